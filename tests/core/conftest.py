"""Shared fixtures for the core tests."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import core
from core.examples import seed_scenario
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


def degenerate_models() -> dict[str, core.PlatformModel]:
    """The seed scenario bent to the edges: no drift, the poles, the equator, platform axes along
    NED, no Earth rate (for every method: each must match the reference there)."""
    base = seed_scenario()
    zero = core.DriftPolynomial(np.array([[0, 0, 0]]), np.zeros((1, 3)))
    return {
        "zero drift": core.PlatformModel(base.site, base.attitude_np, zero),
        "pole": core.PlatformModel(core.GeodeticSite(np.pi / 2), base.attitude_np, base.drift),
        "south pole": core.PlatformModel(
            core.GeodeticSite(-np.pi / 2), base.attitude_np, base.drift
        ),
        "equator": core.PlatformModel(core.GeodeticSite(0.0), base.attitude_np, base.drift),
        "axis aligned": core.PlatformModel(base.site, np.eye(3), base.drift),
        "no earth rate": core.PlatformModel(
            base.site, base.attitude_np, base.drift, earth_rate_rad_s=0.0
        ),
    }
