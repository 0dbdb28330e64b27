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

import numpy as np
from numpy.typing import NDArray

__all__ = ["liouville_s_S", "liouville_nu_theta", "liouville_singularity", "liouville_branch"]

FloatArray = NDArray[np.float64]

_SERIES_LIMIT = 0.5  # |q tau^2| below which C and S are summed as series
_SERIES_TERMS = 14  # remainder < 0.5^14 / 28! ~ 1e-34 relative


def liouville_s_S(
    nu0: FloatArray, alpha: FloatArray, c0: FloatArray, tau: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``s(tau)`` and ``S(tau)`` elementwise (all arguments broadcast together)."""
    nu0, alpha, c0, tau = np.broadcast_arrays(
        *(np.asarray(v, dtype=float) for v in (nu0, alpha, c0, tau))
    )
    q = alpha * alpha - 0.5 * c0 * nu0
    x = q * tau * tau
    s = np.empty(x.shape)
    big_s = np.empty(x.shape)
    small = np.abs(x) < _SERIES_LIMIT
    if np.any(small):
        xs = x[small]
        c_sum = np.zeros(xs.shape)
        s_sum = np.zeros(xs.shape)
        term_c = np.ones(xs.shape)
        term_s = np.ones(xs.shape)
        for n in range(_SERIES_TERMS):
            c_sum += term_c
            s_sum += term_s
            term_c = term_c * xs / ((2 * n + 1) * (2 * n + 2))
            term_s = term_s * xs / ((2 * n + 2) * (2 * n + 3))
        ts = tau[small]
        big_s[small] = ts * s_sum
        s[small] = c_sum - alpha[small] * big_s[small]
    hyp = (~small) & (x > 0)
    if np.any(hyp):
        k = np.sqrt(q[hyp])
        a = alpha[hyp]
        kt = k * tau[hyp]
        # 1 - a/k and 1 + a/k, the small one of the two through q - a^2 = -c0 nu0 / 2.
        d = -0.5 * c0[hyp] * nu0[hyp]
        one_minus = np.where(a >= 0, d / (k * (k + np.abs(a))), 1.0 - a / k)
        one_plus = np.where(a < 0, d / (k * (k + np.abs(a))), 1.0 + a / k)
        s[hyp] = 0.5 * (np.exp(-kt) * one_plus + np.exp(kt) * one_minus)
        big_s[hyp] = np.sinh(kt) / k
    trig = (~small) & (x < 0)
    if np.any(trig):
        k = np.sqrt(-q[trig])
        kt = k * tau[trig]
        big_s[trig] = np.sin(kt) / k
        s[trig] = np.cos(kt) - alpha[trig] * big_s[trig]
    return s, big_s


def liouville_nu_theta(
    nu0: FloatArray, alpha: FloatArray, c0: FloatArray, tau: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """``nu(tau)`` (rad/s) and ``theta(tau) = integral_0^tau nu`` (rad), elementwise."""
    s, big_s = liouville_s_S(nu0, alpha, c0, tau)
    nu0b = np.broadcast_to(np.asarray(nu0, dtype=float), s.shape)
    return nu0b / (s * s), nu0b * big_s / s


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


def liouville_branch(
    t0: float, nu0: float, alpha: float, c0: float
) -> tuple[str, float | None, float | None]:
    """The paper's branch name and constants ``c1``, ``c2`` (``None`` where undefined)."""
    if nu0 == 0.0:
        return "zero", None, None
    if c0 == 0.0:
        return "exponential", None, None
    q = alpha * alpha - 0.5 * c0 * nu0
    c1 = 2.0 * q / abs(c0)
    if q == 0.0:
        return "rational", 0.0, (t0 + 1.0 / alpha) if alpha != 0.0 else None
    k = math.sqrt(abs(q))
    if c0 < 0.0:  # nu = c1 ch^-2(k (t - c2)), tanh(u0) = alpha / k
        return "ch", c1, t0 + math.atanh(alpha / k) / k
    if q > 0.0:  # nu = c1 sh^-2(k (t - c2)), coth(u0) = alpha / k
        return "sh", c1, t0 + math.atanh(k / alpha) / k
    # nu = |c1| sin^-2(k (t - c2)), cot(phi0) = alpha / k, phi0 in (0, pi)
    return "sin", c1, t0 + math.atan2(k, alpha) / k
