"""The plan of windows over the horizon (where the history has pieces and how many nodes each
window needs) and the specific force in initial platform axes at the nodes."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.arrays import FloatArray, split_evenly
from core.errors import WorkLimitError
from core.model.compiled import CompiledModel
from core.model.frames import cross

MAX_NODES = 12_000_000
"""Budget of nodes over the horizon (windows times nodes per window, restarts included): about
ten seconds of sweeps here. Beyond it the solver raises :class:`WorkLimitError`."""


PHASE_PER_WINDOW = 1.0
"""Largest phase (rad) of the integrand's content across one window (``omega_s h``)."""


MIN_NODES = 5


SHORT_NODES = 3
"""Nodes of a window that is short against every time scale of a static, step or linear
history (:func:`_short_window_nodes`): Simpson's rule, exact for cubics."""


MAX_NODES_PER_WINDOW = 32


def _degree(problem: CompiledModel) -> int:
    poly = problem.polynomial
    used = np.any(poly.coefficients != 0.0, axis=1)
    return int(poly.powers[used].sum(axis=1).max()) if np.any(used) else 0


def _rot_sensitivity(problem: CompiledModel, b: FloatArray) -> FloatArray:
    """``max_e |d omega / d(rotation about e)|`` at specific forces ``b`` (finite differences)."""
    eps = 1e-6
    base = problem.polynomial(b)
    out = np.zeros(b.shape[0])
    for e in np.eye(3):
        moved = problem.polynomial(b - eps * cross(np.broadcast_to(e, b.shape), b))
        out = np.maximum(out, np.linalg.norm(moved - base, axis=1) / eps)
    return out


@dataclass
class _Plan:
    edges: FloatArray  # window edges over [0, t_end]
    n: int  # nodes per window
    rate_l: float  # estimated contraction rate L (1/s), global bound
    nu_max: float


