"""Hostile but valid inputs (issue 7): bounded memory and time, no unexpected exception types."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

import core
from core.examples import seed_scenario
from core.model.history import MAX_SPECIFIC_FORCE_M_S2, compile_history, cubic_extrema

ROOT = Path(__file__).resolve().parents[2]

PEAK_RSS_MB = 300.0
"""Bound on a worker's peak resident memory for the worst requests below. Importing numpy,
scipy and the core takes about 95 MB here; the output arrays of these requests are a few
hundred bytes, so everything above that is the solver's working memory."""
WALL_S = 120.0
ADDRESS_SPACE_BYTES = 4 << 30
"""The child's address-space limit: an unbounded allocation fails fast with MemoryError
there instead of taking the host down (the pre-fix code asked for 23 GB). Virtual, not
resident: the BLAS threads' reservations count, so the child runs them single-threaded."""
CHILD_ENV = {
    "PATH": os.environ.get("PATH", ""),
    "HOME": os.environ.get("HOME", ""),
    "PYTHONPATH": str(ROOT),
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
}
"""A clean environment: nothing an earlier test left in os.environ reaches the child."""

_CHILD = textwrap.dedent(
    """
    import json, resource, sys, time
    resource.setrlimit(resource.RLIMIT_AS, ({limit}, {limit}))
    import numpy as np
    import core
    from dataclasses import replace
    from core.examples import seed_scenario

    def peak_rss_mb():
        # VmHWM belongs to this process image; ru_maxrss would carry over the peak of the
        # forked parent (the test runner) across exec.
        for line in open("/proc/self/status"):
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0

    case = json.loads(sys.argv[1])
    model = seed_scenario()
    if case["drift"] is not None:
        powers, coefficients = case["drift"]
        model = replace(model, drift=core.DriftPolynomial(np.array(powers), np.array(coefficients)))
    start = time.perf_counter()
    try:
        sol = core.predict(model, case["t_s"], tolerance=case["tolerance"])
        outcome = "result"
        finite = bool(np.all(np.isfinite(sol.omega_platform_rad_s)))
        message = ""
    except core.WorkLimitError as exc:
        outcome, finite, message = "work_limit", True, str(exc)
    print(json.dumps({{
        "outcome": outcome,
        "finite": finite,
        "message": message,
        "seconds": time.perf_counter() - start,
        "peak_rss_mb": peak_rss_mb(),
    }}))
    """
)

BIAS = ([[0, 0, 0]], [[9e-4, 0.0, 0.0]])
BIAS_AND_A_TRACE_OF_G = ([[0, 0, 0], [1, 0, 0]], [[9e-4, 0.0, 0.0], [1e-12, 0.0, 0.0]])

WORST_CASES: dict[str, dict[str, Any]] = {
    # Issue 7 defect 1: 2.9e9 checks were materialized (OOM after 74 s at 23.6 GB).
    "bias, tol 1e-6, 1e7 s": {"drift": BIAS, "tolerance": 1e-6, "t_s": [0.0, 1e7]},
    # The same with a g-sensitivity so small that the miss never nears the tolerance (the
    # scanning checks of the pre-lean code would all have run: 2.9e9 of them).
    "bias + 1e-12 fX, tol 1e-6, 1e7 s": {
        "drift": BIAS_AND_A_TRACE_OF_G,
        "tolerance": 1e-6,
        "t_s": [0.0, 1e7],
    },
    "seed, tol 1e-2, one point at 1e7 s": {"drift": None, "tolerance": 1e-2, "t_s": [1e7]},
    # The interval budget: 50,000 intervals (about 2 s with the lean method).
    "seed, tol 1e-6, 1e7 s": {"drift": None, "tolerance": 1e-6, "t_s": [0.0, 1e7]},
}


def _run_child(case: dict[str, Any]) -> dict[str, Any]:
    code = _CHILD.format(limit=ADDRESS_SPACE_BYTES)
    proc = subprocess.run(
        [sys.executable, "-c", code, json.dumps(case)],
        capture_output=True,
        text=True,
        timeout=WALL_S,
        cwd=ROOT,
        check=False,
        env=CHILD_ENV,
    )
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-2000:])
    out: dict[str, Any] = json.loads(proc.stdout.strip().splitlines()[-1])
    return out


