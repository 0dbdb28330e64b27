"""Independent reference solver for the gyro-platform drift model (tests only).

Written from /work/shared/MODEL.md sections 2, 3 and 5 without looking at ``core/``.

Model (MODEL.md section 3)
--------------------------
* NED site frame ``n`` at latitude ``phi``; inertial frame ``i`` = ``n`` at ``t = 0``.
* Earth rate in ``n``: ``W = Omega_E (cos phi, 0, -sin phi)``; ``C_in(t) = expm(t [W x])``.
* Specific force ``A(t)`` in NED (static: ``(0, 0, -g)``).
* ``C_ip(0) = C_np(0)``, ``dC_ip/dt = C_ip [omega x]``.
* ``f^p(t) = C_ip(t)^T C_in(t) A(t)``; ``omega_j = sum_k K[k, j] fX^a1 fY^a2 fZ^a3``.
* Drift attitude ``E(t) = C_ip(0)^T C_ip(t)`` with rotation vector ``phi(t)`` (the drift
  angles, in initial platform axes), so ``C_ip(t) = C_ip(0) E(t)`` and ``dE/dt = E [omega x]``.

Method
------
``phi`` obeys the Bortz equation

    phi' = omega + 1/2 phi x omega + c(|phi|) phi x (phi x omega),
    c(x) = (1 - x sin x / (2 (1 - cos x))) / x^2   (-> 1/12 as x -> 0),

with ``omega = P(E(phi)^T C_ip(0)^T C_in(t) A(t))``.  We solve it by Picard iteration
``phi_{k+1}(t) = int_0^t rhs(phi_k(s), s) ds`` on a fixed grid.  The time axis is cut into
panels whose ends are the output times, every knot of the acceleration history (jumps of a
``previous`` history, kinks of a ``linear`` one) and extra subdivisions (``refine`` and a
maximum panel length).  On each panel the integrand is sampled at ``nodes`` Chebyshev-Lobatto
points and integrated cumulatively with the exact integration matrix of the interpolating
polynomial (spectral / Clenshaw-Curtis type quadrature), so the quadrature error is far below
1e-12 on smooth panels; the history is smooth inside each panel by construction.  Sweeps stop
when the change of ``phi`` is below ``tol`` (1e-15) relative.  If a sweep sequence does not
contract (very large drift or very long horizon), the horizon is split into windows that are
solved one after another, each with a local rotation vector on top of the attitude reached
(composed as quaternions, so drift angles keep full precision).

Conventions for an acceleration history ``(t_h, A_h, kind)``: ``A_h`` is the full specific
force in NED (it replaces the static ``(0, 0, -g)``); ``linear`` interpolates linearly between
knots, ``previous`` holds the value of the last knot at or before ``t`` (right-continuous at a
jump); before the first / after the last knot the end values are held.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.polynomial import chebyshev as _cheb

__all__ = [
    "EARTH_RATE_RAD_S",
    "normal_gravity",
    "ypr_dcm",
    "solve_picard",
    "rotvec_apply",
]

EARTH_RATE_RAD_S = 7.292115e-5

# WGS-84 (NIMA TR8350.2) constants for normal gravity.
_WGS84_A = 6378137.0  # semi-major axis, m
_WGS84_B = 6356752.3142  # semi-minor axis, m (published value)
_WGS84_F = 1.0 / 298.257223563  # flattening
_WGS84_GAMMA_E = 9.7803253359  # normal gravity at the equator, m/s^2
_WGS84_GAMMA_P = 9.8321849378  # normal gravity at the poles, m/s^2
_WGS84_M = 0.00344978650684  # omega^2 a^2 b / GM


# --------------------------------------------------------------------------------------------
# Small helpers
# --------------------------------------------------------------------------------------------


def normal_gravity(lat_rad: float, h_m: float = 0.0) -> float:
    """WGS-84 normal gravity: closed Somigliana formula plus the standard height correction.

    ``gamma = (a gamma_e cos^2 + b gamma_p sin^2) / sqrt(a^2 cos^2 + b^2 sin^2)``,
    ``gamma_h = gamma (1 - 2 h (1 + f + m - 2 f sin^2) / a + 3 h^2 / a^2)``.
    """
    s2 = math.sin(lat_rad) ** 2
    c2 = math.cos(lat_rad) ** 2
    a, b = _WGS84_A, _WGS84_B
    gamma = (a * _WGS84_GAMMA_E * c2 + b * _WGS84_GAMMA_P * s2) / math.sqrt(a * a * c2 + b * b * s2)
    if h_m == 0.0:
        return gamma
    corr = (
        1.0
        - 2.0 * h_m * (1.0 + _WGS84_F + _WGS84_M - 2.0 * _WGS84_F * s2) / a
        + 3.0 * (h_m / a) ** 2
    )
    return gamma * corr


def _rx(x: float) -> np.ndarray:
    c, s = math.cos(x), math.sin(x)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ry(x: float) -> np.ndarray:
    c, s = math.cos(x), math.sin(x)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rz(x: float) -> np.ndarray:
    c, s = math.cos(x), math.sin(x)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def ypr_dcm(yaw: float, pitch: float, roll: float) -> np.ndarray:
    """Platform-to-NED DCM, intrinsic z-y'-x'' (radians): ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    return _rz(yaw) @ _ry(pitch) @ _rx(roll)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def rotvec_apply(phi: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``Rot(phi) v`` (Rodrigues, active rotation), broadcasting over leading axes.

    Written as ``v + sin(t)/t (phi x v) + (1 - cos t)/t^2 phi x (phi x v)`` with both
    coefficients evaluated without cancellation, so tiny rotations keep full precision.
    """
    phi = np.asarray(phi, dtype=float)
    v = np.asarray(v, dtype=float)
    th = np.sqrt(np.sum(phi * phi, axis=-1))[..., None]
    a = np.sinc(th / np.pi)  # sin(t)/t
    b = 0.5 * np.sinc(th / (2.0 * np.pi)) ** 2  # (1 - cos t)/t^2
    pxv = _cross(phi, v)
    return v + a * pxv + b * _cross(phi, pxv)


def _bortz_coef(th: np.ndarray) -> np.ndarray:
    """``c(x) = (1 - x sin x / (2 (1 - cos x))) / x^2`` with its series below x = 0.1."""
    th = np.asarray(th, dtype=float)
    out = np.empty_like(th)
    small = th < 0.1
    x2 = th[small] ** 2
    out[small] = 1.0 / 12.0 + x2 * (
        1.0 / 720.0 + x2 * (1.0 / 30240.0 + x2 * (1.0 / 1209600.0 + x2 / 47900160.0))
    )
    xl = th[~small]
    # x sin x / (2 (1 - cos x)) = (x/2) cot(x/2)
    out[~small] = (1.0 - 0.5 * xl / np.tan(0.5 * xl)) / xl**2
    return out


def _bortz_rhs(phi: np.ndarray, omega: np.ndarray) -> np.ndarray:
    th = np.sqrt(np.sum(phi * phi, axis=-1))
    c = _bortz_coef(th)[..., None]
    pxw = _cross(phi, omega)
    return omega + 0.5 * pxw + c * _cross(phi, pxw)


def _quat_from_rotvec(phi: np.ndarray) -> np.ndarray:
    phi = np.asarray(phi, dtype=float)
    th = np.sqrt(np.sum(phi * phi, axis=-1))[..., None]
    w = np.cos(0.5 * th)
    v = 0.5 * np.sinc(th / (2.0 * np.pi)) * phi  # sin(t/2)/t * phi
    return np.concatenate([w, v], axis=-1)


def _quat_mul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    pw, pv = p[..., :1], p[..., 1:]
    qw, qv = q[..., :1], q[..., 1:]
    w = pw * qw - np.sum(pv * qv, axis=-1, keepdims=True)
    v = pw * qv + qw * pv + _cross(pv, qv)
    return np.concatenate([w, v], axis=-1)


def _rotvec_from_quat(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    q = np.where(q[..., :1] < 0.0, -q, q)
    w = q[..., 0]
    v = q[..., 1:]
    s = np.sqrt(np.sum(v * v, axis=-1))
    th = 2.0 * np.arctan2(s, w)
    with np.errstate(invalid="ignore", divide="ignore"):
        k = np.where(s > 0.0, th / np.where(s > 0.0, s, 1.0), 2.0 / w)
    return k[..., None] * v


def _dcm_from_quat(q: np.ndarray) -> np.ndarray:
    """DCM(s) of unit quaternion(s) ``(w, x, y, z)``, shape (..., 3, 3)."""
    q = np.asarray(q, dtype=float)
    q = q / np.sqrt(np.sum(q * q, axis=-1, keepdims=True))
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = 1 - 2 * (y * y + z * z)
    r[..., 0, 1] = 2 * (x * y - w * z)
    r[..., 0, 2] = 2 * (x * z + w * y)
    r[..., 1, 0] = 2 * (x * y + w * z)
    r[..., 1, 1] = 1 - 2 * (x * x + z * z)
    r[..., 1, 2] = 2 * (y * z - w * x)
    r[..., 2, 0] = 2 * (x * z - w * y)
    r[..., 2, 1] = 2 * (y * z + w * x)
    r[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return r


def _lobatto_integration_matrix(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev-Lobatto nodes on [-1, 1] (ascending) and ``S[i, j] = int_{-1}^{x_i} l_j``."""
    x = -np.cos(np.pi * np.arange(n) / (n - 1))
    x[0], x[-1] = -1.0, 1.0
    if n % 2 == 1:
        x[n // 2] = 0.0
    v = _cheb.chebvander(x, n - 1)  # v[i, k] = T_k(x_i)
    vint = np.empty_like(v)
    eye = np.eye(n)
    for k in range(n):
        vint[:, k] = _cheb.chebval(x, _cheb.chebint(eye[k], lbnd=-1.0))
    s = vint @ np.linalg.inv(v)
    return x, s


# --------------------------------------------------------------------------------------------
# Solver
# --------------------------------------------------------------------------------------------


class _History:
    def __init__(self, history: Any) -> None:
        t_h, a_h, kind = history
        self.t = np.asarray(t_h, dtype=float).reshape(-1)
        self.a = np.asarray(a_h, dtype=float).reshape(-1, 3)
        if self.t.size != self.a.shape[0] or self.t.size < 1:
            raise ValueError("history: t_s and A_ned must have matching lengths >= 1")
        if np.any(np.diff(self.t) <= 0.0):
            raise ValueError("history: knot times must be strictly increasing")
        if kind not in ("linear", "previous"):
            raise ValueError("history kind must be 'linear' or 'previous'")
        self.kind = kind

    def at(self, t: np.ndarray) -> np.ndarray:
        """Right-continuous evaluation at arbitrary times (used for outputs)."""
        t = np.asarray(t, dtype=float)
        if self.kind == "linear":
            return np.stack([np.interp(t, self.t, self.a[:, j]) for j in range(3)], axis=-1)
        idx = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, self.t.size - 1)
        return self.a[idx]

    def on_panels(self, tn: np.ndarray, t_mid: np.ndarray) -> np.ndarray:
        """Values at panel nodes ``tn`` (P, N) using, per panel, the history segment that
        contains the panel midpoint (so panel ends see the one-sided limits)."""
        seg = np.searchsorted(self.t, t_mid, side="right") - 1  # (P,)
        k = self.t.size
        if self.kind == "previous" or k == 1:
            return self.a[np.clip(seg, 0, k - 1)][:, None, :] * np.ones_like(tn)[..., None]
        out = np.empty(tn.shape + (3,))
        before = seg < 0
        after = seg >= k - 1
        inner = ~(before | after)
        out[before] = self.a[0]
        out[after] = self.a[-1]
        s = seg[inner]
        t0, t1 = self.t[s][:, None], self.t[s + 1][:, None]
        w = ((tn[inner] - t0) / (t1 - t0))[..., None]
        a0, a1 = self.a[s][:, None, :], self.a[s + 1][:, None, :]
        out[inner] = a0 + w * (a1 - a0)
        return out

    def knots_inside(self, t0: float, t1: float) -> np.ndarray:
        return self.t[(self.t > t0) & (self.t < t1)]


