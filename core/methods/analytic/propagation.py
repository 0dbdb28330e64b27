"""The paper's analytic interval propagation (MODEL.md section 4).

On each interval the rotation axis ``c`` is frozen (eq. 2) and ``nu = |omega|`` follows the
closed form of ``y'' = c0 e^y`` (eq. 8, :mod:`.liouville`) or, optionally, of eq. (7)
(:mod:`.elliptic`). The coefficients come from matching the true model's local
derivatives at the interval start (the paper takes them from matrices of its reference [1],
which we do not have). The interval ends where the paper's check ``omega_i / omega_j = const``
fails at the user's tolerance, evaluated against the true drift rate at the propagated
attitude; the next interval starts from the attitude turned by the finite angle.

Finding the end (the lean method). The jet of ``omega`` at ``t_k`` gives a Taylor model of the
miss, ``|omega_true - c nu| / |omega_true| ~ |omega_1perp tau + omega_2perp tau^2 (+ ...)| /
nu0``, whose root at the tolerance predicts the end. The prediction is then confirmed by the
true check at the propagated attitude, and, if it misses, bracketed and refined by secant steps
on ``log miss`` against ``log tau`` (the miss is close to a power of ``tau``). An interval ends
at a passing check whose miss is within :data:`_END_SLACK` of the tolerance, or at the last
passing check below a failed one: never past a failed check. Checks are also made at every kink
of a linear history inside the interval, and, where the interval is long against the pace at
which the axis can turn (the Taylor model's range), at most :data:`_GAP_TURN_RAD` / pace apart.
With an explicit ``check_step_s`` the checks are instead a grid of that spacing (scanned in
bounded batches), refined at the first failure.

The per-interval algebra (the jet, the checks, the attitude update) runs on plain Python
floats: for 3-vectors a numpy call costs more than its arithmetic. Sampling the output grid is
vectorized, one interval's points at a time.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace

import numpy as np

from core.arrays import FloatArray
from core.errors import InputError, WorkLimitError
from core.methods.analytic.elliptic import EllipticSolution, identify_coefficients, solve_elliptic
from core.methods.analytic.liouville import (
    LiouvilleLaw,
    liouville_branch_scalar,
    liouville_nu_theta,
    liouville_nu_theta_into,
)
from core.methods.analytic.rate_law import RateLaw
from core.model.compiled import CompiledModel, OutputSeries, rotate_by_transpose
from core.model.frames import (
    cross,
    quat_apply,
    quat_dcm_plain,
    quat_mul,
    quat_rotvec_in_place,
)
from core.model.polynomial import PlainPolynomial, PlainSeries
from core.types import Branch, DriftSolution, EndReason, Interval, Representation

__all__ = ["solve_analytic", "MAX_INTERVALS", "MAX_CHECKS_EVALUATED"]

Vec = tuple[float, float, float]

_REFINE_POINTS = 16  # scanning mode: sub-points per refinement pass of an interval end
_REFINE_PASSES = 1  # then linear interpolation of the miss in a check_step / 16 bracket
_SINGULARITY_MARGIN = 0.5  # an interval ends by half the time to a blow-up at the latest
_CHECK_FRACTION = 0.25  # scanning mode: check spacing <= this * tolerance / pace
_MAX_BATCH = 4096  # checks evaluated at once: bounds the working memory of a check batch
_END_SLACK = 0.03  # lean mode: an interval ends at a passing check with miss >= (1 - this) tol
_MAX_PROBES = 24  # lean mode: checks per interval before it ends at its last passing one
_GROWTH = 8.0  # lean mode: a probe reaches at most this factor past the last passing one
_GAP_TURN_RAD = 0.1  # lean mode: passing checks at most this / pace apart
MAX_INTERVALS = 50_000
"""Work budget of one analytic run: more raises WorkLimitError."""
MAX_CHECKS_EVALUATED = 5_000_000
"""Work budget of one analytic run in interval-end checks (each is one evaluation of the true
drift rate at the propagated attitude): more raises WorkLimitError."""
_TOO_MUCH_WORK = (
    "the analytic method would need more than {what} here: use method 'picard' (exact and"
    " fast) or loosen the tolerance"
)
_REPRESENTATIONS = ("liouville", "elliptic", "auto")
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


# --------------------------------------------------------------------------------------------
# Plain-float 3-vector algebra
# --------------------------------------------------------------------------------------------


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


def _mat_skew(m: tuple[float, ...], w: Vec) -> tuple[float, ...]:
    """``M [w x]`` for a row-major 3x3 ``m``: row ``r`` of ``M`` becomes ``r x w``."""
    out: list[float] = []
    for i in (0, 3, 6):
        r = (m[i], m[i + 1], m[i + 2])
        out.extend(_cross(r, w))
    return tuple(out)


# --------------------------------------------------------------------------------------------
# The local law: jet of the true model at t_k, matched coefficients
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# The check, point by point (plain floats) and on a grid (numpy)
# --------------------------------------------------------------------------------------------


class _PointCheck:
    """``miss(t) = |omega_true - c nu| / |omega_true|`` at one time, in plain floats.

    ``omega_true`` is the true drift rate at the attitude the approximation has propagated to:
    the platform sees ``Rot(c, theta)^T e_k^T b(t)``.
    """

    def __init__(
        self,
        model: _Model,
        t_k: float,
        u: tuple[Vec, Vec, Vec],
        parts: FloatArray | None,
        axis: Vec,
        law: _Law,
        problem: CompiledModel,
    ) -> None:
        self.model = model
        self.t_k = t_k
        self.u = u
        self.parts = parts
        self.axis = axis
        self.law = law
        self.problem = problem
        self.last = (math.nan, math.nan)  # (t, theta) of the latest check

    def __call__(self, t: float) -> float:
        nu, theta = self.law.nu_theta_at(t - self.t_k)
        self.last = (t, theta)
        cx, cy, cz = self.axis
        if self.model.static:
            a = self.model.rate * t
            ca, sa = math.cos(a), math.sin(a)
            (u0x, u0y, u0z), (u1x, u1y, u1z), (u2x, u2y, u2z) = self.u
            bx = u0x + ca * u1x + sa * u2x
            by = u0y + ca * u1y + sa * u2y
            bz = u0z + ca * u1z + sa * u2z
        else:
            bx, by, bz = self.problem.specific_force_p0(np.array([t]), self.parts)[0].tolist()
        if not (math.isfinite(nu) and math.isfinite(theta)):
            return math.inf
        # f = Rot(c, theta)^T b (Rodrigues), then the true rate there.
        ct, st = math.cos(theta), math.sin(theta)
        sh = math.sin(0.5 * theta)
        along = 2.0 * sh * sh * (bx * cx + by * cy + bz * cz)
        w = self.model.poly.value(
            ct * bx - st * (cy * bz - cz * by) + along * cx,
            ct * by - st * (cz * bx - cx * bz) + along * cy,
            ct * bz - st * (cx * by - cy * bx) + along * cz,
        )
        dx, dy, dz = w[0] - nu * cx, w[1] - nu * cy, w[2] - nu * cz
        dd = dx * dx + dy * dy + dz * dz
        if dd == 0.0:
            return 0.0
        ww = w[0] * w[0] + w[1] * w[1] + w[2] * w[2]
        if not (ww > 0.0 and math.isfinite(dd) and math.isfinite(ww)):
            return math.inf
        return math.sqrt(dd / ww)


class _Check:
    """The paper's check ``omega_i / omega_j = const`` on one interval.

    ``miss(t)`` is ``|omega_true - c nu| / |omega_true|`` with ``omega_true`` the true drift
    rate at the attitude the approximation has propagated to. The specific force seen by the
    propagated platform is ``Rot(c, theta)^T e_k^T b(t)``; for a static history ``e_k^T b`` is
    ``[1, cos, sin](rate t) @ basis``, so every vector the check needs is precomputed per
    interval and a whole grid of checks is a few matrix products.
    """

    def __init__(
        self, problem: CompiledModel, t_k: float, parts: FloatArray, axis: FloatArray, law: _Law
    ) -> None:
        self.problem = problem
        self.t_k = t_k
        self.parts = parts
        self.axis = axis
        self.law = law
        self.static = problem.history.kind == "static"
        if self.static:
            basis = parts @ problem.history.values[0]  # (3, 3): rows for 1, cos, sin
            self.basis = np.concatenate(
                [basis, cross(np.broadcast_to(axis, basis.shape), basis)], 1
            )
            self.basis_along = basis @ axis

    def miss(self, t: FloatArray) -> FloatArray:
        nu, theta = self.law.nu_theta(t - self.t_k)
        c = self.axis
        if self.static:
            a = self.problem.rate_rad_s * t
            trig = np.stack([np.ones_like(a), np.cos(a), np.sin(a)], axis=1)
            both = trig @ self.basis  # e_k^T b and c x (e_k^T b)
            along = trig @ self.basis_along
            cos_t, sin_t = np.cos(theta)[:, None], np.sin(theta)[:, None]
            vers = 2.0 * np.sin(0.5 * theta) ** 2
            f = cos_t * both[:, :3] - sin_t * both[:, 3:] + (vers * along)[:, None] * c
        else:
            f = rotate_by_transpose(c, theta, self.problem.specific_force_p0(t, self.parts))
        omega = self.problem.polynomial(f)
        d = omega - nu[:, None] * c
        with np.errstate(invalid="ignore", divide="ignore"):
            ratio = np.sqrt(np.einsum("ij,ij->i", d, d) / np.einsum("ij,ij->i", omega, omega))
        ratio = np.where(np.einsum("ij,ij->i", d, d) == 0.0, 0.0, ratio)
        return np.where(np.isfinite(ratio), ratio, np.inf)


class _Budget:
    """Checks evaluated so far in one run, against :data:`MAX_CHECKS_EVALUATED`."""

    def __init__(self) -> None:
        self.used = 0

    def spend(self, n: int) -> None:
        self.used += n
        if self.used > MAX_CHECKS_EVALUATED:
            raise WorkLimitError(
                "tolerance", _TOO_MUCH_WORK.format(what=f"{MAX_CHECKS_EVALUATED} checks")
            )


def _check_batches(
    t_k: float, t_end: float, step: float, kinks: FloatArray
) -> Iterator[FloatArray]:
    """Check times ``t_k + i step`` in ``(t_k, t_end)``, the kinks there and ``t_end``, in order.

    Generated lazily in batches of 32, 64, ... up to :data:`_MAX_BATCH` points (plus the kinks
    that fall in a batch's span), so that memory stays bounded however many checks the
    interval may take; the run's check budget bounds the time.
    """
    span = t_end - t_k
    count = span / step if step > 0.0 else 0.0  # grid points t_k + i step, i = 1 .. < count
    begin, size, last = 1.0, 32, t_k
    while begin < count:
        idx = np.arange(begin, min(begin + size, count))
        times = t_k + idx * step
        times = times[(times > last) & (times < t_end)]
        hi = float(times[-1]) if times.size else last
        if kinks.size:
            inside = _between(kinks, last, hi, right_closed=True)
            if inside.size:
                times = np.union1d(times, inside)
        if times.size:
            yield times
            last = hi
        begin += size
        size = min(2 * size, _MAX_BATCH)
    # The kinks after the last grid point come in bounded batches too, then the end.
    while kinks.size:
        tail = _between(kinks, last, t_end, right_closed=False)[:_MAX_BATCH]
        if not tail.size:
            break
        yield tail
        last = float(tail[-1])
    yield np.array([t_end])


def _between(sorted_times: FloatArray, lo: float, hi: float, *, right_closed: bool) -> FloatArray:
    """The times in ``(lo, hi]`` (or ``(lo, hi)``) of a sorted array, by bisection."""
    i = int(np.searchsorted(sorted_times, lo, side="right"))
    j = int(np.searchsorted(sorted_times, hi, side="right" if right_closed else "left"))
    return sorted_times[i:j]


def _end_of_interval(
    check: _Check, batches: Iterator[FloatArray], tolerance: float, budget: _Budget
) -> float | None:
    """First time the miss exceeds the tolerance, or ``None`` if every check passes.

    A failed check is bracketed by the last passing one, sub-divided once into
    ``_REFINE_POINTS`` and the crossing taken by linear interpolation of the miss inside the
    final bracket, kept only if the miss there is within the tolerance (else the last passing
    sub-point): an interval never ends past the point where its check failed.
    """
    lo, m_lo = check.t_k, 0.0
    for batch in batches:
        budget.spend(batch.size)
        miss = check.miss(batch)
        bad = miss > tolerance
        if np.any(bad):
            break
        lo, m_lo = float(batch[-1]), float(miss[-1])
    else:
        return None
    first = int(np.argmax(bad))
    if first > 0:
        lo, m_lo = float(batch[first - 1]), float(miss[first - 1])
    hi, m_hi = float(batch[first]), float(miss[first])
    for _ in range(_REFINE_PASSES):
        sub = np.unique(np.linspace(lo, hi, _REFINE_POINTS + 1)[1:-1])
        sub = sub[(sub > lo) & (sub < hi)]
        budget.spend(sub.size)
        m_sub = check.miss(sub)
        sbad = m_sub > tolerance
        if np.any(sbad):
            i = int(np.argmax(sbad))
            hi, m_hi = float(sub[i]), float(m_sub[i])
            if i > 0:
                lo, m_lo = float(sub[i - 1]), float(m_sub[i - 1])
        elif sub.size:
            lo, m_lo = float(sub[-1]), float(m_sub[-1])
    t_end = lo
    if math.isfinite(m_hi) and m_hi > m_lo:
        guess = lo + (tolerance - m_lo) / (m_hi - m_lo) * (hi - lo)
        if lo < guess < hi:
            budget.spend(1)
            if check.miss(np.array([guess]))[0] <= tolerance:
                t_end = guess
    return t_end


# --------------------------------------------------------------------------------------------
# Lean end finding: a Taylor model of the miss, confirmed by a few checks
# --------------------------------------------------------------------------------------------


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


def solve_analytic(
    problem: CompiledModel,
    t_s: FloatArray,
    *,
    tolerance: float = 1e-2,
    representation: Representation = "liouville",
    check_step_s: float | None = None,
    max_interval_s: float | None = None,
) -> DriftSolution:
    """Propagate the drift interval by interval and sample it on ``t_s``.

    Parameters
    ----------
    problem : CompiledModel
    t_s : ndarray, shape (n,), s
        Strictly increasing output times, ``>= 0``; propagation starts at ``t = 0``.
    tolerance : float
        Relative miss ``|omega_true - c nu| / |omega_true|`` that ends an interval.
    representation : {"liouville", "elliptic", "auto"}
    check_step_s : float, optional
        Spacing of a grid of checks (scanned; a failed check is refined by sub-division).
        Default: no grid, the end is predicted from the local jets and confirmed by checks
        (module docstring). Knots of a linear history are checked either way.
    max_interval_s : float, optional
        Longest interval (default: no limit).

    Returns
    -------
    DriftSolution
        ``method = "analytic"`` with the interval table.

    Raises
    ------
    InputError
        Unknown ``representation``; a drift rate that overflows.
    WorkLimitError
        More than :data:`MAX_INTERVALS` intervals or :data:`MAX_CHECKS_EVALUATED` checks.
    """
    if representation not in _REPRESENTATIONS:
        raise InputError(
            "representation",
            f"unknown representation {representation!r}: expected one of"
            f" {', '.join(map(repr, _REPRESENTATIONS))}",
        )
    horizon = float(t_s[-1])
    scan_step = check_step_s if check_step_s else horizon / 100.0
    if not scan_step > 0.0:  # a horizon so short (or 0) that 1 % of it underflows
        scan_step = horizon
    # The Earth's turn matters only if the drift depends on the specific force at all.
    earth_pace = problem.rate_rad_s if problem.polynomial.max_power > 0 else 0.0
    max_len = max_interval_s if max_interval_s else math.inf
    jumps = problem.history.jumps_s
    jumps = jumps[(jumps > 0.0) & (jumps <= horizon)]
    kinks = problem.history.kinks_s
    kinks = kinks[(kinks > 0.0) & (kinks < horizon)]
    stepped = problem.history.kind == "previous"
    order = 2 if representation == "liouville" else 3
    forced = 0
    budget = _Budget()
    shared = _Model(problem)

    intervals: list[Interval] = []
    laws: list[_Law] = []
    quats: list[tuple[float, float, float, float]] = []
    angles0: list[float] = []

    t_k = 0.0
    q_k = (1.0, 0.0, 0.0, 0.0)
    angle_k = 0.0
    j_next = 0
    while True:
        if len(intervals) >= MAX_INTERVALS:
            raise WorkLimitError(
                "tolerance", _TOO_MUCH_WORK.format(what=f"{MAX_INTERVALS} intervals")
            )
        # On a step history the interval cannot cross a jump: hold the value it starts with,
        # so that the check at its end (the jump) sees the left limit.
        local = replace(problem, history=problem.history.frozen_at(t_k)) if stepped else problem
        model = _Model(local, shared.series) if stepped else shared
        e = quat_dcm_plain(q_k)
        u = model.frame(e)
        parts = None if model.static else local.earth_parts_seen_from(np.array(e).reshape(3, 3))
        if model.static:  # plain floats: an overflow is an inf, not a warning
            jet = model.omega_jet(model.specific_force_p0_taylor(t_k, order, u, parts), order)
        else:
            with np.errstate(over="ignore", invalid="ignore"):
                jet = model.omega_jet(model.specific_force_p0_taylor(t_k, order, u, parts), order)
        law, c = _law_and_axis(jet, t_k, representation)
        # The pace at which the true axis can turn away from c: |omega'_perp| / nu0, and
        # gravity turning in platform axes at the Earth rate.
        pace = earth_pace + law.turn_rate
        step = scan_step
        if not check_step_s and pace > 0.0:
            step = min(step, _CHECK_FRACTION * max(tolerance, 1e-6) / pace)
        # The shortest step taken where the miss fails at once; at least one ulp of t_k so
        # that the run always moves on.
        min_len = max(step / _REFINE_POINTS**2, math.nextafter(t_k, math.inf) - t_k)
        reason: EndReason
        t_end, reason = min(horizon, t_k + max_len), "end"
        if t_k + max_len < horizon:
            reason = "max_length"
        while j_next < jumps.size and jumps[j_next] <= t_k:
            j_next += 1
        if j_next < jumps.size and float(jumps[j_next]) <= t_end:
            t_end, reason = float(jumps[j_next]), "discontinuity"
        tau_sing = law.tau_singular
        if math.isfinite(tau_sing) and t_k + _SINGULARITY_MARGIN * tau_sing < t_end:
            t_end, reason = t_k + _SINGULARITY_MARGIN * tau_sing, "singularity"
        point = None
        if t_end > t_k:
            if check_step_s:
                found = _end_of_interval(
                    _Check(local, t_k, _parts_or(local, parts, e), np.array(c), law),
                    _check_batches(t_k, t_end, step, kinks),
                    tolerance,
                    budget,
                )
            else:
                point = _PointCheck(model, t_k, u, parts, c, law, local)
                if law.nu0 > 0.0:
                    guess = _predict_end(_miss_model(jet, c), law.nu0, tolerance)
                else:
                    guess = (t_end - t_k, 1.0)
                gap = _GAP_TURN_RAD / pace if pace > 0.0 else math.inf
                found = _lean_end(point, t_k, t_end, kinks, guess, tolerance, budget, min_len, gap)
            if found is not None and found < t_end:
                if found - t_k >= min_len:
                    t_end, reason = found, "tolerance"
                else:
                    # The miss exceeds the tolerance at once (nu0 = 0, or faster than the
                    # checks can follow): take a short step anyway rather than stall, and
                    # count it, since the tolerance is not met on it.
                    t_end, reason = min(t_k + min_len, t_end), "min_length"
                    forced += 1
        if point is not None and point.last[0] == t_end:
            theta = point.last[1]  # the interval ends at its last check, theta is known
        else:
            theta = law.nu_theta_at(t_end - t_k)[1]
        elliptic = None
        branch: Branch
        if law.elliptic is not None:
            branch, c1, c2 = "elliptic", None, None
            ell = law.elliptic
            elliptic = (float(ell.r), float(ell.h), float(ell.p))
        else:
            branch, c1, c2 = liouville_branch_scalar(
                t_k, law.liouville.nu0, law.liouville.half_log_slope, law.liouville.c0
            )
        intervals.append(
            Interval(
                t_start_s=t_k,
                t_end_s=t_end,
                branch=branch,
                c0=law.liouville.c0,
                c1=c1,
                c2=c2,
                axis=np.array(c),
                rotation_angle_rad=theta,
                nu0_rad_s=law.nu0,
                end_reason=reason,
                elliptic=elliptic,
            )
        )
        laws.append(law)
        quats.append(q_k)
        angles0.append(angle_k)
        if t_end >= horizon and not (reason == "discontinuity" and t_k < horizon):
            break
        # E_{k+1} = E_k Rot(c, theta): Hamilton product with [cos(theta/2), sin(theta/2) c].
        ch, sh = math.cos(0.5 * theta), math.sin(0.5 * theta)
        w1, x1, y1, z1 = q_k
        x2, y2, z2 = sh * c[0], sh * c[1], sh * c[2]
        qw = w1 * ch - x1 * x2 - y1 * y2 - z1 * z2
        qx = w1 * x2 + ch * x1 + y1 * z2 - z1 * y2
        qy = w1 * y2 + ch * y1 + z1 * x2 - x1 * z2
        qz = w1 * z2 + ch * z1 + x1 * y2 - y1 * x2
        norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        q_k = (qw / norm, qx / norm, qy / norm, qz / norm)
        angle_k += theta
        t_k = t_end

    shared.poly.release_series(shared.series)
    sol = _sample(problem, t_s, intervals, laws, quats, angles0)
    sol.stats["intervals_below_tolerance_not_met"] = float(forced)
    sol.stats["checks"] = float(budget.used)
    return sol


def _parts_or(problem: CompiledModel, parts: FloatArray | None, e: tuple[float, ...]) -> FloatArray:
    return parts if parts is not None else problem.earth_parts_seen_from(np.array(e).reshape(3, 3))


_SAMPLE_BLOCK = 1024  # points of one interval sampled at once (bounds the temporaries)
_SCALAR_LAWS = 1  # blocks within one interval evaluate its law with scalar parameters
_ACROSS_BLOCK = 512  # points sampled at once across intervals (their constants are gathered)
_PER_INTERVAL_LIMIT = 8  # intervals with output points, up to which they are sampled one by one


def _scale_into(out3: FloatArray, s: FloatArray, v: Vec) -> None:
    """``out3[:, j] = s v_j``: three column writes (a (n, 1) * (3,) broadcast costs 3x more)."""
    np.multiply(s, v[0], out=out3[:, 0])
    np.multiply(s, v[1], out=out3[:, 1])
    np.multiply(s, v[2], out=out3[:, 2])


def _interval_constants(
    q_k: tuple[float, float, float, float], c: Vec, c_np0: tuple[float, ...]
) -> tuple[FloatArray, FloatArray, Vec, Vec]:
    """Per-interval constants of the sampled series, in plain floats but for two small arrays.

    On the interval ``E(tau) = E_k Rot(c, theta)``, whose quaternion is
    ``cos(theta/2) q_k + sin(theta/2) p_k`` with ``p_k = q_k (0, c)``; and since
    ``Rot(c, theta) c = c``, the inertial rate is ``nu C_np0 R(q_k) c``: a fixed direction.
    Returns the vector and the scalar parts of ``[q_k; p_k]`` ((2, 3) and (2,), the factors
    of one matrix product with ``[cos, sin]``), the axis and that direction.
    """
    w, x, y, z = q_k
    cx, cy, cz = c
    pw, px = -(x * cx + y * cy + z * cz), w * cx + y * cz - z * cy
    py, pz = w * cy + z * cx - x * cz, w * cz + x * cy - y * cx
    e = quat_dcm_plain(q_k)
    d = _mat_t_vec(_transpose(e), c)  # R(q_k) c
    direction = _mat_t_vec(_transpose(c_np0), d)
    return np.array([[x, y, z], [px, py, pz]]), np.array([w, pw]), c, direction


def _transpose(m: tuple[float, ...]) -> tuple[float, ...]:
    return (m[0], m[3], m[6], m[1], m[4], m[7], m[2], m[5], m[8])


def _sample(
    problem: CompiledModel,
    t_s: FloatArray,
    intervals: list[Interval],
    laws: list[_Law],
    quats: list[tuple[float, float, float, float]],
    angles0: list[float],
) -> DriftSolution:
    """Evaluate every interval's closed form on the output grid.

    The grid is sorted, so each interval's points are one slice. With few intervals holding
    points, the grid is taken in blocks: the closed forms and the rotation vectors are one
    vectorized call per block (parameters repeated per point only for the Liouville law), and
    the per-interval products are written straight into the output slices. With many, chunks
    of the grid are sampled vectorized across intervals.
    """
    start = np.array([iv.t_start_s for iv in intervals])
    bounds = np.searchsorted(t_s, start, side="left")
    bounds[0] = 0
    ends = np.append(bounds[1:], t_s.size)
    busy = np.flatnonzero(ends > bounds).tolist()
    out = OutputSeries(t_s.size)
    c_np0 = problem.c_np0
    if len(busy) > _PER_INTERVAL_LIMIT:
        _sample_across(out, t_s, start, intervals, laws, quats, angles0, c_np0)
        return out.solution(
            "analytic", t_s, problem, {"intervals": float(len(intervals))}, tuple(intervals)
        )
    consts = []
    c_np0_plain = tuple(c_np0.ravel().tolist())
    for k in busy:
        axis = intervals[k].axis
        c = (float(axis[0]), float(axis[1]), float(axis[2]))
        consts.append(_interval_constants(quats[k], c, c_np0_plain))
    lows = [int(bounds[k]) for k in busy]
    highs = [int(ends[k]) for k in busy]
    liouville = all(laws[k].elliptic is None for k in busy)
    nu0 = [laws[k].nu0 for k in busy]
    alpha = [laws[k].liouville.half_log_slope for k in busy]
    c0 = [laws[k].liouville.c0 for k in busy]
    t0 = [intervals[k].t_start_s for k in busy]
    a0 = [angles0[k] for k in busy]
    first = 0
    for block_lo in range(0, t_s.size, _SAMPLE_BLOCK):
        block_hi = min(block_lo + _SAMPLE_BLOCK, t_s.size)
        while highs[first] <= block_lo:
            first += 1
        last = first
        while last + 1 < len(busy) and lows[last + 1] < block_hi:
            last += 1
        sel = slice(first, last + 1)
        counts = [min(highs[i], block_hi) - max(lows[i], block_lo) for i in range(first, last + 1)]
        part = slice(block_lo, block_hi)
        # The output arrays are the working space: nu and theta go straight into out.nu and
        # out.angle, the quaternion's vector part into out.phi, then each is finished in place.
        nu, theta, phi = out.nu[part], out.angle[part], out.phi[part]
        if last - first < _SCALAR_LAWS or not liouville:
            # One law call per interval, with scalar parameters (the cheap closed form).
            tau = np.empty(block_hi - block_lo)
            at = 0
            for i, n in zip(range(first, last + 1), counts, strict=True):
                span = slice(at, at + n)
                grid = slice(block_lo + at, block_lo + at + n)
                np.subtract(t_s[grid], t0[i], out=tau[span])
                if liouville:
                    liouville_nu_theta_into(
                        nu0[i],
                        alpha[i],
                        c0[i],
                        tau[span],
                        nu[span],
                        theta[span],
                    )
                else:
                    nu[span], theta[span] = laws[busy[i]].nu_theta(tau[span])
                at += n
        else:
            tau = t_s[part] - np.repeat(t0[sel], counts)
            liouville_nu_theta_into(
                np.repeat(nu0[sel], counts),
                np.repeat(alpha[sel], counts),
                np.repeat(c0[sel], counts),
                tau,
                nu,
                theta,
            )
        # out.omega_i is the scratch space for cos and sin of theta / 2 until it is written:
        # each interval's quaternion q_k cos + p_k sin is then one small matrix product.
        scratch = out.omega_i[part]
        half = np.multiply(theta, 0.5, out=tau)  # tau is no longer needed
        np.cos(half, out=scratch[:, 0])
        np.sin(half, out=scratch[:, 1])
        w = half  # reused: the scalar parts of the quaternions
        at = 0
        for i, n in zip(range(first, last + 1), counts, strict=True):
            vectors, scalars = consts[i][0], consts[i][1]
            span = slice(at, at + n)
            hs = scratch[span, :2]
            np.dot(hs, vectors, out=phi[span])
            np.dot(hs, scalars, out=w[span])
            _scale_into(out.omega_p[block_lo + at : block_lo + at + n], nu[span], consts[i][2])
            at += n
        quat_rotvec_in_place(w, phi)
        at = 0
        for i, n in zip(range(first, last + 1), counts, strict=True):
            span = slice(at, at + n)
            _scale_into(scratch[span], nu[span], consts[i][3])
            at += n
        if first == last:
            theta += a0[first]
        else:
            theta += np.repeat(a0[sel], counts)
    return out.solution(
        "analytic", t_s, problem, {"intervals": float(len(intervals))}, tuple(intervals)
    )


def _sample_across(
    out: OutputSeries,
    t_s: FloatArray,
    start: FloatArray,
    intervals: list[Interval],
    laws: list[_Law],
    quats: list[tuple[float, float, float, float]],
    angles0: list[float],
    c_np0: FloatArray,
) -> None:
    """Sampling vectorized across intervals, block by block of the grid.

    The same formulas as the per-interval sampler (the quaternion ``cos(theta/2) q_k +
    sin(theta/2) p_k``, the fixed inertial direction), with each point's interval constants
    gathered by index; the blocks bound the gathered arrays.
    """
    axes = np.array([iv.axis for iv in intervals])
    nu0 = np.array([law.nu0 for law in laws])
    alpha = np.array([law.liouville.half_log_slope for law in laws])
    c0 = np.array([law.liouville.c0 for law in laws])
    elliptic = np.array([law.elliptic is not None for law in laws])
    q_start = np.array(quats)
    # p_k = q_k (0, c_k) and the inertial direction C_np0 R(q_k) c_k, for every interval.
    p_start = quat_mul(q_start, np.concatenate([np.zeros((axes.shape[0], 1)), axes], axis=1))
    direction = quat_apply(q_start, axes) @ c_np0.T
    angle_start = np.array(angles0)
    any_elliptic = bool(np.any(elliptic))
    for lo in range(0, t_s.size, _ACROSS_BLOCK):
        part = slice(lo, min(lo + _ACROSS_BLOCK, t_s.size))
        t = t_s[part]
        idx = np.searchsorted(start, t, side="right") - 1
        np.clip(idx, 0, start.size - 1, out=idx)
        tau = t - start[idx]
        nu, theta, phi = out.nu[part], out.angle[part], out.phi[part]
        if any_elliptic:
            sel = ~elliptic[idx]
            k = idx[sel]
            nu[sel], theta[sel] = liouville_nu_theta(nu0[k], alpha[k], c0[k], tau[sel])
            for j in np.unique(idx[~sel]).tolist():
                at = idx == j
                nu[at], theta[at] = laws[j].nu_theta(tau[at])
        else:
            liouville_nu_theta_into(nu0[idx], alpha[idx], c0[idx], tau, nu, theta)
        half = np.multiply(theta, 0.5, out=tau)
        ch = np.cos(half)
        sh = np.sin(half, out=half)
        np.take(q_start[:, 1:], idx, axis=0, out=phi)
        phi *= ch[:, None]
        tmp = np.take(p_start[:, 1:], idx, axis=0)
        tmp *= sh[:, None]
        phi += tmp
        w = q_start[idx, 0] * ch
        w += p_start[idx, 0] * sh
        quat_rotvec_in_place(w, phi)
        omega_p, omega_i = out.omega_p[part], out.omega_i[part]
        np.take(axes, idx, axis=0, out=omega_p)
        omega_p *= nu[:, None]  # (the gathered rows are in place already)
        np.take(direction, idx, axis=0, out=omega_i)
        omega_i *= nu[:, None]
        theta += angle_start[idx]