def _plan(problem: CompiledModel, t_end: float) -> _Plan:
    """Windows (cut at breaks, subdivided by content phase) and nodes per window."""
    hist = problem.history
    coarse = hist.pieces_until(t_end)
    # Rough bounds of the drift rate and of its sensitivity to the attitude, on the coarse
    # edges (a subsample if there are many) and a uniform grid.
    stride = max(1, coarse.size // 2000)
    probe = np.union1d(coarse[::stride], np.linspace(0.0, t_end, 65))
    b = problem.specific_force_p0(probe)
    nu = np.linalg.norm(problem.polynomial(b), axis=1)
    sens = _rot_sensitivity(problem, b)
    nu_max = float(nu.max())
    rate_l = float(np.max(0.5 * nu + sens))
    d = max(_degree(problem), 1)
    omega_s = d * (problem.rate_rad_s + 2.0 * nu_max) + 2.0 * rate_l
    lengths = np.diff(coarse)
    if omega_s > 0.0:
        pieces = np.ceil(lengths * omega_s / PHASE_PER_WINDOW)
        if float(pieces.sum()) > MAX_NODES:
            raise WorkLimitError(
                "t_s",
                f"the horizon needs more than {MAX_NODES} Picard windows: shorten it or check"
                " the drift magnitudes",
            )
        count = np.maximum(pieces.astype(np.int64), 1)
    else:
        count = np.ones(lengths.size, dtype=np.int64)
    edges = split_evenly(coarse, count)
    # Nodes: the integrand is a polynomial of degree p in t (history pieces) times a rotation
    # turning by at most x = omega_s h / 2 over the half window: Chebyshev tail ~ (x/2)^m / m!.
    p = _degree(problem) * hist.piece_degree
    x = 0.5 * omega_s * float(np.max(np.diff(edges))) if edges.size > 1 else 0.0
    m = 2
    while m < MAX_NODES_PER_WINDOW and (0.5 * x) ** m / math.factorial(m) > 1e-14:
        m += 1
    n = int(min(max(p + m, MIN_NODES), MAX_NODES_PER_WINDOW))
    if p <= SHORT_NODES - 1 and _short_window_nodes(problem, edges, x, omega_s, nu_max):
        n = SHORT_NODES
    return _Plan(edges, n, rate_l, nu_max)


def _short_window_nodes(
    problem: CompiledModel, edges: FloatArray, x: float, omega_s: float, nu_max: float
) -> bool:
    """Whether :data:`SHORT_NODES` Lobatto nodes resolve every window (static, step or linear
    history, drift polynomial of degree at most 2).

    In a window of half length ``h/2`` and ``s = 2 (t - mid)/h``, the specific force is
    ``f0 + f1 s`` (``|f0| <= a``, the largest sample; ``|f1| <= r``, the largest half-window
    change) turned by a rotation of phase at most ``x`` over the half window, whose ``j``-th
    Chebyshev coefficient is below ``(x/2)^j / j!``. A monomial of degree ``d`` with
    coefficient vector ``c`` then has a degree-``k`` part below ``|c| C(d, k) a^(d-k) r^k``
    (``B_k`` summed over monomials), and the degree-``j`` Chebyshev coefficient of the
    integrand is below ``T_j = sum_k B_k (x/2)^(j-k) / (j-k)!``. Two conditions:

    * the window integrals (which chain into every later value) are Simpson's, exact to degree
      3: ``T_4 <= 1e-14 nu_max``, the bound the plan puts on every window's neglected content;
    * inside a window the interpolant's error is below ``T_3 h/2`` in angle: at most what the
      solver's a-posteriori check (``RESOLUTION = 1e-13`` of the rate) admits in a full-phase
      window of ``h = PHASE_PER_WINDOW / omega_s``: ``T_3 h <= 1e-13 nu_max PHASE / omega_s``.
    """
    hist = problem.history
    if hist.kind == "cubic" or edges.size < 2 or x <= 0.0 or nu_max <= 0.0:
        return False
    if _degree(problem) > 2 or 0.5 * x > 1e-4:
        return False
    v = hist.values
    h = np.diff(edges)
    linear = hist.kind == "linear" and hist.t_s.size > 1
    a2 = s2 = 0.0
    step = 1 << 15  # in blocks that stay in cache
    for i in range(0, v.shape[0], step):
        blk = v[i : i + step + 1]
        a2 = max(a2, float(np.einsum("ij,ij->i", blk, blk).max()))
        if linear and blk.shape[0] > 1:
            dv = blk[1:] - blk[:-1]
            dt = np.diff(hist.t_s[i : i + step + 1])
            s2 = max(s2, float((np.einsum("ij,ij->i", dv, dv) / (dt * dt)).max()))
    a = math.sqrt(a2)
    r = 0.0
    if linear:
        r = 0.5 * math.sqrt(s2) * float(h.max())
        # The last piece extrapolates linearly past the last sample (at most the largest slope).
        a += math.sqrt(s2) * max(0.0, float(edges[-1]) - float(hist.t_s[-1]))
    poly = problem.polynomial
    coef = np.linalg.norm(poly.coefficients, axis=1)
    deg = poly.powers.sum(axis=1)
    bk = [
        float(
            sum(
                c * math.comb(int(d), k) * a ** (int(d) - k) * r**k
                for c, d in zip(coef, deg, strict=True)
                if d >= k
            )
        )
        for k in range(3)
    ]
    y = 0.5 * x

    def bound(j: int) -> float:
        return sum(bk[k] * y ** (j - k) / math.factorial(j - k) for k in range(3))

    h_max = float(h.max())
    return (
        bound(4) <= 1e-14 * nu_max
        and bound(3) * h_max <= 1e-13 * nu_max * PHASE_PER_WINDOW / omega_s
    )


def _earth_turn(
    problem: CompiledModel, a: FloatArray, t: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``cos`` and ``sin`` of the Earth angle at the nodes ``t`` (w, n), flattened; by angle
    addition from each window start when the windows are short (series to 1e-20)."""
    rate = problem.rate_rad_s
    d = rate * (t - a[:, None])
    if d.size and float(np.abs(d).max()) <= 1e-3:
        c0, s0 = np.cos(rate * a)[:, None], np.sin(rate * a)[:, None]
        d2 = d * d
        cd = 1.0 - d2 * (0.5 - d2 / 24.0)
        sd = d * (1.0 - d2 * (1.0 / 6.0 - d2 / 120.0))
        return (c0 * cd - s0 * sd).ravel(), (s0 * cd + c0 * sd).ravel()
    angle = (rate * t).ravel()
    return np.cos(angle), np.sin(angle)


def _force_at_nodes(
    problem: CompiledModel, a: FloatArray, bnd: FloatArray, t: FloatArray, parts: FloatArray
) -> FloatArray:
    """``E_g^T b`` at the nodes ``t`` (w, n) of windows ``[a, bnd]``, with
    ``parts = problem.earth_parts_seen_from(E_g)``; each window lies inside one piece of the
    history (a step history is held at its value at the window start).

    Returns component-major ``(3, w * n)``.
    """
    hist = problem.history
    if hist.kind == "linear":
        # The Earth turn across a window is largest at its end node.
        d_turn = problem.rate_rad_s * (t - a[:, None])
        if d_turn.size and float(np.abs(d_turn[:, -1]).max()) <= 1e-4:
            return _force_linear_short(problem, a, bnd, t, parts, d_turn)
    cos, sin = _earth_turn(problem, a, t)
    if hist.kind == "static":
        u = parts @ hist.values[0]  # (3 parts, 3)
        return np.asarray(u[0][:, None] + cos * u[1][:, None] + sin * u[2][:, None])
    knots = hist.t_s
    n = t.shape[1]
    if hist.kind == "previous":
        idx = np.clip(np.searchsorted(knots, a, side="right") - 1, 0, knots.size - 1)
        acc = np.repeat(hist.values[idx].T, n, axis=1)  # (3, w * n)
    else:
        mid = 0.5 * (a + bnd)
        seg = np.clip(np.searchsorted(knots, mid, side="right") - 1, 0, knots.size - 2)
        d = t - knots[seg][:, None]  # (w, n)
        if hist.kind == "linear":
            v = hist.values
            slope = ((v[seg + 1] - v[seg]) / (knots[seg + 1] - knots[seg])[:, None]).T
            acc = (v[seg].T[:, :, None] + d * slope[:, :, None]).reshape(3, -1)
        else:
            assert hist.spline is not None
            c = np.transpose(hist.spline.c[:, seg, :], (0, 2, 1))[..., None]  # (4, 3, w, 1)
            acc = (((c[0] * d + c[1]) * d + c[2]) * d + c[3]).reshape(3, -1)
    out = parts[0] @ acc
    out += cos * (parts[1] @ acc)
    out += sin * (parts[2] @ acc)
    return np.asarray(out)


def _force_linear_short(
    problem: CompiledModel,
    a: FloatArray,
    bnd: FloatArray,
    t: FloatArray,
    parts: FloatArray,
    d_turn: FloatArray,
) -> FloatArray:
    """:func:`_force_at_nodes` of a linear history in windows whose Earth turn ``d_turn``
    (w, n) is at most 1e-4 rad: with ``A = v + s (t - t_k)`` in the window's piece,
    ``E_g^T b = U0 + cos U1 + sin U2`` (``U_i = parts[i] A``), and the Earth angle at a node
    the window start's plus ``d``, the window's 3-vectors absorb ``cos`` and ``sin`` of its start:
    ``b = (U0_v + dt U0_s) + cd (A_v + dt A_s) + sd (B_v + dt B_s)`` with
    ``cd = cos d``, ``sd = sin d`` by their series (truncation below 1e-17 at 1e-4 rad)."""
    hist = problem.history
    knots = hist.t_s
    lo = max(int(np.searchsorted(knots, a[0], side="right")) - 1, 0)
    hi = int(np.searchsorted(knots, bnd[-1], side="right")) + 1
    mid = 0.5 * (a + bnd)
    seg = lo + np.searchsorted(knots[lo:hi], mid, side="right") - 1
    seg = np.clip(seg, 0, knots.size - 2)
    v = hist.values
    k0 = knots[seg]
    slope = (v[seg + 1] - v[seg]) / (knots[seg + 1] - k0)[:, None]  # (w, 3)
    p9 = parts.reshape(9, 3)
    pv = p9 @ v[seg].T  # (9, w)
    ps = p9 @ slope.T
    ang = problem.rate_rad_s * a
    c0, s0 = np.cos(ang), np.sin(ang)
    av = c0 * pv[3:6] + s0 * pv[6:9]
    bv = c0 * pv[6:9] - s0 * pv[3:6]
    as_ = c0 * ps[3:6] + s0 * ps[6:9]
    bs = c0 * ps[6:9] - s0 * ps[3:6]
    # Node-major (3, n, w) so that every elementwise loop runs along the windows.
    dt = np.ascontiguousarray((t - k0[:, None]).T)[None]  # (1, n, w)
    dn = np.ascontiguousarray(d_turn.T)
    d2 = dn * dn
    cd = (1.0 - 0.5 * d2)[None]
    sd = (dn * (1.0 - d2 / 6.0))[None]
    out = dt * ps[0:3, None, :]
    out += pv[0:3, None, :]
    tmp = dt * as_[:, None, :]
    tmp += av[:, None, :]
    tmp *= cd
    out += tmp
    np.multiply(dt, bs[:, None, :], out=tmp)
    tmp += bv[:, None, :]
    tmp *= sd
    out += tmp
    return np.ascontiguousarray(out.transpose(0, 2, 1)).reshape(3, -1)
