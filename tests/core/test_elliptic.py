"""Eq. (7) in closed form (core.methods.analytic.elliptic) against numerical integration,
quadrature and eq. (8)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad, solve_ivp
from scipy.special import ellipk

from core.errors import InputError
from core.methods.analytic.elliptic import EllipticSolution, identify_coefficients, solve_elliptic

NU0 = 2.07e-6  # rad/s, MODEL.md section 5

# DOP853 at rtol 1e-12 keeps the global relative error of nu and theta at or below ~4e-11 on
# every horizon below (measured during development against a 60-digit Taylor integration, which
# also put the closed form itself at <= 2e-13). The bound is the reference's, with a margin.
IVP_RTOL = 2e-10


def from_energy(nu0: float, y1: float, r: float, p: float) -> tuple[float, ...]:
    """``(nu0, dnu0, r, h, p)`` with ``y0' = y1`` and ``h`` the energy of the initial data."""
    return nu0, y1 * nu0, r, 0.5 * y1 * y1 - r * nu0 - p / nu0, p


def from_roots(nu0: float, r: float, e_a: float, e_b: float, direction: int) -> tuple[float, ...]:
    """Data of ``f = 2 r nu (nu - e_a)(nu - e_b)`` at ``nu0``, moving up (+1) or down (-1)."""
    f0 = 2.0 * r * nu0 * (nu0 - e_a) * (nu0 - e_b)
    assert f0 >= 0.0
    return nu0, direction * math.sqrt(f0), r, -r * (e_a + e_b), r * e_a * e_b


def physical(y1: float, r: float, p_rel: float) -> tuple[float, ...]:
    """MODEL.md magnitudes; ``p`` relative to ``|r| nu0^2`` (its weight against ``r`` in (B))."""
    return from_energy(NU0, y1, r, p_rel * abs(r) * NU0**2)


def integrate(data: tuple[float, ...], tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``nu`` and ``theta`` from (B), ``nu'' = 3 r nu^2 + 2 h nu + p``, by DOP853."""
    nu0, dnu0, r, h, p = data

    def rhs(_t: float, z: np.ndarray) -> list[float]:
        return [z[1], 3.0 * r * z[0] ** 2 + 2.0 * h * z[0] + p, z[0]]

    sol = solve_ivp(
        rhs,
        (0.0, float(tau[-1])),
        [nu0, dnu0, 0.0],
        method="DOP853",
        rtol=1e-12,
        atol=[1e-30, 1e-40, 1e-30],  # tiny against nu ~ 1e-6: the relative tolerance rules
        t_eval=tau,
    )
    assert sol.success
    return sol.y[0], sol.y[2]


def event_time(rhs, y0: list[float], t_max: float) -> float:  # type: ignore[no-untyped-def]
    """First zero of the first component of a regular ODE (a singularity of ``nu``)."""

    def hit(_t: float, z: np.ndarray) -> float:
        return float(z[0])

    hit.terminal = True  # type: ignore[attr-defined]
    sol = solve_ivp(
        rhs, (0.0, t_max), y0, method="DOP853", rtol=1e-12, atol=1e-14 * abs(y0[0]), events=hit
    )
    assert sol.t_events[0].size == 1, "no singularity found numerically"
    return float(sol.t_events[0][0])


def blow_up_time(data: tuple[float, ...], t_max: float) -> float:
    """``u = nu^(-1/2)`` obeys ``u'' = (h/2) u + p u^3``, regular through a blow-up of ``nu``."""
    nu0, dnu0, r, h, p = data
    return event_time(
        lambda _t, z: [z[1], 0.5 * h * z[0] + p * z[0] ** 3],
        [nu0**-0.5, -0.5 * dnu0 * nu0**-1.5],
        t_max,
    )


def zero_time(data: tuple[float, ...], t_max: float) -> float:
    """``w = nu^(1/2)`` obeys ``w'' = r w^3 + (h/2) w``; a simple zero of ``f`` is a sign change."""
    nu0, dnu0, r, h, p = data
    return event_time(
        lambda _t, z: [z[1], r * z[0] ** 3 + 0.5 * h * z[0]],
        [nu0**0.5, 0.5 * dnu0 * nu0**-0.5],
        t_max,
    )


def liouville(nu0: float, dnu0: float, r: float, tau: np.ndarray) -> tuple[np.ndarray, ...]:
    """Eq. (8) (``p = 0``): ``nu = nu0 / s^2``, ``s = C - (y0'/2) S``, ``theta = nu0 S / s``."""
    y1 = dnu0 / nu0
    q = (y1 * y1 - 2.0 * r * nu0) / 4.0
    k = math.sqrt(abs(q))
    if q > 0:
        c, s_big = np.cosh(k * tau), np.sinh(k * tau) / k
    elif q < 0:
        c, s_big = np.cos(k * tau), np.sin(k * tau) / k
    else:
        c, s_big = np.ones_like(tau), tau
    s = c - 0.5 * y1 * s_big
    return nu0 / s**2, nu0 * s_big / s


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a / b - 1.0)))


