"""Evaluation of ``nu(tau)`` and ``theta(tau)`` on a classified orbit, and the public
:class:`EllipticSolution` built by :func:`solve_elliptic` (the method: the package docstring)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from core.arrays import FloatArray
from core.errors import InputError
from core.methods.analytic.elliptic.kernels import Kind, kernel
from core.methods.analytic.elliptic.orbit import Orbit, Singularity, build_orbit

__all__ = ["EllipticSolution", "identify_coefficients", "solve_elliptic"]


def _antiderivative(
    orbit: Orbit, total: FloatArray, integral: bool = True
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``G(psi)`` and ``I(psi) = j I0 + rem`` (``I' = G``) at ``psi = q0 K + total``.

    ``psi = q K + f`` with ``q`` integer and ``|f| <= K/2``; then ``I = q I0 + sign(f) A(|f|)``
    (``q`` even) or ``q I0 + sign(f) B(|f|)`` (``q`` odd), so differences of ``I`` are formed
    as ``(j1 - j0) I0 + (rem1 - rem0)`` with both remainders small where ``G`` is.
    """
    k = orbit.k
    if math.isfinite(k):
        shift = np.round(total / k)
        f = total - shift * k
        q = orbit.q0 + shift
    else:
        f = total
        q = np.full_like(total, float(orbit.q0))
    at_k = np.mod(q, 2.0) == 1.0
    sign = np.where(f < 0.0, -1.0, 1.0)
    g, big, tail = kernel(orbit.kind, np.abs(f), at_k, orbit.m, orbit.m1, integral)
    if tail is None:
        return g, q, sign * big
    # anchor-0 side: integral to the other anchor when it is the smaller (A + tail = I0)
    flip = ~at_k & (tail < big)
    return g, q + sign * flip, sign * np.where(flip, -tail, big)


def evaluate_orbit(
    orbit: Orbit, s: FloatArray, theta: bool = True
) -> tuple[FloatArray, FloatArray]:
    """``x(s)`` and (if ``theta``) ``integral_0^s x``, dimensionless; NaN outside the regular
    interval (and for the integral when not asked for)."""
    x = np.full(s.shape, np.nan)
    theta_scaled = np.full(s.shape, np.nan)
    ok = (s > orbit.s_backward) & (s < orbit.s_forward)
    t = s[ok]
    slope_scaled = orbit.slope_scaled
    kind = orbit.kind
    if kind == "constant":
        x[ok], theta_scaled[ok] = 1.0, t
    elif kind == "exponential":
        x[ok], theta_scaled[ok] = (
            np.exp(slope_scaled * t),
            np.expm1(slope_scaled * t) / slope_scaled,
        )
    elif kind == "parabolic":  # x = (1 + slope_scaled s / 2)^2
        u = 1.0 + 0.5 * slope_scaled * t
        x[ok], theta_scaled[ok] = (
            u * u,
            t * (1.0 + 0.5 * slope_scaled * t + slope_scaled * slope_scaled * t * t / 12.0),
        )
    elif kind == "rational":  # x = (1 - slope_scaled s / 2)^-2
        u = 1.0 - 0.5 * slope_scaled * t
        x[ok], theta_scaled[ok] = 1.0 / (u * u), t / u
    else:
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            if not theta:
                g, _, _ = _antiderivative(orbit, orbit.f0 + orbit.omega * t, integral=False)
                x[ok] = orbit.base + orbit.scale * g
                return x, theta_scaled
            total = np.concatenate([[orbit.f0], orbit.f0 + orbit.omega * t])
            g, j, rem = _antiderivative(orbit, total)
            x[ok] = orbit.base + orbit.scale * g[1:]
            dj = j[1:] - j[0]
            increment = np.where(dj == 0.0, 0.0, dj * orbit.i0_half) + (rem[1:] - rem[0])
            closed = orbit.base * t + (orbit.scale / orbit.omega) * increment
        small = np.abs(t) < orbit.s_taylor
        if np.any(small):
            ts = t[small]
            acc = np.zeros_like(ts)
            for n in range(len(orbit.taylor) - 1, -1, -1):
                acc = acc * ts + orbit.taylor[n] / (n + 1)
            closed[small] = acc * ts
        theta_scaled[ok] = closed
    return x, theta_scaled


