"""``core.predict(..., method="numerical")`` against the independent Picard solver.

Only the public API of ``core`` (``core/__init__.py``, ``core/types.py``) is used here; the
reference side is :mod:`tests.independent.picard`, written from MODEL.md alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

import core

from .picard import normal_gravity, solve_picard, ypr_dcm

LAT_MODEL = math.radians(47.23)
YPR_MODEL = (30.0, 10.0, -5.0)
MODEL_TERMS = (
    ((0, 0, 0), (1.0e-6, -0.8e-6, 0.5e-6)),
    ((1, 0, 0), (0.9e-7, -0.2e-7, 0.35e-7)),
    ((0, 1, 0), (0.3e-7, 1.1e-7, -0.6e-7)),
    ((0, 0, 1), (-0.4e-7, 0.5e-7, 0.8e-7)),
    ((1, 1, 0), (2.0e-9, -1.5e-9, 1.0e-9)),
    ((0, 0, 2), (0.5e-9, -0.75e-9, 1.0e-9)),
)
CUBIC_TERMS = MODEL_TERMS + (
    ((3, 0, 0), (4.0e-11, -2.0e-11, 1.0e-11)),
    ((0, 0, 3), (-3.0e-11, 5.0e-11, 2.0e-11)),
    ((2, 1, 0), (1.5e-11, 3.0e-11, -2.5e-11)),
    ((1, 1, 1), (-2.0e-11, 1.0e-11, 4.0e-11)),
    ((0, 2, 1), (2.5e-11, -1.0e-11, 1.0e-11)),
    ((1, 0, 2), (1.0e-11, 2.0e-11, -3.0e-11)),
)


@dataclass(frozen=True)
class Scenario:
    name: str
    latitude_deg: float
    ypr_deg: tuple[float, float, float]
    terms: tuple[tuple[tuple[int, int, int], tuple[float, float, float]], ...]
    t_end_s: float = 1.0e4
    n_points: int = 1001
    height_m: float = 0.0
    history: str | None = None  # None (static), "linear" or "previous"


def _history(kind: str, g: float, t_end: float) -> tuple[np.ndarray, np.ndarray, str]:
    rest = [0.0, 0.0, -g]
    if kind == "linear":
        # 0.5 g North from 2300 s to 5000 s, with 300 s ramps up and down
        t_h = [0.0, 2000.0, 2300.0, 5000.0, 5300.0, t_end]
        a_h = [rest, rest, [0.5 * g, 0.0, -g], [0.5 * g, 0.0, -g], rest, rest]
    else:
        # steps on a grid time (3000 s) and off the grid (6543.21 s), back at rest at 8000 s
        # (core wants the samples to cover the whole horizon)
        t_h = [0.0, 3000.0, 6543.21, 8000.0, t_end]
        a_h = [rest, [0.3 * g, -0.2 * g, -1.1 * g], [-0.1 * g, 0.4 * g, -0.9 * g], rest, rest]
    return np.array(t_h), np.array(a_h, dtype=float), kind


SCENARIOS = [
    Scenario("model_md", 47.23, YPR_MODEL, MODEL_TERMS),
    Scenario("equator", 0.0, (-60.0, 5.0, 20.0), MODEL_TERMS),
    Scenario("near_pole", 89.9, YPR_MODEL, MODEL_TERMS),
    Scenario("cubic_terms", 47.23, (120.0, -15.0, 40.0), CUBIC_TERMS, t_end_s=2.0e4),
    Scenario("linear_history_half_g_north", 47.23, YPR_MODEL, MODEL_TERMS, history="linear"),
    Scenario("previous_step_history", 47.23, YPR_MODEL, MODEL_TERMS, history="previous"),
    Scenario("axis_aligned", 47.23, (0.0, 0.0, 0.0), MODEL_TERMS),
    Scenario("south_high_site", -33.9, (200.0, -25.0, 75.0), MODEL_TERMS, height_m=2500.0),
    # ~20 rad of drift rotation: the Picard solver needs several windows here
    Scenario(
        "large_drift_long_horizon",
        47.23,
        YPR_MODEL,
        tuple((p, tuple(50.0 * c for c in k)) for p, k in MODEL_TERMS),
        t_end_s=1.0e5,
    ),
]


@pytest.mark.parametrize("sc", SCENARIOS, ids=[s.name for s in SCENARIOS])
def test_core_numerical_matches_picard(sc: Scenario) -> None:
    lat = math.radians(sc.latitude_deg)
    c_np0 = ypr_dcm(*(math.radians(a) for a in sc.ypr_deg))
    powers = np.array([p for p, _ in sc.terms], dtype=np.int64)
    coefs = np.array([k for _, k in sc.terms], dtype=float)
    g = normal_gravity(lat, sc.height_m)
    t = np.linspace(0.0, sc.t_end_s, sc.n_points)
    hist = _history(sc.history, g, sc.t_end_s) if sc.history else None

    model = core.PlatformModel(
        site=core.GeodeticSite(latitude_rad=lat, height_m=sc.height_m),
        attitude_np=c_np0,
        drift=core.DriftPolynomial(powers=powers, coefficients=coefs),
        history=None
        if hist is None
        else core.SpecificForceHistory(
            t_s=hist[0], specific_force_ned_m_s2=hist[1], interpolation=hist[2]
        ),
    )
    sol = core.predict(model, t, method="numerical")
    ref = solve_picard(lat, c_np0, powers, coefs, t, g, history=hist)

    if hist is None:  # core picks its own WGS-84 normal gravity
        assert sol.gravity_m_s2 == pytest.approx(g, rel=1e-14)
    assert np.array_equal(np.asarray(sol.t_s), t)
    nu_max = ref["nu_rad_s"].max()
    phi_max = np.abs(ref["drift_angle_rad"]).max()
    dev = {
        "nu": np.abs(sol.nu_rad_s - ref["nu_rad_s"]).max() / nu_max,
        "platform": np.abs(sol.omega_platform_rad_s - ref["omega_platform_rad_s"]).max() / nu_max,
        "inertial": np.abs(sol.omega_inertial_rad_s - ref["omega_inertial_rad_s"]).max() / nu_max,
        "drift_angle": np.abs(sol.drift_angle_rad - ref["drift_angle_rad"]).max() / phi_max,
        "rotation_angle": np.abs(sol.rotation_angle_rad - ref["rotation_angle_rad"]).max()
        / ref["rotation_angle_rad"][-1],
    }
    bad = {k: v for k, v in dev.items() if not v < 1e-9}
    assert not bad, f"{sc.name}: deviations above 1e-9: {bad} (all: {dev})"