# (data, horizon s, representation): every root configuration and direction, the near-Liouville
# regime of MODEL.md (p of relative size 0, 1e-10, 1e-6, 1e-3, both signs) and the r -> 0 limits.
CASES = [
    pytest.param(physical(1e-6, 1.0, 0.0), 1e3, "unbounded-cs2", id="sin-p0"),
    pytest.param(physical(1e-6, 1.0, 1e-10), 1e3, "unbounded-cs2", id="sin-p1e-10"),
    pytest.param(physical(1e-6, 1.0, -1e-10), 1e3, "unbounded-cs2", id="sin-p-1e-10"),
    pytest.param(physical(-1e-5, 10.0, 1e-6), 1e3, "unbounded-cs2", id="sin-p1e-6-r10"),
    pytest.param(physical(1e-7, 1e-3, -1e-6), 1e3, "unbounded-cs2", id="sin-p-1e-6-r1e-3"),
    pytest.param(physical(-3e-6, 1.0, 1e-3), 1e3, "unbounded-cs2", id="sin-p1e-3"),
    pytest.param(physical(2e-3, 0.1, 1e-6), 3e3, "unbounded-cs2", id="sh-p1e-6"),
    pytest.param(physical(1e-6, -1.0, -1e-6), 1e3, "bounded-cn2", id="ch-p-1e-6"),
    pytest.param(physical(-3e-3, -10.0, 1e-10), 5e2, "bounded-cn2", id="ch-decay-p1e-10"),
    pytest.param(from_roots(NU0, 1.0, 1.5 * NU0, 3 * NU0, 1), 1e5, "bounded-sn2", id="sn2-up"),
    pytest.param(from_roots(NU0, 1.0, 1.5 * NU0, 3 * NU0, -1), 1e5, "bounded-sn2", id="sn2-down"),
    pytest.param(from_roots(NU0, -1.0, 0.5 * NU0, 2 * NU0, -1), 2e4, "bounded-cn2", id="cn2-a>0"),
    pytest.param(from_roots(NU0, -1.0, -0.5 * NU0, 2 * NU0, 1), 1e5, "bounded-cn2", id="cn2-a=0"),
    pytest.param(
        from_roots(NU0, 1.0, -0.5 * NU0, -2 * NU0, -1), 1e5, "unbounded-cs2", id="cs2-a=0"
    ),
    pytest.param(
        from_roots(NU0, 1.0, 0.5 * NU0, 0.9 * NU0, -1), 1e5, "unbounded-cs2", id="cs2-a>0"
    ),
    pytest.param(from_roots(NU0, 1.0, 0.2 * NU0, NU0, 0), 1e5, "unbounded-cs2", id="cs2-at-root"),
    pytest.param(from_roots(NU0, -1.0, 0.5 * NU0, NU0, 0), 1e5, "bounded-cn2", id="cn2-at-top"),
    pytest.param(from_energy(NU0, -1e-6, 1.0, NU0**2), 1e5, "unbounded-cs2nd2", id="complex-down"),
    pytest.param(from_energy(NU0, 1e-3, 1.0, NU0**2), 1e5, "unbounded-cs2nd2", id="complex-up"),
    pytest.param(from_energy(NU0, 1e-6, 0.0, 1e-12 * NU0), 3e6, "bounded-sn2", id="r0-oscillating"),
    pytest.param(from_energy(NU0, 3e-4, 0.0, 1e-8 * NU0), 1e4, "unbounded-sinh2", id="r0-sinh"),
    pytest.param(from_energy(NU0, 3e-4, 0.0, 0.0), 1e4, "exponential", id="r0-p0"),
    pytest.param(from_energy(NU0, 3e-4, 1e-12, 1e-8 * NU0), 1e4, "unbounded-cs2", id="r1e-12"),
]


