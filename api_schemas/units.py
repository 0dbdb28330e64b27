"""The unit table of the HTTP edge: every non-SI unit the API accepts, as its SI factor."""

from __future__ import annotations

import math
from typing import Literal

from core import STANDARD_GRAVITY_M_S2

__all__ = [
    "RateUnit",
    "AccelerationUnit",
    "RAD_S_PER_RATE_UNIT",
    "M_S2_PER_ACCELERATION_UNIT",
    "RESPONSE_UNITS",
]

RateUnit = Literal["rad/s", "deg/h"]
AccelerationUnit = Literal["m/s^2", "g"]

RAD_S_PER_RATE_UNIT: dict[str, float] = {
    "rad/s": 1.0,
    "deg/h": math.pi / 180.0 / 3600.0,
}
# "g" is the conventional standard gravity that scales per-g coefficients, not the local gravity.
M_S2_PER_ACCELERATION_UNIT: dict[str, float] = {
    "m/s^2": 1.0,
    "g": STANDARD_GRAVITY_M_S2,
}

RESPONSE_UNITS: dict[str, str] = {
    "t_s": "s",
    "nu_rad_s": "rad/s",
    "omega_platform_rad_s": "rad/s",
    "omega_inertial_rad_s": "rad/s",
    "rotation_angle_rad": "rad",
    "drift_angle_rad": "rad",
    "gravity_m_s2": "m/s^2",
    "intervals.t_start_s": "s",
    "intervals.t_end_s": "s",
    "intervals.c0": "1/(rad*s)",
    "intervals.c1": "rad/s",
    "intervals.c2": "s",
    "intervals.axis": "1 (unit vector, platform axes)",
    "intervals.rotation_angle_rad": "rad",
    "intervals.nu0_rad_s": "rad/s",
}
