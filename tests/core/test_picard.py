"""Chebyshev-Picard method against the DOP853 reference, the shared vectors and exact solutions.

Agreement is measured as in MODEL.md section 5: rates (``omega`` in both frames, ``nu``) by
``max_t |x - x_ref| / max_t nu_ref`` (a pointwise relative error is meaningless where a
component or ``nu`` crosses zero), angles (drift rotation vector, cumulative rotation angle)
relative to their own largest value (they start at 0, so pointwise relative errors near
``t = 0`` say nothing). The bound is the issue's 1e-9; both solvers aim at ~1e-12 (Picard's
``tol`` and DOP853's ``rtol``), and the deviations seen are 1e-16 .. 1e-12.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import core
import core.methods.picard.basis
import core.methods.picard.forcing
import core.methods.picard.iteration
import core.methods.picard.solver
from core.examples import seed_scenario
from core.methods.picard import solve_picard
from core.methods.reference import solve_reference
from core.model.compiled import compile_model

from .conftest import bias_model, degenerate_models, xyz

G = core.normal_gravity(np.radians(47.23))
STATS = {
    "sweeps",
    "max_sweeps",
    "windows",
    "nodes_per_window",
    "nodes",
    "groups",
    "restarts",
    "refinements",
    "max_update",
    "angle_unresolved",
    "fallback",
}


def deviations(sol: core.DriftSolution, ref: core.DriftSolution) -> dict[str, float]:
    nu = float(np.max(ref.nu_rad_s))
    nu = nu if nu > 0.0 else 1.0
    phi = float(np.max(np.abs(ref.drift_angle_rad)))
    phi = phi if phi > 0.0 else 1.0
    ang = float(np.max(ref.rotation_angle_rad))
    ang = ang if ang > 0.0 else 1.0
    return {
        "omega_p": float(np.max(np.abs(sol.omega_platform_rad_s - ref.omega_platform_rad_s))) / nu,
        "omega_i": float(np.max(np.abs(sol.omega_inertial_rad_s - ref.omega_inertial_rad_s))) / nu,
        "nu": float(np.max(np.abs(sol.nu_rad_s - ref.nu_rad_s))) / nu,
        "phi": float(np.max(np.abs(sol.drift_angle_rad - ref.drift_angle_rad))) / phi,
        "angle": float(np.max(np.abs(sol.rotation_angle_rad - ref.rotation_angle_rad))) / ang,
    }


def check_against_reference(
    model: core.PlatformModel, t: np.ndarray, bound: float = 1e-9
) -> core.DriftSolution:
    problem = compile_model(model)
    t = np.asarray(t, dtype=float)
    sol = solve_picard(problem, t)
    ref = solve_reference(problem, t)
    assert sol.method == "picard"
    assert set(sol.stats) >= STATS
    np.testing.assert_array_equal(sol.t_s, t)
    for series in (sol.nu_rad_s, sol.omega_inertial_rad_s, sol.drift_angle_rad):
        assert np.all(np.isfinite(series))
    dev = deviations(sol, ref)
    assert max(dev.values()) <= bound, dev
    return sol


def with_history(t_h: np.ndarray, a: np.ndarray, kind: str, **kw: Any) -> core.PlatformModel:
    base = seed_scenario()
    drift = kw.pop("drift", base.drift)
    history = core.SpecificForceHistory(t_h, a, kind)  # type: ignore[arg-type]
    return core.PlatformModel(base.site, base.attitude_np, drift, history, **kw)


@pytest.mark.parametrize("horizon_s", [1e3, 1e4, 1e5])
def test_seed_scenario_matches_the_reference(horizon_s: float) -> None:
    sol = check_against_reference(seed_scenario(), np.linspace(0.0, horizon_s, 1001), 1e-11)
    assert sol.stats["fallback"] == 0.0 and sol.stats["restarts"] == 0.0


@pytest.mark.parametrize("horizon", ["horizon_1000s", "horizon_10000s"])
def test_matches_shared_vectors(vectors: dict[str, Any], horizon: str) -> None:
    v = vectors[horizon]
    t = np.asarray(v["t_s"])
    sol = solve_picard(compile_model(seed_scenario()), t)
    scale = max(v["nu_rad_s"])
    assert np.max(np.abs(sol.nu_rad_s - v["nu_rad_s"])) < 1e-9 * scale
    assert np.max(np.abs(sol.omega_platform_rad_s - xyz(v["omega_platform_rad_s"]))) < 1e-9 * scale
    angles = xyz(v["drift_angle_rad"])
    assert np.max(np.abs(sol.drift_angle_rad - angles)) < 1e-9 * np.max(np.abs(angles))


def _degenerate() -> dict[str, core.PlatformModel]:
    base = seed_scenario()
    return degenerate_models() | {
        "drift from zero": core.PlatformModel(
            base.site,
            np.eye(3),
            core.DriftPolynomial(np.array([[1, 0, 0]]), np.array([[1e-7, 2e-7, -1e-7]])),
        ),
    }


@pytest.mark.parametrize("name", list(_degenerate()))
def test_static_scenarios_match_the_reference(name: str) -> None:
    sol = check_against_reference(_degenerate()[name], np.linspace(0.0, 1e4, 201))
    if name == "zero drift":
        for series in (sol.nu_rad_s, sol.drift_angle_rad, sol.rotation_angle_rad):
            assert np.all(series == 0.0)


@pytest.mark.parametrize("kind", ["linear", "cubic", "previous"])
def test_moving_histories_match_the_reference(kind: str) -> None:
    t_h = np.linspace(0.0, 1000.0, 41)
    a = np.stack(
        [0.5 * G * np.sin(t_h / 90.0), 0.2 * G * np.cos(t_h / 60.0), -G + 0.1 * np.sin(t_h / 30.0)],
        axis=1,
    )
    check_against_reference(with_history(t_h, a, kind), np.linspace(0.0, 1e3, 1001))


def test_rate_table_matches_the_reference() -> None:
    """2 g horizontal specific force turning at 6 rpm, linear samples every second."""
    t_h = np.arange(0.0, 61.0)
    w = 0.2 * np.pi
    a = np.stack([2 * G * np.cos(w * t_h), 2 * G * np.sin(w * t_h), -G + 0 * t_h], axis=1)
    sol = check_against_reference(with_history(t_h, a, "linear"), np.arange(0.0, 60.5, 0.5))
    assert sol.stats["windows"] >= 60  # one window (at least) per sample interval


def test_step_history_with_jumps_and_a_jump_at_the_horizon() -> None:
    t_h = np.array([0.0, 300.0, 650.0, 1000.0])
    a = np.array([[0, 0, -G], [2.0, 0, -G], [0, -1.0, -G], [0.0, 3.0, -G]])
    model = with_history(t_h, a, "previous")
    check_against_reference(model, np.linspace(0.0, 1e3, 101))
    # Outputs exactly at the jumps take the value after them; the rate jumps there.
    sol = check_against_reference(model, np.array([299.0, 300.0, 650.0, 999.0, 1000.0]))
    assert not np.allclose(sol.omega_platform_rad_s[-1], sol.omega_platform_rad_s[-2], rtol=1e-3)


@pytest.mark.parametrize(
    "t",
    [
        np.array([5e-324]),
        np.array([0.0, 5e-324]),
        np.array([0.0]),
        np.array([1234.5]),
        np.linspace(500.0, 2000.0, 7),
        np.array([1e-9, 1e-3, 1.0]),
    ],
    ids=["denormal", "zero-denormal", "zero", "single", "late start", "tiny steps"],
)
def test_output_grids(t: np.ndarray) -> None:
    sol = check_against_reference(seed_scenario(), t)
    if t[-1] < 1e-300:
        assert np.all(sol.drift_angle_rad == 0.0) and np.all(sol.rotation_angle_rad == 0.0)


def test_high_order_polynomial_terms() -> None:
    powers = np.array([[0, 0, 0], [1, 0, 0], [0, 3, 0], [2, 2, 1], [0, 0, 6], [1, 1, 3]])
    coefs = np.array(
        [
            [1e-6, -5e-7, 3e-7],
            [1e-7, 2e-7, -1e-7],
            [2e-9, -1e-9, 1e-9],
            [1e-12, 2e-12, -1e-12],
            [1e-13, -1e-13, 2e-13],
            [3e-12, 1e-12, -2e-12],
        ]
    )
    base = seed_scenario()
    model = core.PlatformModel(base.site, base.attitude_np, core.DriftPolynomial(powers, coefs))
    check_against_reference(model, np.linspace(0.0, 5e4, 201))
    t_h = np.linspace(0.0, 200.0, 51)
    a = np.stack([0.3 * G * np.sin(t_h / 7.0), 0 * t_h, -G + 0.2 * G * np.cos(t_h / 5.0)], 1)
    check_against_reference(
        with_history(t_h, a, "cubic", drift=core.DriftPolynomial(powers, coefs)),
        np.linspace(0.0, 200.0, 101),
    )


def _large_drift() -> core.PlatformModel:
    """About 7 rad of drift in 200 s, with g-sensitive terms: several sequential groups."""
    base = seed_scenario()
    drift = core.DriftPolynomial(
        np.array([[0, 0, 0], [1, 0, 0], [0, 0, 2]]),
        np.array([[0.02, -0.01, 0.015], [1e-3, 2e-3, -1e-3], [1e-4, 1e-4, 2e-4]]),
    )
    return core.PlatformModel(base.site, base.attitude_np, drift)


def test_large_total_drift_is_solved_by_groups() -> None:
    sol = check_against_reference(_large_drift(), np.linspace(0.0, 200.0, 201))
    assert sol.rotation_angle_rad[-1] > 5.0
    assert sol.stats["groups"] > 1 and sol.stats["fallback"] == 0.0


def test_groups_that_do_not_contract_are_split(monkeypatch: pytest.MonkeyPatch) -> None:
    # one group turning ~7 rad
    monkeypatch.setattr(core.methods.picard.iteration, "MAX_GROUP_TURN", 1e3)
    sol = check_against_reference(_large_drift(), np.linspace(0.0, 200.0, 201))
    assert sol.stats["restarts"] > 0 and sol.stats["fallback"] == 0.0


def test_falls_back_to_the_reference_when_restarts_run_out(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(core.methods.picard.iteration, "MAX_GROUP_TURN", 1e3)
    monkeypatch.setattr(core.methods.picard.solver, "MAX_RESTARTS", 0)
    sol = check_against_reference(_large_drift(), np.linspace(0.0, 200.0, 201), 1e-15)
    assert sol.method == "picard" and sol.stats["fallback"] == 1.0 and sol.stats["nfev"] > 0


def test_unresolved_windows_are_refined(monkeypatch: pytest.MonkeyPatch) -> None:
    # far too long windows
    monkeypatch.setattr(core.methods.picard.forcing, "PHASE_PER_WINDOW", 50.0)
    monkeypatch.setattr(core.methods.picard.forcing, "MAX_NODES_PER_WINDOW", 8)
    sol = check_against_reference(seed_scenario(), np.linspace(0.0, 1e5, 101))
    assert sol.stats["refinements"] > 0


def test_pure_bias_at_zero_earth_rate_is_exact() -> None:
    """omega = bias for ever, and the platform turns about it: phi = bias t exactly."""
    bias = (1.0e-6, -0.8e-6, 0.5e-6)
    t = np.linspace(0.0, 1e5, 1001)
    sol = solve_picard(compile_model(bias_model(bias, earth_rate_rad_s=0.0)), t)
    nu = float(np.linalg.norm(bias))
    np.testing.assert_allclose(sol.omega_platform_rad_s, np.tile(bias, (t.size, 1)), rtol=1e-15)
    np.testing.assert_allclose(sol.nu_rad_s, nu, rtol=1e-15)
    np.testing.assert_allclose(sol.drift_angle_rad, np.outer(t, bias), rtol=1e-14, atol=0.0)
    np.testing.assert_allclose(sol.rotation_angle_rad, nu * t, rtol=1e-14, atol=0.0)
    c_np0 = core.dcm_from_ypr(0.3, 0.2, -0.1)
    np.testing.assert_allclose(
        sol.omega_inertial_rad_s, np.tile(c_np0 @ bias, (t.size, 1)), rtol=1e-13
    )


def test_node_forces_match_the_model() -> None:
    """The solver's own evaluation of b at window nodes equals CompiledModel.b (interior nodes)."""
    t_h = np.linspace(0.0, 100.0, 11)
    a = np.stack([np.sin(t_h), np.cos(t_h / 3.0), -G + 0.1 * t_h], axis=1)
    for kind in ("linear", "cubic", "previous"):
        problem = compile_model(with_history(t_h, a, kind))
        edges = np.linspace(0.0, 100.0, 21)
        lo, hi = edges[:-1], edges[1:]
        x = core.methods.picard.basis.lobatto_basis(7).x
        t = lo[:, None] + (x[None, :] + 1.0) * (0.5 * (hi - lo))[:, None]
        inner = t[:, 1:-1]
        got = core.methods.picard.forcing._force_at_nodes(problem, lo, hi, t, problem.earth_parts)
        got = got.reshape(3, 20, 7)[:, :, 1:-1].reshape(3, -1).T
        np.testing.assert_allclose(
            got, problem.specific_force_p0(inner.ravel()), rtol=1e-14, atol=1e-14 * G
        )
        if problem.history.kind == "linear":  # the weights against numpy's own interpolation
            tt = np.linspace(-5.0, 105.0, 57)
            h = problem.history
            want = np.stack([np.interp(tt, h.t_s, h.values[:, j]) for j in range(3)], -1)
            np.testing.assert_allclose(h(tt), want, rtol=1e-14, atol=1e-14 * G)


