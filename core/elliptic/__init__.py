"""Closed-form solution of the paper's eq. (7), ``y'' + p e^-y - r e^y = 0`` (``y = ln nu``).

The first integral is ``nu'^2 = f(nu) = 2 r nu^3 + 2 h nu^2 + 2 p nu`` (``h`` is the energy of
the initial data), so ``nu(tau)`` is an elliptic function of time. The orbit through
``(nu0, nu0')`` stays in one interval of ``f >= 0``: from a turning point ``a >= 0`` below
(``0`` is always a root of ``f``) to a turning point ``b`` above or to infinity (reached in
finite time when ``r > 0``). It is written as ``nu = a + scale * G(psi)``, ``psi = psi0 +
omega tau``, with ``G`` the square of a Jacobi function of parameter ``m``:

===========================  ====================  ============================================
motion                       ``G``, centred at     ``m`` (``e`` the other roots of ``f``)
===========================  ====================  ============================================
bounded, ``r > 0``           ``sn^2``, bottom      ``(b - a) / (e - a)``, third root ``e > b``
bounded, ``r < 0``           ``cn^2``, top         ``(b - a) / (b - e)``, third root ``e < a``
to infinity, real roots      ``cs^2``, pole        ``(e2 - e3) / (a - e3)``, ``e3 <= e2 <= a``
to infinity, complex pair    ``cs^2 nd^2``, pole   ``(1 + Re e / |e|) / 2``, and ``a = 0``
bounded, ``r = 0``           ``sn^2``, bottom      ``0``
to infinity, ``r = 0``       ``sinh^2``, bottom    ``1`` (``sc^2``)
===========================  ====================  ============================================

Each kernel is centred at the end of the motion that cannot be a double root of ``f`` (the
bottom when the third root lies above, the top when it lies below, the pole when the others
lie below), so the limits the paper leaves out are values of ``m``, not singular formulas:
``p -> 0`` is a double root at ``nu = 0`` (``m -> 0`` or ``1``; at ``p = 0`` the Liouville
branches ``sin``, ``sh``, ``ch`` of eq. (8) exactly), ``r -> 0`` sends a root to infinity
(``m -> 0`` or ``1``), a double root of ``f`` is ``m = 1`` (an asymptotic approach). The
remaining exact degeneracies are elementary: equilibrium (``constant``), ``r = 0``, ``p = 0``
(``exponential``, ``nu0 exp(y0' tau)``), ``r = h = 0`` (``parabolic``) and a triple root at 0
(``rational``, ``nu0 / (1 - y0' tau / 2)^2``).

Numerics. The work is done in ``x = nu / nu0`` and ``s = omega_s tau`` with
``omega_s^2 = max(|r| nu0, |p| / nu0, y0'^2)``. The roots of ``f`` are found about ``x = 0`` and
about ``x = 1`` (there from a quadratic whose constant term is exactly ``y0'^2 / 2``) and every
root and root difference is taken from the form in which it is exact: the distance from
``nu0`` to a nearby turning point (the physical case ``r nu0 >> y0'^2``) and the small root
``~ -p / h`` keep full relative precision. The Jacobi functions come from the descending Gauss
transformation run on ``m`` for ``m <= 1/2`` and, for ``m > 1/2``, on ``1 - m`` at imaginary
argument (Jacobi's imaginary transformation, real in ``sinh``/``asinh``), so that ``m`` within
``1e-300`` of 1 costs nothing. The phase is carried as ``q K + f`` (integer ``q``, ``|f| <= K/2``),
the offset from the nearer of the anchors ``0`` and ``K``; the functions are evaluated at ``|f|``
and moved to the anchor ``K`` by the quarter-period shift (``sn, cn, dn (K - y) = cd y,
k' sd y, k' nd y``), and the initial offset is Carlson's ``RF`` of root differences from
whichever anchor is nearer (``K - F(phi) = sqrt(1 - S) RF(m1 S, m1, 1 - m S)``,
``S = sn^2``): a start or a pass close to a turning point keeps its relative precision.

``theta = integral_0^tau nu`` uses antiderivatives of each ``G`` that are sums of non-negative
Carlson ``RD`` terms, e.g. ``integral_0^u sn^2 = sn^3 RD(cn^2, dn^2, 1) / 3`` and
``integral_0^u sc^2 = sn^3 RD(dn^2, 1, cn^2) / 3``, anchored where ``G`` is small (for ``cn^2``
the top or the bottom, whichever integral is smaller), continued over half periods with the
complete integrals, and differenced as ``(integer) * I(K) + (small remainders)``: nothing of
order ``1 / m`` or ``1 / (1 - m)`` cancels. Below an eighth of the radius of convergence of the
Taylor series of ``nu`` at ``tau = 0`` (where two antiderivatives would be differenced at
nearby points) ``theta`` is the integral of that series, 30 terms from eq. (B).

Accuracy (measured against a 60-digit Taylor integration on every configuration and on 1500
random ones): ``nu`` and ``theta`` to a few 1e-14 relative. Two losses are the problem's own:
near a blow-up or a zero at ``tau*`` the relative error grows like ``1e-16 tau* / |tau* - tau|``
(the rounding of the time itself), and an orbit passing near a double root of ``f`` moves by as
much under a one-ulp change of its inputs (``m`` then depends on ``h^2 - 4 r p``, which cancels).
``nu`` and ``theta`` are NaN outside ``(tau_back, tau_singular_s)``, the open interval about 0
free of blow-ups and zeros (negative ``tau`` runs the orbit backwards).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import ellipk, ellipkm1, elliprd, elliprf

from core.arrays import FloatArray
from core.errors import InputError

__all__ = ["EllipticSolution", "identify_coefficients", "solve_elliptic"]

Kind = Literal[
    "bounded-sn2",
    "bounded-cn2",
    "unbounded-cs2",
    "unbounded-cs2nd2",
    "unbounded-sinh2",
    "exponential",
    "parabolic",
    "rational",
    "constant",
]
Singularity = Literal["blow-up", "zero", "none"]

_R_ZERO = 1e-250  # |r nu0| / omega_s^2 treated as 0: the cubic term would matter only past 1e250
_TAYLOR_TERMS = 30
_TAYLOR_FRACTION = 0.125  # theta from the Taylor series where omega_s |tau| < this * radius
_AGM_MAX = 60


# --------------------------------------------------------------------------------------------
# Jacobi elliptic functions with parameter m and complementary parameter m1 = 1 - m
# --------------------------------------------------------------------------------------------


def _complete_k(m: float, m1: float) -> float:
    """``K(m)``, accurate for ``m`` near 1 through ``m1``; ``inf`` at ``m1 = 0``."""
    if m1 == 0.0:
        return math.inf
    return float(ellipk(m)) if m <= 0.5 else float(ellipkm1(m1))


def _gauss_chain(m: float, m1: float) -> tuple[list[float], list[float]]:
    """``a_n`` and ``c_n / a_n`` of the arithmetic-geometric mean of ``1`` and ``sqrt(m1)``."""
    a_list, ratio = [1.0], [math.sqrt(m)]
    a, b, c = 1.0, math.sqrt(m1), math.sqrt(m)
    for _ in range(_AGM_MAX):
        if c <= 1e-17 * a:
            break
        a_next = 0.5 * (a + b)
        c = c * c / (4.0 * a_next)  # = (a - b) / 2 without cancellation
        b = math.sqrt(a * b)
        a = a_next
        a_list.append(a)
        ratio.append(c / a)
    return a_list, ratio


def _jacobi_core(y: FloatArray, m: float, m1: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``sn, cn, dn`` for ``0 <= y <= K/2`` with full relative precision.

    For ``m <= 1/2`` the descending Gauss transformation (A&S 16.4) gives the amplitude
    ``phi <= am(K/2) < 1.2``. For ``m > 1/2`` the same recursion runs on ``m1`` at the imaginary
    argument ``i y`` (Jacobi's imaginary transformation, ``cn(y|m) = 1 / cn(i y|m1)``); with
    ``am(i y|m1) = i psi`` it is real, ``psi_{n-1} = (psi_n + asinh(c_n / a_n sinh psi_n)) / 2``,
    and ``sn = tanh psi``, ``cn = sech psi``, ``dn^2 = cn^2 + m1 sn^2``: no ``cos`` of an angle
    near ``pi/2``, and ``m1 -> 0`` is the exact limit ``psi = y``.
    """
    if m == 0.0:
        return np.sin(y), np.cos(y), np.ones_like(y)
    if m <= 0.5:
        a_list, ratio = _gauss_chain(m, m1)
        n = len(a_list) - 1
        phi = (2.0**n) * a_list[n] * y
        for j in range(n, 0, -1):
            phi = 0.5 * (phi + np.arcsin(ratio[j] * np.sin(phi)))
        sn, cn = np.sin(phi), np.cos(phi)
        return sn, cn, np.sqrt(m1 + m * cn * cn)
    a_list, ratio = _gauss_chain(m1, m)
    n = len(a_list) - 1
    psi = (2.0**n) * a_list[n] * y
    for j in range(n, 0, -1):
        psi = 0.5 * (psi + np.arcsinh(ratio[j] * np.sinh(psi)))
    sn = np.tanh(psi)
    cn = 1.0 / np.cosh(psi)
    return sn, cn, np.sqrt(cn * cn + m1 * sn * sn)


