"""The reference solver against the shared vectors and exact solutions."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import core
from core.examples import seed_scenario

from .conftest import bias_model, xyz


@pytest.mark.parametrize("horizon", ["horizon_1000s", "horizon_10000s"])
def test_matches_shared_vectors(vectors: dict[str, Any], horizon: str) -> None:
    v = vectors[horizon]
    t = np.asarray(v["t_s"])
    sol = core.predict(seed_scenario(), t, method="numerical")
    scale = max(v["nu_rad_s"])
    # MODEL.md expects agreement near 1e-9 of max nu; measured: 4e-16 (1e3 s) and 3e-15 (1e4 s)
    # for the rates, 2e-15 and 3e-13 of max |phi| for the angles. Both solvers run DOP853 at
    # rtol 1e-12: the rates depend on the attitude only through |phi| ~ 1e-2, so their error
    # stays far below 1e-13; the angles' relative error accumulates up to about rtol (1e-12).
    assert np.max(np.abs(sol.nu_rad_s - v["nu_rad_s"])) < 1e-13 * scale
    assert np.max(np.abs(sol.omega_platform_rad_s - xyz(v["omega_platform_rad_s"]))) < 1e-13 * scale
    angles = xyz(v["drift_angle_rad"])
    assert np.max(np.abs(sol.drift_angle_rad - angles)) < 2e-12 * np.max(np.abs(angles))
    assert sol.gravity_m_s2 == pytest.approx(v["gravity_m_s2_used"], rel=1e-15)


def test_bias_only_is_exact() -> None:
    bias = (1.0e-6, -0.8e-6, 0.5e-6)
    t = np.linspace(0.0, 1e4, 101)
    sol = core.predict(bias_model(bias), t, method="numerical")
    nu = np.linalg.norm(bias)
    np.testing.assert_allclose(sol.omega_platform_rad_s, np.tile(bias, (t.size, 1)), rtol=1e-14)
    np.testing.assert_allclose(sol.rotation_angle_rad, nu * t, rtol=1e-11, atol=1e-20)
    np.testing.assert_allclose(sol.drift_angle_rad, np.outer(t, bias), rtol=1e-11, atol=1e-20)
    # Inertial projection: C_ip(t) omega with C_ip = C_np0 E and E rotating about omega itself.
    c_np0 = core.dcm_from_ypr(0.3, 0.2, -0.1)
    np.testing.assert_allclose(sol.omega_inertial_rad_s[-1], c_np0 @ bias, rtol=1e-12)


def test_pole_with_z_on_the_earth_axis_drifts_constantly() -> None:
    """North pole, Z down = -Earth axis, drift about Z from fZ terms: gravity stays on Z.

    (cos(pi/2) is 6e-17 in floating point, which tilts the Earth axis by as much: hence the
    1e-14 relative floor on the components that are zero in exact arithmetic.)

    The fX and fY terms have arbitrary coefficients but see fX = fY = 0 for ever; the platform
    turns about Z, which is vertical and inertially fixed, so nothing changes: the exact answer
    is a constant drift and a linearly growing angle about Z.
    """
    model = core.PlatformModel(
        site=core.GeodeticSite(latitude_rad=np.pi / 2),
        attitude_np=core.dcm_from_ypr(0.7, 0.0, 0.0),
        drift=core.DriftPolynomial(
            np.array([[0, 0, 1], [0, 0, 2], [1, 0, 0], [0, 1, 1]]),
            np.array([[0.0, 0.0, -3e-7], [0.0, 0.0, 2e-9], [5e-7, 5e-7, 5e-7], [1e-7, 1e-7, 1e-7]]),
        ),
    )
    t = np.linspace(0.0, 2e4, 41)
    fz = -core.normal_gravity(np.pi / 2)
    expected = np.array([0.0, 0.0, -3e-7 * fz + 2e-9 * fz**2])
    for method in ("numerical", "analytic"):
        sol = core.predict(model, t, method=method)
        np.testing.assert_allclose(
            sol.omega_platform_rad_s,
            np.tile(expected, (41, 1)),
            rtol=1e-14,
            atol=1e-14 * abs(expected[2]),
        )
        np.testing.assert_allclose(sol.drift_angle_rad[:, 2], expected[2] * t, rtol=1e-11)
        np.testing.assert_allclose(
            sol.drift_angle_rad[:, :2], 0.0, atol=1e-14 * abs(expected[2]) * t[-1]
        )


def test_zero_drift_gives_zeros() -> None:
    sol = core.predict(bias_model((0.0, 0.0, 0.0)), np.linspace(0, 1e3, 11), method="numerical")
    for series in (sol.nu_rad_s, sol.drift_angle_rad, sol.rotation_angle_rad):
        assert np.all(series == 0.0)