def _poly(fp: np.ndarray, powers: np.ndarray, coefs: np.ndarray) -> np.ndarray:
    """``omega = sum_k coefs[k] fX^a1 fY^a2 fZ^a3`` with integer powers by repeated products."""
    if powers.shape[0] == 0:
        return np.zeros(fp.shape)
    mono = np.ones(fp.shape[:-1] + (powers.shape[0],))
    for j in range(3):
        pmax = int(powers[:, j].max())
        if pmax == 0:
            continue
        tab = [np.ones(fp.shape[:-1]), fp[..., j]]
        for _ in range(2, pmax + 1):
            tab.append(tab[-1] * fp[..., j])
        mono *= np.stack(tab, axis=-1)[..., powers[:, j]]
    return mono @ coefs


def solve_picard(
    latitude_rad: float,
    C_np0: np.ndarray,
    powers: np.ndarray,
    coefficients: np.ndarray,
    t_s: np.ndarray,
    gravity_m_s2: float,
    earth_rate_rad_s: float = EARTH_RATE_RAD_S,
    history: Any = None,
    refine: int = 1,
    *,
    nodes: int = 7,
    max_panel_s: float = 200.0,
    tol: float = 1e-15,
    max_sweeps: int = 60,
) -> dict[str, Any]:
    """Solve the drift model on the output grid ``t_s`` (must start at 0, increasing).

    Parameters
    ----------
    latitude_rad : site latitude.
    C_np0 : (3, 3) platform-to-NED DCM at ``t = 0`` (= ``C_ip(0)``).
    powers : (m, 3) non-negative integer exponents of (fX, fY, fZ) per term.
    coefficients : (m, 3) drift contribution of each term on the platform X, Y, Z axes, SI
        (rad/s per (m/s^2)^order).
    t_s : (n,) output times, ``t_s[0] == 0``.
    gravity_m_s2 : local gravity for the static specific force ``(0, 0, -g)`` (ignored when a
        history is given).
    earth_rate_rad_s : Earth rotation rate.
    history : ``None`` or ``(t_knots (k,), A_ned (k, 3), 'linear' | 'previous')``, the full
        specific force in NED.
    refine : number of panels per output interval (at least); each panel carries ``nodes``
        Chebyshev-Lobatto points, and panels are also cut at history knots and kept shorter
        than ``max_panel_s``.

    Returns a dict with ``t_s``, ``nu_rad_s`` (n,), ``omega_platform_rad_s`` (n, 3),
    ``omega_inertial_rad_s`` (n, 3), ``rotation_angle_rad`` (n,), ``drift_angle_rad`` (n, 3)
    (rotation vector of ``C_ip(0)^T C_ip(t)``, initial platform axes) and ``info``.
    """
    t_out = np.asarray(t_s, dtype=float).reshape(-1)
    if t_out.size < 1 or t_out[0] != 0.0:
        raise ValueError("t_s must start at 0")
    if np.any(np.diff(t_out) <= 0.0):
        raise ValueError("t_s must be strictly increasing")
    c_ip0 = np.asarray(C_np0, dtype=float).reshape(3, 3)
    pw = np.asarray(powers).reshape(-1, 3)
    if pw.size and (np.any(pw < 0) or np.any(pw != np.round(pw))):
        raise ValueError("powers must be non-negative integers")
    pw = pw.astype(np.int64)
    kc = np.asarray(coefficients, dtype=float).reshape(-1, 3)
    if kc.shape[0] != pw.shape[0]:
        raise ValueError("powers and coefficients must have the same number of rows")
    refine = max(int(refine), 1)
    hist = _History(history) if history is not None else None

    lat = float(latitude_rad)
    w_n = earth_rate_rad_s * np.array([math.cos(lat), 0.0, -math.sin(lat)])

    def accel_out(t: np.ndarray) -> np.ndarray:
        if hist is None:
            return np.broadcast_to(np.array([0.0, 0.0, -gravity_m_s2]), t.shape + (3,))
        return hist.at(t)

    # ---- panels --------------------------------------------------------------------------
    n_out = t_out.size
    if n_out == 1:
        bps = t_out.copy()
    else:
        t_end = float(t_out[-1])
        pts = [t_out]
        if hist is not None:
            pts.append(hist.knots_inside(0.0, t_end))
        coarse = np.unique(np.concatenate(pts))
        pieces = []
        for a, b in zip(coarse[:-1], coarse[1:], strict=True):
            m = max(refine, math.ceil((b - a) / max_panel_s))
            pieces.append(a + (b - a) * np.arange(m) / m)
        pieces.append(coarse[-1:])
        bps = np.concatenate(pieces)
    out_idx = np.searchsorted(bps, t_out)
    assert np.array_equal(bps[out_idx], t_out)

    n_pan = bps.size - 1
    x, smat = _lobatto_integration_matrix(nodes)
    if n_pan > 0:
        t_a, t_b = bps[:-1], bps[1:]
        half = 0.5 * (t_b - t_a)  # (P,)
        tn = t_a[:, None] + (x[None, :] + 1.0) * half[:, None]  # (P, N)
        tn[:, 0], tn[:, -1] = t_a, t_b
        if hist is None:
            a_n = np.broadcast_to(np.array([0.0, 0.0, -gravity_m_s2]), tn.shape + (3,))
        else:
            a_n = hist.on_panels(tn, 0.5 * (t_a + t_b))
        # g0 = C_ip0^T C_in(t) A(t)  (row form: v @ C_ip0 = (C_ip0^T v)^T)
        g0 = rotvec_apply(tn[..., None] * w_n, a_n) @ c_ip0
    else:
        half = np.zeros(0)
        g0 = np.zeros((0, nodes, 3))

    def cumint(f: np.ndarray, half_w: np.ndarray) -> np.ndarray:
        """Cumulative integral from the first panel start, at every node, (P, N, ...)."""
        loc = np.einsum("ij,pj...->pi...", smat, f) * half_w.reshape((-1, 1) + (1,) * (f.ndim - 2))
        tot = loc[:, -1]
        off = np.concatenate([np.zeros((1,) + tot.shape[1:]), np.cumsum(tot, axis=0)[:-1]])
        return loc + off[:, None]

    # ---- Picard sweeps, window by window ------------------------------------------------
    phi_loc = np.zeros((n_pan, nodes, 3))  # local rotation vector in each window
    win_of_panel = np.zeros(n_pan, dtype=np.int64)
    win_q: list[np.ndarray] = []  # attitude E at each window start (quaternion)
    sweeps_total = 0
    q_k = np.array([1.0, 0.0, 0.0, 0.0])
    p0 = 0
    win_len = n_pan
    while p0 < n_pan:
        p1 = min(n_pan, p0 + win_len)
        e_k = _dcm_from_quat(q_k)
        h = g0[p0:p1] @ e_k  # E_k^T g0
        hw = half[p0:p1]
        phi = np.zeros((p1 - p0, nodes, 3))
        ok = False
        prev = math.inf
        for sweep in range(max_sweeps):
            fp = rotvec_apply(-phi, h)
            omega = _poly(fp, pw, kc)
            new = cumint(_bortz_rhs(phi, omega), hw)
            sweeps_total += 1
            if not np.all(np.isfinite(new)):
                break
            change = float(np.max(np.abs(new - phi)))
            scale = float(np.max(np.abs(new)))
            phi = new
            if scale > 1.0:  # keep local rotations moderate: split the window
                break
            if change <= tol * scale or scale == 0.0:
                ok = True
                break
            if sweep >= 3 and change >= 0.5 * prev and change <= 1e-13 * scale:
                ok = True  # stagnated at round-off level
                break
            if sweep >= 6 and change > prev:
                break  # not contracting
            prev = change
        if not ok:
            if p1 - p0 == 1:
                raise RuntimeError(
                    f"Picard iteration failed on a single panel [{bps[p0]}, {bps[p0 + 1]}] s;"
                    " increase refine"
                )
            win_len = max(1, (p1 - p0) // 2)
            continue
        phi_loc[p0:p1] = phi
        win_of_panel[p0:p1] = len(win_q)
        win_q.append(q_k)
        q_k = _quat_mul(q_k, _quat_from_rotvec(phi[-1, -1]))
        q_k /= np.linalg.norm(q_k)
        p0 = p1

    # ---- outputs --------------------------------------------------------------------------
    # Local rotation vector and window at each breakpoint (value at the panel start, and the
    # end of the last panel).
    if n_pan > 0:
        phi_bp = np.concatenate([phi_loc[:, 0], phi_loc[-1:, -1]])
        win_bp = np.concatenate([win_of_panel, win_of_panel[-1:]])
        # a breakpoint that starts a new window: the local vector there is 0 by construction
    else:
        phi_bp = np.zeros((1, 3))
        win_bp = np.zeros(1, dtype=np.int64)
        win_q = [np.array([1.0, 0.0, 0.0, 0.0])]
    phi_o = phi_bp[out_idx]
    win_o = win_bp[out_idx]
    qk_o = np.stack([win_q[w] for w in win_o])
    if len(win_q) == 1:
        drift = phi_o.copy()
    else:
        drift = _rotvec_from_quat(_quat_mul(qk_o, _quat_from_rotvec(phi_o)))
        single = win_o == 0
        drift[single] = phi_o[single]

    a_o = accel_out(t_out)
    g0_o = rotvec_apply(t_out[:, None] * w_n, a_o) @ c_ip0
    ek_o = _dcm_from_quat(qk_o)  # (n, 3, 3)
    h_o = np.einsum("nj,njk->nk", g0_o, ek_o)  # E_k^T g0
    fp_o = rotvec_apply(-phi_o, h_o)
    omega_o = _poly(fp_o, pw, kc)
    nu_o = np.sqrt(np.sum(omega_o * omega_o, axis=-1))
    # omega^i = C_ip0 E_k Rot(phi_loc) omega
    om_i = np.einsum("njk,nk->nj", ek_o, rotvec_apply(phi_o, omega_o)) @ c_ip0.T

    if n_pan > 0:
        # rotation angle: integral of nu at the converged nodes
        ek_p = _dcm_from_quat(np.stack(win_q)[win_of_panel])
        h_p = np.einsum("pnj,pjk->pnk", g0, ek_p)
        om_n = _poly(rotvec_apply(-phi_loc, h_p), pw, kc)
        nu_n = np.sqrt(np.sum(om_n * om_n, axis=-1))
        ang = cumint(nu_n, half)
        ang_bp = np.concatenate([ang[:, 0], ang[-1:, -1]])
        rot_angle = ang_bp[out_idx]
    else:
        rot_angle = np.zeros(1)

    return {
        "t_s": t_out.copy(),
        "nu_rad_s": nu_o,
        "omega_platform_rad_s": omega_o,
        "omega_inertial_rad_s": om_i,
        "rotation_angle_rad": rot_angle,
        "drift_angle_rad": drift,
        "info": {
            "panels": n_pan,
            "nodes_per_panel": nodes,
            "windows": len(win_q),
            "sweeps": sweeps_total,
        },
    }
