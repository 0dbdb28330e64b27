"""The Picard iteration of one group of windows, and the integrals that fill the output grid
from the converged Chebyshev coefficients."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.polynomial import chebyshev as cheb

from core.arrays import FloatArray, IntArray
from core.errors import WorkLimitError
from core.methods.picard.basis import (
    LobattoBasis,
    _cross_rows,
    _rotation_coefficients,
    _RowPolynomial,
    lobatto_basis,
)
from core.methods.picard.forcing import _force_at_nodes, _Plan
from core.model.compiled import CompiledModel, OutputSeries, chunks
from core.model.frames import (
    quat_apply,
    quat_apply_conj,
    quat_dcm,
    quat_from_rotvec,
    quat_mul,
    quat_rotvec,
)

GROUP_NODES = 1 << 14
"""At most this many nodes are iterated together (working arrays of 400 KB, near the cache)."""


MAX_GROUP_TURN = 1.0
"""Largest estimated contraction exponent ``integral of L dt`` of a group: Picard's error
after ``k`` sweeps is below ``turn^k / k!`` of the first update (16 sweeps at 1e-13)."""


MAX_GROUP_ANGLE = 3.0
"""A group whose rotation vector exceeds this (rad) is split (the Bortz equation is singular
at ``2 pi``)."""


MAX_SWEEPS = 60


MAX_GROUPS = 20_000
"""Sequential groups (about ``total turn / MAX_GROUP_TURN``): beyond it :class:`WorkLimitError`."""


RESOLUTION = 1e-13
"""Largest admitted Chebyshev tail (two highest coefficients) of the integrand in a window,
relative to the largest drift rate of its group."""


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
    basis: LobattoBasis,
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
    m = w * n
    # Working arrays of the sweeps, allocated once (temporaries of this size cost more than
    # the arithmetic): the iterate and the next, scratch rows, the Bortz right-hand side.
    phi = np.zeros_like(bg)
    new = np.empty_like(bg)
    buf_a = np.empty_like(bg)
    buf_b = np.empty_like(bg)
    rhs_buf = np.empty_like(bg)
    row = np.empty(m)
    th2 = np.empty(m)
    coefs = np.empty((3, m))
    mono = np.empty((max(poly.powers.shape[0], 1), m))
    omega_buf = np.empty_like(bg)
    half_nodes = np.repeat(half, n)  # flat operands: elementwise loops run over all nodes
    integrate_t = np.ascontiguousarray(basis.integrate.T)
    tail_t = np.ascontiguousarray(basis.tail.T)

    def integrate(rhs: FloatArray, out: FloatArray) -> FloatArray:
        np.multiply(rhs, half_nodes, out=buf_a)  # half is constant in a window
        np.matmul(buf_a.reshape(3 * w, n), integrate_t, out=out.reshape(3 * w, n))
        ends = np.ascontiguousarray(out.reshape(3 * w, n)[:, -1]).reshape(3, w)
        start = np.cumsum(ends, axis=1)
        start -= ends
        out += np.repeat(start, n, axis=1)
        return start

    def tail_check(rhs: FloatArray, scale: float) -> None:
        if n < 4:
            return  # too few coefficients: resolved a priori (forcing._short_window_nodes)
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
            np.multiply(phi[0], phi[0], out=th2)
            th2 += np.multiply(phi[1], phi[1], out=row)
            th2 += np.multiply(phi[2], phi[2], out=row)
            sa, sb, sc = _rotation_coefficients(th2, coefs)
            pxv = _cross_rows(phi, bg, buf_a, row)
            second = float(th2.max()) > 1e-17  # second-order terms below round-off if not
            f = np.multiply(pxv, sa, out=new)
            np.subtract(bg, f, out=f)
            if second:
                ppv = _cross_rows(phi, pxv, buf_b, row)
                ppv *= sb
                f += ppv  # f = Rot(phi)^T bg
            omega = poly(f, omega_buf, mono)
            pxw = _cross_rows(phi, omega, buf_a, row)
            rhs = np.multiply(pxw, 0.5, out=rhs_buf)
            rhs += omega
            if second:
                ppw = _cross_rows(phi, pxw, buf_b, row)
                ppw *= sc
                rhs += ppw  # Bortz
        start = integrate(rhs, new)
        diff = np.subtract(new, phi, out=buf_b)
        change = max(float(diff.max()), -float(diff.min()))
        scale = max(float(new.max()), -float(new.min()))
        phi, new = new, phi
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
    omega: FloatArray, half: FloatArray, basis: LobattoBasis
) -> tuple[FloatArray, FloatArray, int]:
    """Integral of ``nu = |omega|`` over each window (w,), Chebyshev coefficients of its
    running integral over ``[-1, 1]`` (w, k), and the count of windows left unresolved.

    ``omega`` is component-major (3, w * n) at the window nodes.
    """
    w, n = half.size, basis.n
    nu = np.sqrt(omega[0] * omega[0] + omega[1] * omega[1] + omega[2] * omega[2]).reshape(w, n)
    scale = float(nu.max()) if nu.size else 0.0
    if n == 3:
        # Too few coefficients for a tail estimate: ``nu`` on the 5 nested Lobatto nodes from
        # the quadratic interpolant of ``omega`` (the nodes at +-1/sqrt 2 are new), checked.
        fine = lobatto_basis(5)
        lag = (cheb.chebvander(fine.x[[1, 3]], 2) @ np.linalg.inv(cheb.chebvander(basis.x, 2))).T
        om_mid = (omega.reshape(3 * w, 3) @ lag).reshape(3, -1)  # (3, w * 2)
        nu_f = np.empty((w, 5))
        nu_f[:, 0::2] = nu
        nu_f[:, 1::2] = np.sqrt(
            om_mid[0] * om_mid[0] + om_mid[1] * om_mid[1] + om_mid[2] * om_mid[2]
        ).reshape(w, 2)
        tails = _tail_estimate((nu_f @ fine.tail.T)[None])
        if not np.any(tails > RESOLUTION * scale):
            return (nu_f @ fine.integrate[-1]) * half, nu_f @ fine.int_coef.T, 0
        bad = np.arange(w)
    coef = nu @ basis.int_coef.T
    total = (nu @ basis.integrate[-1]) * half
    if n != 3:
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
        fine = lobatto_basis((n - 1) * 2**level + 1)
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
    basis: LobattoBasis,
) -> None:
    """Sample outputs ``lo:hi`` (all inside ``group``, or at ``t = 0`` if ``None``)."""
    identity = bool(q[0, 0] == 1.0 and not np.any(q[0, 1:]))
    for part in chunks(lo, hi):
        phi, ang = _group_angles(t_s[part], group, basis, identity)
        _fill_rates(problem, t_s, out, part, phi, ang + ang_base, q, identity)


def _group_angles(
    tt: FloatArray, group: _Group | None, basis: LobattoBasis, identity: bool
) -> tuple[FloatArray, FloatArray]:
    """Drift rotation vector (m, 3) relative to the group's attitude and rotation angle (m,)
    relative to the group's start, at times ``tt`` inside ``group`` (zeros if ``None``).
    ``identity``: the group starts at the initial attitude (at ``t = 0``)."""
    if group is None:
        return np.zeros((tt.size, 3)), np.zeros(tt.size)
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
    phi = group.phi0[win] + half[:, None] * np.einsum("mk,jmk->mj", tk, group.phi_coef[:, win])
    tk = cheb.chebvander(x, group.ang_coef.shape[1] - 1)
    ang = group.ang0[win] + half * np.einsum("mk,mk->m", tk, group.ang_coef[win])
    near = np.flatnonzero((win == 0) & (x < -0.9))
    if identity and near.size:
        # From the very start the angles are tiny: the integral from -1 by Gauss
        # quadrature keeps them at full relative precision (no cancellation).
        xs = x[near]
        phi[near] = half[near, None] * _integral_from_start(np.transpose(group.phi_coef[:, 0]), xs)
        ang[near] = half[near] * _integral_from_start(group.ang_coef[0], xs)
    return np.asarray(phi), np.asarray(ang)


def _fill_rates(
    problem: CompiledModel,
    t_s: FloatArray,
    out: OutputSeries,
    part: slice,
    phi: FloatArray,
    ang: FloatArray,
    q: FloatArray,
    identity: bool,
) -> None:
    """Outputs ``part`` from the drift rotation vectors ``phi`` (m, 3) relative to ``q``
    ((1, 4), or (m, 4) one a point; the identity if ``identity``) and the angles ``ang``."""
    tt = t_s[part]
    qt = quat_from_rotvec(phi)
    if not identity:
        qt = quat_mul(q, qt)
    b = problem.specific_force_p0(tt)
    omega_p = problem.polynomial(quat_apply_conj(qt, b))
    out.omega_p[part] = omega_p
    out.nu[part] = np.linalg.norm(omega_p, axis=1)
    out.omega_i[part] = quat_apply(qt, omega_p) @ problem.c_np0.T
    out.angle[part] = ang
    out.phi[part] = phi if identity else quat_rotvec(qt)
