"""The method table, ``auto``'s choice, the work estimates, and the comparison's figures."""

from __future__ import annotations

import math
from typing import get_args

import numpy as np
import pytest

import core
from core.examples import seed_scenario


def _rate_table(seconds: float = 600.0, samples: int = 601) -> core.PlatformModel:
    """2 g of horizontal specific force turning at 6 rpm on top of gravity (a rate table)."""
    t = np.linspace(0.0, seconds, samples)
    spin = 2.0 * math.pi * 6.0 / 60.0 * t
    g = core.normal_gravity(math.radians(47.23))
    force = np.stack([2 * g * np.cos(spin), 2 * g * np.sin(spin), np.full_like(t, -g)], 1)
    base = seed_scenario()
    return core.PlatformModel(
        site=base.site,
        attitude_np=base.attitude_np,
        drift=base.drift,
        history=core.SpecificForceHistory(t, force, "linear"),
    )


def test_method_table_is_the_one_list_of_methods() -> None:
    """core.types.Method names exactly the table's rows (the HTTP contract's ``method`` field is
    checked against it in tests/api/test_openapi.py); every row but ``auto`` is a solver,
    ``auto`` a rule that picks one of them."""
    assert set(core.METHODS) == {"analytic", "numerical", "picard", "auto"}
    assert set(get_args(core.types.Method)) == set(core.METHODS)
    solvers = {name for name, entry in core.METHODS.items() if entry.solve is not None}
    assert solvers == set(get_args(core.types.SolverName))
    assert core.METHODS["auto"].choose is core.choose_method
    assert all(entry.summary for entry in core.METHODS.values())


@pytest.mark.parametrize("call", [core.predict, core.compare])
def test_unknown_method_is_an_input_error(call) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(core.InputError) as err:
        call(seed_scenario(), [0.0, 1.0], "bogus")
    assert err.value.parameter == "method"


@pytest.mark.parametrize("method", ["analytic", "numerical", "auto"])
def test_unknown_representation_is_an_input_error(method: str) -> None:
    with pytest.raises(core.InputError) as err:
        core.predict(seed_scenario(), [0.0, 1.0], method, representation="bogus")  # type: ignore[arg-type]
    assert err.value.parameter == "representation"


def test_auto_on_the_papers_scenario_meets_the_tolerance() -> None:
    t = np.linspace(0.0, 1e3, 1001)
    estimate = core.estimate_work(seed_scenario(), t, "auto", 1e-2)
    # MODEL.md section 5: 3 intervals at eps = 1e-2 over 1e3 s; the estimate is within one.
    assert 2 <= estimate.analytic_intervals <= 4
    sol = core.predict(seed_scenario(), t, "auto")
    assert sol.method == estimate.method
    ref = core.predict(seed_scenario(), t, "numerical")
    deviation = np.max(np.abs(sol.omega_platform_rad_s - ref.omega_platform_rad_s))
    assert deviation <= 1e-2 * np.max(ref.nu_rad_s)


@pytest.mark.parametrize(("horizon_s", "model_md"), [(1e3, 3), (1e4, 26), (86400.0, None)])
def test_analytic_interval_estimate_is_within_a_quarter_of_the_count(
    horizon_s: float, model_md: int | None
) -> None:
    """The estimate that decides between the methods, against the interval count the analytic
    method really needs on the paper's scenario (eps = 1e-2, at rest), counted here; and that
    count against MODEL.md section 5's (3 over 1e3 s, 26 over 1e4 s) within 10 %: MODEL.md's run
    checks the ends on a 1 % grid, this one predicts them (no figure for 24 h)."""
    t = np.linspace(0.0, horizon_s, 1001)
    estimate = core.estimate_work(seed_scenario(), t, "analytic", 1e-2)
    count = len(core.predict(seed_scenario(), t, "analytic").intervals)
    if model_md is not None:
        assert count == pytest.approx(model_md, rel=0.1)
    assert estimate.analytic_intervals == pytest.approx(count, rel=0.25)


