"""The reference ("true") solution: adaptive high-order integration of the drift rotation.

State: the drift quaternion ``E(t) = C_ip(0)^T C_ip(t)`` (scalar first) and the cumulative
rotation angle. Integrating the drift rotation rather than the full attitude keeps the tiny
drift angles at full relative precision (the tolerance of each component scales with its own
size). DOP853 is restarted at every jump and kink of the acceleration history, where the
local error estimates of a smooth method are not valid.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np
from scipy.integrate import solve_ivp

from core.arrays import FloatArray
from core.errors import GyrodriftError, WorkLimitError
from core.model.compiled import CompiledModel, OutputSeries, chunks
from core.model.frames import quat_apply, quat_apply_conj, quat_rotvec
from core.types import DriftSolution

__all__ = ["solve_reference"]


_SHORT_SEGMENT_S = 1e-3  # one DOP853 step of 1e-3 s errs by ~(1e-3 * max rate)^9: nothing

MAX_RHS_EVALUATIONS = 1_000_000
"""Work budget of one reference run (about half a minute here); beyond it the run stops with
:class:`WorkLimitError` rather than running unbounded."""


def _rhs(problem: CompiledModel, budget: list[int]) -> Callable[[float, FloatArray], FloatArray]:
    def rhs(t: float, y: FloatArray) -> FloatArray:
        budget[0] -= 1
        if budget[0] < 0:
            raise WorkLimitError(
                "t_s",
                f"the reference integration needs more than {MAX_RHS_EVALUATIONS} evaluations:"
                " shorten the horizon or check the drift and acceleration magnitudes",
            )
        q = y[:4] / np.sqrt(y[:4] @ y[:4])
        f = quat_apply_conj(q[None, :], problem.specific_force_p0(t))
        w = problem.polynomial(f)[0]
        q0, q1, q2, q3 = y[:4]
        return np.array(
            [
                -0.5 * (q1 * w[0] + q2 * w[1] + q3 * w[2]),
                0.5 * (q0 * w[0] + q2 * w[2] - q3 * w[1]),
                0.5 * (q0 * w[1] + q3 * w[0] - q1 * w[2]),
                0.5 * (q0 * w[2] + q1 * w[1] - q2 * w[0]),
                np.sqrt(w @ w),
            ]
        )

    return rhs


def solve_reference(
    problem: CompiledModel, t_s: FloatArray, *, rtol: float = 1e-12, atol: float = 1e-16
) -> DriftSolution:
    """Integrate the true model and sample it on ``t_s``.

    Parameters
    ----------
    problem : CompiledModel
    t_s : ndarray, shape (n,), s
        Non-decreasing output times, ``t_s[0] >= 0``; integration starts at ``t = 0``.
    rtol, atol : float
        DOP853 tolerances on the drift quaternion and the rotation angle.

    Returns
    -------
    DriftSolution
        ``method = "numerical"``, no intervals; ``stats`` holds ``nfev`` and ``segments``.
    """
    t_end = float(t_s[-1])
    breaks = problem.history.breaks_s
    # Restart at every break inside the span; a jump at the very end opens a last, empty
    # segment so that the final output takes the value after it, as everywhere else.
    inner = breaks[(breaks > 0.0) & (breaks < t_end)]
    edges = np.concatenate([[0.0], inner, [t_end]])
    if np.any(problem.history.jumps_s == t_end) and t_end > 0.0:
        edges = np.append(edges, t_end)
    budget = [MAX_RHS_EVALUATIONS]
    stepped = problem.history.kind == "previous"
    y = np.array([1.0, 0.0, 0.0, 0.0, 0.0])
    out = OutputSeries(t_s.size)

    def fill(seg: CompiledModel, part: slice, states: FloatArray) -> None:
        q = states[:, :4] / np.linalg.norm(states[:, :4], axis=1)[:, None]
        omega_p = problem.polynomial(quat_apply_conj(q, seg.specific_force_p0(t_s[part])))
        out.omega_p[part] = omega_p
        out.nu[part] = np.linalg.norm(omega_p, axis=1)
        out.omega_i[part] = quat_apply(q, omega_p) @ problem.c_np0.T
        out.angle[part] = states[:, 4]
        out.phi[part] = quat_rotvec(q)

    nfev = 0
    lo = 0
    for k in range(edges.size - 1):
        a, b = edges[k], edges[k + 1]
        last = k == edges.size - 2
        hi = t_s.size if last else int(np.searchsorted(t_s, b, side="left"))
        # A step history is constant on each segment: hold the segment's own value, so that
        # the stages at its right end see the left limit, not the next step.
        seg = replace(problem, history=problem.history.frozen_at(a)) if stepped else problem
        rhs = _rhs(seg, budget)
        if b > a:
            # A very short segment (close samples) is one step: scipy's first-step guess divides
            # by the step and overflows for spans like 1e-300 s.
            short = {"first_step": b - a} if b - a < _SHORT_SEGMENT_S else {}
            sol = solve_ivp(
                rhs, (a, b), y, method="DOP853", rtol=rtol, atol=atol, dense_output=True, **short
            )
            if not sol.success:
                raise GyrodriftError(
                    f"reference integration failed at t={sol.t[-1]}: {sol.message}"
                )
            nfev += int(sol.nfev)
            for part in chunks(lo, hi):
                fill(seg, part, sol.sol(t_s[part]).T)
            y = sol.y[:, -1]
        else:
            for part in chunks(lo, hi):
                fill(seg, part, np.broadcast_to(y, (part.stop - part.start, 5)))
        lo = hi
    return out.solution(
        "numerical", t_s, problem, {"nfev": float(nfev), "segments": float(edges.size - 1)}
    )