@dataclass(frozen=True)
class EllipticSolution:
    """``nu(tau)`` and ``theta(tau)`` of eq. (7) through ``(nu0, nu0')``, in closed form.

    Build with :func:`solve_elliptic`.

    Attributes
    ----------
    nu0_rad_s : float
        ``nu(0)``, rad/s (> 0).
    dnu0_rad_s2 : float
        ``nu'(0)``, rad/s^2.
    r : float
        Coefficient of ``e^y`` in eq. (7), 1/(s^2 rad/s) (``s^-1`` per rad/s of ``nu``).
    h : float
        Energy constant, 1/s^2: the value implied by ``(nu0, nu0', r, p)``, to which the ``h``
        given to :func:`solve_elliptic` agreed within its tolerance.
    p : float
        Coefficient of ``e^-y``, rad/s^3.
    kind : str
        The representation (see the module docstring): ``"bounded-sn2"``, ``"bounded-cn2"``,
        ``"unbounded-cs2"``, ``"unbounded-cs2nd2"``, ``"unbounded-sinh2"``, ``"exponential"``,
        ``"parabolic"``, ``"rational"`` or ``"constant"``.
    modulus : float
        Jacobi parameter ``m = k^2`` of the representation (NaN for the elementary kinds).
    tau_singular_s : float
        First ``tau > 0`` where ``nu`` blows up or reaches 0, s; ``inf`` if none.
    singularity : {"blow-up", "zero", "none"}
        What happens at ``tau_singular_s``.
    """

    nu0_rad_s: float
    dnu0_rad_s2: float
    r: float
    h: float
    p: float
    kind: Kind
    modulus: float
    tau_singular_s: float
    singularity: Singularity
    _omega_s: float = field(repr=False)
    _orbit: Orbit = field(repr=False)

    def _eval(self, tau: ArrayLike, theta: bool = True) -> tuple[FloatArray, FloatArray]:
        t = np.asarray(tau, dtype=float)
        if not np.all(np.isfinite(t)):
            raise InputError("tau", "must be finite")
        flat = np.atleast_1d(t).ravel()
        x, theta_scaled = evaluate_orbit(self._orbit, self._omega_s * flat, theta)
        outside = (flat >= self.tau_singular_s) | (flat <= self._orbit.s_backward / self._omega_s)
        x[outside] = np.nan
        theta_scaled[outside] = np.nan
        return (
            (self.nu0_rad_s * x).reshape(t.shape),
            (self.nu0_rad_s / self._omega_s * theta_scaled).reshape(t.shape),
        )

    def nu(self, tau: ArrayLike) -> FloatArray:
        """Drift-rate magnitude.

        Parameters
        ----------
        tau : array_like, any shape, s
            Time since the interval start.

        Returns
        -------
        ndarray, shape of ``tau``, rad/s
            ``nu(tau)``; NaN outside the regular interval ``(tau_back, tau_singular_s)``.
        """
        return self._eval(tau, theta=False)[0]

    def theta(self, tau: ArrayLike) -> FloatArray:
        """Rotation angle ``integral_0^tau nu``.

        Parameters
        ----------
        tau : array_like, any shape, s
            Time since the interval start.

        Returns
        -------
        ndarray, shape of ``tau``, rad
            ``theta(tau)``; NaN outside the regular interval.
        """
        return self._eval(tau)[1]

    @property
    def tau_singular(self) -> float:
        """:attr:`tau_singular_s` (the name of :class:`core.methods.analytic.rate_law.RateLaw`)."""
        return self.tau_singular_s

    def nu_theta(self, tau: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """``nu(tau)`` (rad/s) and ``theta(tau)`` (rad) in one evaluation."""
        return self._eval(tau)


def _finite(name: str, value: float) -> float:
    v = float(value)
    if not math.isfinite(v):
        raise InputError(name, f"must be finite, got {value!r}")
    return v


def solve_elliptic(
    nu0: float, dnu0: float, r: float, h: float, p: float, *, rtol: float = 1e-8
) -> EllipticSolution:
    """Closed-form solution of eq. (7) through ``nu(0) = nu0``, ``nu'(0) = dnu0``.

    Parameters
    ----------
    nu0 : float
        ``nu(0)``, rad/s, > 0.
    dnu0 : float
        ``nu'(0)``, rad/s^2.
    r, h, p : float
        Coefficients of ``nu'^2 = 2 r nu^3 + 2 h nu^2 + 2 p nu``: ``r`` in 1/(s^2 rad/s),
        ``h`` in 1/s^2, ``p`` in rad/s^3, any signs.
    rtol : float, optional
        Allowed inconsistency ``|dnu0^2 - f(nu0)|`` relative to the sum of the magnitudes of
        its terms. The orbit then uses the ``h`` implied by ``(nu0, dnu0, r, p)`` exactly, so
        that ``nu'(0) = dnu0`` also at a turning point.

    Returns
    -------
    EllipticSolution

    Raises
    ------
    InputError
        (a ``ValueError``) naming ``nu0`` (not positive), any non-finite argument, or ``h``
        when the initial data are inconsistent with ``(r, h, p)``.
    """
    nu0 = _finite("nu0", nu0)
    dnu0 = _finite("dnu0", dnu0)
    r, h, p = _finite("r", r), _finite("h", h), _finite("p", p)
    if nu0 <= 0.0:
        raise InputError("nu0", f"must be positive, got {nu0!r}")
    terms = (dnu0 * dnu0, 2.0 * r * nu0**3, 2.0 * h * nu0**2, 2.0 * p * nu0)
    resid = terms[0] - terms[1] - terms[2] - terms[3]
    if abs(resid) > rtol * sum(abs(t) for t in terms):
        raise InputError(
            "h",
            f"inconsistent with the initial data: dnu0^2 - f(nu0) = {resid:.3e} "
            f"(terms {terms[0]:.3e}, {terms[1]:.3e}, {terms[2]:.3e}, {terms[3]:.3e})",
        )
    k = dnu0 / nu0
    h_eff = 0.5 * k * k - r * nu0 - p / nu0
    omega_s2 = max(abs(r) * nu0, abs(p) / nu0, k * k)
    if omega_s2 == 0.0:
        omega_s2 = 1.0  # r = p = dnu0 = 0: constant nu; any time scale
    omega_s = math.sqrt(omega_s2)
    orbit = build_orbit(r * nu0 / omega_s2, p / (nu0 * omega_s2), k / omega_s)
    return EllipticSolution(
        nu0_rad_s=nu0,
        dnu0_rad_s2=dnu0,
        r=r,
        h=h_eff,
        p=p,
        kind=orbit.kind,
        modulus=orbit.m,
        tau_singular_s=orbit.s_forward / omega_s,
        singularity=orbit.singularity,
        _omega_s=omega_s,
        _orbit=orbit,
    )


def identify_coefficients(
    nu: float, d1: float, d2: float, d3: float, *, rtol: float = 1e-6
) -> tuple[float, float, float] | None:
    """Coefficients ``(r, h, p)`` of eq. (7) matching the local derivatives of ``nu``.

    Solves (A) ``d1^2 = 2 r nu^3 + 2 h nu^2 + 2 p nu``, (B) ``d2 = 3 r nu^2 + 2 h nu + p``,
    (C) ``d3 = (6 r nu + 2 h) d1``, a linear system of determinant ``-4 nu^3 d1``, by
    elimination: ``g = 3 r nu + h = d3 / (2 d1)``, ``r = (d1^2 / (2 nu) - d2 + nu g) / nu^2``,
    ``h = g - 3 r nu``, ``p = d2 - 3 r nu^2 - 2 h nu``.

    Parameters
    ----------
    nu : float
        ``nu(0)``, rad/s, > 0.
    d1, d2, d3 : float
        ``nu'``, ``nu''``, ``nu'''`` at ``0``: rad/s^2, rad/s^3, rad/s^4.
    rtol : float, optional
        Conditioning limit. With the rate scale
        ``omega_d = max(|y'|, sqrt(|d2| / nu), cbrt(|d3| / nu))`` (1/s, ``y' = d1 / nu``), a
        relative error ``e`` in the derivatives moves ``(r nu^2, h nu, p)`` by about
        ``e omega_d / |y'|`` of ``nu omega_d^2``. The coefficients are not identified when
        ``|y'| <= rtol omega_d``.

    Returns
    -------
    tuple of float or None
        ``(r, h, p)`` in 1/(s^2 rad/s), 1/s^2, rad/s^3; ``None`` when not identifiable (then
        eq. (8), ``p = 0``, is the fallback).

    Raises
    ------
    InputError
        (a ``ValueError``) naming ``nu`` (not positive) or any non-finite argument.
    """
    nu = _finite("nu", nu)
    d1, d2, d3 = _finite("d1", d1), _finite("d2", d2), _finite("d3", d3)
    if nu <= 0.0:
        raise InputError("nu", f"must be positive, got {nu!r}")
    y1 = d1 / nu
    omega_d = max(abs(y1), math.sqrt(abs(d2) / nu), (abs(d3) / nu) ** (1.0 / 3.0))
    if omega_d == 0.0 or abs(y1) <= rtol * omega_d:
        return None
    g = d3 / (2.0 * d1)
    r = (0.5 * d1 * y1 - d2 + nu * g) / (nu * nu)
    h = g - 3.0 * r * nu
    p = d2 - 3.0 * r * nu * nu - 2.0 * h * nu
    return r, h, p
