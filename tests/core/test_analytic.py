"""Analytic interval propagation: exact cases, MODEL.md figures, continuity, degenerate input."""

from __future__ import annotations

import numpy as np
import pytest

import core
from core.examples import seed_scenario
from core.model.compiled import compile_model

from .conftest import bias_model, degenerate_models


def test_bias_only_is_one_exact_interval() -> None:
    bias = (1.0e-6, -0.8e-6, 0.5e-6)
    t = np.linspace(0.0, 1e4, 101)
    sol = core.predict(bias_model(bias), t)
    nu = np.linalg.norm(bias)
    assert len(sol.intervals) == 1
    (iv,) = sol.intervals
    assert iv.branch == "exponential" and iv.c0 == 0.0 and iv.end_reason == "end"
    np.testing.assert_allclose(iv.axis, np.array(bias) / nu, rtol=1e-15)
    np.testing.assert_allclose(sol.nu_rad_s, nu, rtol=1e-15)
    np.testing.assert_allclose(sol.rotation_angle_rad, nu * t, rtol=1e-14)
    np.testing.assert_allclose(sol.drift_angle_rad, np.outer(t, bias), rtol=1e-12, atol=1e-22)


@pytest.mark.parametrize(
    ("horizon_s", "tolerance", "model_dev", "model_intervals"),
    [
        (1e3, 1e-2, 0.0078, 3),
        (1e3, 3e-3, 0.0022, 10),
        (1e4, 1e-2, 0.0076, 26),
        (1e4, 3e-3, 0.0018, 100),
    ],
)
def test_seed_scenario_within_a_factor_two_of_model_md(
    horizon_s: float, tolerance: float, model_dev: float, model_intervals: int
) -> None:
    """MODEL.md section 5: check every 1 % of the horizon, 1001 output points."""
    t = np.linspace(0.0, horizon_s, 1001)
    cmp = core.compare(seed_scenario(), t, tolerance=tolerance)
    dev = cmp.max_projection_deviation
    assert dev <= tolerance  # the paper's claim: within 1 % at tolerance 1e-2
    assert model_dev / 2 <= dev <= 2 * model_dev
    n = len(cmp.solution.intervals)
    assert model_intervals / 2 <= n <= 2 * model_intervals
    assert cmp.max_nu_deviation <= dev
    if horizon_s == 1e3 and tolerance == 1e-2:
        assert [iv.branch for iv in cmp.solution.intervals] == ["sin"] * 3


def test_deviation_shrinks_with_the_tolerance() -> None:
    t = np.linspace(0.0, 1e3, 1001)
    devs = [
        core.compare(seed_scenario(), t, tolerance=e).max_projection_deviation
        for e in (3e-2, 1e-2, 3e-3, 1e-3)
    ]
    assert devs == sorted(devs, reverse=True)
    assert devs[-1] < 1.5e-3


def test_attitude_and_angle_are_continuous_across_interval_ends() -> None:
    model = seed_scenario()
    coarse = core.predict(model, np.linspace(0.0, 1e4, 101))
    ends = np.array([iv.t_end_s for iv in coarse.intervals[:-1]])
    eps = 1e-6
    t = np.sort(np.concatenate([[0.0], ends - eps, ends + eps, [1e4]]))
    sol = core.predict(model, t)
    # Both runs share the interval table (same horizon, same checks).
    assert [iv.t_end_s for iv in sol.intervals] == [iv.t_end_s for iv in coarse.intervals]
    before, after = slice(1, -1, 2), slice(2, -1, 2)
    nu = sol.nu_rad_s.max()
    # Across 2e-6 s the angles move by nu * 2e-6 ~ 4e-12 rad; a jump would be far larger.
    jump_angle = np.abs(sol.rotation_angle_rad[after] - sol.rotation_angle_rad[before])
    assert np.all(jump_angle < 1.01 * nu * 2 * eps)
    jump_phi = np.linalg.norm(sol.drift_angle_rad[after] - sol.drift_angle_rad[before], axis=1)
    assert np.all(jump_phi < 1.01 * nu * 2 * eps)
    # The rotation angle of each interval adds up to the cumulative one.
    total = sum(iv.rotation_angle_rad for iv in sol.intervals)
    assert total == pytest.approx(sol.rotation_angle_rad[-1], rel=1e-13)