@pytest.mark.parametrize(("data", "horizon", "kind"), CASES)
def test_matches_numerical_integration(data: tuple[float, ...], horizon: float, kind: str) -> None:
    sol = solve_elliptic(*data)
    assert sol.kind == kind
    t_end = min(horizon, 0.9 * sol.tau_singular_s)
    tau = np.linspace(0.0, t_end, 41)[1:]
    nu_ref, theta_ref = integrate(data, tau)
    assert rel(sol.nu(tau), nu_ref) < IVP_RTOL
    assert rel(sol.theta(tau), theta_ref) < IVP_RTOL


@pytest.mark.parametrize(
    "data",
    [
        pytest.param(physical(1e-6, 1.0, 1e-6), id="sin"),
        pytest.param(physical(2e-3, 0.1, -1e-3), id="sh"),
        pytest.param(from_roots(NU0, -1.0, -0.5 * NU0, 2 * NU0, 1), id="cn2"),
        pytest.param(from_energy(NU0, -1e-6, 1.0, NU0**2), id="complex"),
        pytest.param(from_energy(NU0, 1e-6, 0.0, 1e-12 * NU0), id="r0"),
    ],
)
def test_theta_is_the_integral_of_nu(data: tuple[float, ...]) -> None:
    sol = solve_elliptic(*data)
    t_end = min(1e4, 0.9 * sol.tau_singular_s)
    for tau in (1e-6 * t_end, 1e-2 * t_end, 0.3 * t_end, t_end):
        want, err = quad(lambda t: float(sol.nu(t)), 0.0, tau, epsabs=0.0, epsrel=1e-13, limit=200)
        # quad's estimate is ~1e-15 relative; the antiderivatives are exact to ~1e-15 too
        assert abs(sol.theta(tau) / want - 1.0) < 1e-12 + err / want


@pytest.mark.parametrize(
    "data",
    [
        pytest.param(physical(1e-6, 1.0, 0.0), id="sin-p0"),
        pytest.param(physical(1e-6, 1.0, 1e-6), id="sin-p1e-6"),
        pytest.param(physical(-1e-5, 10.0, -1e-3), id="sin-p-1e-3"),
        pytest.param(physical(2e-3, 0.1, 1e-10), id="sh"),
        pytest.param(from_roots(NU0, 1.0, -0.5 * NU0, -2 * NU0, 1), id="cs2"),
        pytest.param(from_energy(NU0, 1e-3, 1.0, NU0**2), id="complex"),
    ],
)
def test_blow_up_time(data: tuple[float, ...]) -> None:
    sol = solve_elliptic(*data)
    assert sol.singularity == "blow-up"
    want = blow_up_time(data, 10.0 * sol.tau_singular_s)
    # event location at rtol 1e-12 on a regular ODE: ~1e-11 relative
    assert abs(sol.tau_singular_s / want - 1.0) < 1e-9
    assert math.isnan(sol.nu(sol.tau_singular_s)) and math.isnan(sol.theta(1.01 * want))
    assert sol.nu(0.999 * want) > 1e5 * NU0


