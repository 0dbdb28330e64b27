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
  windows are halved.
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
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
from numpy.polynomial import chebyshev as cheb

from core.arrays import FloatArray, IntArray
from core.errors import InputError, WorkLimitError
from core.methods.reference import solve_reference
from core.model.compiled import CompiledModel, OutputSeries, chunks
from core.model.frames import (
    cross,
    quat_apply,
    quat_apply_conj,
    quat_dcm,
    quat_from_rotvec,
    quat_mul,
    quat_rotvec,
)
from core.types import DriftSolution

__all__ = ["solve_picard", "MAX_NODES", "GROUP_NODES"]


MAX_NODES = 12_000_000
"""Budget of nodes over the horizon (windows times nodes per window, restarts included): about
ten seconds of sweeps here. Beyond it the solver raises :class:`WorkLimitError`."""

GROUP_NODES = 1 << 14
"""At most this many nodes are iterated together (working arrays of 400 KB, near the cache)."""

MAX_GROUP_TURN = 1.0
"""Largest estimated contraction exponent ``integral of L dt`` of a group: Picard's error
after ``k`` sweeps is below ``turn^k / k!`` of the first update (16 sweeps at 1e-13)."""

MAX_GROUP_ANGLE = 3.0
"""A group whose rotation vector exceeds this (rad) is split (the Bortz equation is singular
at ``2 pi``)."""

MAX_SWEEPS = 60
MAX_RESTARTS = 200
MAX_GROUPS = 20_000
"""Sequential groups (about ``total turn / MAX_GROUP_TURN``): beyond it :class:`WorkLimitError`."""

RESOLUTION = 1e-13
"""Largest admitted Chebyshev tail (two highest coefficients) of the integrand in a window,
relative to the largest drift rate of its group."""

PHASE_PER_WINDOW = 1.0
"""Largest phase (rad) of the integrand's content across one window (``omega_s h``)."""

MIN_NODES = 5
MAX_NODES_PER_WINDOW = 32


@dataclass(frozen=True)
class _Basis:
    """Chebyshev-Lobatto nodes on [-1, 1] (ascending) and the spectral matrices."""

    n: int
    x: FloatArray
    integrate: FloatArray  # (n, n): node values of the integral from -1 of the interpolant
    int_coef: FloatArray  # (n + 1, n): Chebyshev coefficients of that integral
    tail: FloatArray  # (4, n): the four highest Chebyshev coefficients of the interpolant


