"""The closed form of y'' = c0 e^y (eq. 8) against numerical solutions and quadrature."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from core.methods.analytic.liouville import (
    liouville_branch,
    liouville_nu_theta,
    liouville_s_S,
    liouville_singularity,
)

NU0 = 2.07e-6

# (name, y0', c0): one case per branch of eq. (8) and per limit the paper leaves out.
CASES = [
    ("sin", 1.0e-6, 3.0e3),  # c0 > 0, c1 < 0 (the physical regime of MODEL.md)
    ("sin", -2.0e-4, 50.0),
    ("ch", 1.0e-6, -3.0e3),  # c0 < 0
    ("ch", -3.0e-3, -1.0e1),  # large |k tau|: hyperbolic closed form, not the series
    ("sh", 1.0e-3, 1.0e-1),  # c0 > 0, c1 > 0
    ("sh", -1.0e-3, 1.0e-1),
    ("exponential", 2.0e-5, 0.0),  # c0 = 0: nu0 exp(y0' t)
    ("exponential", -4.0e-3, 0.0),  # decaying, |y0' tau| up to 4
    ("exponential", 0.0, 0.0),  # constant
    ("rational", 1.0e-5, (1.0e-5) ** 2 / (2 * NU0)),  # c1 = 0: 2 / (c0 (t - c2)^2)
]


def _numerical(dy0: float, c0: float, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    def rhs(_t: float, z: np.ndarray) -> list[float]:
        return [z[1], c0 * math.exp(z[0]), math.exp(z[0])]

    sol = solve_ivp(
        rhs,
        (0.0, tau[-1]),
        [math.log(NU0), dy0, 0.0],
        method="DOP853",
        rtol=1e-13,
        atol=1e-22,
        t_eval=tau,
    )
    assert sol.success
    return np.exp(sol.y[0]), sol.y[2]


def _horizon(dy0: float, c0: float) -> float:
    tau_star = liouville_singularity(NU0, 0.5 * dy0, c0)
    return min(1.0e3, 0.9 * tau_star)


@pytest.mark.parametrize(("branch", "dy0", "c0"), CASES)
def test_branch_matches_numerical_solution(branch: str, dy0: float, c0: float) -> None:
    alpha = 0.5 * dy0
    assert liouville_branch(0.0, NU0, alpha, c0)[0] == branch or (
        dy0 == 0.0 and branch == "exponential"
    )
    tau = np.linspace(0.0, _horizon(dy0, c0), 201)
    nu, theta = liouville_nu_theta(NU0, alpha, c0, tau)
    nu_ref, theta_ref = _numerical(dy0, c0, tau)
    # The integrator runs at rtol 1e-13 on ln(nu); growth near a blow-up amplifies it by at
    # most ~10 over these horizons (0.9 of the time to the singularity), hence 1e-10.
    np.testing.assert_allclose(nu, nu_ref, rtol=1e-10)
    np.testing.assert_allclose(theta, theta_ref, rtol=1e-10, atol=1e-300)


@pytest.mark.parametrize(("branch", "dy0", "c0"), CASES)
def test_rotation_angle_is_the_integral_of_nu(branch: str, dy0: float, c0: float) -> None:
    alpha = 0.5 * dy0
    t_end = _horizon(dy0, c0)
    for tau in (0.1 * t_end, 0.5 * t_end, t_end):
        value, _err = quad(
            lambda s: float(liouville_nu_theta(NU0, alpha, c0, np.array([s]))[0][0]),
            0.0,
            tau,
            epsabs=0.0,
            epsrel=1e-13,
        )
        theta = liouville_nu_theta(NU0, alpha, c0, np.array([tau]))[1][0]
        assert theta == pytest.approx(value, rel=1e-11)  # quad converges to ~1e-13


@pytest.mark.parametrize(("branch", "dy0", "c0"), [c for c in CASES if c[0] in ("ch", "sh", "sin")])
def test_paper_constants_reproduce_nu(branch: str, dy0: float, c0: float) -> None:
    """The reported c1, c2 put into the paper's own formulas (8) give the same nu(t)."""
    t0 = 123.0
    name, c1, c2 = liouville_branch(t0, NU0, 0.5 * dy0, c0)
    assert name == branch and c1 is not None and c2 is not None
    t = t0 + np.linspace(0.0, _horizon(dy0, c0), 11)
    beta = math.sqrt(2.0 * abs(c0))
    if branch == "ch":
        w = math.sqrt(c1) * beta * (t - c2)
        paper = c1 / np.cosh(w / 2) ** 2
    elif branch == "sh":
        w = math.sqrt(c1) * beta * (t - c2)
        paper = c1 / np.sinh(w / 2) ** 2
    else:  # nu = -c1 sin^-2(i W / 2), i W = |c1|^(1/2) beta (t - c2)
        iw = math.sqrt(-c1) * beta * (t - c2)
        paper = -c1 / np.sin(iw / 2) ** 2
    nu, _ = liouville_nu_theta(NU0, 0.5 * dy0, c0, t - t0)
    # The paper's forms subtract nearly equal numbers (c2 is far from t0): 1e-8 relative.
    np.testing.assert_allclose(paper, nu, rtol=1e-8)


