"""The worked scenario of MODEL.md section 5, for bench scripts, tests and documentation."""

from __future__ import annotations

import numpy as np

from core.model.frames import dcm_from_ypr
from core.types import DriftPolynomial, GeodeticSite, PlatformModel

__all__ = ["seed_scenario"]


def seed_scenario() -> PlatformModel:
    """Latitude 47.23 deg, height 0, at rest (WGS-84 normal gravity), yaw/pitch/roll 30/10/-5 deg.

    Drift (rad/s per (m/s^2)^order): bias ``(1.0, -0.8, 0.5)e-6``; linear terms (rows X, Y, Z,
    columns fX, fY, fZ) ``[[0.9, 0.3, -0.4], [-0.2, 1.1, 0.5], [0.35, -0.6, 0.8]] * 1e-7``;
    an ``fX fY`` term ``(2.0, -1.5, 1.0)e-9`` and an ``fZ^2`` term ``(0.5, -0.75, 1.0)e-9``.
    """
    linear = np.array([[0.9, 0.3, -0.4], [-0.2, 1.1, 0.5], [0.35, -0.6, 0.8]]) * 1e-7
    powers = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [0, 0, 2]])
    coefficients = np.array(
        [
            [1.0e-6, -0.8e-6, 0.5e-6],
            linear[:, 0],
            linear[:, 1],
            linear[:, 2],
            [2.0e-9, -1.5e-9, 1.0e-9],
            [0.5e-9, -0.75e-9, 1.0e-9],
        ]
    )
    return PlatformModel(
        site=GeodeticSite(latitude_rad=float(np.radians(47.23)), height_m=0.0),
        attitude_np=dcm_from_ypr(*np.radians([30.0, 10.0, -5.0])),
        drift=DriftPolynomial(powers=powers, coefficients=coefficients),
    )