def test_auto_takes_picard_on_a_rate_table() -> None:
    model = _rate_table()
    t = np.linspace(0.0, 600.0, 601)
    estimate = core.estimate_work(model, t, "auto", 1e-2)
    # The axis follows the table: 360 rad of turn, thousands of intervals at 1e-2.
    assert estimate.analytic_intervals > 1000
    assert estimate.method == "picard"
    assert core.choose_method(model, t, 1e-2) == "picard"


def test_auto_takes_picard_over_a_day_at_rest() -> None:
    t = np.arange(0.0, 86400.0 + 1.0, 60.0)
    estimate = core.estimate_work(seed_scenario(), t, "auto", 1e-2)
    # Measured: about 200 intervals over 24 h at 1e-2 (README, numerics).
    assert 50 <= estimate.analytic_intervals <= 1000
    assert estimate.method == "picard"


def test_estimates_rank_the_methods_as_measured() -> None:
    """bench/methods.py measures: picard << numerical everywhere, analytic << numerical on short
    static cases; the estimates must at least rank them that way."""
    t = np.linspace(0.0, 600.0, 601)
    model = _rate_table()
    picard = core.estimate_work(model, t, "picard", 1e-2).seconds
    numerical = core.estimate_work(model, t, "numerical", 1e-2).seconds
    analytic = core.estimate_work(model, t, "analytic", 1e-2).seconds
    assert picard < numerical and picard < analytic
    compare = core.estimate_work(model, t, "picard", 1e-2, compare=True).seconds
    assert compare > numerical


def test_relative_rotation_angle_is_a_distance_between_attitudes() -> None:
    """Rotation vectors of nearly pi about opposite directions are nearly the same attitude:
    their difference is about 2 pi, the angle between them 0.02 rad (issue 7, defect 6)."""
    a = np.array([[math.pi - 0.01, 0.0, 0.0]])
    b = np.array([[-(math.pi - 0.01), 0.0, 0.0]])
    assert np.linalg.norm(a - b) > 6.0
    assert core.relative_rotation_angle(a, b)[0] == pytest.approx(0.02, rel=1e-9)
    tiny = np.array([[1e-12, -2e-12, 3e-12]])
    # Full relative precision for tiny angles (scipy's Rotation uses series there).
    assert core.relative_rotation_angle(tiny, 2 * tiny)[0] == pytest.approx(
        np.linalg.norm(tiny), rel=1e-9
    )


def test_compare_of_a_large_drift_reports_the_rotation_between_attitudes() -> None:
    """A drift that turns the platform past pi: the deviation stays the small angle between the
    two attitudes, not the 2 pi jump of the rotation vectors."""
    base = core.DriftPolynomial(
        np.array([[0, 0, 0], [1, 0, 0]]), np.array([[2e-3, 0, 0], [0, 1e-5, 0]])
    )
    t_h = np.array([0.0, 500.0, 1000.0, 2000.0])
    force = np.array([[0.0, 0.0, -9.8], [3.0, 0.0, -9.8], [0.0, 3.0, -9.8], [0.0, 3.0, -9.8]])
    model = core.PlatformModel(
        site=core.GeodeticSite(latitude_rad=0.8),
        attitude_np=np.eye(3),
        drift=base,
        history=core.SpecificForceHistory(t_h, force, "previous"),
    )
    t = np.linspace(0.0, 2000.0, 201)
    cmp = core.compare(model, t, "analytic", tolerance=1e-2)
    angles = np.linalg.norm(cmp.reference.drift_angle_rad, axis=1)
    assert angles.max() > 3.0  # the drift passes pi
    assert cmp.max_drift_angle_deviation_rad == pytest.approx(
        float(
            np.max(
                core.relative_rotation_angle(
                    cmp.solution.drift_angle_rad, cmp.reference.drift_angle_rad
                )
            )
        )
    )
    assert cmp.max_drift_angle_deviation_rad < 0.5