def test_interval_table_is_consistent() -> None:
    sol = core.predict(seed_scenario(), np.linspace(0, 1e4, 11), max_interval_s=200.0)
    ivs = sol.intervals
    assert ivs[0].t_start_s == 0.0 and ivs[-1].t_end_s == 1e4
    for a, b in zip(ivs, ivs[1:], strict=False):
        assert a.t_end_s == b.t_start_s
    assert all(iv.t_end_s - iv.t_start_s <= 200.0 + 1e-9 for iv in ivs)
    assert {iv.end_reason for iv in ivs} <= {"tolerance", "max_length", "end"}
    assert "max_length" in {iv.end_reason for iv in ivs}
    for iv in ivs:
        assert np.linalg.norm(iv.axis) == pytest.approx(1.0, rel=1e-15)


@pytest.mark.parametrize("name", list(degenerate_models()))
def test_degenerate_inputs_are_finite_and_close_to_the_reference(name: str) -> None:
    model = degenerate_models()[name]
    t = np.linspace(0.0, 1e4, 201)
    cmp = core.compare(model, t, tolerance=1e-2)
    for sol in (cmp.solution, cmp.reference):
        for series in (sol.nu_rad_s, sol.omega_platform_rad_s, sol.drift_angle_rad):
            assert np.all(np.isfinite(series))
    if name == "zero drift":
        assert np.all(cmp.solution.nu_rad_s == 0.0)
        assert cmp.solution.intervals[0].branch == "zero"
        return
    assert cmp.max_projection_deviation <= 1e-2


def test_step_history_ends_intervals_at_its_jumps() -> None:
    g = core.normal_gravity(np.radians(47.23))
    t_h = np.array([0.0, 300.0, 650.0, 1000.0])
    a = np.array([[0, 0, -g], [2.0, 0, -g], [0, -1.0, -g], [0, -1.0, -g]])
    base = seed_scenario()
    model = core.PlatformModel(
        base.site, base.attitude_np, base.drift, core.SpecificForceHistory(t_h, a, "previous")
    )
    t = np.linspace(0.0, 1e3, 1001)
    cmp = core.compare(model, t)
    starts = [iv.t_start_s for iv in cmp.solution.intervals]
    assert 300.0 in starts and 650.0 in starts
    reasons = [iv.end_reason for iv in cmp.solution.intervals]
    assert reasons.count("discontinuity") == 2
    assert cmp.max_projection_deviation <= 1e-2


@pytest.mark.parametrize("kind", ["linear", "cubic"])
def test_moving_histories_stay_within_tolerance(kind: str) -> None:
    g = core.normal_gravity(np.radians(47.23))
    t_h = np.linspace(0.0, 1000.0, 41)
    a = np.stack(
        [0.5 * g * np.sin(t_h / 90.0), 0.2 * g * np.cos(t_h / 60.0), -g + 0.1 * np.sin(t_h / 30.0)],
        axis=1,
    )
    base = seed_scenario()
    model = core.PlatformModel(
        base.site,
        base.attitude_np,
        base.drift,
        core.SpecificForceHistory(t_h, a, kind),  # type: ignore[arg-type]
    )
    cmp = core.compare(model, np.linspace(0.0, 1e3, 1001), tolerance=1e-2)
    # Each interval ends where the true rate leaves the cone of half-angle 1e-2: the projections
    # can differ by at most ~tolerance times the rate (plus the refinement slack).
    assert cmp.max_projection_deviation <= 1.2e-2


def test_local_law_matches_the_true_rate_to_second_order() -> None:
    """Taylor check of the matched coefficients: |nu_true - nu_law| = O(tau^3) at small tau."""
    from core.methods.analytic.local_law import _local_law

    problem = compile_model(seed_scenario())
    law, axis = _local_law(problem, 0.0, problem.earth_parts_seen_from(np.eye(3)), "liouville")
    ref = core.predict(seed_scenario(), np.array([0.0, 1.0, 2.0, 4.0, 8.0, 16.0]), "numerical")
    along = ref.omega_platform_rad_s @ axis  # nu0', nu0'' are the components along the axis
    nu, _ = law.nu_theta(ref.t_s)
    err = np.abs(along - nu)[1:]
    ratios = err[1:] / err[:-1]
    assert np.all((ratios > 6.0) & (ratios < 10.0))  # 2^3 = 8 for a third-order remainder


