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
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from core.liouville import liouville_branch, liouville_nu_theta, liouville_singularity
from core.model import Problem, rotate_by_transpose
from core.quaternion import quat_apply, quat_from_axis_angle, quat_mul, quat_rotvec
from core.types import DriftSolution, Interval, Representation

__all__ = ["solve_analytic"]

FloatArray = NDArray[np.float64]

_REFINE_POINTS = 16  # sub-points per refinement pass of an interval end
_REFINE_PASSES = 2  # end located to check_step / 16^2
_SINGULARITY_MARGIN = 0.5  # an interval ends by half the time to a blow-up at the latest
_ELLIPTIC_AUTO_RATIO = 1e-3  # 'auto': eq. (7) where |p / nu| > this * (|r nu| + |h|)


@dataclass
class _Law:
    """nu(tau) and theta(tau) on one interval."""

    nu0: float
    alpha: float
    c0: float
    elliptic: object | None = None

    def nu_theta(self, tau: FloatArray) -> tuple[FloatArray, FloatArray]:
        if self.elliptic is not None:
            return self.elliptic.nu(tau), self.elliptic.theta(tau)  # type: ignore[attr-defined]
        return liouville_nu_theta(self.nu0, self.alpha, self.c0, tau)

    @property
    def tau_singular(self) -> float:
        if self.elliptic is not None:
            return float(self.elliptic.tau_singular_s)  # type: ignore[attr-defined]
        return liouville_singularity(self.nu0, self.alpha, self.c0)


def _local_law(
    problem: Problem, t_k: float, e_k: FloatArray, representation: Representation
) -> tuple[_Law, FloatArray]:
    """Axis and law matched to the true model's derivatives at ``t_k`` (MODEL.md 4.1-4.5)."""
    order = 2 if representation == "liouville" else 3
    jet = problem.omega_jet(t_k, e_k, order)
    nu0 = float(np.linalg.norm(jet[0]))
    if nu0 == 0.0:
        return _Law(0.0, 0.0, 0.0), np.zeros(3)
    c = jet[0] / nu0
    d1 = float(c @ jet[1])
    d2 = 2.0 * float(c @ jet[2])
    y1 = d1 / nu0
    c0 = (d2 * nu0 - d1 * d1) / nu0**3
    law = _Law(nu0, 0.5 * y1, c0)
    if order == 3:
        from core.elliptic import identify_coefficients, solve_elliptic

        d3 = 6.0 * float(c @ jet[3])
        rhp = identify_coefficients(nu0, d1, d2, d3)
        if rhp is not None:
            r, h, p = rhp
            use = representation == "elliptic" or abs(p / nu0) > _ELLIPTIC_AUTO_RATIO * (
                abs(r * nu0) + abs(h)
            )
            if use:
                law.elliptic = solve_elliptic(nu0, d1, r, h, p)
    return law, c


