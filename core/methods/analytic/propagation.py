"""The paper's analytic interval propagation (MODEL.md section 4).

On each interval the rotation axis ``c`` is frozen (eq. 2) and ``nu = |omega|`` follows the
closed form of ``y'' = c0 e^y`` (eq. 8, :mod:`.liouville`) or, optionally, of eq. (7)
(:mod:`.elliptic`). The coefficients come from matching the true model's local
derivatives at the interval start (the paper takes them from matrices of its reference [1],
which we do not have). The interval ends where the paper's check ``omega_i / omega_j = const``
fails at the user's tolerance, evaluated against the true drift rate at the propagated
attitude; the next interval starts from the attitude turned by the finite angle.

Finding the end (the lean method). The jet of ``omega`` at ``t_k`` gives a Taylor model of the
miss, ``|omega_true - c nu| / |omega_true| ~ |omega_1perp tau + omega_2perp tau^2 (+ ...)| /
nu0``, whose root at the tolerance predicts the end. The prediction is then confirmed by the
true check at the propagated attitude, and, if it misses, bracketed and refined by secant steps
on ``log miss`` against ``log tau`` (the miss is close to a power of ``tau``). An interval ends
at a passing check whose miss is within :data:`_END_SLACK` of the tolerance, or at the last
passing check below a failed one: never past a failed check. Checks are also made at every kink
of a linear history inside the interval, and, where the interval is long against the pace at
which the axis can turn (the Taylor model's range), at most :data:`_GAP_TURN_RAD` / pace apart.
With an explicit ``check_step_s`` the checks are instead a grid of that spacing (scanned in
bounded batches), refined at the first failure.

The per-interval algebra (the jet, the checks, the attitude update) runs on plain Python
floats: for 3-vectors a numpy call costs more than its arithmetic. Sampling the output grid is
vectorized, one interval's points at a time.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import get_args

import numpy as np

from core.arrays import FloatArray
from core.errors import InputError, WorkLimitError
from core.methods.analytic.checks import (
    _REFINE_POINTS,
    _TOO_MUCH_WORK,
    MAX_CHECKS_EVALUATED,
    _Budget,
    _Check,
    _check_batches,
    _end_of_interval,
    _PointCheck,
)
from core.methods.analytic.lean_end import _lean_end, _miss_model, _predict_end
from core.methods.analytic.liouville import liouville_branch
from core.methods.analytic.local_law import _Law, _law_and_axis, _Model
from core.methods.analytic.sampling import _parts_or, _sample
from core.model.compiled import CompiledModel
from core.model.frames import quat_dcm_plain
from core.types import AnalyticInterval, Branch, DriftSolution, EndReason, Representation

__all__ = ["solve_analytic", "MAX_INTERVALS", "MAX_CHECKS_EVALUATED"]


_SINGULARITY_MARGIN = 0.5  # an interval ends by half the time to a blow-up at the latest
_CHECK_FRACTION = 0.25  # scanning mode: check spacing <= this * tolerance / pace
_GAP_TURN_RAD = 0.1  # lean mode: passing checks at most this / pace apart
MAX_INTERVALS = 50_000
"""Work budget of one analytic run: more raises WorkLimitError."""
REPRESENTATIONS: tuple[Representation, ...] = get_args(Representation)
"""The analytic method's laws: eq. (8) (``liouville``), eq. (7) (``elliptic``), or ``auto``."""


def check_representation(representation: str) -> None:
    """Refuse a representation the analytic method does not know (``InputError``)."""
    if representation not in REPRESENTATIONS:
        raise InputError(
            "representation",
            f"unknown representation {representation!r}: expected one of"
            f" {', '.join(map(repr, REPRESENTATIONS))}",
            kind="unknown_representation",
        )