def test_drift_that_starts_at_zero_is_followed() -> None:
    """X points North, so fX = 0 at t = 0 and the fX-only drift starts from nu0 = 0."""
    model = core.PlatformModel(
        core.GeodeticSite(np.radians(47.23)),
        np.eye(3),
        core.DriftPolynomial(np.array([[1, 0, 0]]), np.array([[1e-7, 2e-7, -1e-7]])),
    )
    cmp = core.compare(model, np.linspace(0.0, 1e4, 1001))
    assert cmp.solution.intervals[0].branch == "zero"
    assert cmp.solution.intervals[0].t_end_s > 0.0
    assert cmp.max_projection_deviation <= 1e-2


def test_loose_tolerance_stays_finite() -> None:
    """Long intervals reach |k tau| >> 1 in the ch branch: no overflow (warnings are errors)."""
    sol = core.predict(seed_scenario(), np.linspace(0.0, 1e5, 101), tolerance=0.9)
    assert np.all(np.isfinite(sol.nu_rad_s)) and np.all(np.isfinite(sol.drift_angle_rad))
    assert np.all(sol.nu_rad_s > 0.0)


def test_drift_angles_compose_exactly_from_the_interval_table() -> None:
    """E at each interval end is the product of Rot(axis_k, angle_k) over the table (scipy)."""
    from scipy.spatial.transform import Rotation

    model = seed_scenario()
    coarse = core.predict(model, np.linspace(0.0, 1e4, 11))
    ends = np.array([0.0] + [iv.t_end_s for iv in coarse.intervals])
    sol = core.predict(model, ends)
    assert [iv.t_end_s for iv in sol.intervals] == [iv.t_end_s for iv in coarse.intervals]
    e = Rotation.identity()
    for k, iv in enumerate(sol.intervals):
        e = e * Rotation.from_rotvec(iv.axis * iv.rotation_angle_rad)
        phi = sol.drift_angle_rad[k + 1]
        # One rounding per composition: 1e-13 relative to the ~2e-2 rad angles.
        np.testing.assert_allclose(
            phi, e.as_rotvec(), rtol=0, atol=float(1e-13 * np.linalg.norm(phi))
        )


def test_step_history_intervals_end_at_the_jumps_without_slivers() -> None:
    g = core.normal_gravity(np.radians(47.23))
    t_h = np.array([0.0, 300.0, 650.0, 1000.0])
    a = np.array([[0, 0, -g], [2.0, 0, -g], [0, -1.0, -g], [0, -1.0, -g]])
    base = seed_scenario()
    model = core.PlatformModel(
        base.site, base.attitude_np, base.drift, core.SpecificForceHistory(t_h, a, "previous")
    )
    sol = core.predict(model, np.linspace(0.0, 1e3, 1001))
    for jump in (300.0, 650.0):
        before = [iv for iv in sol.intervals if iv.t_end_s == jump]
        assert len(before) == 1 and before[0].end_reason == "discontinuity"
        # The check at the jump sees the held value, so no interval ends just short of it.
        assert not [iv for iv in sol.intervals if jump - 5.0 < iv.t_end_s < jump]


def test_a_jump_at_the_horizon_is_honoured_by_both_methods() -> None:
    g = core.normal_gravity(np.radians(47.23))
    t_h = np.array([0.0, 500.0, 1000.0])
    a = np.array([[0, 0, -g], [1.0, 0, -g], [0.0, 3.0, -g]])  # the last sample differs
    base = seed_scenario()
    model = core.PlatformModel(
        base.site, base.attitude_np, base.drift, core.SpecificForceHistory(t_h, a, "previous")
    )
    cmp = core.compare(model, np.linspace(0.0, 1e3, 101))
    assert cmp.max_projection_deviation <= 1e-2
    assert cmp.solution.intervals[-1].t_start_s == 1e3  # an empty last interval after it


def test_tiny_bias_near_a_blow_up_is_followed() -> None:
    """omega_X = 1e-15 + 1e-9 fY^2 starts in the sin branch a few seconds from its pole."""
    model = core.PlatformModel(
        core.GeodeticSite(np.radians(47.23)),
        np.eye(3),
        core.DriftPolynomial(
            np.array([[0, 0, 0], [0, 2, 0]]), np.array([[1e-15, 0, 0], [1e-9, 0, 0]])
        ),
    )
    cmp = core.compare(model, np.linspace(0.0, 1e4, 1001))
    assert np.all(np.isfinite(cmp.solution.nu_rad_s))
    assert np.all(np.diff(cmp.solution.rotation_angle_rad) >= 0.0)
    assert cmp.max_projection_deviation <= 1e-2


