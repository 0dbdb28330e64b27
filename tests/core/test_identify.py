"""Identification (core.identify) against synthetic benches made by the ``numerical`` method.

Truth: bench-typical coefficients (bias 0.01-1 deg/h, mass unbalance 0.1-1 deg/h/g, anisoelastic
0.01-0.1 deg/h/g^2); readings: the DOP853 reference's drift angles plus Gaussian noise of a known
sigma. The fit uses another solver (picard) and another integration (its own quadrature), so
agreement is a check of the whole chain, not of one code with itself.
"""

from __future__ import annotations

import dataclasses
import math
from functools import lru_cache

import numpy as np
import pytest

import core
import core.identify.forward
from core import identify as ci

DEG_H = math.pi / 180.0 / 3600.0
G0 = core.STANDARD_GRAVITY_M_S2
SITE = core.GeodeticSite(latitude_rad=math.radians(47.23))
SIGMA = 5e-6  # rad, about 1 arcsec
T_READ = np.arange(1.0, 31.0) * 60.0  # 30 min, one reading a minute

LINEAR5 = ((0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (0, 0, 2))
TRUE5 = np.array(
    [
        [0.5, -0.3, 0.2],  # deg/h
        [0.5, 0.2, -0.4],  # deg/h/g
        [0.1, 0.6, 0.3],
        [-0.3, 0.2, 0.7],
        [0.05, -0.03, 0.08],  # deg/h/g^2
    ]
)
QUAD4 = ((0, 0, 0), (2, 0, 0), (0, 2, 0), (0, 0, 2))
TRUE4 = np.array([[0.5, -0.3, 0.2], [0.05, 0.02, -0.04], [0.01, 0.06, 0.03], [-0.03, 0.02, 0.07]])


def si(powers: tuple[tuple[int, int, int], ...], coefs: np.ndarray) -> np.ndarray:
    order = np.array([sum(p) for p in powers], dtype=float)
    return np.asarray(coefs * (DEG_H / G0**order)[:, None])


def units_of(powers: tuple[tuple[int, int, int], ...]) -> np.ndarray:
    return np.repeat([DEG_H / G0 ** sum(p) for p in powers], 3)


def rate_table(duration_s: float = 300.0) -> core.SpecificForceHistory:
    """2 g rate table: sqrt(3) g horizontal, turning at 6 rpm, plus 1 g up; 1 s linear samples."""
    t = np.arange(0.0, duration_s + 0.5, 1.0)
    w = 2.0 * math.pi * 0.1
    g = 9.80665
    f = np.column_stack(
        [math.sqrt(3) * g * np.cos(w * t), math.sqrt(3) * g * np.sin(w * t), -g + 0.0 * t]
    )
    return core.SpecificForceHistory(t_s=t, specific_force_ned_m_s2=f, interpolation="linear")


@lru_cache(maxsize=8)
def truth(
    powers: tuple[tuple[int, int, int], ...], table: bool = False
) -> list[tuple[str, np.ndarray, np.ndarray, np.ndarray, core.SpecificForceHistory | None]]:
    """(name, C_np, t, noise-free drift angles, history) of the twelve positions (+ rate table)."""
    coefs = si(powers, TRUE5 if powers == LINEAR5 else TRUE4)
    drift = core.DriftPolynomial(powers=np.array(powers), coefficients=coefs)
    runs: list[tuple[str, np.ndarray, np.ndarray, core.SpecificForceHistory | None]] = [
        (name, c, T_READ, None) for name, c in ci.position_set("twelve")
    ]
    if table:
        runs.append(
            ("rate-table", ci.position_set("six")[0][1], np.arange(10.0, 301.0, 10.0), rate_table())
        )
    out = []
    for name, c, t, hist in runs:
        model = core.PlatformModel(site=SITE, attitude_np=c, drift=drift, history=hist)
        phi = core.predict(model, t, method="numerical").drift_angle_rad
        out.append((name, c, t, phi, hist))
    return out


def bench(
    powers: tuple[tuple[int, int, int], ...],
    seed: int | None,
    *,
    table: bool = False,
    skip: tuple[str, ...] = (),
    **options: object,
) -> ci.IdentificationProblem:
    rng = np.random.default_rng(seed)
    exps = []
    for name, c, t, phi, hist in truth(powers, table):
        if name in skip:
            continue
        noisy = phi + (0.0 if seed is None else rng.normal(0.0, SIGMA, phi.shape))
        exps.append(ci.BenchExperiment(name, c, t, np.full(phi.shape, SIGMA), noisy, history=hist))
    terms = tuple(ci.IdentificationTerm(p, (True, True, True), np.zeros(3)) for p in powers)
    return ci.IdentificationProblem(SITE, terms, tuple(exps), **options)  # type: ignore[arg-type]


def truth_vector(
    powers: tuple[tuple[int, int, int], ...], fit: ci.IdentificationResult
) -> np.ndarray:
    coefs = si(powers, TRUE5 if powers == LINEAR5 else TRUE4)
    return np.array([coefs[k, j] for k, j in fit.parameters])


def test_variational_jacobian_matches_central_differences_of_the_forward_model() -> None:
    prob = bench(LINEAR5, 1)
    coefs = si(LINEAR5, TRUE5)
    jac = ci.jacobian(prob, coefs)
    params = core.identify.forward._parameters(prob.terms)
    worst = 0.0
    for p in (0, 4, 8, 13):
        k, j = params[p]
        h = abs(coefs[k, j]) * 1e-3
        up, down = coefs.copy(), coefs.copy()
        up[k, j] += h
        down[k, j] -= h
        f_up = ci.forward_drift_angles(prob, up)
        f_down = ci.forward_drift_angles(prob, down)
        for e in range(0, 12, 5):
            fd = (f_up[e] - f_down[e]) / (2 * h)
            worst = max(worst, float(np.abs(fd - jac[e][:, :, p]).max() / np.abs(jac[e]).max()))
    # Relative to the experiment's largest sensitivity. Central differences are good to about
    # h^2 * (relative nonlinearity) + (forward tolerance 1e-12) / (step 1e-3): 1e-9.
    assert worst < 1e-9


def test_first_order_design_matrix_is_the_jacobian_at_zero_drift() -> None:
    prob = bench(LINEAR5, 1)
    lin = ci.design_matrix(prob)
    exact = ci.jacobian(prob, np.zeros((5, 3)))
    for a, b in zip(lin, exact, strict=True):
        assert np.abs(a - b).max() <= 1e-13 * np.abs(b).max()


def test_noise_free_bench_gives_the_truth() -> None:
    fit = ci.identify(bench(LINEAR5, None))
    assert fit.converged and fit.observability.rank == 15
    # The numerical reference is good to ~1e-12 of the angle: the estimate is as good.
    truth_x = truth_vector(LINEAR5, fit)
    assert np.abs(fit.estimate - truth_x).max() < 1e-9 * np.abs(truth_x).max()


def test_noisy_bench_fits_to_the_noise_and_predicts_a_held_out_position() -> None:
    held = "z-down-90deg"
    fit = ci.identify(bench(LINEAR5, 7, skip=(held,)), units_of(LINEAR5))
    assert fit.converged and fit.iterations <= 4
    assert fit.observability.rank == 15 and fit.observability.null_space.shape[0] == 0
    assert fit.dof == 11 * 30 * 3 - 15
    # reduced chi2 of 975 dof: 1 +- 3 sqrt(2/975) = 1 +- 0.14
    assert abs(fit.reduced_chi2 - 1.0) < 0.14
    z = (fit.estimate - truth_vector(LINEAR5, fit)) / fit.standard_errors
    assert np.abs(z).max() < 4.0
    # The held-out position, predicted with the estimate, is within its sigma of the truth.
    name, c, t, phi, _ = next(r for r in truth(LINEAR5) if r[0] == held)
    one = ci.IdentificationProblem(
        SITE,
        tuple(
            ci.IdentificationTerm(p, (False,) * 3, fit.coefficients[k])
            for k, p in enumerate(LINEAR5)
        ),
        (ci.BenchExperiment(name, c, t, np.full(phi.shape, SIGMA)),),
    )
    predicted = ci.forward_drift_angles(one, fit.coefficients)[0]
    assert np.abs(predicted - phi).max() < SIGMA
    noisy = phi + np.random.default_rng(3).normal(0.0, SIGMA, phi.shape)
    assert np.sqrt(np.mean(((noisy - predicted) / SIGMA) ** 2)) < 1.2


def test_static_quadratic_terms_leave_bias_and_square_sum_unidentifiable() -> None:
    fit = ci.identify(bench(QUAD4, 11), units_of(QUAD4))
    obs = fit.observability
    assert obs.rank == 9 and obs.null_space.shape == (3, 12)
    g = core.normal_gravity(SITE.latitude_rad, 0.0)
    for j in range(3):
        row = obs.null_space[j]
        # per axis j: bias_j - (g/g0)^2 (Kxx_j + Kyy_j + Kzz_j), in deg/h and deg/h/g^2
        expected = np.zeros(12)
        expected[j] = 1.0
        expected[[3 + j, 6 + j, 9 + j]] = -((G0 / g) ** 2)
        assert np.abs(row - expected).max() < 1e-9
    assert not obs.estimable.any()
    assert np.all(np.isnan(fit.standard_errors))
    assert abs(fit.reduced_chi2 - 1.0) < 0.15 and fit.dof == 12 * 30 * 3 - 9
    # What is estimable is estimated: bias_j + g^2 K_zz_j (the drift with Z up) is right.
    x = fit.estimate
    x_true = truth_vector(QUAD4, fit)
    for j in range(3):
        combo = np.zeros(12)
        combo[j], combo[9 + j] = 1.0, g**2
        assert abs(combo @ (x - x_true)) < 1e-3 * DEG_H


def test_a_two_g_rate_table_run_makes_everything_identifiable() -> None:
    fit = ci.identify(bench(QUAD4, 12, table=True), units_of(QUAD4))
    obs = fit.observability
    assert obs.rank == 12 and obs.null_space.shape[0] == 0 and obs.estimable.all()
    assert obs.condition_number < 100.0
    z = (fit.estimate - truth_vector(QUAD4, fit)) / fit.standard_errors
    assert np.abs(z).max() < 4.0


def test_test_plan_predicts_the_fit_standard_errors() -> None:
    prob = bench(LINEAR5, 5)
    plan = ci.plan_test(prob, units_of(LINEAR5))
    fit = ci.identify(prob, units_of(LINEAR5))
    assert plan.observability.rank == 15 and plan.readings == 12 * 30 * 3
    # Jacobian at zero drift vs at the estimate: they differ by the drift's feedback, ~|phi|.
    assert np.abs(plan.standard_errors / fit.standard_errors - 1.0).max() < 0.02
    quad = ci.plan_test(bench(QUAD4, None), units_of(QUAD4))
    assert quad.observability.rank == 9 and np.all(np.isnan(quad.standard_errors))


def test_scaled_covariance_says_so_and_scales_by_reduced_chi2() -> None:
    prob = bench(LINEAR5, 5)
    plain = ci.identify(prob)
    scaled = ci.identify(bench(LINEAR5, 5, scale_covariance=True))
    assert not plain.covariance_scaled and scaled.covariance_scaled
    ratio = scaled.standard_errors / plain.standard_errors
    assert np.allclose(ratio, math.sqrt(plain.reduced_chi2), rtol=1e-9)


@pytest.mark.parametrize("robust", ["3sigma", "huber"])
def test_robust_fit_lists_and_discounts_outliers(robust: str) -> None:
    prob = bench(LINEAR5, 21, robust=robust)
    exps = list(prob.experiments)
    bad = exps[2].drift_angle_rad.copy()  # type: ignore[union-attr]
    bad[10, 1] += 40 * SIGMA
    bad[20, 0] -= 25 * SIGMA
    exps[2] = ci.BenchExperiment(
        exps[2].name, exps[2].attitude_np, exps[2].t_s, exps[2].sigma_rad, bad
    )
    fit = ci.identify(ci.IdentificationProblem(SITE, prob.terms, tuple(exps), robust=robust))  # type: ignore[arg-type]
    flagged = {(p.index, p.axis) for p in fit.residuals[2].rejected}
    assert {(10, 1), (20, 0)} <= flagged
    z = (fit.estimate - truth_vector(LINEAR5, fit)) / fit.standard_errors
    assert np.abs(z).max() < 4.0
    plain = ci.identify(ci.IdentificationProblem(SITE, prob.terms, tuple(exps)))
    assert plain.reduced_chi2 > fit.reduced_chi2


def test_missing_readings_and_fixed_terms() -> None:
    prob = bench(LINEAR5, 8)
    exps = []
    for e in prob.experiments:
        phi = e.drift_angle_rad.copy()  # type: ignore[union-attr]
        phi[::2, 2] = np.nan  # every other z reading missing
        exps.append(ci.BenchExperiment(e.name, e.attitude_np, e.t_s, e.sigma_rad, phi))
    known = si(LINEAR5, TRUE5)[4]
    terms = prob.terms[:4] + (ci.IdentificationTerm(LINEAR5[4], (False,) * 3, known),)
    fit = ci.identify(ci.IdentificationProblem(SITE, terms, tuple(exps)))
    assert len(fit.parameters) == 12 and fit.dof == 12 * (30 * 3 - 15) - 12
    assert np.array_equal(fit.coefficients[4], known)
    z = (fit.estimate - truth_vector(LINEAR5, fit)) / fit.standard_errors
    assert np.abs(z).max() < 4.0


def _with_experiment(prob: ci.IdentificationProblem, **change: object) -> ci.IdentificationProblem:
    e = prob.experiments[0]
    one = dataclasses.replace(e, **change)  # type: ignore[arg-type]
    return ci.IdentificationProblem(SITE, prob.terms, (one,))


def test_bad_input_names_its_place() -> None:
    prob = bench(LINEAR5, 2)
    dup = ci.IdentificationProblem(SITE, prob.terms + prob.terms[:1], prob.experiments)
    with pytest.raises(core.InputError, match="terms.5.powers"):
        ci.identify(dup)
    with pytest.raises(core.InputError, match=r"experiments.0.measurements.sigma_rad"):
        ci.identify(_with_experiment(prob, sigma_rad=np.zeros((30, 3))))
    with pytest.raises(core.InputError, match="differ in length"):
        ci.identify(_with_experiment(prob, drift_angle_rad=np.zeros((29, 3))))
    with pytest.raises(core.InputError, match="no readings"):
        ci.identify(_with_experiment(prob, drift_angle_rad=np.full((30, 3), np.nan)))
    few = np.full((30, 3), np.nan)
    few[:4] = 0.0
    with pytest.raises(core.InputError, match="15 coefficients to estimate from only 12"):
        ci.identify(_with_experiment(prob, drift_angle_rad=few))
    with pytest.raises(core.InputError, match="strictly increasing"):
        ci.identify(_with_experiment(prob, t_s=T_READ[::-1].copy()))
    with pytest.raises(core.InputError, match="experiments"):
        ci.identify(ci.IdentificationProblem(SITE, prob.terms, ()))


def test_position_sets_are_proper_and_distinct() -> None:
    for kind, count in (("six", 6), ("twelve", 12), ("twentyfour", 24)):
        sets = ci.position_set(kind)
        assert len(sets) == count and len({n for n, _ in sets}) == count
        mats = [c for _, c in sets]
        for c in mats:
            assert np.allclose(c.T @ c, np.eye(3), atol=1e-15) and np.linalg.det(c) > 0
        assert len({tuple(np.round(c, 12).ravel()) for c in mats}) == count
        ups = {tuple(np.round(c.T @ [0.0, 0.0, -1.0]).astype(int)) for c in mats}
        assert len(ups) == 6  # every axis up and down
    tumble = ci.position_set("tumble", axis="y", steps=8)
    assert len(tumble) == 8
    for k, (_, c) in enumerate(tumble):
        up = c.T @ [0.0, 0.0, -1.0]  # gravity reaction in platform axes (unit)
        ang = 2 * math.pi * k / 8
        assert np.allclose(up, [math.sin(ang), 0.0, math.cos(ang)], atol=1e-15)
        assert np.allclose(c[:, 1], [1.0, 0.0, 0.0], atol=1e-15)  # y points North


@pytest.mark.slow
def test_monte_carlo_coverage_and_reduced_chi2() -> None:
    """>= 200 noise draws: 95 % intervals cover the truth 95 +- 3 % of the time; reduced
    chi-square averages 1 +- 0.05."""
    draws = 200
    covered = np.zeros(15)
    reduced = []
    for seed in range(draws):
        fit = ci.identify(bench(LINEAR5, 1000 + seed))
        z = (fit.estimate - truth_vector(LINEAR5, fit)) / fit.standard_errors
        covered += np.abs(z) < 1.959964
        reduced.append(fit.reduced_chi2)
    rate = covered / draws
    print(f"coverage per parameter {np.round(rate, 3)}, pooled {rate.mean():.4f}")
    print(f"reduced chi2 mean {np.mean(reduced):.4f} sd {np.std(reduced):.4f}")
    assert abs(rate.mean() - 0.95) < 0.03
    assert np.all(np.abs(rate - 0.95) < 0.05)  # per parameter: 3.2 binomial sd of 200 draws
    assert abs(np.mean(reduced) - 1.0) < 0.05
