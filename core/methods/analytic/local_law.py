"""The local law of one analytic interval: the jet of the true model at ``t_k`` (in plain floats)
and the coefficients of eq. (8) or eq. (7) matched to it (MODEL.md section 4)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from core.arrays import FloatArray
from core.errors import InputError
from core.methods.analytic.elliptic import EllipticSolution, identify_coefficients, solve_elliptic
from core.methods.analytic.liouville import LiouvilleLaw
from core.methods.analytic.rate_law import RateLaw
from core.model.compiled import CompiledModel
from core.model.polynomial import PlainPolynomial, PlainSeries
from core.types import Representation

Vec = tuple[float, float, float]


_ELLIPTIC_AUTO_RATIO = 1e-3  # 'auto': eq. (7) where |p / nu| > this * (|r nu| + |h|)


@dataclass(slots=True)
class _Law:
    """``nu(tau)`` and ``theta(tau)`` on one interval.

    ``liouville`` is eq. (8) matched at the interval start (its constants fill the interval
    table, and the sampling loops evaluate it vectorized across intervals); ``elliptic`` is
    eq. (7) where the representation chose it, and then the law that is evaluated.
    """

    liouville: LiouvilleLaw
    turn_rate: float = 0.0  # |omega'_perp| / nu0 at the start, rad/s
    elliptic: EllipticSolution | None = None

    @property
    def rate_law(self) -> RateLaw:
        return self.liouville if self.elliptic is None else self.elliptic

    @property
    def nu0(self) -> float:
        return self.liouville.nu0

    def nu_theta(self, tau: FloatArray) -> tuple[FloatArray, FloatArray]:
        return self.rate_law.nu_theta(tau)

    def nu_theta_at(self, tau: float) -> tuple[float, float]:
        if self.elliptic is None:
            return self.liouville.nu_theta_at(tau)
        nu, theta = self.elliptic.nu_theta(np.array([tau]))
        return float(nu[0]), float(theta[0])

    @property
    def tau_singular(self) -> float:
        return self.rate_law.tau_singular


def _dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _axpy(s: float, x: Vec, y: Vec) -> Vec:
    return (s * x[0] + y[0], s * x[1] + y[1], s * x[2] + y[2])


def _mat_t_vec(m: tuple[float, ...], v: Vec) -> Vec:
    """``M^T v`` for a row-major 3x3 ``m`` (9 floats)."""
    return (
        m[0] * v[0] + m[3] * v[1] + m[6] * v[2],
        m[1] * v[0] + m[4] * v[1] + m[7] * v[2],
        m[2] * v[0] + m[5] * v[1] + m[8] * v[2],
    )


class _Model:
    """What every interval of one run shares, in plain floats."""

    def __init__(self, problem: CompiledModel, series: PlainSeries | None = None) -> None:
        self.problem = problem
        self.poly: PlainPolynomial = problem.polynomial.plain()
        self.series = series if series is not None else self.poly.acquire_series()
        self.rate = float(problem.rate_rad_s)
        self.static = problem.history.kind == "static"
        # Static: b(t) = v0 + cos(rate t) v1 + sin(rate t) v2 in initial platform axes, and
        # e_k^T b(t) from the same three vectors turned by e_k^T.
        acc = problem.history.values[0] if self.static else np.zeros(3)
        v = problem.earth_parts @ acc
        self.v: tuple[Vec, Vec, Vec] = tuple(  # type: ignore[assignment]
            (float(r[0]), float(r[1]), float(r[2])) for r in v
        )

    def frame(self, e: tuple[float, ...]) -> tuple[Vec, Vec, Vec]:
        """``e^T v_i``: the static history's three vectors seen from a drifted platform."""
        return (_mat_t_vec(e, self.v[0]), _mat_t_vec(e, self.v[1]), _mat_t_vec(e, self.v[2]))

    def specific_force_p0_taylor(
        self, t: float, order: int, u: tuple[Vec, Vec, Vec], parts: FloatArray | None
    ) -> list[Vec]:
        """Right-sided Taylor coefficients of ``e_k^T b`` at ``t``, ``order + 1`` vectors."""
        if not self.static:
            assert parts is not None
            bk = self.problem.specific_force_p0_taylor(t, order, parts).tolist()
            return [(r[0], r[1], r[2]) for r in bk]
        a = self.rate * t
        ca, sa = math.cos(a), math.sin(a)
        out = [_axpy(sa, u[2], _axpy(ca, u[1], u[0]))]
        scale = 1.0
        for m in range(1, order + 1):
            scale *= self.rate / m
            phase = a + 0.5 * math.pi * m
            cp, sp = scale * math.cos(phase), scale * math.sin(phase)
            out.append(_axpy(sp, u[2], (cp * u[1][0], cp * u[1][1], cp * u[1][2])))
        return out

    def omega_jet(self, bk: list[Vec], order: int) -> list[Vec]:
        """Taylor coefficients of the true drift rate from those of ``e_k^T b`` (as
        :meth:`core.model.compiled.CompiledModel.omega_jet`, in plain floats)."""
        # R = e_k^T E = I + R_1 s + R_2 s^2 + ..., R' = R [omega x]; with [w x]^T v = -w x v
        # the terms R_m^T b_{n-m} that f_n = sum_m R_m^T b_{n-m} needs are, written out,
        #   R_1^T v = -w0 x v,   R_2^T v = (w0 x (w0 x v) - w1 x v) / 2,
        #   R_3^T v = (w1 x (w0 x v) + w0 x (w1 x v) / 2 - w0 x (w0 x (w0 x v)) / 2
        #              - w2 x v) / 3.
        series = self.series.start()
        b0 = bk[0]
        w0 = series.push(b0[0], b0[1], b0[2])
        out = [w0]
        if order == 0:
            return out
        b1 = bk[1]
        w0b0 = _cross(w0, b0)
        f1 = (b1[0] - w0b0[0], b1[1] - w0b0[1], b1[2] - w0b0[2])
        w1 = series.push(f1[0], f1[1], f1[2])
        out.append(w1)
        if order == 1:
            return out
        b2 = bk[2]
        w0b1 = _cross(w0, b1)
        w00b0 = _cross(w0, w0b0)
        w1b0 = _cross(w1, b0)
        f2 = tuple(b2[i] - w0b1[i] + 0.5 * (w00b0[i] - w1b0[i]) for i in range(3))
        w2 = series.push(f2[0], f2[1], f2[2])
        out.append(w2)
        if order == 2:
            return out
        b3 = bk[3]
        w0b2 = _cross(w0, b2)
        w00b1 = _cross(w0, w0b1)
        w1b1 = _cross(w1, b1)
        w10b0 = _cross(w1, w0b0)
        w01b0 = _cross(w0, w1b0)
        w000b0 = _cross(w0, w00b0)
        w2b0 = _cross(w2, b0)
        f3 = tuple(
            b3[i]
            - w0b2[i]
            + 0.5 * (w00b1[i] - w1b1[i])
            + (w10b0[i] + 0.5 * (w01b0[i] - w000b0[i]) - w2b0[i]) / 3.0
            for i in range(3)
        )
        out.append(series.push(f3[0], f3[1], f3[2]))
        return out


