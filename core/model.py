"""The "true" model of MODEL.md section 3, compiled for evaluation.

The only time-dependent input of the drift is the specific force seen in the *initial*
platform axes, ``b(t) = C_np(0)^T C_in(t) A(t)``; the platform then sees
``f^p(t) = E(t)^T b(t)`` with ``E`` the drift rotation, and drifts at ``omega = P(f^p)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from core.earth import earth_rate_ned, normal_gravity
from core.errors import InputError
from core.frames import skew
from core.history import History, compile_history, static_history
from core.polynomial import CompiledPolynomial, compile_polynomial
from core.types import PlatformModel

__all__ = ["Problem", "compile_model", "rotate_by_transpose"]

FloatArray = NDArray[np.float64]


def rotate_by_transpose(axis: FloatArray, angle: FloatArray, v: FloatArray) -> FloatArray:
    """``Rot(axis, angle)^T v`` for many angles (n,) and vectors (n, 3) (Rodrigues)."""
    a = angle[:, None]
    cross = np.cross(axis, v)
    return (
        v * np.cos(a) - np.sin(a) * cross + (2.0 * np.sin(0.5 * a) ** 2) * (v @ axis)[:, None] * axis
    )


@dataclass(frozen=True)
class Problem:
    """A validated, compiled drift problem (SI).

    Attributes
    ----------
    c_np0 : ndarray, shape (3, 3)
        Initial attitude, platform to NED (= platform to inertial at ``t = 0``).
    w_ned : ndarray, shape (3,), rad/s
        Earth rate in NED (constant in both ``n`` and ``i``: it is the rotation axis).
    gravity_m_s2 : float
    polynomial : CompiledPolynomial
    history : History
    """

    c_np0: FloatArray
    w_ned: FloatArray
    gravity_m_s2: float
    polynomial: CompiledPolynomial
    history: History

    def c_in(self, t: ArrayLike) -> FloatArray:
        """Site frame in inertial axes, ``exp(t [W x])``, shape (n, 3, 3)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        rate = float(np.linalg.norm(self.w_ned))
        if rate == 0.0:
            return np.broadcast_to(np.eye(3), (t.size, 3, 3)).copy()
        k = skew(self.w_ned / rate)
        a = rate * t
        return (
            np.eye(3)
            + np.sin(a)[:, None, None] * k
            + (2.0 * np.sin(0.5 * a) ** 2)[:, None, None] * (k @ k)
        )

    def b(self, t: ArrayLike) -> FloatArray:
        """Specific force in initial platform axes, ``C_np0^T C_in(t) A(t)``, shape (n, 3)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        a = self.history(t)
        rate = float(np.linalg.norm(self.w_ned))
        if rate > 0.0:
            # C_in(t) A = Rot(w, rate t) A: Rodrigues on the vectors, no matrices built.
            a = rotate_by_transpose(self.w_ned / rate, -rate * t, a)
        return np.asarray(a @ self.c_np0)

    def b_taylor(self, t: float, order: int) -> FloatArray:
        """Right-sided Taylor coefficients of ``b`` at ``t``, shape (order + 1, 3)."""
        a = self.history.taylor(t, order)
        wx = skew(self.w_ned)
        out = np.zeros((order + 1, 3))
        # exp(s [W x]) = sum_m s^m [W x]^m / m!, times the series of A.
        powers = [np.eye(3)]
        for m in range(1, order + 1):
            powers.append(powers[-1] @ wx / m)
        for n in range(order + 1):
            for m in range(n + 1):
                out[n] += powers[m] @ a[n - m]
        c_in = self.c_in(t)[0]
        return np.asarray((out @ c_in.T) @ self.c_np0)

    def omega_jet(self, t: float, e_k: FloatArray, order: int) -> FloatArray:
        """Taylor coefficients of the true drift rate (platform axes) at ``t``.

        The platform's attitude follows the true dynamics ``dE/dt = E [omega x]`` from
        ``E(t) = e_k``; the recursion runs order by order: ``omega_n`` needs ``f_0..f_n``,
        which need ``R_0..R_n`` (``R = e_k^T E``), which need ``omega_0..omega_{n-1}``.

        Returns
        -------
        ndarray, shape (order + 1, 3)
            ``omega(t + s) = sum_k out[k] s**k``; derivatives are ``k! out[k]``.
        """
        bk = self.b_taylor(t, order) @ e_k  # rows: e_k^T b_n
        r = np.zeros((order + 1, 3, 3))
        r[0] = np.eye(3)
        f = np.zeros((order + 1, 3))
        omega = np.zeros((order + 1, 3))
        for n in range(order + 1):
            f[n] = sum(r[m].T @ bk[n - m] for m in range(n + 1))
            omega[: n + 1] = self.polynomial.jet(f[: n + 1])
            if n < order:
                r[n + 1] = sum(r[m] @ skew(omega[n - m]) for m in range(n + 1)) / (n + 1)
        return omega


def compile_model(model: PlatformModel) -> Problem:
    """Validate a :class:`PlatformModel` and precompute what the solvers share."""
    lat = float(model.site.latitude_rad)
    if not (math.isfinite(lat) and abs(lat) <= math.pi / 2 + 1e-12):
        raise InputError("site.latitude_rad", "must be within [-pi/2, pi/2]")
    if not math.isfinite(model.site.height_m):
        raise InputError("site.height_m", "must be finite")
    c = np.asarray(model.attitude_np, dtype=float)
    if c.shape != (3, 3) or not np.all(np.isfinite(c)):
        raise InputError("attitude_np", "expected a finite 3x3 matrix")
    if np.max(np.abs(c.T @ c - np.eye(3))) > 1e-6 or np.linalg.det(c) < 0:
        raise InputError("attitude_np", "not a proper rotation matrix (orthonormal, det +1)")
    # Re-orthonormalize (polar factor) so that round-off in the input does not drift.
    u, _, vt = np.linalg.svd(c)
    c = u @ vt
    rate = float(model.earth_rate_rad_s)
    if not math.isfinite(rate):
        raise InputError("earth_rate_rad_s", "must be finite")
    g = model.gravity_m_s2
    if g is None:
        g = normal_gravity(lat, model.site.height_m)
    elif not math.isfinite(g):
        raise InputError("gravity_m_s2", "must be finite")
    history = static_history(g) if model.history is None else compile_history(model.history)
    return Problem(
        c_np0=c,
        w_ned=earth_rate_ned(lat, rate),
        gravity_m_s2=float(g),
        polynomial=compile_polynomial(model.drift),
        history=history,
    )
