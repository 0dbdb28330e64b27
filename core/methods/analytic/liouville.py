"""Closed-form solution of ``y'' = c0 e^y`` (``y = ln nu``), the paper's eq. (8), in one form
valid across all of its branches.

With ``nu = nu0 / s(tau)^2`` the equation becomes linear, ``s'' = q s``, where
``q = alpha^2 - c0 nu0 / 2`` and ``alpha = y0' / 2``; with ``s(0) = 1``, ``s'(0) = -alpha``:

    s(tau) = C(q, tau) - alpha S(q, tau),    C = cosh(sqrt(q) tau),  S = sinh(sqrt(q) tau)/sqrt(q)

(``cos``/``sin`` for ``q < 0``), both entire in ``q``. The rotation angle is exact too: ``S`` is the
solution with Wronskian 1 against ``s``, so ``d(S/s)/dtau = 1/s^2`` and

    theta(tau) = integral_0^tau nu = nu0 S(tau) / s(tau).

The paper's branches are the signs of ``c0`` and ``q`` (``c1 = 2 q / |c0|``):
``ch`` (``c0 < 0``), ``sh`` (``c0 > 0, q > 0``), ``sin`` (``q < 0``), ``rational`` (``q = 0``),
``exponential`` (``c0 = 0``: ``s = exp(-alpha tau)``, ``nu = nu0 exp(y0' tau)``). Evaluating
``C`` and ``S`` by their power series for small ``|q| tau^2`` and ``1 -+ alpha/sqrt(q)`` through
``-c0 nu0 / 2`` removes every division by ``c0``, ``q`` or ``c1``: no precision is lost near the
switches ``c0 -> 0`` or ``c1 -> 0``, and no special case is needed for them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from core.arrays import FloatArray
from core.types import Branch

__all__ = [
    "LiouvilleLaw",
    "liouville_s_S",
    "liouville_nu_theta",
    "liouville_nu_theta_scalar",
    "liouville_singularity",
    "liouville_branch",
    "liouville_nu_theta_into",
]


_SERIES_LIMIT = 0.1  # |q tau^2| below which C and S are summed as series
# Taylor coefficients in x = q tau^2: C = sum x^n / (2n)!, S / tau = sum x^n / (2n+1)!;
# eight terms leave a remainder below 0.1^8 / 16! ~ 5e-22 relative.
_C_COEF = tuple(1.0 / math.factorial(2 * n) for n in range(8))[::-1]
_S_COEF = tuple(1.0 / math.factorial(2 * n + 1) for n in range(8))[::-1]


_SERIES_TERM_LIMITS = tuple((1e-17 * math.factorial(2 * n)) ** (1.0 / n) for n in range(1, 8))
"""``|x|`` below which ``n`` terms leave a remainder ``x^n / (2n)!`` below 1e-17."""


def _series_terms(x_max: float) -> int:
    """Fewest terms whose remainder ``x^n / (2n)!`` is below 1e-17 (at most all eight)."""
    for n in range(1, 8):
        if x_max**n / math.factorial(2 * n) < 1e-17:
            return n
    return 8


def _closed_form_scalar(
    nu0: float, alpha: float, c0: float, q: float, tau: FloatArray
) -> tuple[FloatArray, FloatArray]:
    k = math.sqrt(abs(q))
    kt = k * tau
    if q > 0.0:
        one_minus, one_plus = _one_minus_plus(nu0, alpha, c0, np.asarray(k))
        s = 0.5 * (np.exp(-kt) * one_plus + np.exp(kt) * one_minus)
        return s, np.sinh(kt) / k
    big_s = np.sin(kt) / k
    return np.cos(kt) - alpha * big_s, big_s


def _pick(v: FloatArray | float, mask: NDArray[np.bool_]) -> FloatArray | float:
    return v[mask] if np.ndim(v) else v  # type: ignore[index]


def liouville_s_S(
    nu0: FloatArray | float, alpha: FloatArray | float, c0: FloatArray | float, tau: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``s(tau)`` and ``S(tau)`` elementwise (parameters scalar or shaped like ``tau``)."""
    tau = np.asarray(tau, dtype=float)
    q = alpha * alpha - 0.5 * c0 * nu0
    x = q * tau * tau
    scalar = np.ndim(q) == 0
    x_max = float(np.max(np.abs(x))) if x.size else 0.0
    if x_max < _SERIES_LIMIT:  # the physical regime: one short Horner pass, no masking
        terms = _series_terms(x_max)
        c_sum: FloatArray | float = _C_COEF[-terms]
        s_sum: FloatArray | float = _S_COEF[-terms]
        for cc, sc in zip(_C_COEF[1 - terms :], _S_COEF[1 - terms :], strict=True):
            c_sum = c_sum * x + cc
            s_sum = s_sum * x + sc
        big_s = tau * s_sum
        return np.asarray(c_sum - alpha * big_s), np.asarray(big_s)
    if scalar and q != 0.0:
        # One branch for the whole grid; cosh/sinh(k tau)/k and cos/sin keep full relative
        # precision for any q != 0 (q == 0 exactly always takes the series above).
        return _closed_form_scalar(float(nu0), float(alpha), float(c0), float(q), tau)
    if np.ndim(x) == 0:
        x = np.full(tau.shape, x)
    small = np.abs(x) < _SERIES_LIMIT
    s = np.empty(x.shape)
    big_s = np.empty(x.shape)
    if np.any(small):
        part_c, part_s = liouville_s_S(
            _pick(nu0, small), _pick(alpha, small), _pick(c0, small), tau[small]
        )
        s[small], big_s[small] = part_c, part_s
    hyp = (~small) & (x > 0)
    if np.any(hyp):
        qh = _pick(q, hyp)
        k = np.sqrt(qh)
        a = _pick(alpha, hyp)
        kt = k * tau[hyp]
        one_minus, one_plus = _one_minus_plus(_pick(nu0, hyp), a, _pick(c0, hyp), k)
        s[hyp] = 0.5 * (np.exp(-kt) * one_plus + np.exp(kt) * one_minus)
        big_s[hyp] = np.sinh(kt) / k
    trig = (~small) & (x < 0)
    if np.any(trig):
        k = np.sqrt(-_pick(q, trig))
        kt = k * tau[trig]
        big_s[trig] = np.sin(kt) / k
        s[trig] = np.cos(kt) - _pick(alpha, trig) * big_s[trig]
    return s, big_s