@pytest.mark.parametrize("horizon_s", [3e5, pytest.param(1e6, marks=pytest.mark.slow)])
def test_tolerance_is_met_at_long_horizons(horizon_s: float) -> None:
    model = seed_scenario()
    t = np.linspace(0.0, horizon_s, 501)
    analytic = core.predict(model, t, tolerance=1e-2)
    reference = core.predict(model, t, method="numerical")
    dev = np.max(np.abs(analytic.omega_platform_rad_s - reference.omega_platform_rad_s))
    assert dev / reference.nu_rad_s.max() <= 1e-2
    assert analytic.stats["intervals_below_tolerance_not_met"] == 0


@pytest.mark.parametrize(
    ("options", "parameter"),
    [
        ({"max_interval_s": -1.0}, "max_interval_s"),
        ({"max_interval_s": 1e-3}, "max_interval_s"),
        ({"check_step_s": 1e-7}, "check_step_s"),
        ({"check_step_s": float("nan")}, "check_step_s"),
        ({"tolerance": 0.0}, "tolerance"),
        ({"tolerance": float("inf")}, "tolerance"),
    ],
)
def test_bad_options_are_rejected_up_front(options: dict[str, float], parameter: str) -> None:
    with pytest.raises(core.InputError) as err:
        core.predict(seed_scenario(), np.linspace(0.0, 1e4, 11), **options)  # type: ignore[arg-type]
    assert err.value.parameter == parameter


def test_work_budgets_stop_runaway_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    import core.methods.analytic.propagation
    import core.methods.reference

    monkeypatch.setattr(core.methods.analytic.propagation, "MAX_INTERVALS", 5)
    monkeypatch.setattr(core.methods.reference, "MAX_RHS_EVALUATIONS", 50)
    t = np.linspace(0.0, 1e4, 11)
    for method in ("analytic", "numerical"):
        with pytest.raises(core.WorkLimitError):
            core.predict(seed_scenario(), t, method=method)


@pytest.mark.parametrize("representation", ["elliptic", "auto"])
def test_eq7_representation_meets_the_tolerance(representation: str) -> None:
    cmp = core.compare(seed_scenario(), np.linspace(0.0, 1e3, 1001), representation=representation)  # type: ignore[arg-type]
    assert cmp.max_projection_deviation <= 1e-2
    ivs = cmp.solution.intervals
    # On this scenario the identified e^-y coefficient is not negligible, so auto takes eq. (7).
    assert all(iv.branch == "elliptic" and iv.elliptic is not None for iv in ivs)
    # eq. (7) and eq. (8) share the axis and nu0 of each interval (the same local match).
    liouville = core.predict(seed_scenario(), np.linspace(0.0, 1e3, 11)).intervals[0]
    np.testing.assert_allclose(ivs[0].axis, liouville.axis, rtol=1e-15)
    assert ivs[0].nu0_rad_s == liouville.nu0_rad_s


# --- the lean method (issue 8 item 3) -----------------------------------------------------


def _strong_drift_model(history: core.SpecificForceHistory | None) -> core.PlatformModel:
    """Drift 1e4 times the seed's, so that the platform's own turn matters in the jets."""
    base = seed_scenario()
    drift = core.DriftPolynomial(base.drift.powers, base.drift.coefficients * 1e4)
    return core.PlatformModel(base.site, base.attitude_np, drift, history)


def _histories() -> dict[str, core.SpecificForceHistory | None]:
    g = core.normal_gravity(np.radians(47.23))
    t_h = np.linspace(0.0, 100.0, 11)
    a = np.stack([0.5 * g * np.sin(t_h / 9), 0.2 * g * np.cos(t_h / 6), -g + np.sin(t_h / 3)], 1)
    return {
        "static": None,
        "linear": core.SpecificForceHistory(t_h, a, "linear"),
        "cubic": core.SpecificForceHistory(t_h, a, "cubic"),
    }


