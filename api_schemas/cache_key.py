"""The cache key of a request: the SHA-256 of its canonical SI form.

Canonical: defaults filled in, units converted, terms sorted, the grid expanded, the model and
document versions included, options that cannot change the answer left out, and every ``-0.0``
written as ``0.0`` (the two are the same input). The scalars and the structure are serialized by
orjson with sorted keys (each float as its shortest round-trip repr); each numpy array enters
as its shape and its little-endian float64 bytes, so equal SI inputs give equal keys, no digit
is lost, and a 1e6-sample history is hashed in tens of milliseconds rather than printed as text.
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np
import orjson

__all__ = ["cache_key", "DOCUMENT_VERSION"]

DOCUMENT_VERSION = "v1.1"
"""Bump when the layout of the response document changes: cached documents are keyed on it."""


def _structure(value: Any, arrays: list[np.ndarray]) -> Any:
    """``value`` with each array replaced by a placeholder (its place, kind and shape), the
    arrays collected in order; ``-0.0`` becomes ``0.0`` (``-0.0 + 0.0 == +0.0``)."""
    if isinstance(value, np.ndarray):
        kind = "f8" if value.dtype.kind == "f" else "i8"
        arrays.append(np.ascontiguousarray(value + 0.0 if kind == "f8" else value, "<" + kind))
        return {"array": len(arrays) - 1, "dtype": kind, "shape": list(value.shape)}
    if isinstance(value, float):
        return value + 0.0
    if isinstance(value, dict):
        return {k: _structure(v, arrays) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_structure(v, arrays) for v in value]
    return value


def cache_key(canonical: dict[str, Any]) -> str:
    """Hex SHA-256 of ``canonical`` (a dict of JSON scalars, lists and numpy arrays)."""
    arrays: list[np.ndarray] = []
    digest = hashlib.sha256(
        orjson.dumps(_structure(canonical, arrays), option=orjson.OPT_SORT_KEYS)
    )
    for array in arrays:
        digest.update(array.data)  # C-contiguous (see _structure): hashed in place, no copy
    return digest.hexdigest()
