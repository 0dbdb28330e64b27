"""Classification of an orbit of eq. (7): which kernel, which turning points, parameter ``m``,
phase and time to the next blow-up or zero (dimensionless ``x = nu / nu0``, ``s = omega_s tau``)."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

from scipy.special import elliprf

from core.methods.analytic.elliptic.jacobi import complete_k
from core.methods.analytic.elliptic.kernels import Kind, complete_i0
from core.methods.analytic.elliptic.roots import (
    ZERO_ROOT,
    Root,
    quadratic_roots,
    root_cmp,
    root_diff,
)

Singularity = Literal["blow-up", "zero", "none"]


_R_ZERO = 1e-250  # |r nu0| / omega_s^2 treated as 0: the cubic term would matter only past 1e250

_TAYLOR_TERMS = 30
_TAYLOR_FRACTION = 0.125  # theta from the Taylor series where omega_s |tau| < this * radius


@dataclass(frozen=True)
class Orbit:
    """``x(s) = base + scale G(psi0 + omega s)`` (or an elementary law), ``x(0) = 1``."""

    kind: Kind
    r_scaled: float  # R = r nu0 / omega_s^2
    h_scaled: float  # H = h / omega_s^2
    p_scaled: float  # P = p / (nu0 omega_s^2)
    slope_scaled: float  # k = x'(0) = y0' / omega_s
    base: float = 0.0
    scale: float = 0.0
    m: float = math.nan
    m1: float = math.nan
    k: float = math.nan  # K(m)
    omega: float = math.nan
    q0: int = 0  # initial phase psi0 = q0 K + f0, |f0| <= K/2 (q0 = 0 when K = inf)
    f0: float = 0.0
    i0_half: float = 0.0  # integral_0^K G
    s_forward: float = math.inf  # first singular s > 0
    s_backward: float = -math.inf  # last singular s < 0
    singularity: Singularity = "none"
    taylor: tuple[float, ...] = ()
    s_taylor: float = 0.0


def _taylor(
    r_scaled: float, h_scaled: float, p_scaled: float, slope_scaled: float
) -> tuple[tuple[float, ...], float]:
    """Taylor coefficients of ``x(s)`` from ``x'' = 3R x^2 + 2H x + P`` and the safe radius."""
    c = [1.0, slope_scaled]
    for n in range(_TAYLOR_TERMS - 2):
        conv = sum(c[i] * c[n - i] for i in range(n + 1))
        c.append(
            (3.0 * r_scaled * conv + 2.0 * h_scaled * c[n] + (p_scaled if n == 0 else 0.0))
            / ((n + 2) * (n + 1))
        )
    # root test |c_n|^(-1/n) (biased high by a small common factor of the c_n) and ratio test
    # |c_n / c_(n+2)|^(1/2) (free of it; every other term, as parity may zero half of them)
    tail = range(_TAYLOR_TERMS // 2, _TAYLOR_TERMS - 2)
    growth = max((abs(c[n]) ** (1.0 / n) for n in tail if c[n] != 0.0), default=0.0)
    ratios = [abs(c[n] / c[n + 2]) ** 0.5 for n in tail if c[n] != 0.0 and c[n + 2] != 0.0]
    radius = min(math.inf if growth == 0.0 else 1.0 / growth, min(ratios, default=math.inf))
    return tuple(c), _TAYLOR_FRACTION * min(radius, 1e300)


def _event_distance(parity: int, q0: int, f0: float, k: float, forward: bool) -> float:
    """Phase distance from ``q0 K + f0`` to the nearest ``q K`` with ``q = parity (mod 2)``."""
    if math.isinf(k):
        if parity == 1:
            return math.inf
        d = -f0 if forward else f0
        return d if d > 0.0 else math.inf
    g = f0 if forward else -f0
    if (q0 - parity) % 2 == 0:
        return -g if g < 0.0 else 2.0 * k - g
    return k - g


def _jacobi_orbit(
    kind: Kind,
    base_root: Root,
    scale: float,
    m: float,
    m1: float,
    omega2: float,
    init: tuple[float, float, float],
    rising: bool,
    pars: tuple[float, float, float, float],
) -> Orbit:
    """Assemble an orbit from its kernel, ``init = (sn^2, cn^2, dn^2)`` at the initial phase
    (each from root differences, so exact) and the direction of motion."""
    k = complete_k(m, m1)
    big_s, big_c, big_d = init
    from_0 = math.sqrt(big_s) * float(elliprf(big_c, big_d, 1.0))  # F(phi0)
    from_k = math.inf
    if m1 > 0.0:  # K - F(phi0) directly: sn^2 of the complement is cn^2 / dn^2
        from_k = math.sqrt(big_c) * float(elliprf(m1 * big_s, m1, big_d))
    increasing = kind in ("bounded-sn2", "unbounded-sinh2")  # G rises from anchor 0 to K
    sign = 1 if rising == increasing else -1
    if from_0 <= from_k:
        q0, f0 = 0, sign * from_0
    else:
        q0, f0 = sign, -sign * from_k
    omega = math.sqrt(omega2)
    # (anchor parity, event): the pole of the pole kernels at anchor 0; a zero of nu at the
    # bottom when the bottom is 0 (a simple root: at K = inf it is never reached)
    events: list[tuple[int, Singularity]] = []
    if kind in ("unbounded-cs2", "unbounded-cs2nd2"):
        events.append((0, "blow-up"))
    if base_root.x == 0.0:
        events.append((0 if increasing else 1, "zero"))
    fwd, bwd = math.inf, math.inf
    what: Singularity = "none"
    for parity, name in events:
        dist = _event_distance(parity, q0, f0, k, True)
        if dist < fwd:
            fwd, what = dist, name
        bwd = min(bwd, _event_distance(parity, q0, f0, k, False))
    r_scaled, h_scaled, p_scaled, slope_scaled = pars
    coef, s_t = _taylor(r_scaled, h_scaled, p_scaled, slope_scaled)
    return Orbit(
        kind=kind,
        r_scaled=r_scaled,
        h_scaled=h_scaled,
        p_scaled=p_scaled,
        slope_scaled=slope_scaled,
        base=base_root.x,
        scale=scale,
        m=m,
        m1=m1,
        k=k,
        omega=omega,
        q0=q0,
        f0=f0,
        i0_half=complete_i0(kind, m, m1),
        s_forward=fwd / omega,
        s_backward=-bwd / omega,
        singularity=what,
        taylor=coef,
        s_taylor=s_t,
    )


def _elementary(kind: Kind, pars: tuple[float, float, float, float]) -> Orbit:
    r_scaled, h_scaled, p_scaled, slope_scaled = pars
    fwd, bwd = math.inf, -math.inf
    what: Singularity = "none"
    if kind in ("parabolic", "rational") and slope_scaled != 0.0:
        # with k = slope_scaled: parabolic x = (1 + k s / 2)^2 vanishes, rational
        # x = (1 - k s / 2)^-2 blows up
        at = (-2.0 if kind == "parabolic" else 2.0) / slope_scaled
        if at > 0.0:
            fwd, what = at, ("zero" if kind == "parabolic" else "blow-up")
        else:
            bwd = at
    return Orbit(
        kind,
        r_scaled,
        h_scaled,
        p_scaled,
        slope_scaled,
        s_forward=fwd,
        s_backward=bwd,
        singularity=what,
    )


def build_orbit(r_scaled: float, p_scaled: float, slope_scaled: float) -> Orbit:
    """Classify the motion of ``x'^2 = 2R x^3 + 2H x^2 + 2P x`` through ``x = 1``, ``x' = k``.

    ``R, P, k`` are ``r_scaled, p_scaled, slope_scaled`` (see :class:`Orbit`).
    """
    c0 = 0.5 * slope_scaled * slope_scaled  # Q(1) exactly: Q(x) = R x^2 + H x + P, f = 2 x Q
    h_scaled = c0 - r_scaled - p_scaled
    b = r_scaled + c0 - p_scaled  # Q'(1)
    pars = (r_scaled, h_scaled, p_scaled, slope_scaled)
    rising = slope_scaled > 0.0 or (slope_scaled == 0.0 and b > 0.0)
    if c0 == 0.0 and b == 0.0:
        return _elementary("constant", pars)
    if abs(r_scaled) < _R_ZERO:
        r_scaled = 0.0
        pars = (0.0, h_scaled, p_scaled, slope_scaled)
        if h_scaled == 0.0:
            return _elementary("parabolic", pars)
        xr = -p_scaled / h_scaled
        root = Root.at_xi(-c0 / b) if abs(-c0 / b) < abs(xr) else Root.at_x(xr)
        if h_scaled < 0.0:  # oscillation between 0 and -P/H >= 1
            return _bounded_sn2(ZERO_ROOT, root, None, 0.0, -0.5 * h_scaled, rising, pars)
        if p_scaled == 0.0:
            return _elementary("exponential", pars)
        lo, hi = sorted([ZERO_ROOT, root], key=functools.cmp_to_key(root_cmp))
        scale = root_diff(hi, lo)
        t2 = -hi.xi / scale  # sinh^2(x0); tanh^2 = t2 / (1 + t2), sech^2 = 1 / (1 + t2)
        init = (t2 / (1.0 + t2), 1.0 / (1.0 + t2), 1.0 / (1.0 + t2))
        omega2 = 0.5 * h_scaled
        return _jacobi_orbit("unbounded-sinh2", hi, scale, 1.0, 0.0, omega2, init, rising, pars)
    d_x = h_scaled * h_scaled - 4.0 * r_scaled * p_scaled
    d_xi = b * b - 4.0 * r_scaled * c0
    err_x = h_scaled * h_scaled + 4.0 * abs(r_scaled * p_scaled)
    err_xi = b * b + 4.0 * abs(r_scaled * c0)
    disc = d_x if err_x <= err_xi else d_xi
    if r_scaled < 0.0:
        disc = max(disc, 0.0)  # exactly: d_xi >= 0 when R < 0 <= c0
    if disc < 0.0:
        return _complex_pair(r_scaled, h_scaled, p_scaled, disc, rising, pars)
    roots = sorted(
        [ZERO_ROOT, *quadratic_roots(r_scaled, h_scaled, p_scaled, b, c0, disc)],
        key=functools.cmp_to_key(root_cmp),
    )
    below = [u for u in roots if u.xi < 0.0 or (u.xi == 0.0 and b > 0.0)]
    above = [u for u in roots if u.xi > 0.0 or (u.xi == 0.0 and b < 0.0)]
    a = below[-1]
    if above:
        top = above[0]
        rest = [u for u in roots if u is not a and u is not top]
        if r_scaled > 0.0:
            return _bounded_sn2(a, top, rest[0], r_scaled, 0.0, rising, pars)
        e_out = rest[0]
        scale = root_diff(top, a)
        span = root_diff(top, e_out)
        m, m1 = scale / span, root_diff(a, e_out) / span
        c2 = -a.xi / scale  # cn^2(x0) = (1 - a) / (b - a)
        init = (top.xi / scale, c2, m1 + m * c2)
        omega2 = -0.5 * r_scaled * span
        return _jacobi_orbit("bounded-cn2", a, scale, m, m1, omega2, init, rising, pars)
    if r_scaled <= 0.0:  # pragma: no cover - f(1) >= 0 forbids it
        raise AssertionError("unbounded motion with r <= 0")
    e2, e3 = below[-2], below[-3]
    scale = root_diff(a, e3)
    if scale == 0.0:  # triple root at 0: x = (1 - slope_scaled s / 2)^-2
        return _elementary("rational", pars)
    m, m1 = root_diff(e2, e3) / scale, root_diff(a, e2) / scale
    y = -a.xi / scale  # cs^2(x0)
    init = (1.0 / (1.0 + y), y / (1.0 + y), (y + m1) / (1.0 + y))
    return _jacobi_orbit(
        "unbounded-cs2", a, scale, m, m1, 0.5 * r_scaled * scale, init, rising, pars
    )


def _bounded_sn2(
    a: Root,
    top: Root,
    e_out: Root | None,
    r_scaled: float,
    omega2_r0: float,
    rising: bool,
    pars: tuple[float, float, float, float],
) -> Orbit:
    """``x = a + (b - a) sn^2``; ``e_out = None`` for ``r = 0`` (``m = 0``)."""
    scale = root_diff(top, a)
    if e_out is None:
        m, m1, omega2 = 0.0, 1.0, omega2_r0
    else:
        span = root_diff(e_out, a)
        m, m1, omega2 = scale / span, root_diff(e_out, top) / span, 0.5 * r_scaled * span
    c2 = top.xi / scale  # sn^2(x0) = (1 - a) / (b - a)
    init = (-a.xi / scale, c2, m1 + m * c2)
    return _jacobi_orbit("bounded-sn2", a, scale, m, m1, omega2, init, rising, pars)


def _complex_pair(
    r_scaled: float,
    h_scaled: float,
    p_scaled: float,
    disc: float,
    rising: bool,
    pars: tuple[float, float, float, float],
) -> Orbit:
    """``x = A cs^2 nd^2`` about the pole; ``0`` the only real root, ``A = sqrt(P / R)``."""
    g = 2.0 * math.sqrt(r_scaled * p_scaled)
    if h_scaled > 0.0:
        m = -disc / ((g + h_scaled) * 2.0 * g)
        m1 = (g + h_scaled) / (2.0 * g)
    else:
        m1 = -disc / ((g - h_scaled) * 2.0 * g)
        m = (g - h_scaled) / (2.0 * g)
    amp = math.sqrt(p_scaled / r_scaled)
    y = 1.0 / amp  # cs^2 nd^2 (x0)
    root = math.sqrt((1.0 - y) ** 2 + 4.0 * m1 * y)
    s2 = 2.0 / ((1.0 + y) + root)
    if y <= 1.0:
        c2 = 4.0 * m1 * y / ((root + 1.0 - y) * ((1.0 + y) + root))
    else:
        c2 = (y - 1.0 + root) / ((1.0 + y) + root)
    init = (s2, c2, m1 + m * c2)
    return _jacobi_orbit("unbounded-cs2nd2", ZERO_ROOT, amp, m, m1, 0.25 * g, init, rising, pars)