@pytest.mark.parametrize(
    "data",
    [
        pytest.param(from_roots(NU0, 1.0, 1.5 * NU0, 3 * NU0, 1), id="sn2-after-top"),
        pytest.param(from_roots(NU0, 1.0, 1.5 * NU0, 3 * NU0, -1), id="sn2-down"),
        pytest.param(from_roots(NU0, -1.0, -0.5 * NU0, 2 * NU0, 1), id="cn2"),
        pytest.param(from_roots(NU0, -1.0, -0.05 * NU0, 2 * NU0, -1), id="ch-like"),
        pytest.param(from_roots(NU0, 1.0, -0.5 * NU0, -2 * NU0, -1), id="cs2"),
        pytest.param(from_energy(NU0, -1e-6, 1.0, NU0**2), id="complex"),
        pytest.param(from_energy(NU0, 1e-6, 0.0, 1e-12 * NU0), id="r0"),
    ],
)
def test_zero_time(data: tuple[float, ...]) -> None:
    sol = solve_elliptic(*data)
    assert sol.singularity == "zero"
    want = zero_time(data, 10.0 * sol.tau_singular_s)
    assert abs(sol.tau_singular_s / want - 1.0) < 1e-9
    assert sol.nu(0.9999 * want) < 1e-6 * NU0


def test_zero_after_near_liouville_decay() -> None:
    # ch branch with p > 0 of relative size 1e-9: nu decays like sech^2 for ~10 e-folds, then
    # touches 0 at a simple root of f, where nu'' = p: nu = (p / 2) (tau* - tau)^2 (1 + O(delta)).
    # (Integrating an ODE through that decay loses the digits to the growing mode: the 60-digit
    # Taylor integration used during development agreed with these values to 1e-15.)
    data = from_roots(NU0, -1.0, -1e-9 * NU0, 2 * NU0, -1)
    sol = solve_elliptic(*data)
    assert sol.singularity == "zero"
    p = data[4]
    for delta, second_order in ((10.0, 7e-5), (1.0, 7e-7)):
        ratio = sol.nu(sol.tau_singular_s - delta) / (0.5 * p * delta**2)
        assert abs(ratio - 1.0) == pytest.approx(second_order, rel=0.05)


@pytest.mark.parametrize(
    "data",
    [
        pytest.param(physical(1e-6, -1.0, 0.0), id="ch-p0"),
        pytest.param(from_roots(NU0, -1.0, 0.5 * NU0, 2 * NU0, 1), id="cn2-a>0"),
        pytest.param(from_roots(NU0, -1.0, 1e-9 * NU0, 2 * NU0, -1), id="ch-p<0"),
        pytest.param(physical(3e-4, 0.0, 1e-8), id="r0-sinh"),
    ],
)
def test_no_singularity(data: tuple[float, ...]) -> None:
    sol = solve_elliptic(*data)
    assert sol.tau_singular_s == math.inf and sol.singularity == "none"
    assert np.all(np.isfinite(sol.nu(np.array([1e3, 1e5]))))


def test_bounded_orbit_is_periodic_over_several_periods() -> None:
    e_out, a, b = 0.0, 0.5 * NU0, 2.0 * NU0  # r < 0: oscillation in [a, b], third root below
    data = from_roots(NU0, -1.0, a, b, -1)
    sol = solve_elliptic(*data)
    m = (b - a) / (b - e_out)  # independent of the module: x = a + (b - a) cn^2(omega t | m)
    period = 2.0 * float(ellipk(m)) / math.sqrt(1.0 * (b - e_out) / 2.0)
    tau = np.linspace(0.0, period, 17)
    for n in (1, 3, 7):
        # rounding of n * period itself (1e-16 relative) is all that separates them
        assert rel(sol.nu(tau + n * period), sol.nu(tau)) < 1e-12
        shifted = sol.theta(tau[1:] + n * period)
        assert rel(shifted, sol.theta(tau[1:]) + n * sol.theta(period)) < 1e-12
    long = np.linspace(0.0, 5 * period, 51)[1:]
    nu_ref, theta_ref = integrate(data, long)
    assert rel(sol.nu(long), nu_ref) < IVP_RTOL
    assert rel(sol.theta(long), theta_ref) < IVP_RTOL
    fine = sol.nu(np.linspace(0.0, period, 2001))
    assert np.min(fine) == pytest.approx(a, rel=1e-6) and np.max(fine) == pytest.approx(b, rel=1e-6)


