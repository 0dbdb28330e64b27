"""The "true" model of MODEL.md section 3, compiled for evaluation.

The only time-dependent input of the drift is the specific force seen in the *initial*
platform axes, ``b(t) = C_np(0)^T C_in(t) A(t)``; the platform then sees
``f^p(t) = E(t)^T b(t)`` with ``E`` the drift rotation, and drifts at ``omega = P(f^p)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from core.arrays import FloatArray
from core.errors import InputError
from core.model.earth import earth_rate_ned, normal_gravity
from core.model.frames import cross, skew
from core.model.history import History, compile_history, static_history
from core.model.polynomial import CompiledPolynomial, compile_polynomial, compose_jet
from core.types import AnalyticInterval, DriftSolution, PlatformModel, SolverName

__all__ = ["CompiledModel", "compile_model", "rotate_by_transpose", "chunks", "OutputSeries"]


CHUNK_POINTS = 8192
"""Output grids are sampled this many points at a time, so that a solver's working memory
stays bounded whatever the grid size (both solvers, so that their costs stay comparable)."""


def chunks(lo: int, hi: int) -> list[slice]:
    """Slices of at most :data:`CHUNK_POINTS` covering ``range(lo, hi)``."""
    return [slice(i, min(i + CHUNK_POINTS, hi)) for i in range(lo, hi, CHUNK_POINTS)]


class OutputSeries:
    """Preallocated output arrays of a solution on ``n`` points, filled chunk by chunk."""

    def __init__(self, n: int) -> None:
        self.nu = np.empty(n)
        self.omega_p = np.empty((n, 3))
        self.omega_i = np.empty((n, 3))
        self.angle = np.empty(n)
        self.phi = np.empty((n, 3))

    def solution(
        self,
        method: SolverName,
        t_s: FloatArray,
        problem: CompiledModel,
        stats: dict[str, float],
        intervals: tuple[AnalyticInterval, ...] = (),
    ) -> DriftSolution:
        return DriftSolution(
            method=method,
            t_s=t_s,
            nu_rad_s=self.nu,
            omega_platform_rad_s=self.omega_p,
            omega_inertial_rad_s=self.omega_i,
            rotation_angle_rad=self.angle,
            drift_angle_rad=self.phi,
            intervals=intervals,
            gravity_m_s2=problem.gravity_m_s2,
            stats=stats,
        )


def rotate_by_transpose(axis: FloatArray, angle: FloatArray, v: FloatArray) -> FloatArray:
    """``Rot(axis, angle)^T v`` for many angles (n,) and vectors (n, 3) (Rodrigues)."""
    a = angle[:, None]
    cross_av = cross(np.broadcast_to(axis, v.shape), v)
    vers = 2.0 * np.sin(0.5 * a) ** 2  # 1 - cos a without cancellation
    return np.asarray(v * np.cos(a) - np.sin(a) * cross_av + vers * (v @ axis)[:, None] * axis)


@dataclass(frozen=True)
class CompiledModel:
    """A validated, compiled drift problem (SI).

    The Earth turns the site frame about the fixed unit axis ``w`` at ``rate``:
    ``C_in(t) = Rot(w, rate t) = M0 + cos(rate t) M1 + sin(rate t) M2`` with ``M0 = w w^T``,
    ``M1 = I - w w^T``, ``M2 = [w x]``. ``earth_parts[i] = C_np0^T M_i`` so that
    ``b(t) = sum_i g_i(t) earth_parts[i] A(t)`` is three matrix products on a whole grid.

    Attributes
    ----------
    c_np0 : ndarray, shape (3, 3)
        Initial attitude, platform to NED (= platform to inertial at ``t = 0``).
    w_ned : ndarray, shape (3,), rad/s
        Earth rate in NED (constant in both ``n`` and ``i``: it is the rotation axis).
    gravity_m_s2 : float
    polynomial : CompiledPolynomial
    history : History
    rate_rad_s : float
    earth_parts : ndarray, shape (3, 3, 3)
    """

    c_np0: FloatArray
    w_ned: FloatArray
    gravity_m_s2: float
    polynomial: CompiledPolynomial
    history: History
    rate_rad_s: float
    earth_parts: FloatArray

    def earth_parts_seen_from(self, e_k: FloatArray) -> FloatArray:
        """``e_k^T earth_parts[i]``: the Earth's parts seen from a drifted platform, (3, 3, 3)."""
        return np.asarray(np.einsum("ji,kjl->kil", e_k, self.earth_parts))

    def specific_force_p0(self, t: ArrayLike, parts: FloatArray | None = None) -> FloatArray:
        """Specific force in initial platform axes, ``C_np0^T C_in(t) A(t)``, shape (n, 3).

        With ``parts = self.earth_parts_seen_from(e_k)`` the result is ``e_k^T b(t)``.
        """
        t = np.atleast_1d(np.asarray(t, dtype=float))
        parts = self.earth_parts if parts is None else parts
        a = self.rate_rad_s * t
        if self.history.kind == "static":
            u = parts @ self.history.values[0]  # (3, 3): one vector per part
            return np.asarray(u[0] + np.cos(a)[:, None] * u[1] + np.sin(a)[:, None] * u[2])
        acc = self.history(t)
        return np.asarray(
            acc @ parts[0].T
            + np.cos(a)[:, None] * (acc @ parts[1].T)
            + np.sin(a)[:, None] * (acc @ parts[2].T)
        )

    def specific_force_p0_taylor(
        self, t: float, order: int, parts: FloatArray | None = None
    ) -> FloatArray:
        """Right-sided Taylor coefficients of ``b`` (or ``e_k^T b``) at ``t``, (order + 1, 3)."""
        acc = self.history.taylor(t, order)
        parts = self.earth_parts if parts is None else parts
        a = self.rate_rad_s * t
        # Taylor coefficients of C_in(t + s): m-th derivative of cos/sin over m!.
        rot = [parts[0] + math.cos(a) * parts[1] + math.sin(a) * parts[2]]
        for m in range(1, order + 1):
            scale = self.rate_rad_s**m / math.factorial(m)
            phase = a + 0.5 * math.pi * m
            rot.append(scale * (math.cos(phase) * parts[1] + math.sin(phase) * parts[2]))
        out = np.zeros((order + 1, 3))
        for n in range(order + 1):
            for m in range(n + 1):
                out[n] += rot[m] @ acc[n - m]
        return out

    def omega_jet(self, t: float, parts: FloatArray, order: int) -> FloatArray:
        """Taylor coefficients of the true drift rate (platform axes) at ``t``.

        The platform's attitude follows the true dynamics ``dE/dt = E [omega x]`` from
        ``E(t) = e_k``, given as ``parts = self.earth_parts_seen_from(e_k)``. The recursion runs
        order by order: ``omega_n`` needs ``f_0..f_n``, which need ``R_0..R_n`` (``R = e_k^T E``),
        which need ``omega_0..omega_{n-1}``.

        Returns
        -------
        ndarray, shape (order + 1, 3)
            ``omega(t + s) = sum_k out[k] s**k``; derivatives are ``k! out[k]``.
        """
        bk = self.specific_force_p0_taylor(t, order, parts)  # e_k^T b_n
        r = [np.eye(3)]
        f = np.zeros((order + 1, 3))
        omega = np.zeros((order + 1, 3))
        expansion = self.polynomial.expansion(bk[0], order)
        for n in range(order + 1):
            f[n] = sum((r[m].T @ bk[n - m] for m in range(1, n + 1)), bk[n])
            omega[: n + 1] = compose_jet(expansion, f[: n + 1])
            if n < order:
                turn = sum((r[m] @ skew(omega[n - m]) for m in range(1, n + 1)), skew(omega[n]))
                r.append(turn / (n + 1))
        return omega


def compile_model(model: PlatformModel) -> CompiledModel:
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
    w_ned = earth_rate_ned(lat, rate)
    speed = float(np.linalg.norm(w_ned))
    w = w_ned / speed if speed > 0.0 else np.array([0.0, 0.0, 1.0])
    m0 = np.outer(w, w)
    earth_parts = np.stack([c.T @ m0, c.T @ (np.eye(3) - m0), c.T @ skew(w)])
    return CompiledModel(
        c_np0=c,
        w_ned=w_ned,
        rate_rad_s=speed,
        earth_parts=earth_parts,
        gravity_m_s2=float(g),
        polynomial=compile_polynomial(model.drift),
        history=history,
    )