def test_work_budget(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(core.methods.picard.forcing, "MAX_NODES", 100)
    monkeypatch.setattr(core.methods.picard.solver, "MAX_NODES", 100)
    t_h = np.linspace(0.0, 100.0, 101)
    a = np.stack([np.sin(t_h), 0 * t_h, -G + 0 * t_h], axis=1)
    with pytest.raises(core.WorkLimitError) as err:
        solve_picard(compile_model(with_history(t_h, a, "linear")), np.linspace(0.0, 100.0, 11))
    assert "nodes" in str(err.value)


@pytest.mark.parametrize("tol", [0.0, -1.0, float("nan"), 1.0, 1e-17])
def test_bad_tolerance_is_rejected(tol: float) -> None:
    with pytest.raises(core.InputError) as err:
        solve_picard(compile_model(seed_scenario()), np.linspace(0.0, 10.0, 3), tol=tol)
    assert err.value.parameter == "tolerance"


def test_loose_tolerance_takes_fewer_sweeps() -> None:
    problem = compile_model(seed_scenario())
    t = np.linspace(0.0, 1e5, 101)
    tight = solve_picard(problem, t)
    loose = solve_picard(problem, t, tol=1e-6)
    assert loose.stats["sweeps"] < tight.stats["sweeps"]
    assert deviations(loose, tight)["phi"] <= 1e-6


def _bench_drift() -> core.DriftPolynomial:
    """Biases of hundredths of deg/h, 0.1 deg/h/g sensitivities and a g^2 term (degree 2)."""
    deg_h = np.pi / 180.0 / 3600.0
    k1 = 0.1 * deg_h / G
    powers = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 2]])
    coefficients = np.array(
        [
            [0.05 * deg_h, -0.03 * deg_h, 0.02 * deg_h],
            [k1, 0.2 * k1, -0.1 * k1],
            [-0.2 * k1, 1.2 * k1, 0.3 * k1],
            [0.1 * k1, -0.3 * k1, 0.8 * k1],
            [0.01 * deg_h / G**2, 0.005 * deg_h / G**2, -0.01 * deg_h / G**2],
        ]
    )
    return core.DriftPolynomial(powers, coefficients)