def _assert_bounded(out: dict[str, Any]) -> None:
    assert out["peak_rss_mb"] < PEAK_RSS_MB, out
    assert out["finite"], out
    if out["outcome"] == "work_limit":
        assert "use method 'picard' (exact and fast) or loosen the tolerance" in out["message"]


@pytest.mark.parametrize("name", list(WORST_CASES))
def test_worst_requests_stay_within_memory_and_time(name: str) -> None:
    _assert_bounded(_run_child(WORST_CASES[name]))


def test_a_drift_independent_of_the_force_is_one_exact_interval() -> None:
    """A constant drift never needs checks at the Earth's pace: one interval, exact."""
    model = replace(seed_scenario(), drift=core.DriftPolynomial(*map(np.array, BIAS)))
    sol = core.predict(model, [0.0, 1e7], tolerance=1e-6)
    assert len(sol.intervals) == 1
    np.testing.assert_allclose(sol.nu_rad_s, 9e-4, rtol=1e-15)


def test_the_check_budget_raises_a_work_limit_naming_picard(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import core.methods.analytic.checks

    monkeypatch.setattr(core.methods.analytic.checks, "MAX_CHECKS_EVALUATED", 1000)
    with pytest.raises(core.WorkLimitError, match="use method 'picard'") as err:
        core.predict(seed_scenario(), np.linspace(0.0, 1e4, 11), tolerance=1e-4)
    assert err.value.parameter == "tolerance"


# --- tiny horizons (issue 7 defect 3) -----------------------------------------------------


@pytest.mark.parametrize("t_s", [[5e-324], [0.0, 5e-324], [1e-300], [0.0, 1e-310, 2e-310]])
@pytest.mark.parametrize("representation", ["liouville", "elliptic", "auto"])
def test_tiny_horizons_give_the_initial_rate(t_s: list[float], representation: str) -> None:
    sol = core.predict(seed_scenario(), t_s, representation=representation)  # type: ignore[arg-type]
    ref = core.predict(seed_scenario(), [0.0], method="numerical")
    # Over 1e-300 s nothing moves: every point is the initial rate, to rounding.
    np.testing.assert_allclose(
        sol.omega_platform_rad_s, np.repeat(ref.omega_platform_rad_s, len(t_s), 0), rtol=1e-14
    )
    assert np.all(np.abs(sol.drift_angle_rad) < 1e-290)


@pytest.mark.parametrize("t_s", [[5e-324], [0.0, 5e-324]])
def test_tiny_horizons_compare(t_s: list[float]) -> None:
    cmp = core.compare(seed_scenario(), t_s)
    assert cmp.max_projection_deviation < 1e-14


def test_tiny_check_step_stays_bounded() -> None:
    sol = core.predict(seed_scenario(), [0.0, 1e-300], check_step_s=1e-306)
    assert np.all(np.isfinite(sol.nu_rad_s))


# --- representation (issue 7 item 11) -----------------------------------------------------


def test_unknown_representation_is_refused_by_the_solver() -> None:
    from core.methods.analytic.propagation import solve_analytic
    from core.model.compiled import compile_model

    problem = compile_model(seed_scenario())
    with pytest.raises(core.InputError) as err:
        solve_analytic(problem, np.array([0.0, 1.0]), representation="bogus")  # type: ignore[arg-type]
    assert err.value.parameter == "representation"
    assert "bogus" in err.value.message


def test_elliptic_intervals_carry_their_eq7_coefficients() -> None:
    """(r, h, p) of each elliptic interval reproduce nu'^2 = 2 r nu^3 + 2 h nu^2 + 2 p nu."""
    sol = core.predict(seed_scenario(), np.linspace(0, 1e3, 11), representation="elliptic")
    for iv in sol.intervals:
        assert iv.branch == "elliptic" and iv.elliptic is not None
        r, h, p = iv.elliptic
        nu0 = iv.nu0_rad_s
        # nu'^2 >= 0 at the start: the first integral holds there.
        assert 2 * r * nu0**3 + 2 * h * nu0**2 + 2 * p * nu0 >= -1e-30
    liouville = core.predict(seed_scenario(), np.linspace(0, 1e3, 11))
    assert all(iv.elliptic is None for iv in liouville.intervals)


# --- cubic histories (issue 7 defect 4) ---------------------------------------------------


def _history_model(
    t: list[float], a_n: list[float], kind: core.types.Interpolation
) -> core.PlatformModel:
    g = core.normal_gravity(np.radians(47.23))
    a = np.column_stack([a_n, np.zeros(len(t)), np.full(len(t), -g)])
    return replace(
        seed_scenario(),
        history=core.SpecificForceHistory(np.array(t), a, kind),
    )


def test_cubic_with_samples_1e300_apart_is_refused_not_singular() -> None:
    model = _history_model([0.0, 1e-300, 2e-300, 1000.0], [0.0, 0.0, 0.0, 0.0], "cubic")
    methods: tuple[core.types.Method, ...] = ("analytic", "numerical")
    for method in methods:
        with pytest.raises(core.InputError) as err:
            core.predict(model, [0.0, 1000.0], method=method)
        assert err.value.parameter == "history.t_s"
        assert "1e-300 s apart" in err.value.message and "linear" in err.value.message


@pytest.mark.parametrize("kind", ["linear", "previous"])
def test_close_samples_are_fine_for_linear_and_step_histories(
    kind: core.types.Interpolation,
) -> None:
    model = _history_model([0.0, 1e-300, 2e-300, 1000.0], [0.0, 1.0, 0.0, 0.0], kind)
    t = np.linspace(0.0, 1000.0, 11)
    cmp = core.compare(model, t)
    assert cmp.max_projection_deviation <= 1e-2


def test_cubic_overshoot_beyond_the_force_bound_is_refused() -> None:
    """The issue's spline reaches 1.9e9 m/s^2 between samples bounded by 1e4."""
    model = _history_model([0.0, 500.0, 500.001, 1000.0], [0.0, 0.0, 1e4, 1e4], "cubic")
    methods: tuple[core.types.Method, ...] = ("analytic", "numerical")
    for method in methods:
        with pytest.raises(core.InputError) as err:
            core.predict(model, [0.0, 1000.0], method=method)
        assert err.value.parameter == "history"
        assert "1.92e+09" in err.value.message and "linear" in err.value.message
    # The same samples, linear: bounded by the samples, accepted.
    linear = _history_model([0.0, 500.0, 500.001, 1000.0], [0.0, 0.0, 1e4, 1e4], "linear")
    assert np.all(np.isfinite(core.predict(linear, [0.0, 1000.0]).nu_rad_s))


def test_samples_beyond_the_force_bound_are_refused() -> None:
    model = _history_model([0.0, 10.0], [0.0, 2e4], "linear")
    with pytest.raises(core.InputError) as err:
        core.predict(model, [0.0, 10.0])
    assert err.value.parameter == "history.specific_force_ned_m_s2"
    assert MAX_SPECIFIC_FORCE_M_S2 == 1e4


def test_cubic_extrema_match_dense_sampling() -> None:
    rng = np.random.default_rng(7)
    for _ in range(20):
        t = np.cumsum(rng.uniform(0.1, 10.0, 12))
        a = rng.normal(0.0, 100.0, (12, 3))
        spline = CubicSpline(t, a, axis=0)
        peak, where = cubic_extrema(spline)
        for i in range(t.size - 1):
            x = np.linspace(t[i], t[i + 1], 2001)
            dense = np.abs(spline(x)).max(axis=0)
            # The closed form is never below the dense scan, and at most its grid error above.
            assert np.all(peak[i] >= dense - 1e-9 * np.abs(dense).max())
            assert np.all(peak[i] <= dense * (1 + 1e-5) + 1e-9)
            np.testing.assert_allclose(
                np.abs(spline(where[i])[np.arange(3), np.arange(3)]), peak[i], rtol=1e-12
            )


def test_cubic_spline_with_a_blown_up_coefficient_is_refused() -> None:
    with pytest.raises(core.InputError):
        compile_history(
            core.SpecificForceHistory(
                np.array([0.0, 1.0, 1.0 + 2e-6, 3.0]),
                np.array([[0, 0, -9.8], [0, 0, -9.8], [1e4, 0, -9.8], [-1e4, 0, -9.8]]),
                "cubic",
            )
        )
