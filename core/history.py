"""Acceleration history: interpolation of the specific force in NED and its derivatives."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import CubicSpline

from core.errors import InputError
from core.types import AccelerationHistory

__all__ = ["History", "static_history", "compile_history"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class History:
    """Specific force ``A(t)`` in NED with right-sided Taylor coefficients.

    Attributes
    ----------
    kind : {"static", "linear", "cubic", "previous"}
    t_s : ndarray, shape (n,)
        Knots (empty for ``static``).
    values : ndarray, shape (n, 3), m/s^2
    jumps_s : ndarray
        Times inside the span where ``A`` itself is discontinuous (``previous``).
    kinks_s : ndarray
        Times where a derivative of ``A`` is discontinuous (knots of ``linear``; of ``cubic``
        the third derivative only, not listed).
    """

    kind: str
    t_s: FloatArray
    values: FloatArray
    jumps_s: FloatArray = field(default_factory=lambda: np.empty(0))
    kinks_s: FloatArray = field(default_factory=lambda: np.empty(0))
    spline: CubicSpline | None = None

    @property
    def breaks_s(self) -> FloatArray:
        """Every time where the local derivatives stop being valid (jumps and kinks)."""
        return np.union1d(self.jumps_s, self.kinks_s)

    def frozen_at(self, t: float) -> History:
        """The value at ``t`` (after a jump there) held for ever: a ``previous`` history
        between two of its jumps, so that a segment ending at a jump sees its left limit."""
        return History("static", np.empty(0), self(t)[:1].copy())

    def covers(self, t_min: float, t_max: float) -> bool:
        if self.kind == "static":
            return True
        return bool(self.t_s[0] <= t_min and t_max <= self.t_s[-1])

    def __call__(self, t: ArrayLike) -> FloatArray:
        """``A(t)``, shape (len(t), 3), m/s^2; at a jump the value after it."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if self.kind == "static":
            return np.broadcast_to(self.values[0], (t.size, 3)).copy()
        if self.kind == "previous":
            idx = np.clip(np.searchsorted(self.t_s, t, side="right") - 1, 0, self.t_s.size - 1)
            return self.values[idx]
        if self.kind == "linear":
            return np.stack([np.interp(t, self.t_s, self.values[:, j]) for j in range(3)], -1)
        assert self.spline is not None
        return np.asarray(self.spline(t))

    def taylor(self, t: float, order: int) -> FloatArray:
        """Right-sided Taylor coefficients ``A(t + s) = sum_k out[k] s**k``, shape (order+1, 3)."""
        out = np.zeros((order + 1, 3))
        if self.kind in ("static", "previous"):
            out[0] = self(t)[0]
            return out
        # Segment to the right of t (a knot at t belongs to the segment it starts).
        i = int(np.clip(np.searchsorted(self.t_s, t, side="right") - 1, 0, self.t_s.size - 2))
        if self.kind == "linear":
            dt = self.t_s[i + 1] - self.t_s[i]
            slope = (self.values[i + 1] - self.values[i]) / dt
            out[0] = self.values[i] + slope * (t - self.t_s[i])
            if order >= 1:
                out[1] = slope
            return out
        assert self.spline is not None
        # The spline's own local cubic of that segment, re-centred at t.
        c = self.spline.c[:, i, :]  # (4, 3): c[0] (x - x_i)^3 + ... + c[3]
        d = t - self.t_s[i]
        poly = [c[3] + d * (c[2] + d * (c[1] + d * c[0])), c[2] + d * (2 * c[1] + 3 * d * c[0])]
        poly += [c[1] + 3 * d * c[0], c[0]]
        for k in range(min(order, 3) + 1):
            out[k] = poly[k]
        return out


def static_history(gravity_m_s2: float) -> History:
    """At rest: ``A = (0, 0, -g)`` for all time."""
    return History("static", np.empty(0), np.array([[0.0, 0.0, -gravity_m_s2]]))


def compile_history(history: AccelerationHistory) -> History:
    """Validate samples and build the interpolant."""
    t = np.asarray(history.t_s, dtype=float)
    a = np.asarray(history.specific_force_ned_m_s2, dtype=float)
    kind = history.interpolation
    if t.ndim != 1 or t.size < 2:
        raise InputError("history.t_s", "need at least two sample times")
    if a.shape != (t.size, 3):
        raise InputError("history.specific_force_ned_m_s2", f"expected shape ({t.size}, 3)")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(a))):
        raise InputError("history", "sample times and values must be finite")
    if np.any(np.diff(t) <= 0):
        first = int(np.argmax(np.diff(t) <= 0)) + 1
        raise InputError("history.t_s", f"must be strictly increasing (index {first})")
    inner = t[1:-1]
    if kind == "previous":
        # Every sample after the first whose value differs from the one before is a jump,
        # the last one included (at the end of the span the value after it counts too).
        jumps = t[1:][np.any(a[1:] != a[:-1], axis=1)]
        return History(kind, t, a, jumps_s=jumps)
    if kind == "linear":
        slopes = np.diff(a, axis=0) / np.diff(t)[:, None]
        kinks = inner[np.any(slopes[1:] != slopes[:-1], axis=1)]
        return History(kind, t, a, kinks_s=kinks)
    if kind == "cubic":
        if t.size < 4:
            spline = CubicSpline(t, a, axis=0, bc_type="natural")
        else:
            spline = CubicSpline(t, a, axis=0)
        return History(kind, t, a, spline=spline)
    raise InputError("history.interpolation", f"unknown interpolation {kind!r}")