def _noisy_history(samples: int, t_end: float) -> core.PlatformModel:
    rng = np.random.default_rng(7)
    t_h = np.linspace(0.0, t_end, samples)
    a = np.array([0.0, 0.0, -G]) + 0.01 * rng.standard_normal((samples, 3))
    return with_history(t_h, a, "linear", drift=_bench_drift())


def test_short_linear_windows_take_three_nodes() -> None:
    """0.01 s between linear samples: 3 nodes, and the reference (restarted at every kink)."""
    sol = check_against_reference(_noisy_history(501, 5.0), np.linspace(0.0, 5.0, 101), 1e-11)
    assert sol.stats["nodes_per_window"] == 3.0
    assert sol.stats["angle_unresolved"] == 0.0


def test_three_nodes_agree_with_five(monkeypatch: pytest.MonkeyPatch) -> None:
    """On 2e4 short windows, 3 nodes against 5 (whose Chebyshev tails the solver checks)."""
    problem = compile_model(_noisy_history(20_001, 200.0))
    t = np.linspace(0.0, 200.0, 401)
    three = solve_picard(problem, t)
    monkeypatch.setattr(core.methods.picard.forcing, "_short_window_nodes", lambda *a: False)
    five = solve_picard(problem, t)
    assert (three.stats["nodes_per_window"], five.stats["nodes_per_window"]) == (3.0, 5.0)
    assert max(deviations(three, five).values()) <= 1e-13