@pytest.mark.parametrize(
    "y1_r",
    [
        pytest.param((1e-6, 1.0), id="sin"),
        pytest.param((-2e-4, 50.0), id="sin-fast"),
        pytest.param((2e-3, 0.1), id="sh"),
        pytest.param((-2e-3, 0.1), id="sh-decaying"),
        pytest.param((1e-6, -1.0), id="ch"),
        pytest.param((-3e-3, -10.0), id="ch-decaying"),
        pytest.param((-3e-3, -1e-3), id="ch-far-top"),  # top ~ 2000 nu0: sech^2 tail from t = 0
    ],
)
def test_liouville_limit(y1_r: tuple[float, float]) -> None:
    y1, r = y1_r
    base = solve_elliptic(*physical(y1, r, 0.0))
    t_end = min(1e3, 0.9 * base.tau_singular_s)
    tau = np.linspace(0.0, t_end, 41)[1:]
    nu_l, theta_l = liouville(NU0, y1 * NU0, r, tau)
    # p = 0 is eq. (8): two closed forms, both exact to rounding
    assert rel(base.nu(tau), nu_l) < 1e-13
    assert rel(base.theta(tau), theta_l) < 1e-13
    # p -> 0 is smooth although the double root at 0 splits to opposite sides for p >< 0:
    # the difference quotients for +p, -p and 2p agree to O(p), up to the rounding floor of a
    # quotient: ~1e-14 relative error of nu / 1e-8 = 1e-6
    slopes = []
    for p_rel in (1e-8, -1e-8, 2e-8):
        nu_p = solve_elliptic(*physical(y1, r, p_rel)).nu(tau)
        slopes.append((nu_p - nu_l) / (p_rel * nu_l))
    scale = np.max(np.abs(slopes[0])) + 1e-300
    assert np.max(np.abs(slopes[0] - slopes[1])) < 1e-4 * scale + 2e-6
    assert np.max(np.abs(slopes[0] - slopes[2])) < 1e-4 * scale + 2e-6
    for p_rel in (1e-10, -1e-10):
        nu_p, theta_p = solve_elliptic(*physical(y1, r, p_rel)).nu_theta(tau)
        assert rel(nu_p, nu_l) < 1e-9 * (1.0 + scale)
        assert rel(theta_p, theta_l) < 1e-9 * (1.0 + scale)


@pytest.mark.parametrize("r_tiny", [1e-20, -1e-20])
@pytest.mark.parametrize(
    ("nu0", "y1", "p", "kind"),
    [
        pytest.param(NU0, 3e-4, 1e-8 * NU0, "unbounded-sinh2", id="growing"),
        pytest.param(NU0, -3e-4, 1e-8 * NU0, "unbounded-sinh2", id="decaying-to-zero"),
        pytest.param(NU0, -3e-4, -1e-8 * NU0, "unbounded-sinh2", id="decaying-to-root"),
        # binary fractions: h = y0'^2 / 2 - p / nu0 = 0 exactly
        pytest.param(2.0**-19, -(2.0**-12), 2.0**-44, "parabolic", id="parabola-to-zero"),
    ],
)
def test_r_to_zero_limit(nu0: float, y1: float, p: float, kind: str, r_tiny: float) -> None:
    # |r| nu0 ~ 2e-26 against y0'^2 ~ 1e-7: over this horizon the cubic term moves nu by ~1e-19,
    # so the orbit with a root near +-1e19 nu0 (pole or cn^2 kernel, m within 1e-19 of 1) must
    # equal the r = 0 law (sinh^2, or the parabola (1 + y0' tau / 2)^2) to rounding, also deep
    # in the decay and next to the zero (relative error 1e-16 tau* / (tau* - tau) there).
    exact = solve_elliptic(*from_energy(nu0, y1, 0.0, p))
    near = solve_elliptic(*from_energy(nu0, y1, r_tiny, p))
    assert exact.kind == kind and near.kind != kind
    if exact.singularity == "zero":
        assert near.singularity == "zero"
        assert near.tau_singular_s == pytest.approx(exact.tau_singular_s, rel=1e-13)
    t_end = min(1e4, exact.tau_singular_s)
    tau = t_end * np.concatenate([np.linspace(0.0, 0.9, 10)[1:], 1.0 - np.logspace(-2, -5, 4)])
    assert rel(near.nu(tau), exact.nu(tau)) < 1e-10
    assert rel(near.theta(tau), exact.theta(tau)) < 1e-12
    if kind == "parabolic":
        np.testing.assert_allclose(exact.nu(tau), nu0 * (1.0 + 0.5 * y1 * tau) ** 2, rtol=1e-14)