def _dcm(q: FloatArray) -> FloatArray:
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _violates(
    problem: Problem,
    t_k: float,
    e_k: FloatArray,
    c: FloatArray,
    law: _Law,
    t: FloatArray,
    tolerance: float,
) -> NDArray[np.bool_]:
    """The paper's check at times ``t``: does the frozen axis miss the true drift rate?"""
    nu, theta = law.nu_theta(t - t_k)
    f = rotate_by_transpose(c, theta, problem.b(t, e_k))
    omega = problem.polynomial(f)
    err = np.linalg.norm(omega - nu[:, None] * c, axis=1)
    bad = err > tolerance * np.linalg.norm(omega, axis=1)
    return np.asarray(bad | ~np.isfinite(err))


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
        Spacing of the checks (default 1 % of the horizon); a failed check is refined by
        sub-division down to ``check_step_s / 256``.
    max_interval_s : float, optional
        Longest interval (default: no limit).

    Returns
    -------
    DriftSolution
        ``method = "analytic"`` with the interval table.
    """
    horizon = float(t_s[-1])
    step = check_step_s if check_step_s else (horizon / 100.0 if horizon > 0 else 1.0)
    max_len = max_interval_s if max_interval_s else math.inf
    min_len = step / _REFINE_POINTS**_REFINE_PASSES
    jumps = problem.history.jumps_s
    jumps = jumps[(jumps > 0.0) & (jumps < horizon)]
    kinks = problem.history.kinks_s
    kinks = kinks[(kinks > 0.0) & (kinks < horizon)]

    intervals: list[Interval] = []
    laws: list[_Law] = []
    starts: list[float] = []
    quats: list[FloatArray] = []
    axes: list[FloatArray] = []
    angles0: list[float] = []

    t_k = 0.0
    q_k = np.array([1.0, 0.0, 0.0, 0.0])
    angle_k = 0.0
    while True:
        e_k = _dcm(q_k)
        law, c = _local_law(problem, t_k, e_k, representation)
        caps = [(horizon, "end"), (t_k + max_len, "max_length")]
        j = int(np.searchsorted(jumps, t_k, side="right"))
        if j < jumps.size:
            caps.append((float(jumps[j]), "discontinuity"))
        tau_sing = law.tau_singular
        if math.isfinite(tau_sing):
            caps.append((t_k + max(_SINGULARITY_MARGIN * tau_sing, min_len), "singularity"))
        t_cap, reason = min(caps)
        checks = np.append(np.arange(t_k + step, t_cap, step), t_cap)
        if kinks.size:
            inside = kinks[(kinks > t_k) & (kinks < t_cap)]
            checks = np.union1d(checks, inside)
        t_end = t_cap
        if horizon > t_k:
            bad = _violates(problem, t_k, e_k, c, law, checks, tolerance)
            if np.any(bad):
                first = int(np.argmax(bad))
                lo = checks[first - 1] if first > 0 else t_k
                hi = checks[first]
                for _ in range(_REFINE_PASSES):
                    sub = np.linspace(lo, hi, _REFINE_POINTS + 1)[1:]
                    sbad = _violates(problem, t_k, e_k, c, law, sub, tolerance)
                    i = int(np.argmax(sbad))
                    if not sbad[i]:  # rounding: the end point passed this time
                        lo = hi
                        break
                    lo, hi = (sub[i - 1] if i > 0 else lo), sub[i]
                t_end = lo if lo - t_k >= min_len else min(hi, t_cap)
                reason = "tolerance" if t_end < t_cap else reason
        _, theta_end = law.nu_theta(np.array([t_end - t_k]))
        theta = float(theta_end[0])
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
        starts.append(t_k)
        quats.append(q_k)
        axes.append(c)
        angles0.append(angle_k)
        if t_end >= horizon:
            break
        half = 0.5 * theta
        q_k = quat_mul(q_k, np.concatenate([[math.cos(half)], math.sin(half) * c]))
        q_k = q_k / math.sqrt(q_k @ q_k)
        angle_k += theta
        t_k = t_end

    return _sample(problem, t_s, intervals, laws, starts, quats, axes, angles0)


def _sample(
    problem: Problem,
    t_s: FloatArray,
    intervals: list[Interval],
    laws: list[_Law],
    starts: list[float],
    quats: list[FloatArray],
    axes: list[FloatArray],
    angles0: list[float],
) -> DriftSolution:
    """Evaluate every interval's closed form on the output grid, vectorized across intervals."""
    start = np.asarray(starts)
    idx = np.clip(np.searchsorted(start, t_s, side="right") - 1, 0, start.size - 1)
    tau = t_s - start[idx]
    nu = np.empty(t_s.size)
    theta = np.empty(t_s.size)
    elliptic = np.array([law.elliptic is not None for law in laws])
    if np.any(~elliptic[idx]):
        sel = ~elliptic[idx]
        k = idx[sel]
        nu0 = np.array([law.nu0 for law in laws])[k]
        alpha = np.array([law.alpha for law in laws])[k]
        c0 = np.array([law.c0 for law in laws])[k]
        nu[sel], theta[sel] = liouville_nu_theta(nu0, alpha, c0, tau[sel])
    for j in np.flatnonzero(elliptic):
        sel = idx == j
        if np.any(sel):
            nu[sel], theta[sel] = laws[j].nu_theta(tau[sel])
    axis = np.asarray(axes)[idx]
    q = quat_mul(np.asarray(quats)[idx], quat_from_axis_angle(axis, theta))
    omega_p = axis * nu[:, None]
    omega_i = quat_apply(q, omega_p) @ problem.c_np0.T
    return DriftSolution(
        method="analytic",
        t_s=t_s,
        nu_rad_s=nu,
        omega_platform_rad_s=omega_p,
        omega_inertial_rad_s=omega_i,
        rotation_angle_rad=np.asarray(angles0)[idx] + theta,
        drift_angle_rad=quat_rotvec(q),
        intervals=tuple(intervals),
        gravity_m_s2=problem.gravity_m_s2,
        stats={"intervals": float(len(intervals))},
    )