def liouville_nu_theta(
    nu0: FloatArray | float, alpha: FloatArray | float, c0: FloatArray | float, tau: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``nu(tau)`` (rad/s) and ``theta(tau) = integral_0^tau nu`` (rad), elementwise.

    Where ``q tau^2`` is large and positive, ``s`` itself may overflow although ``nu`` and
    ``theta`` do not (the ``ch`` branch decays for ever): there, with ``E = exp(-k tau)``,
    ``nu = 4 nu0 E^2 / (E^2 A+ + A-)^2`` and ``theta = nu0 (1 - E^2) / (k (E^2 A+ + A-))``,
    ``A-+ = 1 -+ alpha / k``.
    """
    tau = np.asarray(tau, dtype=float)
    q = alpha * alpha - 0.5 * c0 * nu0
    hyp = q * tau * tau >= _SERIES_LIMIT
    if not np.any(hyp):
        s, big_s = liouville_s_S(nu0, alpha, c0, tau)
        return nu0 / (s * s), nu0 * big_s / s
    nu = np.empty(tau.shape)
    theta = np.empty(tau.shape)
    rest = ~hyp
    if np.any(rest):
        n0 = _pick(nu0, rest)
        s, big_s = liouville_s_S(n0, _pick(alpha, rest), _pick(c0, rest), tau[rest])
        nu[rest], theta[rest] = n0 / (s * s), n0 * big_s / s
    n0, a, qh = _pick(nu0, hyp), _pick(alpha, hyp), _pick(q, hyp)
    k = np.sqrt(qh)
    one_minus, one_plus = _one_minus_plus(n0, a, _pick(c0, hyp), k)
    e2 = np.exp(-2.0 * k * tau[hyp])
    den = e2 * one_plus + one_minus
    nu[hyp] = 4.0 * n0 * e2 / (den * den)
    theta[hyp] = -n0 * np.expm1(-2.0 * k * tau[hyp]) / (k * den)
    return nu, theta


def _one_minus_plus(
    nu0: FloatArray | float, alpha: FloatArray | float, c0: FloatArray | float, k: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``1 - alpha/k`` and ``1 + alpha/k``, the small one through ``q - alpha^2 = -c0 nu0/2``."""
    d = -0.5 * c0 * nu0
    small = d / (k * (k + np.abs(alpha)))
    one_minus = np.where(np.asarray(alpha) >= 0, small, 1.0 - alpha / k)
    one_plus = np.where(np.asarray(alpha) < 0, small, 1.0 + alpha / k)
    return one_minus, one_plus


def liouville_singularity(nu0: float, alpha: float, c0: float) -> float:
    """First ``tau > 0`` where ``s = 0`` (``nu`` blows up), ``inf`` if none."""
    q = alpha * alpha - 0.5 * c0 * nu0
    if q > 0.0:
        k = math.sqrt(q)
        if alpha <= k:
            return math.inf
        return math.atanh(k / alpha) / k
    if q < 0.0:
        k = math.sqrt(-q)
        return math.atan2(k, alpha) / k
    return 1.0 / alpha if alpha > 0.0 else math.inf


def liouville_nu_theta_scalar(
    nu0: float, alpha: float, c0: float, tau: float
) -> tuple[float, float]:
    """:func:`liouville_nu_theta` for one ``tau``, in plain floats (no numpy call overhead).

    The same formulas: the series of ``C`` and ``S`` in ``x = q tau^2`` for ``|x| < 0.1``, the
    overflow-free ``E = exp(-k tau)`` form for ``x >= 0.1``, ``cos``/``sin`` for ``x <= -0.1``.
    Returns NaN-free values wherever the array version does (past a blow-up: ``inf``/NaN as
    there).
    """
    q = alpha * alpha - 0.5 * c0 * nu0
    x = q * tau * tau
    ax = abs(x)
    if ax < _SERIES_LIMIT:
        # As few terms as the array version takes (remainder below 1e-17).
        terms = 8
        for n, limit in enumerate(_SERIES_TERM_LIMITS, start=1):
            if ax < limit:
                terms = n
                break
        c_sum = _C_COEF[-terms]
        s_sum = _S_COEF[-terms]
        for i in range(1 - terms, 0):
            c_sum = c_sum * x + _C_COEF[i]
            s_sum = s_sum * x + _S_COEF[i]
        big_s = tau * s_sum
        s = c_sum - alpha * big_s
        if s == 0.0:
            return math.inf, math.inf
        return nu0 / (s * s), nu0 * big_s / s
    if x > 0.0:
        k = math.sqrt(q)
        d = -0.5 * c0 * nu0
        small = d / (k * (k + abs(alpha)))
        one_minus = small if alpha >= 0.0 else 1.0 - alpha / k
        one_plus = small if alpha < 0.0 else 1.0 + alpha / k
        e2 = math.exp(-2.0 * k * tau)
        den = e2 * one_plus + one_minus
        if den == 0.0:
            return math.inf, math.inf
        return 4.0 * nu0 * e2 / (den * den), -nu0 * math.expm1(-2.0 * k * tau) / (k * den)
    k = math.sqrt(-q)
    kt = k * tau
    big_s = math.sin(kt) / k
    s = math.cos(kt) - alpha * big_s
    if s == 0.0:
        return math.inf, math.inf
    return nu0 / (s * s), nu0 * big_s / s


def liouville_branch(
    t0: float, nu0: float, alpha: float, c0: float
) -> tuple[Branch, float | None, float | None]:
    """The paper's branch name and constants ``c1``, ``c2`` (``None`` where undefined).

    ch: ``tanh(u0) = alpha / k``; sh: ``coth(u0) = alpha / k``; both are
    ``u0 = log|(1 + alpha/k) / (1 - alpha/k)| / 2``, with the small factor taken exactly
    through ``q - alpha^2 = -c0 nu0 / 2``. sin: ``cot(phi0) = alpha / k``, ``phi0`` in
    ``(0, pi)``. Plain floats: it runs once per interval in the analytic loop.
    """
    if nu0 == 0.0:
        return "zero", None, None
    if c0 == 0.0:
        return "exponential", None, None
    q = alpha * alpha - 0.5 * c0 * nu0
    c1 = 2.0 * q / abs(c0)
    if q == 0.0:
        return "rational", 0.0, (t0 + 1.0 / alpha) if alpha != 0.0 else None
    k = math.sqrt(abs(q))
    if q > 0.0:
        d = -0.5 * c0 * nu0
        small = d / (k * (k + abs(alpha)))
        one_minus = small if alpha >= 0.0 else 1.0 - alpha / k
        one_plus = small if alpha < 0.0 else 1.0 + alpha / k
        ratio = abs(one_plus / one_minus) if one_minus != 0.0 else math.inf
        c2 = t0 + 0.5 * math.log(ratio) / k if 0.0 < ratio < math.inf else None
        return ("ch" if c0 < 0.0 else "sh"), c1, c2
    return "sin", c1, t0 + math.atan2(k, alpha) / k


def liouville_nu_theta_into(
    nu0: FloatArray | float,
    alpha: FloatArray | float,
    c0: FloatArray | float,
    tau: FloatArray,
    nu_out: FloatArray,
    theta_out: FloatArray,
) -> None:
    """:func:`liouville_nu_theta` written into ``nu_out`` and ``theta_out`` (shaped like ``tau``).

    In the physical regime (``|q tau^2| < 0.1`` everywhere) the result is computed in place
    with one or two temporaries the size of ``tau``: with scalar parameters by
    ``C = cos(k tau)`` (``cosh``), ``S = sin(k tau) / k`` (``sinh``), which are as accurate as
    the series there (no cancellation, no overflow) and take a few calls; with per-point
    parameters by the series. Elsewhere it falls back to the general function.
    """
    if np.ndim(nu0) == 0 and np.ndim(alpha) == 0 and np.ndim(c0) == 0:
        n0, a, c = float(nu0), float(alpha), float(c0)
        qs = a * a - 0.5 * c * n0
        t_max = max(abs(float(tau[0])), abs(float(tau[-1]))) if tau.size else 0.0
        if not abs(qs) * t_max * t_max < _SERIES_LIMIT:  # tau is sorted: its ends bound it
            nu_out[...], theta_out[...] = liouville_nu_theta(n0, a, c, tau)
            return
        if qs == 0.0:
            big_c = np.ones(tau.shape)
            big_s = theta_out
            big_s[...] = tau
            ratio = a
            k = 1.0
        else:
            k = math.sqrt(abs(qs))
            kt = np.multiply(tau, k, out=nu_out)
            big_c = np.cos(kt) if qs < 0.0 else np.cosh(kt)
            big_s = np.sin(kt, out=theta_out) if qs < 0.0 else np.sinh(kt, out=theta_out)
            ratio = a / k  # big_s is S k
        tmp = np.multiply(big_s, ratio)
        big_c -= tmp  # s = C - alpha S
        np.multiply(big_c, big_c, out=tmp)
        np.divide(n0, tmp, out=nu_out)  # nu = nu0 / s^2
        big_s *= n0 / k
        big_s /= big_c  # theta = nu0 S / s
        return
    q = alpha * alpha - 0.5 * c0 * nu0
    x = q * tau * tau
    x_max = float(np.max(np.abs(x))) if x.size else 0.0
    if not x_max < _SERIES_LIMIT:
        nu_out[...], theta_out[...] = liouville_nu_theta(nu0, alpha, c0, tau)
        return
    terms = _series_terms(x_max)
    c_sum = np.full(tau.shape, _C_COEF[-terms])
    s_sum = theta_out
    s_sum.fill(_S_COEF[-terms])
    for cc, sc in zip(_C_COEF[1 - terms :], _S_COEF[1 - terms :], strict=True):
        c_sum *= x
        c_sum += cc
        s_sum *= x
        s_sum += sc
    s_sum *= tau  # S
    np.multiply(alpha, s_sum, out=x)
    c_sum -= x  # s = C - alpha S
    np.multiply(c_sum, c_sum, out=x)
    np.divide(nu0, x, out=nu_out)  # nu = nu0 / s^2
    s_sum *= nu0
    s_sum /= c_sum  # theta = nu0 S / s


@dataclass(frozen=True, slots=True)
class LiouvilleLaw:
    """Eq. (8) through ``nu(0) = nu0``: a :class:`core.methods.analytic.rate_law.RateLaw`."""

    nu0: float
    half_log_slope: float  # alpha = y0' / 2 = nu0' / (2 nu0) of the formulas above, 1/s
    c0: float

    def nu_theta(self, tau: FloatArray) -> tuple[FloatArray, FloatArray]:
        return liouville_nu_theta(self.nu0, self.half_log_slope, self.c0, tau)

    def nu_theta_at(self, tau: float) -> tuple[float, float]:
        """:meth:`nu_theta` at one offset, in plain floats."""
        return liouville_nu_theta_scalar(self.nu0, self.half_log_slope, self.c0, tau)

    @property
    def tau_singular(self) -> float:
        return liouville_singularity(self.nu0, self.half_log_slope, self.c0)
