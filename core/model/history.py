"""Acceleration history: interpolation of the specific force in NED and its derivatives."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike
from scipy.interpolate import CubicSpline

from core.arrays import FloatArray
from core.errors import InputError, require_increasing
from core.model.earth import STANDARD_GRAVITY_M_S2
from core.types import SpecificForceHistory

__all__ = [
    "History",
    "static_history",
    "check_history",
    "compile_history",
    "cubic_extrema",
    "MAX_SPECIFIC_FORCE_M_S2",
    "MIN_CUBIC_SPACING_S",
    "MIN_CUBIC_RELATIVE_SPACING",
]


MAX_SPECIFIC_FORCE_M_S2 = 1.0e4
"""Largest specific-force component (m/s^2, about 1000 g) a history may reach anywhere: at its
samples and, for ``cubic``, anywhere on the spline between them (the contract's bound)."""

MIN_CUBIC_SPACING_S = 1.0e-6
MIN_CUBIC_RELATIVE_SPACING = 1.0e-9
"""A cubic history's samples must be at least ``max(MIN_CUBIC_SPACING_S,
MIN_CUBIC_RELATIVE_SPACING * max|t|)`` apart.

Why: a spacing ``h`` among times of size ``T`` is itself rounded by ``1.1e-16 T``; at
``h >= 1e-9 T`` that is below 1e-7 relative, so the spline's divided differences (and its
not-a-knot end conditions, singular when a spacing rounds to nothing) are well determined.
The absolute floor keeps the spline's third-derivative coefficients (``~ dA / h^3``, dA up to
``2 MAX_SPECIFIC_FORCE_M_S2``) far from overflow in the drift jets, and no accelerometer record
is sampled faster than 1 MHz. ``linear`` and ``previous`` need no such floor: their values stay
within the samples whatever the spacing."""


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

    def pieces_until(self, t_end: float) -> FloatArray:
        """The ends of the pieces on which ``A`` is one polynomial in ``t``, over
        ``[0, t_end]``: 0, the breaks inside, the knots of a cubic spline inside, ``t_end``."""
        cuts = [np.array([0.0, t_end])]
        breaks = self.breaks_s
        cuts.append(breaks[(breaks > 0.0) & (breaks < t_end)])
        if self.kind == "cubic":
            cuts.append(self.t_s[(self.t_s > 0.0) & (self.t_s < t_end)])
        return np.unique(np.concatenate(cuts))

    @property
    def piece_degree(self) -> int:
        """Degree in ``t`` of ``A`` on one piece (0 static or steps, 1 linear, 3 cubic)."""
        return {"static": 0, "previous": 0, "linear": 1, "cubic": 3}[self.kind]

    def frozen_at(self, t: float) -> History:
        """The value at ``t`` (after a jump there) held for ever: a ``previous`` history
        between two of its jumps, so that a segment ending at a jump sees its left limit."""
        return History("static", np.empty(0), self(t)[:1].copy())

    def __call__(self, t: ArrayLike) -> FloatArray:
        """``A(t)``, shape (len(t), 3), m/s^2; at a jump the value after it."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if self.kind == "static":
            return np.broadcast_to(self.values[0], (t.size, 3)).copy()
        if self.kind == "previous":
            idx = np.clip(np.searchsorted(self.t_s, t, side="right") - 1, 0, self.t_s.size - 1)
            return self.values[idx]
        if self.kind == "linear":
            # One searchsorted and weights for the three components at once (np.interp per
            # column would copy the strided columns on every call); held flat outside.
            knots, v = self.t_s, self.values
            seg = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, knots.size - 2)
            w = ((t - knots[seg]) / (knots[seg + 1] - knots[seg]))[:, None]
            acc = v[seg] + w * (v[seg + 1] - v[seg])
            return np.where(
                (t >= knots[-1])[:, None], v[-1], np.where((t <= knots[0])[:, None], v[0], acc)
            )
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


def check_history(history: SpecificForceHistory, t_end_s: float | None = None) -> None:
    """The preconditions on a history that need no interpolant, in O(n).

    At least two finite samples, of shape (n, 3); strictly increasing times; every component
    within ``MAX_SPECIFIC_FORCE_M_S2``; and, given ``t_end_s``, samples covering
    ``[0, t_end_s]``. :func:`compile_history` and the solvers rely on these; the HTTP layer
    calls this before queueing a request, so a bad history is refused in milliseconds.

    Raises
    ------
    InputError
        Naming ``history.t_s`` (with the sample's ``index`` where one is at fault) or
        ``history.specific_force_ned_m_s2``.
    """
    t = np.asarray(history.t_s, dtype=float)
    a = np.asarray(history.specific_force_ned_m_s2, dtype=float)
    if t.ndim != 1 or t.size < 2:
        raise InputError("history.t_s", "need at least two sample times", kind="too_short")
    if a.shape != (t.size, 3):
        raise InputError(
            "history.specific_force_ned_m_s2",
            f"expected shape ({t.size}, 3), got {a.shape}",
            kind="length_mismatch",
        )
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(a))):
        raise InputError("history", "sample times and values must be finite", kind="not_finite")
    require_increasing(t, "history.t_s")
    peak = float(np.max(np.abs(a)))
    if peak > MAX_SPECIFIC_FORCE_M_S2:
        i, j = np.unravel_index(int(np.argmax(np.abs(a))), a.shape)
        g0 = STANDARD_GRAVITY_M_S2
        raise InputError(
            "history.specific_force_ned_m_s2",
            f"the {'NED'[j]} component is {a[i, j]:.6g} m/s^2 ({a[i, j] / g0:.6g} g) at"
            f" t = {t[i]:.9g} s, beyond +-{MAX_SPECIFIC_FORCE_M_S2:g} m/s^2"
            f" ({MAX_SPECIFIC_FORCE_M_S2 / g0:.5g} g)",
            index=int(i),
            kind="out_of_range",
        )
    if t_end_s is not None and (t[0] > 0.0 or t[-1] < t_end_s):
        raise InputError(
            "history.t_s",
            f"the samples span [{t[0]:.9g}, {t[-1]:.9g}] s but must cover [0, {t_end_s:.9g}] s",
            kind="history_coverage",
        )


def compile_history(history: SpecificForceHistory) -> History:
    """Validate samples (:func:`check_history`) and build the interpolant."""
    check_history(history)
    t = np.asarray(history.t_s, dtype=float)
    a = np.asarray(history.specific_force_ned_m_s2, dtype=float)
    kind = history.interpolation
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
        _check_cubic_spacing(t)
        if t.size < 4:
            spline = CubicSpline(t, a, axis=0, bc_type="natural")
        else:
            spline = CubicSpline(t, a, axis=0)
        _check_cubic_bound(spline)
        return History(kind, t, a, spline=spline)
    raise InputError(
        "history.interpolation", f"unknown interpolation {kind!r}", kind="unknown_interpolation"
    )


def _check_cubic_spacing(t: FloatArray) -> None:
    """Refuse sample spacings too small for a well-conditioned spline (see the constants)."""
    floor = max(MIN_CUBIC_SPACING_S, MIN_CUBIC_RELATIVE_SPACING * float(np.max(np.abs(t))))
    h = np.diff(t)
    if np.any(h < floor):
        i = int(np.argmax(h < floor))
        raise InputError(
            "history.t_s",
            f"cubic interpolation needs samples at least {floor:.3g} s apart (1e-6 s, and 1e-9"
            f" of the largest time), but samples {i} and {i + 1} at t = {t[i]:.9g} s are"
            f" {h[i]:.3g} s apart: use linear interpolation, or drop one of them",
            index=i + 1,
            kind="cubic_spacing",
        )


def cubic_extrema(spline: CubicSpline) -> tuple[FloatArray, FloatArray]:
    """Largest ``|A_j|`` of each component over each segment of a cubic spline, in closed form.

    On segment ``i``, ``A_j(t_i + x) = c0 x^3 + c1 x^2 + c2 x + c3`` for ``x`` in ``[0, h_i]``;
    its extrema are at the ends and at the real roots of ``3 c0 x^2 + 2 c1 x + c2`` inside,
    taken by the cancellation-free quadratic formula, vectorized over segments and components.

    Returns
    -------
    peak : ndarray, shape (segments, 3)
        ``max |A_j|`` over the segment.
    where : ndarray, shape (segments, 3)
        A time where it is reached.
    """
    x_knots = np.asarray(spline.x, dtype=float)
    c = np.asarray(spline.c, dtype=float)  # (4, segments, 3)
    h = np.diff(x_knots)[:, None] * np.ones(c.shape[2])
    c0, c1, c2, c3 = c
    candidates = [np.zeros_like(h), h]
    qa, qb, qc = 3.0 * c0, 2.0 * c1, c2
    with np.errstate(all="ignore"):
        disc = qb * qb - 4.0 * qa * qc
        root = np.sqrt(np.where(disc >= 0.0, disc, np.nan))
        big = -0.5 * (qb + np.copysign(root, qb))  # same sign as -qb: no cancellation
        quad = (qa != 0.0) & (disc >= 0.0)
        r1 = np.where(quad & (big != 0.0), big / qa, np.nan)
        r2 = np.where(quad & (big != 0.0), qc / big, np.where(quad, 0.0, np.nan))
        lin = np.where((qa == 0.0) & (qb != 0.0), -qc / qb, np.nan)
    for r in (r1, r2, lin):
        inside = np.isfinite(r) & (r > 0.0) & (r < h)
        candidates.append(np.where(inside, r, 0.0))
    xs = np.stack(candidates)  # (5, segments, 3)
    with np.errstate(all="ignore"):
        vals = np.abs(((c0 * xs + c1) * xs + c2) * xs + c3)
    vals = np.where(np.isfinite(vals), vals, np.inf)
    best = np.argmax(vals, axis=0)
    peak = np.take_along_axis(vals, best[None], 0)[0]
    where = x_knots[:-1, None] + np.take_along_axis(xs, best[None], 0)[0]
    return peak, where


def _check_cubic_bound(spline: CubicSpline) -> None:
    """Refuse a spline that overshoots the specific-force bound between its samples."""
    peak, where = cubic_extrema(spline)
    if not np.all(peak <= MAX_SPECIFIC_FORCE_M_S2):
        flat = int(np.argmax(np.where(np.isnan(peak), np.inf, peak)))
        i, j = np.unravel_index(flat, peak.shape)
        raise InputError(
            "history",
            f"the cubic spline through the samples reaches |A_{'NED'[j]}| = {peak[i, j]:.3g}"
            f" m/s^2 at t = {where[i, j]:.9g} s (between samples {i} and {i + 1}), beyond"
            f" +-{MAX_SPECIFIC_FORCE_M_S2:g} m/s^2: it overshoots the samples; use linear"
            " interpolation, or sample the history more evenly",
            kind="out_of_range",
        )
