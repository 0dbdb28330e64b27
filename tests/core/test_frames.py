"""Attitude conversions: yaw/pitch/roll to a DCM and back."""

from __future__ import annotations

import numpy as np
import pytest

import core


@pytest.mark.parametrize(
    "ypr_deg",
    [(30.0, 10.0, -5.0), (-170.0, 89.0, 179.0), (0.0, 90.0, 45.0), (0.0, -90.0, -120.0), (0, 0, 0)],
)
def test_ypr_from_dcm_inverts_dcm_from_ypr(ypr_deg: tuple[float, float, float]) -> None:
    """Round trip to the matrix within 1e-15; at gimbal lock (pitch +-90) yaw comes back 0."""
    c = core.dcm_from_ypr(*np.radians(ypr_deg))
    yaw, pitch, roll = core.ypr_from_dcm(c)
    np.testing.assert_allclose(core.dcm_from_ypr(yaw, pitch, roll), c, atol=1e-15)
    if abs(ypr_deg[1]) == 90.0:
        assert yaw == 0.0
    else:
        np.testing.assert_allclose(np.degrees([yaw, pitch, roll]), ypr_deg, atol=1e-12)


def test_ypr_from_dcm_on_random_rotations() -> None:
    from scipy.spatial.transform import Rotation

    for c in Rotation.random(200, random_state=7).as_matrix():
        np.testing.assert_allclose(core.dcm_from_ypr(*core.ypr_from_dcm(c)), c, atol=1e-14)
