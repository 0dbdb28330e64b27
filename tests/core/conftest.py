"""Shared fixtures for the core tests."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import core

VECTORS = Path(__file__).resolve().parents[3] / "shared" / "vectors" / "seed_scenario.json"


@pytest.fixture(scope="session")
def vectors() -> dict[str, Any]:
    if not VECTORS.exists():
        pytest.fail(f"reference vectors not found at {VECTORS} (shared/ beside the checkout)")
    data: dict[str, Any] = json.loads(VECTORS.read_text())
    return data


def xyz(d: dict[str, list[float]]) -> np.ndarray:
    return np.stack([np.asarray(d[k]) for k in "xyz"], axis=1)


def bias_model(bias: tuple[float, float, float], **kw: Any) -> core.PlatformModel:
    return core.PlatformModel(
        site=core.GeodeticSite(latitude_rad=np.radians(kw.pop("latitude_deg", 47.23))),
        attitude_np=kw.pop("attitude_np", core.dcm_from_ypr(0.3, 0.2, -0.1)),
        drift=core.DriftPolynomial(np.array([[0, 0, 0]]), np.array([bias])),
        **kw,
    )