def test_elementary_kinds() -> None:
    tau = np.linspace(0.0, 1.5, 7)
    # triple root at 0: nu = nu0 / (1 - y0' tau / 2)^2, blow-up at 2 / y0'
    sol = solve_elliptic(2.0, 2.0, 0.25, 0.0, 0.0)
    assert sol.kind == "rational" and sol.tau_singular_s == pytest.approx(2.0, rel=1e-15)
    np.testing.assert_allclose(sol.nu(tau), 2.0 / (1.0 - 0.5 * tau) ** 2, rtol=1e-15)
    np.testing.assert_allclose(sol.theta(tau), 2.0 * tau / (1.0 - 0.5 * tau), rtol=1e-15)
    # r = h = 0: nu'' = p, a parabola touching 0 at -2 nu0 / nu0'
    sol = solve_elliptic(1.0, -1.0, 0.0, 0.0, 0.5)
    assert sol.kind == "parabolic" and sol.singularity == "zero"
    assert sol.tau_singular_s == pytest.approx(2.0, rel=1e-15)
    np.testing.assert_allclose(sol.nu(tau), (1.0 - 0.5 * tau) ** 2, rtol=1e-15)
    # equilibrium at a double root of f
    sol = solve_elliptic(NU0, 0.0, 3.0, -2 * 3.0 * NU0, 3.0 * NU0**2)
    assert sol.kind == "constant" and sol.tau_singular_s == math.inf
    assert np.all(sol.nu(tau * 1e3) == NU0)
    np.testing.assert_allclose(sol.theta(tau * 1e3), NU0 * tau * 1e3, rtol=1e-15)


def test_backward_time_is_the_reversed_orbit() -> None:
    data = physical(3e-6, 1.0, 1e-6)
    fwd = solve_elliptic(*data)
    rev = solve_elliptic(data[0], -data[1], *data[2:])
    tau = np.linspace(0.0, 0.9 * min(fwd.tau_singular_s, rev.tau_singular_s), 9)
    assert rel(fwd.nu(-tau[1:]), rev.nu(tau[1:])) < 1e-13
    assert rel(-fwd.theta(-tau[1:]), rev.theta(tau[1:])) < 1e-13


def test_shapes_and_scalars() -> None:
    sol = solve_elliptic(*physical(1e-6, 1.0, 1e-6))
    grid = np.linspace(0.0, 500.0, 12).reshape(3, 4)
    assert sol.nu(grid).shape == (3, 4) and sol.theta(grid).shape == (3, 4)
    assert np.ndim(sol.nu(100.0)) == 0
    nu, theta = sol.nu_theta(grid)
    assert np.array_equal(nu, sol.nu(grid)) and np.array_equal(theta, sol.theta(grid))
    assert isinstance(sol, EllipticSolution) and sol.theta(0.0) == 0.0
    assert sol.nu(0.0) == pytest.approx(NU0, rel=1e-15)


@pytest.mark.parametrize(
    "rhp",
    [
        pytest.param((1.0, -NU0, 1e-6 * NU0**2), id="physical"),
        pytest.param((-10.0, 5e-5, -3e-3 * NU0**2), id="r<0"),
        pytest.param((1e-3, 2e-8, 0.4 * NU0**2 * 1e-3), id="small-r"),
        pytest.param((0.0, 1e-8, 0.0), id="exponential"),
        pytest.param((2.0, -2.0 * NU0, 0.0), id="liouville"),
    ],
)
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_identify_round_trip(rhp: tuple[float, float, float], sign: float) -> None:
    r, h, p = rhp
    nu = 1.3 * NU0
    f = 2.0 * r * nu**3 + 2.0 * h * nu**2 + 2.0 * p * nu
    d1 = sign * math.sqrt(f)
    d2 = 3.0 * r * nu**2 + 2.0 * h * nu + p
    d3 = (6.0 * r * nu + 2.0 * h) * d1
    got = identify_coefficients(nu, d1, d2, d3)
    assert got is not None
    # each coefficient to rounding of the largest term of (B), r nu^2 + h nu + p
    scale = abs(r) * nu**2 + abs(h) * nu + abs(p)
    for want, have, weight in zip((r, h, p), got, (nu**2, nu, 1.0), strict=True):
        assert abs(have - want) * weight < 1e-12 * scale
    sol = solve_elliptic(nu, d1, *got)  # consistent by construction
    assert sol.nu(0.0) == pytest.approx(nu, rel=1e-15)