def _jacobi_at(y: FloatArray, m: float, m1: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``sn, cn, dn`` at an offset ``0 <= y <= K/2`` from an anchor (any ``y`` when ``m1 = 0``)."""
    if m1 == 0.0:  # tanh, sech without overflow
        e = np.exp(-y)
        e2 = e * e
        sech = 2.0 * e / (1.0 + e2)
        return -np.expm1(-2.0 * y) / (1.0 + e2), sech, sech
    return _jacobi_core(y, m, m1)


# --------------------------------------------------------------------------------------------
# Kernels G(x) >= 0 and antiderivatives I0(x) on [0, K], even and 2K-periodic in psi
# --------------------------------------------------------------------------------------------


def _rd(x: FloatArray, y: FloatArray | float, z: FloatArray | float) -> FloatArray:
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return np.asarray(elliprd(x, y, z), dtype=float)


def _kernel(
    kind: Kind, y: FloatArray, at_k: NDArray[np.bool_], m: float, m1: float, integral: bool
) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    """``G`` and its integral over the offset ``y`` from the nearer anchor of the phase.

    ``psi`` lies at distance ``y <= K/2`` from the anchor ``0`` (``at_k`` false) or ``K``.
    Returned: ``G(psi)``; ``A(y) = integral_0^y G`` from anchor 0 (for the pole kernels
    ``-integral_y^K G``) or ``B(y) = integral_(K-y)^K G`` from anchor ``K``; and, for ``cn2``,
    ``integral_y^K G`` too (meaningful on the anchor-0 side): centred at the top, ``cn2`` may
    spend its time where ``G ~ e^(-2y)`` long before ``y = K/2`` when ``K`` is large. With
    ``s, c, d`` the Jacobi functions at ``y`` and ``sn, cn, dn (K - y) = cd, k' sd, k' nd (y)``,
    every term is non-negative: nothing cancels however small ``G`` is. The integrals (Carlson
    ``RD``, the costly part) are formed only when ``integral`` is set, each where it is used.
    """
    s, c, d = _jacobi_at(y, m, m1)
    s2, c2, d2 = s * s, c * c, d * d
    near_0 = ~at_k
    big = np.zeros_like(y)
    tail = None

    def part(mask: NDArray[np.bool_], term: Callable[..., FloatArray]) -> FloatArray:
        """``term(s, c, d, s2, c2, d2)`` where ``mask`` holds, 0 elsewhere."""
        out = np.zeros_like(y)
        if np.any(mask):
            out[mask] = term(s[mask], c[mask], d[mask], s2[mask], c2[mask], d2[mask])
        return out

    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if kind == "bounded-sn2":
            g = np.where(at_k, c2 / d2, s2)
            if integral:  # anchor 0: integral_0^y sn^2; anchor K: integral_0^y cd^2
                big = part(near_0, lambda s, c, d, s2, c2, d2: s2 * s * _rd(c2, d2, 1.0) / 3.0)
                big += part(at_k, lambda s, c, d, s2, c2, d2: -m1 * s2 * s * _rd(c2, 1.0, d2) / 3.0)
                big += np.where(at_k, y, 0.0)  # cd^2 = 1 - m1 sd^2
        elif kind == "bounded-cn2":
            g = np.where(at_k, m1 * s2 / d2, c2)
            if integral:  # m1 integral_0^y sd^2 (+ sn cd on the top side)
                big = m1 * s2 * s * _rd(c2, 1.0, d2) / 3.0 + np.where(at_k, 0.0, s * c / d)
                # integral_y^K cn^2 = m1 integral_0^(K-y) sd^2 (1 - tanh y = integral_y^inf sech^2)
                if m1 == 0.0:
                    tail = c2 / (1.0 + s)
                else:
                    tail = part(
                        near_0,
                        lambda s, c, d, s2, c2, d2: (
                            m1 * (c / d) ** 3 * _rd(m1 * s2 / d2, 1.0, m1 / d2) / 3.0
                        ),
                    )
        elif kind == "unbounded-sinh2":  # sc^2 at m = 1, K = inf
            g = s2 / c2
            if integral:
                big = s2 * s * _rd(d2, 1.0, c2) / 3.0
        elif kind in ("unbounded-cs2", "unbounded-cs2nd2"):
            cd_weight = 0.0 if kind == "unbounded-cs2" else m  # G = cs^2 + m cd^2 about the pole

            def to_k(
                s: FloatArray,
                c: FloatArray,
                d: FloatArray,
                s2: FloatArray,
                c2: FloatArray,
                d2: FloatArray,
            ) -> FloatArray:
                # -integral_y^K G: coth y - 1 at m = 1, else m1 integral_0^(K-y) sc^2, and
                # m integral_y^K cd^2 = m integral_0^(K-y) sn^2
                if m1 == 0.0:
                    cs_part = c2 / (s * (1.0 + s))
                else:
                    cs_part = m1 * c2 * c * _rd(d2, m1, m1 * s2) / 3.0
                if cd_weight == 0.0:
                    return -cs_part
                cd_part = (c / d) ** 3 * _rd(m1 * s2 / d2, m1 / d2, 1.0) / 3.0
                return -cs_part - cd_weight * cd_part

            def from_k(
                s: FloatArray,
                c: FloatArray,
                d: FloatArray,
                s2: FloatArray,
                c2: FloatArray,
                d2: FloatArray,
            ) -> FloatArray:
                # m1 integral_0^y sc^2 (+ m integral_0^y sn^2)
                out = m1 * s2 * s * _rd(d2, 1.0, c2) / 3.0
                if cd_weight == 0.0:
                    return out
                return out + cd_weight * s2 * s * _rd(c2, d2, 1.0) / 3.0

            g = np.where(at_k, m1 * s2 / c2 + cd_weight * s2, c2 / s2 + cd_weight * c2 / d2)
            if integral:
                big = part(near_0, to_k) + part(at_k, from_k)
        else:  # pragma: no cover - guarded by the callers
            raise AssertionError(kind)
    return np.asarray(g), np.asarray(big), None if tail is None else np.asarray(tail)


def _complete_i0(kind: Kind, m: float, m1: float) -> float:
    """``I0 = integral_0^K G`` of the regular kernels (0 for the pole kernels, by convention)."""
    if kind == "bounded-sn2":
        return float(elliprd(0.0, m1, 1.0)) / 3.0 if m1 > 0.0 else 0.0  # K = inf: unused
    if kind == "bounded-cn2":
        return m1 * float(elliprd(0.0, 1.0, m1)) / 3.0 if m1 > 0.0 else 1.0
    return 0.0


# --------------------------------------------------------------------------------------------
# Roots of f in the dimensionless x = nu / nu0
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Root:
    """A root of ``f`` as ``x`` and ``xi = x - 1``; the smaller in magnitude is the exact one."""

    x: float
    xi: float

    @staticmethod
    def at_x(x: float) -> _Root:
        return _Root(x, x - 1.0)

    @staticmethod
    def at_xi(xi: float) -> _Root:
        return _Root(1.0 + xi, xi)

    @property
    def near_one(self) -> bool:
        return abs(self.xi) < abs(self.x)


def _diff(u: _Root, v: _Root) -> float:
    """``u - v`` from the representation in which both are exact."""
    if u.near_one and v.near_one:
        return u.xi - v.xi
    return u.x - v.x


def _cmp(u: _Root, v: _Root) -> int:
    d = _diff(u, v)
    return (d > 0) - (d < 0)


_ZERO = _Root(0.0, -1.0)


def _quadratic_roots(r: float, h: float, p: float, b: float, c: float, disc: float) -> list[_Root]:
    """Real roots of ``r x^2 + h x + p`` (``= r xi^2 + b xi + c``), ``r != 0``, ``disc >= 0``."""
    sq = math.sqrt(disc)
    qx = -0.5 * (h + math.copysign(sq, h))
    xs = sorted([p / qx, qx / r]) if qx != 0.0 else [0.0, 0.0]
    qxi = -0.5 * (b + math.copysign(sq, b))
    xis = sorted([c / qxi, qxi / r]) if qxi != 0.0 else [0.0, 0.0]
    out = []
    for x, xi in zip(xs, xis, strict=True):
        out.append(_Root.at_xi(xi) if abs(xi) < abs(x) else _Root.at_x(x))
    return out


# --------------------------------------------------------------------------------------------
# The orbit in dimensionless form
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Orbit:
    """``x(s) = base + scale G(psi0 + omega s)`` (or an elementary law), ``x(0) = 1``."""

    kind: Kind
    big_r: float  # r nu0 / omega_s^2
    big_h: float  # h / omega_s^2
    big_p: float  # p / (nu0 omega_s^2)
    k1: float  # y0' / omega_s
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


def _taylor(big_r: float, big_h: float, big_p: float, k1: float) -> tuple[tuple[float, ...], float]:
    """Taylor coefficients of ``x(s)`` from ``x'' = 3R x^2 + 2H x + P`` and the safe radius."""
    c = [1.0, k1]
    for n in range(_TAYLOR_TERMS - 2):
        conv = sum(c[i] * c[n - i] for i in range(n + 1))
        c.append(
            (3.0 * big_r * conv + 2.0 * big_h * c[n] + (big_p if n == 0 else 0.0))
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
    base_root: _Root,
    scale: float,
    m: float,
    m1: float,
    omega2: float,
    init: tuple[float, float, float],
    rising: bool,
    pars: tuple[float, float, float, float],
) -> _Orbit:
    """Assemble an orbit from its kernel, ``init = (sn^2, cn^2, dn^2)`` at the initial phase
    (each from root differences, so exact) and the direction of motion."""
    k = _complete_k(m, m1)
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
    big_r, big_h, big_p, k1 = pars
    coef, s_t = _taylor(big_r, big_h, big_p, k1)
    return _Orbit(
        kind=kind,
        big_r=big_r,
        big_h=big_h,
        big_p=big_p,
        k1=k1,
        base=base_root.x,
        scale=scale,
        m=m,
        m1=m1,
        k=k,
        omega=omega,
        q0=q0,
        f0=f0,
        i0_half=_complete_i0(kind, m, m1),
        s_forward=fwd / omega,
        s_backward=-bwd / omega,
        singularity=what,
        taylor=coef,
        s_taylor=s_t,
    )


def _elementary(kind: Kind, pars: tuple[float, float, float, float]) -> _Orbit:
    big_r, big_h, big_p, k1 = pars
    fwd, bwd = math.inf, -math.inf
    what: Singularity = "none"
    if kind in ("parabolic", "rational") and k1 != 0.0:
        # parabolic: x = (1 + k1 s / 2)^2 vanishes, rational: x = (1 - k1 s / 2)^-2 blows up
        at = (-2.0 if kind == "parabolic" else 2.0) / k1
        if at > 0.0:
            fwd, what = at, ("zero" if kind == "parabolic" else "blow-up")
        else:
            bwd = at
    return _Orbit(kind, big_r, big_h, big_p, k1, s_forward=fwd, s_backward=bwd, singularity=what)


def _build_orbit(big_r: float, big_p: float, k1: float) -> _Orbit:
    """Classify the motion of ``x'^2 = 2R x^3 + 2H x^2 + 2P x`` through ``x = 1``, ``x' = k1``."""
    c0 = 0.5 * k1 * k1  # Q(1) exactly: Q(x) = R x^2 + H x + P, f = 2 x Q
    big_h = c0 - big_r - big_p
    b = big_r + c0 - big_p  # Q'(1)
    pars = (big_r, big_h, big_p, k1)
    rising = k1 > 0.0 or (k1 == 0.0 and b > 0.0)
    if c0 == 0.0 and b == 0.0:
        return _elementary("constant", pars)
    if abs(big_r) < _R_ZERO:
        big_r = 0.0
        pars = (0.0, big_h, big_p, k1)
        if big_h == 0.0:
            return _elementary("parabolic", pars)
        xr = -big_p / big_h
        root = _Root.at_xi(-c0 / b) if abs(-c0 / b) < abs(xr) else _Root.at_x(xr)
        if big_h < 0.0:  # oscillation between 0 and -P/H >= 1
            return _bounded_sn2(_ZERO, root, None, 0.0, -0.5 * big_h, rising, pars)
        if big_p == 0.0:
            return _elementary("exponential", pars)
        lo, hi = sorted([_ZERO, root], key=functools.cmp_to_key(_cmp))
        scale = _diff(hi, lo)
        t2 = -hi.xi / scale  # sinh^2(x0); tanh^2 = t2 / (1 + t2), sech^2 = 1 / (1 + t2)
        init = (t2 / (1.0 + t2), 1.0 / (1.0 + t2), 1.0 / (1.0 + t2))
        omega2 = 0.5 * big_h
        return _jacobi_orbit("unbounded-sinh2", hi, scale, 1.0, 0.0, omega2, init, rising, pars)
    d_x = big_h * big_h - 4.0 * big_r * big_p
    d_xi = b * b - 4.0 * big_r * c0
    err_x = big_h * big_h + 4.0 * abs(big_r * big_p)
    err_xi = b * b + 4.0 * abs(big_r * c0)
    disc = d_x if err_x <= err_xi else d_xi
    if big_r < 0.0:
        disc = max(disc, 0.0)  # exactly: d_xi >= 0 when R < 0 <= c0
    if disc < 0.0:
        return _complex_pair(big_r, big_h, big_p, disc, rising, pars)
    roots = sorted(
        [_ZERO, *_quadratic_roots(big_r, big_h, big_p, b, c0, disc)], key=functools.cmp_to_key(_cmp)
    )
    below = [u for u in roots if u.xi < 0.0 or (u.xi == 0.0 and b > 0.0)]
    above = [u for u in roots if u.xi > 0.0 or (u.xi == 0.0 and b < 0.0)]
    a = below[-1]
    if above:
        top = above[0]
        rest = [u for u in roots if u is not a and u is not top]
        if big_r > 0.0:
            return _bounded_sn2(a, top, rest[0], big_r, 0.0, rising, pars)
        e_out = rest[0]
        scale = _diff(top, a)
        span = _diff(top, e_out)
        m, m1 = scale / span, _diff(a, e_out) / span
        c2 = -a.xi / scale  # cn^2(x0) = (1 - a) / (b - a)
        init = (top.xi / scale, c2, m1 + m * c2)
        omega2 = -0.5 * big_r * span
        return _jacobi_orbit("bounded-cn2", a, scale, m, m1, omega2, init, rising, pars)
    if big_r <= 0.0:  # pragma: no cover - f(1) >= 0 forbids it
        raise AssertionError("unbounded motion with r <= 0")
    e2, e3 = below[-2], below[-3]
    scale = _diff(a, e3)
    if scale == 0.0:  # triple root at 0: x = (1 - k1 s / 2)^-2
        return _elementary("rational", pars)
    m, m1 = _diff(e2, e3) / scale, _diff(a, e2) / scale
    y = -a.xi / scale  # cs^2(x0)
    init = (1.0 / (1.0 + y), y / (1.0 + y), (y + m1) / (1.0 + y))
    return _jacobi_orbit("unbounded-cs2", a, scale, m, m1, 0.5 * big_r * scale, init, rising, pars)


def _bounded_sn2(
    a: _Root,
    top: _Root,
    e_out: _Root | None,
    big_r: float,
    omega2_r0: float,
    rising: bool,
    pars: tuple[float, float, float, float],
) -> _Orbit:
    """``x = a + (b - a) sn^2``; ``e_out = None`` for ``r = 0`` (``m = 0``)."""
    scale = _diff(top, a)
    if e_out is None:
        m, m1, omega2 = 0.0, 1.0, omega2_r0
    else:
        span = _diff(e_out, a)
        m, m1, omega2 = scale / span, _diff(e_out, top) / span, 0.5 * big_r * span
    c2 = top.xi / scale  # sn^2(x0) = (1 - a) / (b - a)
    init = (-a.xi / scale, c2, m1 + m * c2)
    return _jacobi_orbit("bounded-sn2", a, scale, m, m1, omega2, init, rising, pars)


def _complex_pair(
    big_r: float,
    big_h: float,
    big_p: float,
    disc: float,
    rising: bool,
    pars: tuple[float, float, float, float],
) -> _Orbit:
    """``x = A cs^2 nd^2`` about the pole; ``0`` the only real root, ``A = sqrt(P / R)``."""
    g = 2.0 * math.sqrt(big_r * big_p)
    if big_h > 0.0:
        m = -disc / ((g + big_h) * 2.0 * g)
        m1 = (g + big_h) / (2.0 * g)
    else:
        m1 = -disc / ((g - big_h) * 2.0 * g)
        m = (g - big_h) / (2.0 * g)
    amp = math.sqrt(big_p / big_r)
    y = 1.0 / amp  # cs^2 nd^2 (x0)
    root = math.sqrt((1.0 - y) ** 2 + 4.0 * m1 * y)
    s2 = 2.0 / ((1.0 + y) + root)
    if y <= 1.0:
        c2 = 4.0 * m1 * y / ((root + 1.0 - y) * ((1.0 + y) + root))
    else:
        c2 = (y - 1.0 + root) / ((1.0 + y) + root)
    init = (s2, c2, m1 + m * c2)
    return _jacobi_orbit("unbounded-cs2nd2", _ZERO, amp, m, m1, 0.25 * g, init, rising, pars)


def _antiderivative(
    orbit: _Orbit, total: FloatArray, integral: bool = True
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
    g, big, tail = _kernel(orbit.kind, np.abs(f), at_k, orbit.m, orbit.m1, integral)
    if tail is None:
        return g, q, sign * big
    # anchor-0 side: integral to the other anchor when it is the smaller (A + tail = I0)
    flip = ~at_k & (tail < big)
    return g, q + sign * flip, sign * np.where(flip, -tail, big)


def _evaluate(orbit: _Orbit, s: FloatArray, theta: bool = True) -> tuple[FloatArray, FloatArray]:
    """``x(s)`` and (if ``theta``) ``integral_0^s x``, dimensionless; NaN outside the regular
    interval (and for the integral when not asked for)."""
    x = np.full(s.shape, np.nan)
    big_theta = np.full(s.shape, np.nan)
    ok = (s > orbit.s_backward) & (s < orbit.s_forward)
    t = s[ok]
    k1 = orbit.k1
    kind = orbit.kind
    if kind == "constant":
        x[ok], big_theta[ok] = 1.0, t
    elif kind == "exponential":
        x[ok], big_theta[ok] = np.exp(k1 * t), np.expm1(k1 * t) / k1
    elif kind == "parabolic":  # x = (1 + k1 s / 2)^2
        u = 1.0 + 0.5 * k1 * t
        x[ok], big_theta[ok] = u * u, t * (1.0 + 0.5 * k1 * t + k1 * k1 * t * t / 12.0)
    elif kind == "rational":  # x = (1 - k1 s / 2)^-2
        u = 1.0 - 0.5 * k1 * t
        x[ok], big_theta[ok] = 1.0 / (u * u), t / u
    else:
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            if not theta:
                g, _, _ = _antiderivative(orbit, orbit.f0 + orbit.omega * t, integral=False)
                x[ok] = orbit.base + orbit.scale * g
                return x, big_theta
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
        big_theta[ok] = closed
    return x, big_theta


# --------------------------------------------------------------------------------------------
# Public interface
# --------------------------------------------------------------------------------------------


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
    _orbit: _Orbit = field(repr=False)

    def _eval(self, tau: ArrayLike, theta: bool = True) -> tuple[FloatArray, FloatArray]:
        t = np.asarray(tau, dtype=float)
        if not np.all(np.isfinite(t)):
            raise InputError("tau", "must be finite")
        flat = np.atleast_1d(t).ravel()
        x, big_theta = _evaluate(self._orbit, self._omega_s * flat, theta)
        outside = (flat >= self.tau_singular_s) | (flat <= self._orbit.s_backward / self._omega_s)
        x[outside] = np.nan
        big_theta[outside] = np.nan
        return (
            (self.nu0_rad_s * x).reshape(t.shape),
            (self.nu0_rad_s / self._omega_s * big_theta).reshape(t.shape),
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
    orbit = _build_orbit(r * nu0 / omega_s2, p / (nu0 * omega_s2), k / omega_s)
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