@lru_cache(maxsize=64)
def _basis(n: int) -> _Basis:
    j = np.arange(n)
    x = -np.cos(np.pi * j / (n - 1))
    x[0], x[-1] = -1.0, 1.0
    if n % 2 == 1:
        x[n // 2] = 0.0
    v = cheb.chebvander(x, n - 1)  # v[i, k] = T_k(x_i)
    # Discrete orthogonality on Lobatto points (ends weighted 1/2): c = vinv @ values.
    w = np.ones(n)
    w[0] = w[-1] = 0.5
    gamma = np.full(n, 0.5 * (n - 1))
    gamma[0] = gamma[-1] = n - 1.0
    vinv = (v * w[:, None]).T / gamma[:, None]
    int_c = np.zeros((n + 1, n))
    eye = np.eye(n)
    for k in range(n):
        int_c[:, k] = cheb.chebint(eye[k], lbnd=-1.0)
    int_coef = int_c @ vinv
    integrate = cheb.chebvander(x, n) @ int_coef
    integrate[0] = 0.0
    return _Basis(n, x, integrate, int_coef, vinv[-4:].copy())


def _cross_rows(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cross product of component-major (3, m) arrays."""
    out = np.empty_like(b)
    np.subtract(a[1] * b[2], a[2] * b[1], out=out[0])
    np.subtract(a[2] * b[0], a[0] * b[2], out=out[1])
    np.subtract(a[0] * b[1], a[1] * b[0], out=out[2])
    return out


_SERIES_MAX_ANGLE = 0.1
"""Below this rotation angle (rad) the Rodrigues and Bortz coefficients come from their
series (truncation below 1e-17), above it from the closed forms."""


def _rotation_coefficients(
    th2: FloatArray,
) -> tuple[FloatArray | float, FloatArray | float, FloatArray | float]:
    """``sin(t)/t``, ``(1 - cos t)/t^2`` and the Bortz ``(1 - (t/2) cot(t/2))/t^2`` at
    ``t^2 = th2``, without cancellation at small angles.

    Below :data:`_SERIES_MAX_ANGLE` the series are cut where the next term is below 1e-17 of
    the first (a single constant each for the tiny angles of a short group).
    """
    x_max = float(th2.max()) if th2.size else 0.0
    if x_max <= _SERIES_MAX_ANGLE**2:
        x = th2
        if x_max <= 1e-17:
            return 1.0, 0.5, 1.0 / 12.0
        if x_max <= 1e-8:
            return 1.0 - x / 6.0, 0.5 - x / 24.0, 1.0 / 12.0 + x / 720.0
        sa = 1.0 - x / 6.0 * (1.0 - x / 20.0 * (1.0 - x / 42.0 * (1.0 - x / 72.0)))
        sb = 0.5 * (1.0 - x / 12.0 * (1.0 - x / 30.0 * (1.0 - x / 56.0 * (1.0 - x / 90.0))))
        sc = 1.0 / 12.0 + x * (1.0 / 720.0 + x * (1.0 / 30240.0 + x / 1209600.0))
        return sa, sb, sc
    th = np.sqrt(th2)
    small = th < _SERIES_MAX_ANGLE
    big = np.where(small, 1.0, th)
    x = np.where(small, th2, 0.0)
    sa = np.where(
        small,
        1.0 - x / 6.0 * (1.0 - x / 20.0 * (1.0 - x / 42.0 * (1.0 - x / 72.0))),
        np.sin(big) / big,
    )
    sb = np.where(
        small,
        0.5 * (1.0 - x / 12.0 * (1.0 - x / 30.0 * (1.0 - x / 56.0 * (1.0 - x / 90.0)))),
        2.0 * (np.sin(0.5 * big) / big) ** 2,
    )
    sc = np.where(
        small,
        1.0 / 12.0 + x * (1.0 / 720.0 + x * (1.0 / 30240.0 + x / 1209600.0)),
        (1.0 - 0.5 * big / np.tan(0.5 * big)) / big**2,
    )
    return sa, sb, sc


class _RowPolynomial:
    """The drift polynomial on component-major (3, m) specific forces, as one matrix product
    of its monomials (the bias term added apart)."""

    def __init__(self, problem: CompiledModel) -> None:
        powers = problem.polynomial.powers
        coefs = problem.polynomial.coefficients
        const = np.all(powers == 0, axis=1)
        self.bias = coefs[const].sum(axis=0)[:, None]
        self.powers = powers[~const]
        self.coefs_t = np.ascontiguousarray(coefs[~const].T)  # (3, k)
        self.max_power = [int(self.powers[:, j].max()) if self.powers.size else 0 for j in range(3)]

    def __call__(self, f: FloatArray) -> FloatArray:
        m = f.shape[1]
        if self.powers.shape[0] == 0:
            return np.broadcast_to(self.bias, (3, m)).copy()
        tables: list[list[FloatArray]] = []
        for j in range(3):
            row = [f[j]]
            for _ in range(2, self.max_power[j] + 1):
                row.append(row[-1] * f[j])
            tables.append(row)
        mono = np.empty((self.powers.shape[0], m))
        for k, pw in enumerate(self.powers):
            factors = [tables[j][pw[j] - 1] for j in range(3) if pw[j] > 0]
            if len(factors) == 1:
                mono[k] = factors[0]
            else:
                np.multiply(factors[0], factors[1], out=mono[k])
                for extra in factors[2:]:
                    mono[k] *= extra
        out = self.coefs_t @ mono
        out += self.bias
        return np.asarray(out)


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
    cuts = [np.array([0.0, t_end])]
    breaks = hist.breaks_s
    cuts.append(breaks[(breaks > 0.0) & (breaks < t_end)])
    if hist.kind == "cubic":
        cuts.append(hist.t_s[(hist.t_s > 0.0) & (hist.t_s < t_end)])
    coarse = np.unique(np.concatenate(cuts))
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
    if np.all(count == 1):
        edges = coarse
    else:
        seg = np.repeat(np.arange(lengths.size), count)
        first = np.cumsum(count) - count
        k = np.arange(seg.size) - first[seg]
        edges = np.append(coarse[seg] + lengths[seg] * (k / count[seg]), t_end)
        edges = np.unique(edges)
    # Nodes: the integrand is a polynomial of degree p in t (history pieces) times a rotation
    # turning by at most x = omega_s h / 2 over the half window: Chebyshev tail ~ (x/2)^m / m!.
    k_hist = {"static": 0, "previous": 0, "linear": 1, "cubic": 3}[hist.kind]
    p = _degree(problem) * k_hist
    x = 0.5 * omega_s * float(np.max(np.diff(edges))) if edges.size > 1 else 0.0
    m = 2
    while m < MAX_NODES_PER_WINDOW and (0.5 * x) ** m / math.factorial(m) > 1e-14:
        m += 1
    n = int(min(max(p + m, MIN_NODES), MAX_NODES_PER_WINDOW))
    return _Plan(edges, n, rate_l, nu_max)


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


def _force_at_times(problem: CompiledModel, t: FloatArray) -> FloatArray:
    """``b(t)`` (m, 3) as :meth:`CompiledModel.b` (a step history takes the value after a jump at
    ``t``), without copying the history's columns on every call."""
    hist = problem.history
    if hist.kind in ("static", "cubic"):
        return problem.specific_force_p0(t)
    knots = hist.t_s
    v = hist.values
    if hist.kind == "previous":
        acc = v[np.clip(np.searchsorted(knots, t, side="right") - 1, 0, knots.size - 1)]
    else:
        seg = np.clip(np.searchsorted(knots, t, side="right") - 1, 0, knots.size - 2)
        w = ((t - knots[seg]) / (knots[seg + 1] - knots[seg]))[:, None]
        acc = v[seg] + w * (v[seg + 1] - v[seg])
        acc = np.where(
            (t >= knots[-1])[:, None], v[-1], np.where((t <= knots[0])[:, None], v[0], acc)
        )
    parts = problem.earth_parts
    a = problem.rate_rad_s * t
    return np.asarray(
        acc @ parts[0].T
        + np.cos(a)[:, None] * (acc @ parts[1].T)
        + np.sin(a)[:, None] * (acc @ parts[2].T)
    )


@dataclass
class _Group:
    """A converged group: per-window integral coefficients and its end state."""

    edges: FloatArray
    phi0: FloatArray  # (w, 3) phi at each window start (relative to the group's Q)
    ang0: FloatArray  # (w,) rotation angle at each window start (relative to the group)
    phi_coef: FloatArray  # (3, w, n + 1) Chebyshev coefficients of the window integral / half
    ang_coef: FloatArray  # (w, n + 1)
    phi_end: FloatArray  # (3,)
    ang_end: float
    sweeps: int
    update: float
    angle_unresolved: int = 0


class _NoContraction(Exception):
    pass


class _Unresolved(Exception):
    def __init__(self, windows: IntArray) -> None:
        super().__init__("unresolved windows")
        self.windows = windows


def _tail_estimate(coef: FloatArray) -> FloatArray:
    """Size of the first neglected Chebyshev coefficients per window, extrapolated from the
    last four (geometric decay over two degrees, even and odd degrees apart, never growing):
    ``coef`` (3, w, 4) -> (w,)."""
    c = np.abs(coef).max(axis=0)  # (w, 4): degrees n-4 .. n-1
    tiny = np.finfo(float).tiny
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.maximum(c[:, 3] / np.maximum(c[:, 1], tiny), c[:, 2] / np.maximum(c[:, 0], tiny))
    return np.asarray(np.maximum(c[:, 2], c[:, 3]) * np.minimum(r, 1.0))


def _iterate(
    problem: CompiledModel,
    poly: _RowPolynomial,
    edges: FloatArray,
    q: FloatArray,
    basis: _Basis,
    tol: float,
) -> _Group:
    """Picard sweeps of one group of windows from attitude ``q`` (quaternion, (1, 4)).

    Node arrays are component-major, ``(3, w * n)``, window after window.
    """
    a, bnd = edges[:-1], edges[1:]
    w, n = a.size, basis.n
    half = 0.5 * (bnd - a)
    t = a[:, None] + (basis.x[None, :] + 1.0) * half[:, None]
    t[:, 0], t[:, -1] = a, bnd
    parts = problem.earth_parts_seen_from(quat_dcm(q))
    bg = _force_at_nodes(problem, a, bnd, t, parts)
    phi = np.zeros_like(bg)
    half_row = half[None, :, None]
    integrate_t = np.ascontiguousarray(basis.integrate.T)
    tail_t = np.ascontiguousarray(basis.tail.T)

    def integrate(rhs: FloatArray) -> tuple[FloatArray, FloatArray]:
        loc = (rhs.reshape(3 * w, n) @ integrate_t).reshape(3, w, n)
        loc *= half_row
        ends = np.ascontiguousarray(loc[:, :, -1])
        start = np.cumsum(ends, axis=1)
        start -= ends
        loc += start[:, :, None]
        return loc.reshape(3, -1), start

    def tail_check(rhs: FloatArray, scale: float) -> None:
        tails = _tail_estimate(rhs.reshape(3, w, n) @ tail_t)
        bad = np.flatnonzero(tails > RESOLUTION * scale)
        if bad.size:
            raise _Unresolved(bad)

    prev = math.inf
    update = math.inf
    omega = poly(bg)
    rhs = omega
    for sweep in range(1, MAX_SWEEPS + 1):
        if sweep > 1:
            th2 = phi[0] * phi[0] + phi[1] * phi[1] + phi[2] * phi[2]
            sa, sb, sc = _rotation_coefficients(th2)
            pxv = _cross_rows(phi, bg)
            second = float(th2.max()) > 1e-17  # second-order terms below round-off if not
            f = bg - sa * pxv
            if second:
                f += sb * _cross_rows(phi, pxv)  # f = Rot(phi)^T bg
            omega = poly(f)
            pxw = _cross_rows(phi, omega)
            rhs = omega + 0.5 * pxw
            if second:
                rhs += sc * _cross_rows(phi, pxw)  # Bortz
        new, start = integrate(rhs)
        diff = new - phi
        change = max(float(diff.max()), -float(diff.min()))
        scale = max(float(new.max()), -float(new.min()))
        phi = new
        if not (math.isfinite(change) and math.isfinite(scale)) or scale > MAX_GROUP_ANGLE:
            raise _NoContraction
        if scale == 0.0 or change <= tol * scale:
            update = change / scale if scale > 0.0 else 0.0
            break
        rho = change / prev
        if sweep >= 2 and rho < 0.5 and change * rho / (1.0 - rho) <= tol * scale:
            update = change * rho / (1.0 - rho) / scale
            break
        if sweep >= 3 and rho >= 0.5 and change <= 1e-13 * scale:
            update = change / scale  # round-off level: nothing more to gain
            break
        if sweep >= 4 and rho > 0.7:
            raise _NoContraction
        prev = change
    else:
        raise _NoContraction
    tail_check(rhs, max(float(omega.max()), -float(omega.min())))
    phi_coef = rhs.reshape(3, w, n) @ basis.int_coef.T  # (3, w, n + 1)
    phi0 = start.T.copy()
    ang_w, ang_coef, unresolved = _angle_integrals(omega, half, basis)
    ang_start = np.cumsum(ang_w) - ang_w
    return _Group(
        edges=edges,
        phi0=phi0,
        ang0=ang_start,
        phi_coef=phi_coef,
        ang_coef=ang_coef,
        phi_end=phi[:, -1].copy(),
        ang_end=float(ang_start[-1] + ang_w[-1]),
        sweeps=sweep,
        update=update,
        angle_unresolved=unresolved,
    )


ANGLE_LEVELS = 3
"""The rotation angle integrates ``nu = |omega|``, which is not a polynomial where ``omega``
is: a window whose ``nu`` is not resolved by its nodes is resampled on nested Lobatto grids
of ``(n - 1) 2^l + 1`` nodes, ``l`` up to this, from the (resolved) interpolant of ``omega``."""


def _angle_integrals(
    omega: FloatArray, half: FloatArray, basis: _Basis
) -> tuple[FloatArray, FloatArray, int]:
    """Integral of ``nu = |omega|`` over each window (w,), Chebyshev coefficients of its
    running integral over ``[-1, 1]`` (w, k), and the count of windows left unresolved.

    ``omega`` is component-major (3, w * n) at the window nodes.
    """
    w, n = half.size, basis.n
    nu = np.sqrt(omega[0] * omega[0] + omega[1] * omega[1] + omega[2] * omega[2]).reshape(w, n)
    scale = float(nu.max()) if nu.size else 0.0
    coef = nu @ basis.int_coef.T
    total = (nu @ basis.integrate[-1]) * half
    tails = _tail_estimate((nu @ basis.tail.T)[None])
    bad = np.flatnonzero(tails > RESOLUTION * scale)
    if bad.size == 0:
        return total, coef, 0
    width = (n - 1) * 2**ANGLE_LEVELS + 2
    wide = np.zeros((w, width))
    wide[:, : n + 1] = coef
    om3 = omega.reshape(3, w, n)
    vinv = np.linalg.inv(cheb.chebvander(basis.x, n - 1))
    for level in range(1, ANGLE_LEVELS + 1):
        fine = _basis((n - 1) * 2**level + 1)
        interp = (cheb.chebvander(fine.x, n - 1) @ vinv).T  # (n, fine.n)
        om_f = om3[:, bad] @ interp  # (3, bad, fine.n)
        nu_f = np.sqrt(om_f[0] ** 2 + om_f[1] ** 2 + om_f[2] ** 2)
        total[bad] = (nu_f @ fine.integrate[-1]) * half[bad]
        wide[bad] = 0.0
        wide[bad, : fine.n + 1] = nu_f @ fine.int_coef.T
        tails = _tail_estimate((nu_f @ fine.tail.T)[None])
        bad = bad[tails > RESOLUTION * scale]
        if bad.size == 0:
            break
    return total, wide, int(bad.size)


def _group_breaks(plan: _Plan) -> list[tuple[int, int]]:
    """Consecutive window ranges with bounded contraction exponent and node count."""
    h = np.diff(plan.edges)
    w = h.size
    turn = plan.rate_l * h
    cum = np.cumsum(turn) - turn
    key_turn = np.floor(cum / MAX_GROUP_TURN)
    key_nodes = np.arange(w) // max(1, GROUP_NODES // plan.n)
    change = np.flatnonzero((np.diff(key_turn) != 0) | (np.diff(key_nodes) != 0)) + 1
    bounds = np.concatenate([[0], change, [w]])
    if bounds.size - 1 > MAX_GROUPS:
        raise WorkLimitError(
            "t_s",
            f"the drift turns the platform by about {float(turn.sum()):.3g} rad over the horizon,"
            f" which needs more than {MAX_GROUPS} sequential Picard groups: shorten the horizon",
        )
    return [(int(i), int(j)) for i, j in zip(bounds[:-1], bounds[1:], strict=True)]


@lru_cache(maxsize=64)
def _gauss(n: int) -> tuple[FloatArray, FloatArray]:
    nodes, weights = np.polynomial.legendre.leggauss(n)
    return nodes, weights


def _integral_from_start(coef: FloatArray, x: FloatArray) -> FloatArray:
    """``I(x) = integral_{-1}^x p`` for the Chebyshev series ``coef`` (k, ...) of ``I`` (with
    ``I(-1) = 0``), as ``(1 + x)/2 sum_i w_i p(y_i)`` by Gauss-Legendre on ``[-1, x]``: exact
    for the polynomial ``p = I'``, and free of the cancellation ``I(x) - I(-1)`` near -1."""
    p = cheb.chebder(coef, axis=0)
    s, wts = _gauss(max(1, (coef.shape[0] + 1) // 2))
    y = -1.0 + np.outer(1.0 + x, 0.5 * (1.0 + s))  # (m, g)
    out = 0.5 * (1.0 + x) * (cheb.chebval(y, p) @ wts)  # (..., m): trailing axes of p first
    return np.asarray(np.moveaxis(out, 0, -1) if p.ndim > 1 else out)


def _fill(
    problem: CompiledModel,
    t_s: FloatArray,
    out: OutputSeries,
    lo: int,
    hi: int,
    group: _Group | None,
    q: FloatArray,
    ang_base: float,
    basis: _Basis,
) -> None:
    """Sample outputs ``lo:hi`` (all inside ``group``, or at ``t = 0`` if ``None``)."""
    identity = bool(q[0, 0] == 1.0 and not np.any(q[0, 1:]))
    for part in chunks(lo, hi):
        tt = t_s[part]
        if group is None:
            phi = np.zeros((tt.size, 3))
            ang = np.zeros(tt.size)
        else:
            edges = group.edges
            nw = edges.size - 1
            win = np.clip(np.searchsorted(edges, tt, side="right") - 1, 0, nw - 1)
            a = edges[win]
            h = edges[win + 1] - a
            with np.errstate(divide="ignore", invalid="ignore"):
                x = np.where(h > 0.0, 2.0 * ((tt - a) / np.where(h > 0.0, h, 1.0)) - 1.0, -1.0)
            x = np.clip(x, -1.0, 1.0)
            tk = cheb.chebvander(x, basis.n)  # (m, n + 1)
            half = 0.5 * h
            phi = group.phi0[win] + half[:, None] * np.einsum(
                "mk,jmk->mj", tk, group.phi_coef[:, win]
            )
            tk = cheb.chebvander(x, group.ang_coef.shape[1] - 1)
            ang = ang_base + group.ang0[win] + half * np.einsum("mk,mk->m", tk, group.ang_coef[win])
            near = np.flatnonzero((win == 0) & (x < -0.9))
            if identity and near.size:
                # From the very start the angles are tiny: the integral from -1 by Gauss
                # quadrature keeps them at full relative precision (no cancellation).
                xs = x[near]
                phi[near] = half[near, None] * _integral_from_start(
                    np.transpose(group.phi_coef[:, 0]), xs
                )
                ang[near] = ang_base + half[near] * _integral_from_start(group.ang_coef[0], xs)
        qt = quat_from_rotvec(phi)
        if not identity:
            qt = quat_mul(q, qt)
        b = _force_at_times(problem, tt)
        omega_p = problem.polynomial(quat_apply_conj(qt, b))
        out.omega_p[part] = omega_p
        out.nu[part] = np.linalg.norm(omega_p, axis=1)
        out.omega_i[part] = quat_apply(qt, omega_p) @ problem.c_np0.T
        out.angle[part] = ang
        out.phi[part] = phi if identity else quat_rotvec(qt)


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
        _fill(problem, t_s, out, 0, t_s.size, None, q, 0.0, _basis(MIN_NODES))
        return out.solution("picard", t_s, problem, stats)
    plan = _plan(problem, t_end)
    basis = _basis(plan.n)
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
        _fill(problem, t_s, out, lo, hi, group, q, ang_base, basis)
        lo = hi
        q_end = quat_from_rotvec(group.phi_end[None, :])
        identity = bool(q[0, 0] == 1.0 and not np.any(q[0, 1:]))
        q = q_end if identity else quat_mul(q, q_end)
        q /= np.linalg.norm(q)
        ang_base += group.ang_end
    stats["groups"] = float(groups)
    stats["nodes"] = stats["windows"] * plan.n
    return out.solution("picard", t_s, problem, stats)


def _fallback(problem: CompiledModel, t_s: FloatArray, stats: dict[str, float]) -> DriftSolution:
    """The reference integration, labelled as this method's answer with the fallback counted."""
    ref = solve_reference(problem, t_s)
    merged = dict(stats)
    merged["fallback"] = 1.0
    merged["nfev"] = ref.stats.get("nfev", 0.0)
    return replace(ref, method="picard", stats=merged)
