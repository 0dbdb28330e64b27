"""The reference answers of MODEL.md section 5 (``shared/vectors/seed_scenario.json``, beside
the checkout): loaded once here for the core, API and e2e tests. Missing, they fail the tests
that need them, in CI or not."""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any

import pytest

VECTORS = Path(__file__).resolve().parents[2] / "shared" / "vectors" / "seed_scenario.json"


@functools.cache
def _read() -> str:
    return VECTORS.read_text()


def load_vectors() -> dict[str, Any]:
    """A fresh copy of the vectors (a test may change what it gets)."""
    if not VECTORS.exists():
        pytest.fail(f"reference vectors not found at {VECTORS} (shared/ beside the checkout)")
    data: dict[str, Any] = json.loads(_read())
    return data
