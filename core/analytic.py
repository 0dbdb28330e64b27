"""The paper's analytic interval propagation (MODEL.md section 4).

On each interval the rotation axis ``c`` is frozen (eq. 2) and ``nu = |omega|`` follows the
closed form of ``y'' = c0 e^y`` (eq. 8, :mod:`core.liouville`) or, optionally, of eq. (7)
(:mod:`core.elliptic`). The coefficients come from matching the true model's local
derivatives at the interval start (the paper takes them from matrices of its reference [1],
which we do not have). The interval ends where the paper's check ``omega_i / omega_j = const``
fails at the user's tolerance, evaluated against the true drift rate at the propagated
attitude; the next interval starts from the attitude turned by the finite angle.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from core.errors import InputError, WorkLimitError
from core.liouville import liouville_branch, liouville_nu_theta, liouville_singularity
from core.model import OutputSeries, Problem, chunks, rotate_by_transpose
from core.quaternion import cross, quat_apply, quat_from_axis_angle, quat_mul, quat_rotvec
from core.types import DriftSolution, Interval, Representation

__all__ = ["solve_analytic"]

FloatArray = NDArray[np.float64]

_REFINE_POINTS = 16  # sub-points per refinement pass of an interval end
_REFINE_PASSES = 1  # then linear interpolation of the miss in a check_step / 16 bracket
_SINGULARITY_MARGIN = 0.5  # an interval ends by half the time to a blow-up at the latest
_CHECK_FRACTION = 0.25  # check spacing <= this * tolerance / (rate at which the axis can turn)
_MAX_BATCH = 4096  # checks evaluated at once: bounds the working memory of a check batch
MAX_INTERVALS = 50_000
"""Work budget of one analytic run: more raises WorkLimitError."""
MAX_CHECKS_EVALUATED = 5_000_000
"""Work budget of one analytic run in interval-end checks (each is one evaluation of the true
drift rate at the propagated attitude): more raises WorkLimitError."""
_TOO_MUCH_WORK = (
    "the analytic method would need more than {what} here: use method 'picard' (exact and"
    " fast) or loosen the tolerance"
)
_REPRESENTATIONS = ("liouville", "elliptic", "auto")
_ELLIPTIC_AUTO_RATIO = 1e-3  # 'auto': eq. (7) where |p / nu| > this * (|r nu| + |h|)


@dataclass
class _Law:
    """nu(tau) and theta(tau) on one interval."""

    nu0: float
    alpha: float
    c0: float
    turn_rate: float = 0.0  # |omega'_perp| / nu0 at the start, rad/s
    elliptic: object | None = None

    def nu_theta(self, tau: FloatArray) -> tuple[FloatArray, FloatArray]:
        if self.elliptic is not None:
            return self.elliptic.nu_theta(tau)  # type: ignore[attr-defined,no-any-return]
        return liouville_nu_theta(self.nu0, self.alpha, self.c0, tau)

    @property
    def tau_singular(self) -> float:
        if self.elliptic is not None:
            return float(self.elliptic.tau_singular_s)  # type: ignore[attr-defined]
        return liouville_singularity(self.nu0, self.alpha, self.c0)


def _local_law(
    problem: Problem, t_k: float, parts: FloatArray, representation: Representation
) -> tuple[_Law, FloatArray]:
    """Axis and law matched to the true model's derivatives at ``t_k`` (MODEL.md 4.1-4.5)."""
    order = 2 if representation == "liouville" else 3
    with np.errstate(over="ignore", invalid="ignore"):
        jet = problem.omega_jet(t_k, parts, order)
        nu0 = float(np.linalg.norm(jet[0]))
    if not math.isfinite(nu0):
        raise InputError("drift", f"the drift rate overflows at t = {t_k:g} s (nu0 = {nu0:g})")
    if nu0 == 0.0:
        return _Law(0.0, 0.0, 0.0), np.zeros(3)
    c = jet[0] / nu0
    # Where a derivative overflows (a linear history's segment 1e-300 s long has a slope near
    # 1e304), drop the orders from it on: the law is then of lower order, and the checks at
    # the propagated attitude still end the interval where it misses.
    for top in range(order, -1, -1):
        law = _law_from_jet(jet, top, nu0, c, representation)
        if law is not None:
            return law, c
    raise AssertionError("unreachable: the order-0 law is always finite")