@pytest.mark.parametrize("kind", ["static", "linear", "cubic"])
@pytest.mark.parametrize("order", [2, 3])
def test_plain_float_jet_matches_the_numpy_jet(kind: str, order: int) -> None:
    """The loop's jet (closed-form turn terms, Taylor-mode polynomial) against
    CompiledModel.omega_jet (generic recursion, multivariate expansion), at random attitudes."""
    from scipy.spatial.transform import Rotation

    from core.methods.analytic.local_law import _Model
    from core.model.frames import quat_dcm_plain

    problem = compile_model(_strong_drift_model(_histories()[kind]))
    model = _Model(problem)
    rng = np.random.default_rng(order)
    for q in Rotation.random(20, random_state=rng).as_quat(canonical=True):
        q_wxyz = (float(q[3]), float(q[0]), float(q[1]), float(q[2]))
        e = quat_dcm_plain(q_wxyz)
        t = float(rng.uniform(0.0, 99.0))
        parts = problem.earth_parts_seen_from(np.array(e).reshape(3, 3))
        expected = problem.omega_jet(t, parts, order)
        u = model.frame(e)
        jet = np.array(model.omega_jet(model.specific_force_p0_taylor(t, order, u, parts), order))
        scale = np.abs(expected).max(axis=1, keepdims=True)
        np.testing.assert_allclose(jet / scale, expected / scale, rtol=0, atol=1e-14)


def _bench_day() -> tuple[core.PlatformModel, np.ndarray]:
    deg_h = np.pi / 180 / 3600
    powers = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 2]])
    coefficients = np.array(
        [
            [0.05, -0.03, 0.02],
            np.array([0.10, 0.02, -0.01]) / 9.80665,
            np.array([-0.02, 0.12, 0.03]) / 9.80665,
            np.array([0.01, -0.03, 0.08]) / 9.80665,
            np.array([0.01, 0.005, -0.01]) / 9.80665**2,
        ]
    )
    base = seed_scenario()
    model = core.PlatformModel(
        base.site, base.attitude_np, core.DriftPolynomial(powers, coefficients * deg_h)
    )
    return model, np.arange(0.0, 86400.0 + 1.0, 60.0)


def _dense_miss(
    problem: core.model.compiled.CompiledModel, sol: core.DriftSolution, per: int
) -> float:
    """Largest miss of the paper's check, at the propagated attitude, on ``per`` points inside
    every interval (the numpy grid check of the propagation, independent of the point check)."""
    from core.methods.analytic.checks import _Check
    from core.methods.analytic.local_law import _local_law
    from core.model.frames import quat_dcm, quat_from_axis_angle, quat_mul

    worst = 0.0
    q = np.array([1.0, 0.0, 0.0, 0.0])
    for iv in sol.intervals:
        if iv.t_end_s > iv.t_start_s:
            e = quat_dcm(q)
            law, axis = _local_law(
                problem, iv.t_start_s, problem.earth_parts_seen_from(e), "liouville"
            )
            np.testing.assert_allclose(axis, iv.axis, rtol=0, atol=1e-12)
            t = np.linspace(iv.t_start_s, iv.t_end_s, per)[1:]
            check = _Check(problem, iv.t_start_s, problem.earth_parts_seen_from(e), axis, law)
            worst = max(worst, float(np.max(check.miss(t))))
        rot = quat_from_axis_angle(iv.axis[None], np.array([iv.rotation_angle_rad]))[0]
        q = quat_mul(q, rot)
        q /= np.linalg.norm(q)
    return worst


@pytest.mark.parametrize(
    ("case", "tolerance"),
    [("seed 1e3", 1e-2), ("seed 1e4", 3e-3), ("bench day", 1e-2), ("strong drift", 1e-2)],
)
def test_the_miss_stays_within_the_tolerance_inside_every_interval(
    case: str, tolerance: float
) -> None:
    """The lean end finding checks a few points per interval; on 200 points inside each, the
    miss never exceeds the tolerance (no excursion slipped between checks), and intervals
    ending on the tolerance end within the slack of it (they are not needlessly short)."""
    from core.methods.analytic.lean_end import _END_SLACK

    if case == "bench day":
        model, t = _bench_day()
    elif case == "strong drift":
        model, t = _strong_drift_model(None), np.linspace(0.0, 1e3, 101)
    else:
        model, t = seed_scenario(), np.linspace(0.0, float(case.split()[1]), 1001)
    problem = compile_model(model)
    sol = core.predict(model, t, "analytic", tolerance=tolerance)
    assert sol.stats["intervals_below_tolerance_not_met"] == 0
    assert _dense_miss(problem, sol, 200) <= tolerance * (1 + 1e-9)
    # One check per interval where the Taylor model holds (the seed and the bench day).
    if case != "strong drift":
        assert sol.stats["checks"] <= 1.1 * len(sol.intervals)
    ends = [iv for iv in sol.intervals if iv.end_reason == "tolerance"]
    assert ends
    from core.methods.analytic.checks import _Check
    from core.methods.analytic.local_law import _local_law
    from core.model.frames import quat_dcm

    q = np.array([1.0, 0.0, 0.0, 0.0])
    for iv in sol.intervals[:3]:
        e = quat_dcm(q)
        law, axis = _local_law(problem, iv.t_start_s, problem.earth_parts_seen_from(e), "liouville")
        miss = _Check(problem, iv.t_start_s, problem.earth_parts_seen_from(e), axis, law).miss(
            np.array([iv.t_end_s])
        )[0]
        if iv.end_reason == "tolerance":
            assert (1 - _END_SLACK) * tolerance * 0.999 <= miss <= tolerance
        q = core.model.frames.quat_mul(
            q,
            core.model.frames.quat_from_axis_angle(
                iv.axis[None], np.array([iv.rotation_angle_rad])
            )[0],
        )


