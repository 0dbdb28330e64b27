"""Shared fixtures for the core tests."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import core
from tests.vectors import load_vectors


@pytest.fixture(scope="session")
def vectors() -> dict[str, Any]:
    return load_vectors()


def xyz(d: dict[str, list[float]]) -> np.ndarray:
    return np.stack([np.asarray(d[k]) for k in "xyz"], axis=1)


def bias_model(bias: tuple[float, float, float], **kw: Any) -> core.PlatformModel:
    return core.PlatformModel(
        site=core.GeodeticSite(latitude_rad=np.radians(kw.pop("latitude_deg", 47.23))),
        attitude_np=kw.pop("attitude_np", core.dcm_from_ypr(0.3, 0.2, -0.1)),
        drift=core.DriftPolynomial(np.array([[0, 0, 0]]), np.array([bias])),
        **kw,
    )