def _law_from_jet(
    jet: FloatArray, top: int, nu0: float, c: FloatArray, representation: Representation
) -> _Law | None:
    """The law from the jet's orders ``0..top`` (higher ones taken as 0); None if it overflows."""
    with np.errstate(over="ignore", invalid="ignore"):
        d1 = float(c @ jet[1]) if top >= 1 else 0.0
        turn_rate = float(np.linalg.norm(jet[1] - d1 * c)) / nu0 if top >= 1 else 0.0
        d2 = 2.0 * float(c @ jet[2]) if top >= 2 else 0.0
        y1 = d1 / nu0
        c0 = (d2 * nu0 - d1 * d1) / nu0**3
        q = 0.25 * y1 * y1 - 0.5 * c0 * nu0
    if not all(math.isfinite(v) for v in (turn_rate, y1, c0, q)):
        return None
    law = _Law(nu0, 0.5 * y1, c0, turn_rate=turn_rate)
    if top == 3:
        from core.elliptic import identify_coefficients, solve_elliptic

        d3 = 6.0 * float(c @ jet[3])
        if not math.isfinite(d3):
            return None
        rhp = identify_coefficients(nu0, d1, d2, d3)
        if rhp is not None:
            r, h, p = rhp
            use = representation == "elliptic" or abs(p / nu0) > _ELLIPTIC_AUTO_RATIO * (
                abs(r * nu0) + abs(h)
            )
            if use:
                law.elliptic = solve_elliptic(nu0, d1, r, h, p)
    return law


def _dcm(q: FloatArray) -> FloatArray:
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


