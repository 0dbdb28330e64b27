"""Earth constants and the site's rate and gravity (WGS-84)."""

from __future__ import annotations

import numpy as np

from core.arrays import FloatArray

__all__ = ["EARTH_RATE_RAD_S", "STANDARD_GRAVITY_M_S2", "normal_gravity", "earth_rate_ned"]

EARTH_RATE_RAD_S = 7.292115e-5
"""WGS-84 angular velocity of the Earth, rad/s."""

STANDARD_GRAVITY_M_S2 = 9.80665
"""The conventional ``g`` that scales per-g drift coefficients (not the local gravity)."""

_A_M = 6378137.0
_F = 1.0 / 298.257223563
_B_M = 6356752.3142  # semi-minor axis, as tabulated in NIMA TR8350.2
_GAMMA_E = 9.7803253359  # normal gravity at the equator
_GAMMA_P = 9.8321849378  # normal gravity at the poles
_M_RATIO = 0.00344978650684  # omega^2 a^2 b / GM


def normal_gravity(latitude_rad: float, height_m: float = 0.0) -> float:
    """WGS-84 normal gravity magnitude, m/s^2.

    Somigliana's closed formula on the ellipsoid (in its a, b, gamma_e, gamma_p form) with
    the second-order height correction (NIMA TR8350.2, eqs. 4-1 and 4-3).

    Parameters
    ----------
    latitude_rad : float
        Geodetic latitude, rad.
    height_m : float
        Height above the ellipsoid, m.
    """
    s2 = np.sin(latitude_rad) ** 2
    c2 = 1.0 - s2
    gamma0 = (_A_M * _GAMMA_E * c2 + _B_M * _GAMMA_P * s2) / np.sqrt(_A_M**2 * c2 + _B_M**2 * s2)
    h = height_m
    correction = (
        1.0 - 2.0 / _A_M * (1.0 + _F + _M_RATIO - 2.0 * _F * s2) * h + 3.0 * h * h / _A_M**2
    )
    return float(gamma0 * correction)


def earth_rate_ned(latitude_rad: float, earth_rate_rad_s: float) -> FloatArray:
    """Earth rate in the site's NED frame, ``Omega (cos phi, 0, -sin phi)``, shape (3,), rad/s."""
    return earth_rate_rad_s * np.array([np.cos(latitude_rad), 0.0, -np.sin(latitude_rad)])