def solve_analytic(
    problem: CompiledModel,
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
    problem : CompiledModel
    t_s : ndarray, shape (n,), s
        Strictly increasing output times, ``>= 0``; propagation starts at ``t = 0``.
    tolerance : float
        Relative miss ``|omega_true - c nu| / |omega_true|`` that ends an interval.
    representation : {"liouville", "elliptic", "auto"}
    check_step_s : float, optional
        Spacing of a grid of checks (scanned; a failed check is refined by sub-division).
        Default: no grid, the end is predicted from the local jets and confirmed by checks
        (module docstring). Knots of a linear history are checked either way.
    max_interval_s : float, optional
        Longest interval (default: no limit).

    Returns
    -------
    DriftSolution
        ``method = "analytic"`` with the interval table.

    Raises
    ------
    InputError
        Unknown ``representation``; a drift rate that overflows.
    WorkLimitError
        More than :data:`MAX_INTERVALS` intervals or :data:`MAX_CHECKS_EVALUATED` checks.
    """
    check_representation(representation)
    horizon = float(t_s[-1])
    scan_step = check_step_s if check_step_s else horizon / 100.0
    if not scan_step > 0.0:  # a horizon so short (or 0) that 1 % of it underflows
        scan_step = horizon
    # The Earth's turn matters only if the drift depends on the specific force at all.
    earth_pace = problem.rate_rad_s if problem.polynomial.max_power > 0 else 0.0
    max_len = max_interval_s if max_interval_s else math.inf
    jumps_s = problem.history.jumps_s
    # Plain floats: the loop compares them with t_k once an interval.
    jumps = jumps_s[(jumps_s > 0.0) & (jumps_s <= horizon)].tolist()
    kinks = problem.history.kinks_s
    kinks = kinks[(kinks > 0.0) & (kinks < horizon)]
    stepped = problem.history.kind == "previous"
    check_turn = _CHECK_FRACTION * max(tolerance, 1e-6)  # axis turn between two checks, rad
    order = 2 if representation == "liouville" else 3
    forced = 0
    budget = _Budget()
    shared = _Model(problem)

    intervals: list[AnalyticInterval] = []
    laws: list[_Law] = []
    quats: list[tuple[float, float, float, float]] = []
    angles0: list[float] = []

    t_k = 0.0
    q_k = (1.0, 0.0, 0.0, 0.0)
    angle_k = 0.0
    j_next = 0
    while True:
        if len(intervals) >= MAX_INTERVALS:
            raise WorkLimitError(
                "tolerance", _TOO_MUCH_WORK.format(what=f"{MAX_INTERVALS} intervals")
            )
        # On a step history the interval cannot cross a jump: hold the value it starts with,
        # so that the check at its end (the jump) sees the left limit.
        local = replace(problem, history=problem.history.frozen_at(t_k)) if stepped else problem
        model = _Model(local, shared.series) if stepped else shared
        e = quat_dcm_plain(q_k)
        u = model.frame(e)
        parts = None if model.static else local.earth_parts_seen_from(np.array(e).reshape(3, 3))
        if model.static:  # plain floats: an overflow is an inf, not a warning
            jet = model.omega_jet(model.specific_force_p0_taylor(t_k, order, u, parts), order)
        else:
            with np.errstate(over="ignore", invalid="ignore"):
                jet = model.omega_jet(model.specific_force_p0_taylor(t_k, order, u, parts), order)
        law, c = _law_and_axis(jet, t_k, representation)
        # The pace at which the true axis can turn away from c: |omega'_perp| / nu0, and
        # gravity turning in platform axes at the Earth rate.
        pace = earth_pace + law.turn_rate
        step = scan_step
        if not check_step_s and pace > 0.0:
            step = min(step, check_turn / pace)
        # The shortest step taken where the miss fails at once; at least one ulp of t_k so
        # that the run always moves on.
        min_len = max(step / _REFINE_POINTS**2, math.nextafter(t_k, math.inf) - t_k)
        reason: EndReason
        t_end, reason = min(horizon, t_k + max_len), "end"
        if t_k + max_len < horizon:
            reason = "max_length"
        while j_next < len(jumps) and jumps[j_next] <= t_k:
            j_next += 1
        if j_next < len(jumps) and jumps[j_next] <= t_end:
            t_end, reason = jumps[j_next], "discontinuity"
        tau_sing = law.tau_singular
        if math.isfinite(tau_sing) and t_k + _SINGULARITY_MARGIN * tau_sing < t_end:
            t_end, reason = t_k + _SINGULARITY_MARGIN * tau_sing, "singularity"
        point = None
        if t_end > t_k:
            if check_step_s:
                found = _end_of_interval(
                    _Check(local, t_k, _parts_or(local, parts, e), np.array(c), law),
                    _check_batches(t_k, t_end, step, kinks),
                    tolerance,
                    budget,
                )
            else:
                point = _PointCheck(model, t_k, u, parts, c, law, local)
                if law.nu0 > 0.0:
                    guess = _predict_end(_miss_model(jet, c), law.nu0, tolerance)
                else:
                    guess = (t_end - t_k, 1.0)
                gap = _GAP_TURN_RAD / pace if pace > 0.0 else math.inf
                found = _lean_end(point, t_k, t_end, kinks, guess, tolerance, budget, min_len, gap)
            if found is not None and found < t_end:
                if found - t_k >= min_len:
                    t_end, reason = found, "tolerance"
                else:
                    # The miss exceeds the tolerance at once (nu0 = 0, or faster than the
                    # checks can follow): take a short step anyway rather than stall, and
                    # count it, since the tolerance is not met on it.
                    t_end, reason = min(t_k + min_len, t_end), "min_length"
                    forced += 1
        if point is not None and point.last[0] == t_end:
            theta = point.last[1]  # the interval ends at its last check, theta is known
        else:
            theta = law.nu_theta_at(t_end - t_k)[1]
        elliptic = None
        branch: Branch
        if law.elliptic is not None:
            branch, c1, c2 = "elliptic", None, None
            ell = law.elliptic
            elliptic = (float(ell.r), float(ell.h), float(ell.p))
        else:
            branch, c1, c2 = liouville_branch(
                t_k, law.liouville.nu0, law.liouville.half_log_slope, law.liouville.c0
            )
        intervals.append(
            AnalyticInterval(
                t_start_s=t_k,
                t_end_s=t_end,
                branch=branch,
                c0=law.liouville.c0,
                c1=c1,
                c2=c2,
                axis=np.array(c),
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
        # E_{k+1} = E_k Rot(c, theta): Hamilton product with [cos(theta/2), sin(theta/2) c].
        ch, sh = math.cos(0.5 * theta), math.sin(0.5 * theta)
        w1, x1, y1, z1 = q_k
        x2, y2, z2 = sh * c[0], sh * c[1], sh * c[2]
        qw = w1 * ch - x1 * x2 - y1 * y2 - z1 * z2
        qx = w1 * x2 + ch * x1 + y1 * z2 - z1 * y2
        qy = w1 * y2 + ch * y1 + z1 * x2 - x1 * z2
        qz = w1 * z2 + ch * z1 + x1 * y2 - y1 * x2
        norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        q_k = (qw / norm, qx / norm, qy / norm, qz / norm)
        angle_k += theta
        t_k = t_end

    shared.poly.release_series(shared.series)
    sol = _sample(problem, t_s, intervals, laws, quats, angles0)
    sol.stats["intervals_below_tolerance_not_met"] = float(forced)
    sol.stats["checks"] = float(budget.used)
    return sol
