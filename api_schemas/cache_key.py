"""The cache key of a request: the SHA-256 of its canonical SI form.

Canonical: defaults filled in, units converted, terms sorted, the grid expanded, the model and
document versions included, options that cannot change the answer left out, and every ``-0.0``
written as ``0.0`` (the two are the same input). orjson writes each float as its shortest
round-trip repr with sorted keys, so equal SI inputs give equal bytes and no digit is lost.
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np
import orjson

__all__ = ["cache_key", "DOCUMENT_VERSION"]

DOCUMENT_VERSION = "v1.1"
"""Bump when the layout of the response document changes: cached documents are keyed on it."""


def _without_negative_zero(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value + 0.0 if value.dtype.kind == "f" else value  # -0.0 + 0.0 == +0.0
    if isinstance(value, float):
        return value + 0.0
    if isinstance(value, dict):
        return {k: _without_negative_zero(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_without_negative_zero(v) for v in value]
    return value


def cache_key(canonical: dict[str, Any]) -> str:
    """Hex SHA-256 of ``canonical`` (a dict of JSON scalars, lists and numpy arrays)."""
    blob = orjson.dumps(
        _without_negative_zero(canonical),
        option=orjson.OPT_SORT_KEYS | orjson.OPT_SERIALIZE_NUMPY,
    )
    return hashlib.sha256(blob).hexdigest()