def test_identify_reports_the_singular_system() -> None:
    assert identify_coefficients(NU0, 0.0, 1e-12, 1e-18) is None
    assert identify_coefficients(NU0, 0.0, 0.0, 0.0) is None
    # |y0'| = 1e-9 / s against a rate scale sqrt(|nu''| / nu) = 1e-3 / s: ratio 1e-6
    assert identify_coefficients(NU0, 1e-9 * NU0, 1e-6 * NU0, 0.0) is None
    assert identify_coefficients(NU0, 1e-9 * NU0, 1e-6 * NU0, 0.0, rtol=1e-7) is not None


@pytest.mark.parametrize(
    ("call", "name"),
    [
        (lambda: solve_elliptic(0.0, 1.0, 1.0, 0.0, 0.0), "nu0"),
        (lambda: solve_elliptic(-1.0, 1.0, 1.0, 0.0, 0.0), "nu0"),
        (lambda: solve_elliptic(1.0, math.nan, 1.0, 0.0, 0.0), "dnu0"),
        (lambda: solve_elliptic(1.0, 1.0, math.inf, 0.0, 0.0), "r"),
        (lambda: solve_elliptic(1.0, 1.0, 1.0, 5.0, 0.0), "h"),
        (lambda: solve_elliptic(1.0, 1.0, -1.0, 1.5, 0.0).nu(math.nan), "tau"),
        (lambda: identify_coefficients(-1.0, 1.0, 1.0, 1.0), "nu"),
        (lambda: identify_coefficients(1.0, 1.0, math.inf, 1.0), "d2"),
    ],
)
def test_bad_input_names_the_parameter(call, name: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(InputError) as info:
        call()
    assert info.value.parameter == name
    assert isinstance(info.value, ValueError)


@settings(max_examples=25, deadline=None)
@given(
    nu0=st.floats(1e-6, 5e-6),
    y1_exp=st.floats(-7.0, -5.0),
    y1_sign=st.sampled_from([1.0, -1.0]),
    r_exp=st.floats(-3.0, 1.0),
    r_sign=st.sampled_from([1.0, -1.0]),
    p_exp=st.one_of(st.just(-math.inf), st.floats(-12.0, -2.0)),
    p_sign=st.sampled_from([1.0, -1.0]),
)
def test_random_physical_inputs(
    nu0: float,
    y1_exp: float,
    y1_sign: float,
    r_exp: float,
    r_sign: float,
    p_exp: float,
    p_sign: float,
) -> None:
    r = r_sign * 10.0**r_exp
    p = p_sign * 10.0**p_exp * abs(r) * nu0**2
    data = from_energy(nu0, y1_sign * 10.0**y1_exp, r, p)
    sol = solve_elliptic(*data)
    t_end = min(1e3, 0.5 * sol.tau_singular_s)
    # On a decay (the ch branch) the error of any forward integration grows like rtol times
    # (nu0 / nu)^~1.3 (the growing mode): compare only while nu >= nu0 / 20.
    fine = np.linspace(0.0, t_end, 201)
    low = np.nonzero(sol.nu(fine) < 0.05 * nu0)[0]
    if low.size:
        t_end = fine[max(low[0] - 1, 1)]
    tau = np.linspace(0.0, t_end, 11)[1:]
    nu_ref, theta_ref = integrate(data, tau)
    assert rel(sol.nu(tau), nu_ref) < IVP_RTOL
    assert rel(sol.theta(tau), theta_ref) < IVP_RTOL
