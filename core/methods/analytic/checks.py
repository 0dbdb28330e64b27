"""The paper's interval-end check ``omega_i / omega_j = const``, point by point (plain floats) and
on a grid (numpy), and the scanning search of an interval end (explicit ``check_step_s``)."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from core.arrays import FloatArray
from core.errors import WorkLimitError
from core.methods.analytic.local_law import Vec, _Law, _Model
from core.model.compiled import CompiledModel, rotate_by_transpose
from core.model.frames import cross

_REFINE_POINTS = 16  # scanning mode: sub-points per refinement pass of an interval end
_REFINE_PASSES = 1  # then linear interpolation of the miss in a check_step / 16 bracket
_MAX_BATCH = 4096  # checks evaluated at once: bounds the working memory of a check batch
MAX_CHECKS_EVALUATED = 5_000_000
"""Work budget of one analytic run in interval-end checks (each is one evaluation of the true
drift rate at the propagated attitude): more raises WorkLimitError."""


_TOO_MUCH_WORK = (
    "the analytic method would need more than {what} here: use method 'picard' (exact and"
    " fast) or loosen the tolerance"
)


class _PointCheck:
    """``miss(t) = |omega_true - c nu| / |omega_true|`` at one time, in plain floats.

    ``omega_true`` is the true drift rate at the attitude the approximation has propagated to:
    the platform sees ``Rot(c, theta)^T e_k^T b(t)``.
    """

    def __init__(
        self,
        model: _Model,
        t_k: float,
        u: tuple[Vec, Vec, Vec],
        parts: FloatArray | None,
        axis: Vec,
        law: _Law,
        problem: CompiledModel,
    ) -> None:
        self.model = model
        self.t_k = t_k
        self.u = u
        self.parts = parts
        self.axis = axis
        self.law = law
        self.problem = problem
        self.last = (math.nan, math.nan)  # (t, theta) of the latest check

    def __call__(self, t: float) -> float:
        nu, theta = self.law.nu_theta_at(t - self.t_k)
        self.last = (t, theta)
        cx, cy, cz = self.axis
        if self.model.static:
            a = self.model.rate * t
            ca, sa = math.cos(a), math.sin(a)
            (u0x, u0y, u0z), (u1x, u1y, u1z), (u2x, u2y, u2z) = self.u
            bx = u0x + ca * u1x + sa * u2x
            by = u0y + ca * u1y + sa * u2y
            bz = u0z + ca * u1z + sa * u2z
        else:
            bx, by, bz = self.problem.specific_force_p0(np.array([t]), self.parts)[0].tolist()
        if not (math.isfinite(nu) and math.isfinite(theta)):
            return math.inf
        # f = Rot(c, theta)^T b (Rodrigues), then the true rate there.
        ct, st = math.cos(theta), math.sin(theta)
        sh = math.sin(0.5 * theta)
        along = 2.0 * sh * sh * (bx * cx + by * cy + bz * cz)
        w = self.model.poly.value(
            ct * bx - st * (cy * bz - cz * by) + along * cx,
            ct * by - st * (cz * bx - cx * bz) + along * cy,
            ct * bz - st * (cx * by - cy * bx) + along * cz,
        )
        dx, dy, dz = w[0] - nu * cx, w[1] - nu * cy, w[2] - nu * cz
        dd = dx * dx + dy * dy + dz * dz
        if dd == 0.0:
            return 0.0
        ww = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
        if not (ww > 0.0 and math.isfinite(dd) and math.isfinite(ww)):
            return math.inf
        return math.sqrt(dd / ww)


class _Check:
    """The paper's check ``omega_i / omega_j = const`` on one interval.

    ``miss(t)`` is ``|omega_true - c nu| / |omega_true|`` with ``omega_true`` the true drift
    rate at the attitude the approximation has propagated to. The specific force seen by the
    propagated platform is ``Rot(c, theta)^T e_k^T b(t)``; for a static history ``e_k^T b`` is
    ``[1, cos, sin](rate t) @ basis``, so every vector the check needs is precomputed per
    interval and a whole grid of checks is a few matrix products.
    """

    def __init__(
        self, problem: CompiledModel, t_k: float, parts: FloatArray, axis: FloatArray, law: _Law
    ) -> None:
        self.problem = problem
        self.t_k = t_k
        self.parts = parts
        self.axis = axis
        self.law = law
        self.static = problem.history.kind == "static"
        if self.static:
            basis = parts @ problem.history.values[0]  # (3, 3): rows for 1, cos, sin
            self.basis = np.concatenate(
                [basis, cross(np.broadcast_to(axis, basis.shape), basis)], 1
            )
            self.basis_along = basis @ axis

    def miss(self, t: FloatArray) -> FloatArray:
        nu, theta = self.law.nu_theta(t - self.t_k)
        c = self.axis
        if self.static:
            a = self.problem.rate_rad_s * t
            trig = np.stack([np.ones_like(a), np.cos(a), np.sin(a)], axis=1)
            both = trig @ self.basis  # e_k^T b and c x (e_k^T b)
            along = trig @ self.basis_along
            cos_t, sin_t = np.cos(theta)[:, None], np.sin(theta)[:, None]
            vers = 2.0 * np.sin(0.5 * theta) ** 2
            f = cos_t * both[:, :3] - sin_t * both[:, 3:] + (vers * along)[:, None] * c
        else:
            f = rotate_by_transpose(c, theta, self.problem.specific_force_p0(t, self.parts))
        omega = self.problem.polynomial(f)
        d = omega - nu[:, None] * c
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.sqrt(np.einsum("ij,ij->i", d, d) / np.einsum("ij,ij->i", omega, omega))
        ratio = np.where(np.einsum("ij,ij->i", d, d) == 0.0, 0.0, ratio)
        return np.where(np.isfinite(ratio), ratio, np.inf)


class _Budget:
    """Checks evaluated so far in one run, against :data:`MAX_CHECKS_EVALUATED`."""

    def __init__(self) -> None:
        self.used = 0

    def spend(self, n: int) -> None:
        self.used += n
        if self.used > MAX_CHECKS_EVALUATED:
            raise WorkLimitError(
                "tolerance", _TOO_MUCH_WORK.format(what=f"{MAX_CHECKS_EVALUATED} checks")
            )


def _check_batches(
    t_k: float, t_end: float, step: float, kinks: FloatArray
) -> Iterator[FloatArray]:
    """Check times ``t_k + i step`` in ``(t_k, t_end)``, the kinks there and ``t_end``, in order.

    Generated lazily in batches of 32, 64, ... up to :data:`_MAX_BATCH` points (plus the kinks
    that fall in a batch's span), so that memory stays bounded however many checks the
    interval may take; the run's check budget bounds the time.
    """
    span = t_end - t_k
    count = span / step if step > 0.0 else 0.0  # grid points t_k + i step, i = 1 .. < count
    begin, size, last = 1.0, 32, t_k
    while begin < count:
        idx = np.arange(begin, min(begin + size, count))
        times = t_k + idx * step
        times = times[(times > last) & (times < t_end)]
        hi = float(times[-1]) if times.size else last
        if kinks.size:
            inside = _between(kinks, last, hi, right_closed=True)
            if inside.size:
                times = np.union1d(times, inside)
        if times.size:
            yield times
            last = hi
        begin += size
        size = min(2 * size, _MAX_BATCH)
    # The kinks after the last grid point come in bounded batches too, then the end.
    while kinks.size:
        tail = _between(kinks, last, t_end, right_closed=False)[:_MAX_BATCH]
        if not tail.size:
            break
        yield tail
        last = float(tail[-1])
    yield np.array([t_end])


def _between(sorted_times: FloatArray, lo: float, hi: float, *, right_closed: bool) -> FloatArray:
    """The times in ``(lo, hi]`` (or ``(lo, hi)``) of a sorted array, by bisection."""
    i = int(np.searchsorted(sorted_times, lo, side="right"))
    j = int(np.searchsorted(sorted_times, hi, side="right" if right_closed else "left"))
    return sorted_times[i:j]


def _end_of_interval(
    check: _Check, batches: Iterator[FloatArray], tolerance: float, budget: _Budget
) -> float | None:
    """First time the miss exceeds the tolerance, or ``None`` if every check passes.

    A failed check is bracketed by the last passing one, sub-divided once into
    ``_REFINE_POINTS`` and the crossing taken by linear interpolation of the miss inside the
    final bracket, kept only if the miss there is within the tolerance (else the last passing
    sub-point): an interval never ends past the point where its check failed.
    """
    lo, m_lo = check.t_k, 0.0
    for batch in batches:
        budget.spend(batch.size)
        miss = check.miss(batch)
        bad = miss > tolerance
        if np.any(bad):
            break
        lo, m_lo = float(batch[-1]), float(miss[-1])
    else:
        return None
    first = int(np.argmax(bad))
    if first > 0:
        lo, m_lo = float(batch[first - 1]), float(miss[first - 1])
    hi, m_hi = float(batch[first]), float(miss[first])
    for _ in range(_REFINE_PASSES):
        sub = np.unique(np.linspace(lo, hi, _REFINE_POINTS + 1)[1:-1])
        sub = sub[(sub > lo) & (sub < hi)]
        budget.spend(sub.size)
        m_sub = check.miss(sub)
        sbad = m_sub > tolerance
        if np.any(sbad):
            i = int(np.argmax(sbad))
            hi, m_hi = float(sub[i]), float(m_sub[i])
            if i > 0:
                lo, m_lo = float(sub[i - 1]), float(m_sub[i - 1])
        elif sub.size:
            lo, m_lo = float(sub[-1]), float(m_sub[-1])
    t_end = lo
    if math.isfinite(m_hi) and m_hi > m_lo:
        guess = lo + (tolerance - m_lo) / (m_hi - m_lo) * (hi - lo)
        if lo < guess < hi:
            budget.spend(1)
            if check.miss(np.array([guess]))[0] <= tolerance:
                t_end = guess
    return t_end
