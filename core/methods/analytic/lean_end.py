"""Lean end finding: a Taylor model of the miss predicts where an interval ends, confirmed and
refined by a few true checks (see :mod:`.propagation`)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from core.arrays import FloatArray
from core.methods.analytic.checks import _Budget
from core.methods.analytic.local_law import Vec, _axpy, _dot

_END_SLACK = 0.03  # lean mode: an interval ends at a passing check with miss >= (1 - this) tol
_MAX_PROBES = 24  # lean mode: checks per interval before it ends at its last passing one
_GROWTH = 8.0  # lean mode: a probe reaches at most this factor past the last passing one


def _miss_model(jet: list[Vec], c: Vec) -> list[float]:
    """The Taylor model of the miss as a polynomial: ``(nu0 miss)^2 = sum_n g[n] tau^n``.

    ``omega_true - (omega_true . c) c ~ sum_k perp_k tau^k`` with ``perp_k`` the part of
    ``omega_k`` (the jet) across the axis; ``g`` is its squared norm (Gram sums
    ``perp_i . perp_j`` collected by ``i + j``), ``g[0] = g[1] = 0``.
    """
    if len(jet) == 3:  # the default order, written out
        (ax, ay, az), (bx, by, bz) = jet[1], jet[2]
        da = c[0] * ax + c[1] * ay + c[2] * az
        db = c[0] * bx + c[1] * by + c[2] * bz
        ax, ay, az = ax - da * c[0], ay - da * c[1], az - da * c[2]
        bx, by, bz = bx - db * c[0], by - db * c[1], bz - db * c[2]
        ab = ax * bx + ay * by + az * bz
        return [0.0, 0.0, ax * ax + ay * ay + az * az, 2.0 * ab, bx * bx + by * by + bz * bz]
    perp = [_axpy(-_dot(c, w), c, w) for w in jet[1:]]
    g = [0.0] * (2 * len(perp) + 1)
    for i, a in enumerate(perp, start=1):
        for j, b in enumerate(perp, start=1):
            g[i + j] += _dot(a, b)
    return g


def _predict_end(g: list[float], nu0: float, tolerance: float) -> tuple[float, float]:
    """Root of the Taylor model of the miss at the tolerance, and the model's exponent there
    (``d log miss / d log tau``; ``inf`` if the model never reaches the tolerance)."""
    target = (tolerance * nu0) ** 2
    tau = math.inf
    for n, gn in enumerate(g):
        if gn > 0.0:
            tau = (target / gn) ** (1.0 / n)
            break
    if not math.isfinite(tau):
        return math.inf, 1.0
    expo = 1.0
    quartic = len(g) == 5
    for _ in range(6):  # Newton steps on log(miss^2) against log tau
        if quartic:  # the order-2 model, written out
            t2 = tau * tau
            a2, a3, a4 = g[2] * t2, g[3] * t2 * tau, g[4] * t2 * t2
            value = a2 + a3 + a4
            slope = 2.0 * a2 + 3.0 * a3 + 4.0 * a4
        else:
            value = slope = 0.0
            power = 1.0
            for n, gn in enumerate(g):
                value += gn * power
                slope += n * gn * power
                power *= tau
        if not (value > 0.0 and slope > 0.0 and math.isfinite(value)):
            break
        expo = 0.5 * slope / value  # of miss, not miss^2
        if expo < 0.25:
            break
        step = max(-2.0, min(2.0, 0.5 * math.log(target / value) / expo))
        tau *= math.exp(step)
        if abs(step) < 1e-3:
            break
    return tau, max(0.5, min(4.0, expo))


def _next_probe(
    lo: float,
    m_lo: float,
    hi: float,
    m_hi: float,
    expo: float,
    target: float,
    scale: float,
    span: float,
    min_len: float,
) -> float | None:
    """The next probe of :func:`_lean_end`, or ``None`` once the end is located.

    Bracketed (a failed check at ``hi``): log-log interpolation between the last passing and
    the first failing check, kept 5 % inside the bracket. Not yet: extrapolation from the last
    passing check with the observed exponent, at most ``_GROWTH`` times as far (or to the
    model's prediction ``scale``) and never past ``span``.
    """
    if hi < math.inf:
        if lo == 0.0 and hi <= min_len:
            return None
        if hi - lo <= 1e-3 * hi or math.nextafter(lo, math.inf) >= hi:
            return None
        if lo > 0.0 and m_lo > 0.0 and math.isfinite(m_hi) and m_hi > m_lo:
            frac = math.log(target / m_lo) / math.log(m_hi / m_lo)
            nxt = lo * float((hi / lo) ** frac)
        elif math.isfinite(m_hi) and m_hi > 0.0:
            nxt = hi * float((target / m_hi) ** (1.0 / expo))
        else:
            nxt = 0.5 * (lo + hi)
        width = hi - lo
        return min(max(nxt, lo + 0.05 * width), hi - 0.05 * width)
    nxt = lo * float((target / m_lo) ** (1.0 / expo)) if m_lo > 0.0 else _GROWTH * lo
    nxt = min(nxt, max(_GROWTH * lo, scale), span)
    return max(nxt, min(1.01 * lo, span))


def _lean_end(
    check: Callable[[float], float],
    t_k: float,
    t_cap: float,
    kinks: FloatArray,
    guess: tuple[float, float],
    tolerance: float,
    budget: _Budget,
    min_len: float,
    gap: float,
) -> float | None:
    """End of the interval by confirmed prediction; ``None`` if it reaches ``t_cap``.

    ``guess`` is the Taylor model's end and exponent (:func:`_predict_end`). Returns a time
    whose check passed (or ``t_k`` if none did), below every failed check: probes and every
    kink on the way are checked in order of the search, the end is the last passing one.
    """
    span = t_cap - t_k
    if kinks.size:
        ki = int(np.searchsorted(kinks, t_k, side="right"))
        k_end = int(np.searchsorted(kinks, t_cap, side="left"))
    else:
        ki = k_end = 0
    lo, m_lo = 0.0, 0.0  # the last passing check (tau, miss)
    hi, m_hi = math.inf, math.inf  # the first failing one
    tau_p, expo = guess
    target = (1.0 - 0.5 * _END_SLACK) * tolerance
    accept = (1.0 - _END_SLACK) * tolerance
    # The first probe aims inside the tolerance by half the slack, so that an accurate model
    # ends the interval with this one check.
    tau_p *= (target / tolerance) ** (1.0 / expo)
    scale = min(tau_p, span) if tau_p > 0.0 else span
    if ki == k_end and not scale > gap:
        # Fast path, the usual case: no kink on the way and the probe within the model's
        # range; one passing check near the tolerance (or at the cap) ends the interval.
        budget.spend(1)
        m = check(t_k + scale)
        if m <= tolerance:
            if scale >= span:
                return None
            if m >= accept:
                return t_k + scale
            lo, m_lo = scale, m
        else:
            hi, m_hi = scale, m
        last: tuple[float, float] | None = (scale, m)
        passes = [0.0, lo] if lo > 0.0 else [0.0]
        tau: float | None = _next_probe(lo, m_lo, hi, m_hi, expo, target, scale, span, min_len)
    else:
        last, passes, tau = None, [0.0], scale
    probes = 1
    while tau is not None and probes < _MAX_PROBES:
        probes += 1
        # Every kink below the probe is checked first (in order): the law's derivatives stop
        # being valid there.
        failed_kink = False
        while ki < k_end and float(kinks[ki]) - t_k < tau:
            tk = float(kinks[ki]) - t_k
            budget.spend(1)
            m = check(t_k + tk)
            if m > tolerance:
                hi, m_hi, failed_kink = tk, m, True
                break
            lo, m_lo = tk, m
            passes.append(tk)
            ki += 1
        if not failed_kink:
            budget.spend(1)
            m = check(t_k + tau)
            if m <= tolerance:
                lo, m_lo = tau, m
                passes.append(tau)
                if tau >= span or m >= accept:
                    break
            else:
                hi, m_hi = tau, m
            if last is not None and 0.0 < m < math.inf and last[1] > 0.0 and last[0] != tau:
                observed = math.log(m / last[1]) / math.log(tau / last[0])
                if math.isfinite(observed):
                    expo = max(0.5, min(4.0, observed))
            last = (tau, m)
        tau = _next_probe(lo, m_lo, hi, m_hi, expo, target, scale, span, min_len)
    end = lo
    # Gap filling: where passing checks are far apart against the pace at which the axis can
    # turn, the Taylor model is out of its range: check in between, end before a failure.
    if gap < math.inf and end > gap:
        passes = sorted(p for p in passes if p <= end)
        for a, b in zip(passes, passes[1:], strict=False):
            if b - a > gap:
                n = math.ceil((b - a) / gap)
                for i in range(1, n):
                    budget.spend(1)
                    if check(t_k + a + (b - a) * i / n) > tolerance:
                        return t_k + a + (b - a) * (i - 1) / n
    if end >= span:
        return None
    return t_k + end