def test_fast_loads_keep_more_nodes() -> None:
    """A 2 g load turning at 6 rpm changes too much inside a 1 s window for 3 nodes."""
    t_h = np.arange(0.0, 61.0)
    w = 0.2 * np.pi
    a = np.stack([2 * G * np.cos(w * t_h), 2 * G * np.sin(w * t_h), -G + 0 * t_h], axis=1)
    model = with_history(t_h, a, "linear", drift=_bench_drift())
    sol = check_against_reference(model, np.arange(0.0, 60.5, 0.5))
    assert sol.stats["nodes_per_window"] >= 5.0


def test_node_forces_of_short_linear_windows_match_the_model() -> None:
    """The folded evaluation of windows turning less than 1e-4 rad with the Earth."""
    t_h = np.linspace(0.0, 10.0, 11)
    a = np.stack([np.sin(t_h), np.cos(t_h / 3.0), -G + 0.1 * t_h], axis=1)
    problem = compile_model(with_history(t_h, a, "linear"))
    edges = np.union1d(np.linspace(0.0, 10.0, 41), t_h)
    lo, hi = edges[:-1], edges[1:]
    x = core.methods.picard.basis.lobatto_basis(3).x
    t = lo[:, None] + (x[None, :] + 1.0) * (0.5 * (hi - lo))[:, None]
    got = core.methods.picard.forcing._force_at_nodes(problem, lo, hi, t, problem.earth_parts)
    want = problem.specific_force_p0(t[:, 1].ravel())  # the middles: inside one piece each
    got_mid = got.reshape(3, lo.size, 3)[:, :, 1].T
    np.testing.assert_allclose(got_mid, want, rtol=1e-14, atol=1e-14 * G)


def test_three_node_angle_falls_back_to_finer_grids(monkeypatch: pytest.MonkeyPatch) -> None:
    """With an unreachable resolution, nu of 3-node windows goes through the nested grids."""
    monkeypatch.setattr(core.methods.picard.iteration, "RESOLUTION", 1e-30)
    sol = check_against_reference(_noisy_history(201, 2.0), np.linspace(0.0, 2.0, 41), 1e-11)
    assert sol.stats["nodes_per_window"] == 3.0
    assert sol.stats["angle_unresolved"] > 0.0