def test_no_precision_lost_across_the_series_switch(monkeypatch: pytest.MonkeyPatch) -> None:
    """Series and cosh/cos evaluations agree where they hand over (|q tau^2| = 0.1)."""
    import core.methods.analytic.liouville as lv

    for c0 in (-1.0e1, 1.0e1):
        alpha = 1.0e-3
        q = alpha**2 - 0.5 * c0 * NU0
        tau = math.sqrt(0.1 / abs(q)) * np.array([0.9, 1.0, 1.1])
        monkeypatch.setattr(lv, "_SERIES_LIMIT", 1.0)  # all by series
        s_series, big_series = liouville_s_S(NU0, alpha, c0, tau)
        monkeypatch.setattr(lv, "_SERIES_LIMIT", 0.0)  # all closed form
        s_closed, big_closed = liouville_s_S(NU0, alpha, c0, tau)
        np.testing.assert_allclose(s_series, s_closed, rtol=1e-14)
        np.testing.assert_allclose(big_series, big_closed, rtol=1e-14)


@pytest.mark.parametrize("tiny", [1e-300, 1e-30, 1e-18])
def test_limits_c0_to_zero_and_c1_to_zero_are_continuous(tiny: float) -> None:
    tau = np.linspace(0.0, 1e3, 11)
    dy0 = 3.0e-5
    exp_nu, exp_theta = liouville_nu_theta(NU0, 0.5 * dy0, 0.0, tau)
    np.testing.assert_allclose(exp_nu, NU0 * np.exp(dy0 * tau), rtol=1e-14)
    np.testing.assert_allclose(exp_theta, NU0 * np.expm1(dy0 * tau) / dy0, rtol=1e-14)
    for sign in (1.0, -1.0):
        nu, theta = liouville_nu_theta(NU0, 0.5 * dy0, sign * tiny, tau)
        np.testing.assert_allclose(nu, exp_nu, rtol=1e-12)
        np.testing.assert_allclose(theta, exp_theta, rtol=1e-12)
    c0_rational = dy0**2 / (2 * NU0)  # q = 0 exactly in exact arithmetic
    rational = NU0 / (1 - 0.5 * dy0 * tau) ** 2
    for rel in (tiny, -tiny):
        nu, _ = liouville_nu_theta(NU0, 0.5 * dy0, c0_rational * (1 + rel), tau)
        np.testing.assert_allclose(nu, rational, rtol=1e-12)


def test_singularity_is_where_nu_blows_up() -> None:
    for dy0, c0 in [(1.0e-6, 3.0e3), (1.0e-3, 1.0e-1), (1.0e-5, (1.0e-5) ** 2 / (2 * NU0))]:
        tau_star = liouville_singularity(NU0, 0.5 * dy0, c0)
        assert math.isfinite(tau_star)
        s, _ = liouville_s_S(NU0, 0.5 * dy0, c0, np.array([tau_star]))
        assert abs(s[0]) < 1e-9
    assert liouville_singularity(NU0, 0.5e-6, -3.0e3) == math.inf  # ch: never
    assert liouville_singularity(NU0, -1e-5, 0.0) == math.inf  # decaying exponential


def _random_laws(count: int, seed: int) -> list[tuple[float, float, float, float]]:
    """(nu0, alpha, c0, tau_max) across every branch, up to 90 % of the time to a blow-up."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        nu0 = 10 ** rng.uniform(-8, -5)
        alpha = rng.normal() * 10 ** rng.uniform(-8, -2)
        c0 = rng.normal() * 10 ** rng.uniform(-6, 2) * (rng.uniform() > 0.05)
        tau_max = min(0.9 * liouville_singularity(nu0, alpha, c0), 10 ** rng.uniform(-2, 5))
        out.append((nu0, alpha, c0, tau_max))
    return out


def test_scalar_and_in_place_forms_match_the_array_form() -> None:
    """The analytic loop's plain-float law and the in-place sampler against the array form:
    a few ulps (2e-15 relative where the in-place form takes cos/sin instead of the series)."""
    from core.methods.analytic.liouville import (
        liouville_nu_theta_into,
        liouville_nu_theta_scalar,
    )

    for nu0, alpha, c0, tau_max in _random_laws(600, 11):
        tau = np.linspace(0.0, tau_max, 33)
        nu, theta = liouville_nu_theta(nu0, alpha, c0, tau)
        scalar = np.array([liouville_nu_theta_scalar(nu0, alpha, c0, float(x)) for x in tau])
        np.testing.assert_allclose(scalar[:, 0], nu, rtol=2e-15)
        np.testing.assert_allclose(scalar[:, 1], theta, rtol=2e-15, atol=1e-300)
        into_nu, into_theta = np.empty(tau.size), np.empty(tau.size)
        liouville_nu_theta_into(nu0, alpha, c0, tau, into_nu, into_theta)
        np.testing.assert_allclose(into_nu, nu, rtol=5e-15)
        np.testing.assert_allclose(into_theta, theta, rtol=5e-15, atol=1e-300)
        # Per-point parameters (the sampler's repeated form).
        full = np.full(tau.size, 1.0)
        liouville_nu_theta_into(nu0 * full, alpha * full, c0 * full, tau, into_nu, into_theta)
        np.testing.assert_allclose(into_nu, nu, rtol=2e-15)