class _Check:
    """The paper's check ``omega_i / omega_j = const`` on one interval.

    ``miss(t)`` is ``|omega_true - c nu| / |omega_true|`` with ``omega_true`` the true drift
    rate at the attitude the approximation has propagated to. The specific force seen by the
    propagated platform is ``Rot(c, theta)^T e_k^T b(t)``; for a static history ``e_k^T b`` is
    ``[1, cos, sin](rate t) @ basis``, so every vector the check needs is precomputed per
    interval and a whole grid of checks is a few matrix products.
    """

    def __init__(
        self, problem: Problem, t_k: float, parts: FloatArray, axis: FloatArray, law: _Law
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
            f = rotate_by_transpose(c, theta, self.problem.b(t, self.parts))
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
            inside = kinks[(kinks > last) & (kinks <= hi)]
            if inside.size:
                times = np.union1d(times, inside)
        if times.size:
            yield times
            last = hi
        begin += size
        size = min(2 * size, _MAX_BATCH)
    tail = kinks[(kinks > last) & (kinks < t_end)] if kinks.size else kinks
    yield np.append(tail, t_end)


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


def solve_analytic(
    problem: Problem,
    t_s: FloatArray,
    *,
    tolerance: float = 1e-2,
    representation: Representation = "liouville",
    check_step_s: float | None = None,
    max_interval_s: float | None = None,
) -> DriftSolution:
    """Propagate the drift interval by interval and sample it on ``t_s``.

    Parameters
    ----------
    problem : Problem
    t_s : ndarray, shape (n,), s
        Strictly increasing output times, ``>= 0``; propagation starts at ``t = 0``.
    tolerance : float
        Relative miss ``|omega_true - c nu| / |omega_true|`` that ends an interval.
    representation : {"liouville", "elliptic", "auto"}
    check_step_s : float, optional
        Spacing of the checks (default 1 % of the horizon); knots of a linear history are
        checked too. A failed check is refined ``_REFINE_PASSES`` times by sub-division.
    max_interval_s : float, optional
        Longest interval (default: no limit).

    Returns
    -------
    DriftSolution
        ``method = "analytic"`` with the interval table.
    """
    if representation not in _REPRESENTATIONS:
        raise InputError(
            "representation",
            f"unknown representation {representation!r}: expected one of"
            f" {', '.join(map(repr, _REPRESENTATIONS))}",
        )
    horizon = float(t_s[-1])
    default_step = check_step_s if check_step_s else horizon / 100.0
    if not default_step > 0.0:  # a horizon so short (or 0) that 1 % of it underflows
        default_step = horizon
    # The Earth's turn matters only if the drift depends on the specific force at all.
    earth_pace = problem.rate_rad_s if problem.polynomial.max_power > 0 else 0.0
    max_len = max_interval_s if max_interval_s else math.inf
    jumps = problem.history.jumps_s
    jumps = jumps[(jumps > 0.0) & (jumps <= horizon)]
    kinks = problem.history.kinks_s
    kinks = kinks[(kinks > 0.0) & (kinks < horizon)]
    stepped = problem.history.kind == "previous"
    forced = 0
    budget = _Budget()

    intervals: list[Interval] = []
    laws: list[_Law] = []
    quats: list[FloatArray] = []
    angles0: list[float] = []

    t_k = 0.0
    q_k = np.array([1.0, 0.0, 0.0, 0.0])
    angle_k = 0.0
    while True:
        if len(intervals) >= MAX_INTERVALS:
            raise WorkLimitError(
                "tolerance", _TOO_MUCH_WORK.format(what=f"{MAX_INTERVALS} intervals")
            )
        # On a step history the interval cannot cross a jump: hold the value it starts with,
        # so that the check at its end (the jump) sees the left limit.
        local = replace(problem, history=problem.history.frozen_at(t_k)) if stepped else problem
        parts = local.parts(_dcm(q_k))
        law, c = _local_law(local, t_k, parts, representation)
        # Checks every 1 % of the horizon by default, but never coarser than the dynamics
        # allow: the true axis turns away from c at about |omega'_perp| / nu0 (and gravity
        # turns in platform axes at the Earth rate).
        pace = earth_pace + law.turn_rate
        step = default_step
        if not check_step_s and pace > 0.0:
            step = min(step, _CHECK_FRACTION * max(tolerance, 1e-6) / pace)
        # The shortest step taken where the miss fails at once; at least one ulp of t_k so
        # that the run always moves on.
        min_len = max(step / _REFINE_POINTS**2, math.nextafter(t_k, math.inf) - t_k)
        caps = [(horizon, "end"), (t_k + max_len, "max_length")]
        j = int(np.searchsorted(jumps, t_k, side="right"))
        if j < jumps.size:
            caps.append((float(jumps[j]), "discontinuity"))
        tau_sing = law.tau_singular
        if math.isfinite(tau_sing):
            caps.append((t_k + _SINGULARITY_MARGIN * tau_sing, "singularity"))
        t_end, reason = min(caps)
        if t_end > t_k:
            batches = _check_batches(t_k, t_end, step, kinks)
            found = _end_of_interval(_Check(local, t_k, parts, c, law), batches, tolerance, budget)
            if found is not None and found < t_end:
                if found - t_k >= min_len:
                    t_end, reason = found, "tolerance"
                else:
                    # The miss exceeds the tolerance at once (nu0 = 0, or faster than the
                    # checks can follow): take a short step anyway rather than stall, and
                    # count it, since the tolerance is not met on it.
                    t_end, reason = min(t_k + min_len, t_end), "min_length"
                    forced += 1
        theta = float(law.nu_theta(np.array([t_end - t_k]))[1][0])
        branch, c1, c2 = liouville_branch(t_k, law.nu0, law.alpha, law.c0)
        elliptic = None
        if law.elliptic is not None:
            branch, c1, c2 = "elliptic", None, None
            e = law.elliptic
            elliptic = (float(e.r), float(e.h), float(e.p))  # type: ignore[attr-defined]
        intervals.append(
            Interval(
                t_start_s=t_k,
                t_end_s=t_end,
                branch=branch,
                c0=law.c0,
                c1=c1,
                c2=c2,
                axis=c,
                rotation_angle_rad=theta,
                nu0_rad_s=law.nu0,
                end_reason=reason,
                elliptic=elliptic,
            )
        )
        laws.append(law)
        quats.append(q_k)
        angles0.append(angle_k)
        if t_end >= horizon and not (reason == "discontinuity" and t_k < horizon):
            break
        half = 0.5 * theta
        q_k = quat_mul(q_k, np.concatenate([[math.cos(half)], math.sin(half) * c]))
        q_k = q_k / math.sqrt(q_k @ q_k)
        angle_k += theta
        t_k = t_end

    sol = _sample(problem, t_s, intervals, laws, quats, angles0)
    sol.stats["intervals_below_tolerance_not_met"] = float(forced)
    return sol


def _sample(
    problem: Problem,
    t_s: FloatArray,
    intervals: list[Interval],
    laws: list[_Law],
    quats: list[FloatArray],
    angles0: list[float],
) -> DriftSolution:
    """Evaluate every interval's closed form on the output grid, vectorized across intervals."""
    start = np.array([iv.t_start_s for iv in intervals])
    axes = np.array([iv.axis for iv in intervals])
    nu0 = np.array([law.nu0 for law in laws])
    alpha = np.array([law.alpha for law in laws])
    c0 = np.array([law.c0 for law in laws])
    elliptic = np.array([law.elliptic is not None for law in laws])
    q_start = np.asarray(quats)
    angle_start = np.asarray(angles0)
    out = OutputSeries(t_s.size)
    for part in chunks(0, t_s.size):
        t = t_s[part]
        idx = np.clip(np.searchsorted(start, t, side="right") - 1, 0, start.size - 1)
        tau = t - start[idx]
        if np.any(elliptic):
            nu = np.empty(t.size)
            theta = np.empty(t.size)
            sel = ~elliptic[idx]
            k = idx[sel]
            nu[sel], theta[sel] = liouville_nu_theta(nu0[k], alpha[k], c0[k], tau[sel])
            for j in np.unique(idx[~sel]):
                at = idx == j
                nu[at], theta[at] = laws[j].nu_theta(tau[at])
        else:
            nu, theta = liouville_nu_theta(nu0[idx], alpha[idx], c0[idx], tau)
        axis = axes[idx]
        q = quat_mul(q_start[idx], quat_from_axis_angle(axis, theta))
        out.nu[part] = nu
        out.omega_p[part] = axis * nu[:, None]
        out.omega_i[part] = quat_apply(q, out.omega_p[part]) @ problem.c_np0.T
        out.angle[part] = angle_start[idx] + theta
        out.phi[part] = quat_rotvec(q)
    return out.solution(
        "analytic", t_s, problem, {"intervals": float(len(intervals))}, tuple(intervals)
    )