def test_both_samplers_give_the_same_series(monkeypatch: pytest.MonkeyPatch) -> None:
    """The blocked per-interval sampler against the one vectorized across intervals."""
    import core.methods.analytic.sampling

    t = np.linspace(0.0, 1e4, 1001)
    blocked = core.predict(seed_scenario(), t, tolerance=3e-3)
    monkeypatch.setattr(core.methods.analytic.sampling, "_PER_INTERVAL_LIMIT", 0)
    across = core.predict(seed_scenario(), t, tolerance=3e-3)
    for name in ("nu_rad_s", "omega_platform_rad_s", "omega_inertial_rad_s", "drift_angle_rad"):
        a, b = getattr(blocked, name), getattr(across, name)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-14 * np.abs(b).max())
    np.testing.assert_allclose(blocked.rotation_angle_rad, across.rotation_angle_rad, rtol=1e-14)


def test_an_explicit_check_grid_still_scans() -> None:
    """check_step_s keeps the paper's grid of checks: the same tolerance, a similar table."""
    t = np.linspace(0.0, 1e3, 1001)
    lean = core.predict(seed_scenario(), t)
    grid = core.predict(seed_scenario(), t, check_step_s=10.0)
    assert abs(len(grid.intervals) - len(lean.intervals)) <= 1
    assert grid.stats["checks"] > 10 * lean.stats["checks"]
    ref = core.predict(seed_scenario(), t, "numerical")
    for sol in (lean, grid):
        dev = np.max(np.abs(sol.omega_platform_rad_s - ref.omega_platform_rad_s))
        assert dev <= 1e-2 * ref.nu_rad_s.max()


def test_linear_history_kinks_are_checked() -> None:
    """Every knot of a linear history inside an interval is a check: with a knot where the
    load turns sharply, an interval cannot run past it with a failing miss."""
    g = core.normal_gravity(np.radians(47.23))
    t_h = np.array([0.0, 300.0, 301.0, 1000.0])
    a = np.array([[0, 0, -g], [0, 0, -g], [3.0, 0, -g], [3.0, 0, -g]])
    base = seed_scenario()
    model = core.PlatformModel(
        base.site, base.attitude_np, base.drift, core.SpecificForceHistory(t_h, a, "linear")
    )
    t = np.linspace(0.0, 1e3, 1001)
    sol = core.predict(model, t)
    problem = compile_model(model)
    assert _dense_miss(problem, sol, 400) <= 1e-2 * (1 + 1e-9)
    ref = core.predict(model, t, "numerical")
    assert np.max(np.abs(sol.omega_platform_rad_s - ref.omega_platform_rad_s)) <= (
        1.2e-2 * ref.nu_rad_s.max()
    )


def test_concurrent_runs_share_no_workspace() -> None:
    """The plain-float jet workspace is reused across runs: runs in threads at once on one
    compiled problem give the same answers as one run alone."""
    from concurrent.futures import ThreadPoolExecutor

    from core.methods.analytic.propagation import solve_analytic

    problem = compile_model(seed_scenario())
    t = np.linspace(0.0, 1e4, 201)
    alone = solve_analytic(problem, t, tolerance=3e-3)
    with ThreadPoolExecutor(4) as pool:
        runs = list(pool.map(lambda _: solve_analytic(problem, t, tolerance=3e-3), range(8)))
    for sol in runs:
        np.testing.assert_array_equal(sol.omega_platform_rad_s, alone.omega_platform_rad_s)
        assert [iv.t_end_s for iv in sol.intervals] == [iv.t_end_s for iv in alone.intervals]