def _law_from_jet(
    jet: list[Vec], top: int, nu0: float, c: Vec, representation: Representation
) -> _Law | None:
    """The law from the jet's orders ``0..top`` (higher ones taken as 0); None if it overflows."""
    try:
        d1 = _dot(c, jet[1]) if top >= 1 else 0.0
        if top >= 1:
            perp = _axpy(-d1, c, jet[1])
            turn_rate = math.sqrt(_dot(perp, perp)) / nu0
        else:
            turn_rate = 0.0
        d2 = 2.0 * _dot(c, jet[2]) if top >= 2 else 0.0
        y1 = d1 / nu0
        c0 = (d2 * nu0 - d1 * d1) / nu0**3
        q = 0.25 * y1 * y1 - 0.5 * c0 * nu0
    except OverflowError:
        return None
    if not all(math.isfinite(v) for v in (turn_rate, y1, c0, q)):
        return None
    law = _Law(LiouvilleLaw(nu0, 0.5 * y1, c0), turn_rate=turn_rate)
    if top == 3:
        d3 = 6.0 * _dot(c, jet[3])
        if not math.isfinite(d3):
            return None
        rhp = identify_coefficients(nu0, d1, d2, d3)
        if rhp is not None:
            r, h, p = rhp
            use = representation == "elliptic" or abs(p / nu0) > _ELLIPTIC_AUTO_RATIO * (
                abs(r * nu0) + abs(h)
            )
            if use:
                law.elliptic = solve_elliptic(nu0, d1, r, h, p)
    return law


