"""Ready-made position sets of a three-axis platform at rest."""

from __future__ import annotations

import math

import numpy as np

from core.arrays import FloatArray
from core.errors import InputError

_AXES = "xyz"


def _c_np(up: FloatArray, north: FloatArray, heading_rad: float = 0.0) -> FloatArray:
    """``C_np`` with the platform vector ``up`` (platform coordinates) pointing up and ``north``
    pointing North, then the whole platform turned by ``heading_rad`` about Down."""
    down = -np.asarray(up, dtype=float)
    n = np.asarray(north, dtype=float)
    east = np.cross(down, n)
    c_pn = np.column_stack([n, east, down])
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.asarray(rz @ c_pn.T)


def _signed(axis: int, sign: float) -> FloatArray:
    v = np.zeros(3)
    v[axis] = sign
    return v


def position_set(kind: str, *, axis: str = "x", steps: int = 8) -> list[tuple[str, FloatArray]]:
    """Named attitudes ``C_np`` of a ready-made test.

    ``six``: each platform axis up, then down (the next axis cyclically pointing North);
    ``twelve``: the six, and each turned 90 deg about the vertical; ``twentyfour``: every one
    of the 24 axis-aligned attitudes (6 axes up x 4 headings, 90 deg apart); ``tumble``: the
    platform turned about its ``axis`` (held horizontal, pointing North) in ``steps`` equal
    steps of 360 / steps deg, starting with the next axis cyclically up.
    """
    out: list[tuple[str, FloatArray]] = []
    if kind == "tumble":
        if axis not in _AXES:
            raise InputError("positions.tumble.axis", "must be x, y or z")
        if not 2 <= steps <= 360:
            raise InputError("positions.tumble.steps", "must be in [2, 360]")
        a = _AXES.index(axis)
        b, c = (a + 1) % 3, (a + 2) % 3
        for k in range(steps):
            ang = 2.0 * math.pi * k / steps
            up = math.cos(ang) * _signed(b, 1.0) + math.sin(ang) * _signed(c, 1.0)
            deg = 360.0 * k / steps
            out.append((f"tumble-{axis}-{deg:g}deg", _c_np(up, _signed(a, 1.0))))
        return out
    headings = {"six": [0.0], "twelve": [0.0, 90.0], "twentyfour": [0.0, 90.0, 180.0, 270.0]}
    if kind not in headings:
        raise InputError("positions", "must be six, twelve, twentyfour or a tumble")
    for heading in headings[kind]:
        for a in range(3):
            for sign, word in ((1.0, "up"), (-1.0, "down")):
                north = _signed((a + 1) % 3, 1.0)
                name = f"{_AXES[a]}-{word}"
                if kind != "six":
                    name += f"-{heading:g}deg"
                out.append((name, _c_np(_signed(a, sign), north, math.radians(heading))))
    return out
