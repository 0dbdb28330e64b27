"""Modified Chebyshev-Picard iteration of the drift rotation (MODEL.md section 6).

The drift attitude ``E(t)`` obeys ``dE/dt = E [omega x]`` with ``omega = P(E^T b(t))``, where
``b(t) = C_np0^T C_in(t) A(t)`` does not depend on ``E`` and is evaluated once. Because drift
angles are small, Picard iteration of this ODE over a whole span (waveform relaxation)
contracts by about the span's drift turn per sweep (Bai and Junkins, 2011, for orbits).

Scheme
------
* **Windows.** ``[0, t_end]`` is cut at the history's jumps and kinks (and at every knot of a
  cubic spline, whose third derivative jumps there), then further so that each window's Earth
  turn and drift turn are small: inside a window the integrand is then a low-degree polynomial
  times a slowly turning rotation, resolved by ``N`` Chebyshev-Lobatto nodes (``N`` = the
  polynomial degree in ``t`` of the integrand plus a margin from the window's phase). After the
  first sweep and at convergence, the two highest Chebyshev coefficients of the integrand in each
  window are checked against :data:`RESOLUTION` (relative to the largest rate) and unresolved
  windows are halved. Windows short against every time scale of a static, step or linear
  history (the 1e6-sample case: 0.01 s) take 3 nodes (Simpson) when an a-priori bound of their
  Chebyshev content allows (``forcing._short_window_nodes``); their ``nu`` is checked on the
  nested 5-node grid.
* **Groups.** Consecutive windows form a group whose estimated contraction exponent
  ``integral of L dt`` (``L`` = sensitivity of the integrand to the attitude, about ``nu/2``
  plus the rotational derivative of ``P``) is at most :data:`MAX_GROUP_TURN`, and whose node
  count is at most :data:`GROUP_NODES` (bounded memory). Inside a group the state is one
  rotation vector ``phi`` relative to the group's initial attitude ``Q_g`` (Bortz equation);
  each sweep is one vectorized pass over all the group's nodes: attitude, specific force in
  platform axes ``f = Rot(phi)^T Q_g^T b``, polynomial, Bortz right-hand side, spectral
  integration per window, the windows' integrals chained by a cumulative sum. Groups run in
  order and compose as quaternions, so tiny angles keep full relative precision.
* **Stopping.** A group stops when the estimated error of its last iterate
  (``update * rho / (1 - rho)``, ``rho`` the ratio of the last two updates) or the update itself
  is below ``tol`` relative to the group's largest ``|phi|``.
* **Restarts.** A group that does not contract (update not shrinking, non-finite values, or
  ``|phi|`` beyond :data:`MAX_GROUP_ANGLE`) is split in two and redone; a single window is
  halved. After :data:`MAX_RESTARTS` restarts the whole problem falls back to the DOP853
  reference (counted in ``stats["fallback"]``), so the result is always the exact model.
* **Output.** Each window keeps the Chebyshev coefficients of the integral of its converged
  integrand (``phi`` and the rotation angle); output times are evaluated from them, then ``omega``
  from the interpolated attitude and the true ``b(t)``. A step history holds, in each window,
  the value at its start (the left limit at its end); an output at a jump takes the value after
  it, as in the reference.

Cost is linear in windows (history samples) and output points; memory is bounded by
:data:`GROUP_NODES` and the output chunks.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from core.arrays import FloatArray
from core.errors import InputError, WorkLimitError
from core.methods.picard.basis import _RowPolynomial, lobatto_basis
from core.methods.picard.forcing import MAX_NODES, MIN_NODES, _plan
from core.methods.picard.iteration import (
    GROUP_NODES,
    MAX_GROUPS,
    _fill,
    _fill_rates,
    _group_angles,
    _group_breaks,
    _iterate,
    _NoContraction,
    _Unresolved,
)
from core.methods.reference import solve_reference
from core.model.compiled import CompiledModel, OutputSeries
from core.model.frames import (
    quat_from_rotvec,
    quat_mul,
)
from core.types import DriftSolution

__all__ = ["solve_picard", "MAX_RESTARTS"]


MAX_RESTARTS = 200


def solve_picard(problem: CompiledModel, t_s: FloatArray, *, tol: float = 1e-12) -> DriftSolution:
    """Solve the true model by Chebyshev-Picard iteration and sample it on ``t_s``.

    Parameters
    ----------
    problem : CompiledModel
    t_s : ndarray, shape (n,), s
        Strictly increasing output times, ``t_s[0] >= 0``; the drift starts at ``t = 0``.
    tol : float
        Sweeps stop when the estimated error of the drift rotation vector is below ``tol``
        relative to its largest value in each group (``1e-15 <= tol < 1``).

    Returns
    -------
    DriftSolution
        ``method = "picard"``; ``stats``: ``sweeps`` (all groups, restarts included),
        ``max_sweeps`` (of one group), ``windows``, ``nodes_per_window``, ``nodes``, ``groups``,
        ``restarts``, ``refinements`` (windows halved for resolution), ``max_update``
        (largest final relative update), ``fallback`` (1 if the reference produced the result).

    Raises
    ------
    WorkLimitError
        The horizon needs more than :data:`MAX_NODES` nodes or :data:`MAX_GROUPS` groups.
    """
    if not (math.isfinite(tol) and 1e-15 <= tol < 1.0):
        raise InputError("tolerance", "must be in [1e-15, 1)")
    t_end = float(t_s[-1])
    out = OutputSeries(t_s.size)
    stats = {
        "sweeps": 0.0,
        "max_sweeps": 0.0,
        "windows": 0.0,
        "nodes_per_window": 0.0,
        "nodes": 0.0,
        "groups": 0.0,
        "restarts": 0.0,
        "refinements": 0.0,
        "max_update": 0.0,
        "angle_unresolved": 0.0,
        "fallback": 0.0,
    }
    q = np.array([[1.0, 0.0, 0.0, 0.0]])
    if t_end == 0.0:
        _fill(problem, t_s, out, 0, t_s.size, None, q, 0.0, lobatto_basis(MIN_NODES))
        return out.solution("picard", t_s, problem, stats)
    plan = _plan(problem, t_end)
    basis = lobatto_basis(plan.n)
    poly = _RowPolynomial(problem)
    stats["nodes_per_window"] = float(plan.n)
    if (plan.edges.size - 1) * plan.n > MAX_NODES:
        raise WorkLimitError(
            "t_s",
            f"the horizon needs {(plan.edges.size - 1) * plan.n} Picard nodes, more than"
            f" {MAX_NODES}: shorten it or use fewer history samples",
        )
    pending = [plan.edges[i : j + 1] for i, j in reversed(_group_breaks(plan))]
    budget = MAX_NODES
    ang_base = 0.0
    lo = 0
    groups = 0
    batch: list[tuple[int, int, FloatArray, FloatArray, FloatArray]] = []
    batched = 0
    while pending:
        edges = pending.pop()
        nw = edges.size - 1
        budget -= nw * plan.n
        if budget < 0:
            raise WorkLimitError(
                "t_s", f"the Picard iteration needs more than {MAX_NODES} nodes with restarts"
            )
        try:
            group = _iterate(problem, poly, edges, q, basis, tol)
        except (_NoContraction, _Unresolved) as err:
            if isinstance(err, _Unresolved):
                stats["refinements"] += float(err.windows.size)
                mids = 0.5 * (edges[err.windows] + edges[err.windows + 1])
                split = np.union1d(edges, mids)
                if split.size == edges.size:  # windows too short to halve
                    return _fallback(problem, t_s, stats)
                if split.size - 1 > 2 * max(1, GROUP_NODES // plan.n):
                    k = (split.size - 1) // 2
                    pending += [split[k:], split[: k + 1]]
                else:
                    pending.append(split)
                continue
            stats["restarts"] += 1.0
            if stats["restarts"] > MAX_RESTARTS:
                return _fallback(problem, t_s, stats)
            if nw > 1:
                k = nw // 2
                pending += [edges[k:], edges[: k + 1]]
            else:
                mid = 0.5 * (edges[0] + edges[1])
                if not edges[0] < mid < edges[1]:
                    return _fallback(problem, t_s, stats)
                pending.append(np.array([edges[0], mid, edges[1]]))
            continue
        groups += 1
        if groups > MAX_GROUPS:
            raise WorkLimitError(
                "t_s", f"the drift needs more than {MAX_GROUPS} sequential Picard groups"
            )
        stats["sweeps"] += group.sweeps
        stats["max_sweeps"] = max(stats["max_sweeps"], float(group.sweeps))
        stats["windows"] += nw
        stats["max_update"] = max(stats["max_update"], group.update)
        stats["angle_unresolved"] += group.angle_unresolved
        last = edges[-1] == t_end
        hi = t_s.size if last else int(np.searchsorted(t_s, edges[-1], side="left"))
        identity = bool(q[0, 0] == 1.0 and not np.any(q[0, 1:]))
        if identity or hi - lo > FILL_BATCH:
            _fill(problem, t_s, out, lo, hi, group, q, ang_base, basis)
        elif hi > lo:
            phi, ang = _group_angles(t_s[lo:hi], group, basis, False)
            batch.append((lo, hi, phi, ang + ang_base, q))
            batched += hi - lo
        if batched > FILL_BATCH or (last and batch):
            _flush(problem, t_s, out, batch)
            batch, batched = [], 0
        lo = hi
        q_end = quat_from_rotvec(group.phi_end[None, :])
        q = q_end if identity else quat_mul(q, q_end)
        q /= np.linalg.norm(q)
        ang_base += group.ang_end
    if batch:
        _flush(problem, t_s, out, batch)
    stats["groups"] = float(groups)
    stats["nodes"] = stats["windows"] * plan.n
    return out.solution("picard", t_s, problem, stats)


FILL_BATCH = 4096
"""Outputs of consecutive groups (each few) are sampled together, up to this many."""


def _flush(
    problem: CompiledModel,
    t_s: FloatArray,
    out: OutputSeries,
    batch: list[tuple[int, int, FloatArray, FloatArray, FloatArray]],
) -> None:
    """Rates of the contiguous outputs of consecutive groups ``(lo, hi, phi, angle, q)``."""
    part = slice(batch[0][0], batch[-1][1])
    phi = np.concatenate([b[2] for b in batch])
    ang = np.concatenate([b[3] for b in batch])
    q = np.concatenate([np.repeat(b[4], b[1] - b[0], axis=0) for b in batch])
    _fill_rates(problem, t_s, out, part, phi, ang, q, False)


def _fallback(problem: CompiledModel, t_s: FloatArray, stats: dict[str, float]) -> DriftSolution:
    """The reference integration, labelled as this method's answer with the fallback counted."""
    ref = solve_reference(problem, t_s)
    merged = dict(stats)
    merged["fallback"] = 1.0
    merged["nfev"] = ref.stats.get("nfev", 0.0)
    return replace(ref, method="picard", stats=merged)