def _finite(vectors: list[Vec]) -> bool:
    """Every component finite (a sum of finite terms times 0 is 0; inf or NaN give NaN)."""
    total = 0.0
    for v in vectors:
        total += abs(v[0]) + abs(v[1]) + abs(v[2])
    return total * 0.0 == 0.0 or all(math.isfinite(x) for v in vectors for x in v)


def _law_and_axis(jet: list[Vec], t_k: float, representation: Representation) -> tuple[_Law, Vec]:
    """Axis and law matched to the jet of the true model at ``t_k`` (MODEL.md 4.1-4.5)."""
    w0 = jet[0]
    nu0 = math.sqrt(_dot(w0, w0)) if all(map(math.isfinite, w0)) else math.inf
    if not math.isfinite(nu0):
        raise InputError("drift", f"the drift rate overflows at t = {t_k:g} s (nu0 = {nu0:g})")
    if nu0 == 0.0:
        return _Law(LiouvilleLaw(0.0, 0.0, 0.0)), (0.0, 0.0, 0.0)
    c = (w0[0] / nu0, w0[1] / nu0, w0[2] / nu0)
    if len(jet) == 3:
        # Eq. (8) from an order-2 jet, the default, written out (as _law_from_jet).
        (ax, ay, az), (bx, by, bz) = jet[1], jet[2]
        d1 = c[0] * ax + c[1] * ay + c[2] * az
        px, py, pz = ax - d1 * c[0], ay - d1 * c[1], az - d1 * c[2]
        turn_rate = math.sqrt(px * px + py * py + pz * pz) / nu0
        d2 = 2.0 * (c[0] * bx + c[1] * by + c[2] * bz)
        y1 = d1 / nu0
        c0 = (d2 * nu0 - d1 * d1) / (nu0 * nu0 * nu0)
        if (turn_rate + abs(y1) + abs(c0) + abs(0.25 * y1 * y1 - 0.5 * c0 * nu0)) * 0.0 == 0.0:
            return _Law(LiouvilleLaw(nu0, 0.5 * y1, c0), turn_rate=turn_rate), c
    # Where a derivative overflows (a linear history's segment 1e-300 s long has a slope near
    # 1e304), drop the orders from it on: the law is then of lower order, and the checks at
    # the propagated attitude still end the interval where it misses.
    for top in range(len(jet) - 1, -1, -1):
        if _finite(jet[: top + 1]):
            law = _law_from_jet(jet, top, nu0, c, representation)
            if law is not None:
                return law, c
    raise AssertionError("unreachable: the order-0 law is always finite")


def _local_law(
    problem: CompiledModel, t_k: float, parts: FloatArray, representation: Representation
) -> tuple[_Law, FloatArray]:
    """:func:`_law_and_axis` from a numpy ``parts`` (for tests and callers outside the loop)."""
    order = 2 if representation == "liouville" else 3
    with np.errstate(over="ignore", invalid="ignore"):
        jet = problem.omega_jet(t_k, parts, order).tolist()
    law, c = _law_and_axis([(r[0], r[1], r[2]) for r in jet], t_k, representation)
    return law, np.array(c)
