"""Worked example of the v1 request: the scenario of MODEL.md section 5 (analytic method)."""

from __future__ import annotations

from typing import Any

__all__ = ["SEED_SCENARIO_REQUEST"]

# Latitude 47.23 deg at sea level, WGS-84 gravity, yaw 30 / pitch 10 / roll -5 deg; drift: a bias,
# a full linear (g-sensitive) matrix, an fX*fY and an fZ^2 term, all in SI; 1000 s every 10 s.
SEED_SCENARIO_REQUEST: dict[str, Any] = {
    "site": {"latitude_deg": 47.23, "height_m": 0.0},
    "attitude": {"yaw_deg": 30.0, "pitch_deg": 10.0, "roll_deg": -5.0},
    "drift": {
        "rate_unit": "rad/s",
        "acceleration_unit": "m/s^2",
        "terms": [
            {"powers": [0, 0, 0], "coefficients": [1.0e-6, -8.0e-7, 5.0e-7]},
            {"powers": [1, 0, 0], "coefficients": [9.0e-8, -2.0e-8, 3.5e-8]},
            {"powers": [0, 1, 0], "coefficients": [3.0e-8, 1.1e-7, -6.0e-8]},
            {"powers": [0, 0, 1], "coefficients": [-4.0e-8, 5.0e-8, 8.0e-8]},
            {"powers": [1, 1, 0], "coefficients": [2.0e-9, -1.5e-9, 1.0e-9]},
            {"powers": [0, 0, 2], "coefficients": [5.0e-10, -7.5e-10, 1.0e-9]},
        ],
    },
    "output": {"t_end_s": 1000.0, "step_s": 10.0},
    "method": "analytic",
    "tolerance": 0.01,
    "compare": False,
}
