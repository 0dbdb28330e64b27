"""The core's preconditions on the grid, the history and the attitude: each names its parameter,
the element at fault and its kind, and survives pickling (workers raise, the server reports)."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

import core
from core.examples import seed_scenario


def _with_history(t: list[float], peak: float = 9.8) -> core.PlatformModel:
    force = np.tile([0.0, 0.0, -9.8], (len(t), 1))
    force[-1, 0] = peak
    history = core.SpecificForceHistory(np.array(t), force, "linear")
    return dataclasses.replace(seed_scenario(), history=history, gravity_m_s2=None)


CASES = [
    # (what, model, output times, parameter, index, kind)
    ("grid empty", seed_scenario(), [], "t_s", None, "too_short"),
    ("grid negative", seed_scenario(), [-1.0, 2.0], "t_s", 0, "negative_time"),
    ("grid repeats", seed_scenario(), [0.0, 5.0, 5.0], "t_s", 2, "not_increasing"),
    ("grid decreases", seed_scenario(), [0.0, 5.0, 4.0, 6.0], "t_s", 2, "not_increasing"),
    ("grid not finite", seed_scenario(), [0.0, np.nan], "t_s", 1, "not_finite"),
    ("history repeats", _with_history([0.0, 5.0, 5.0, 9.0]), [0.0, 9.0], "history.t_s", 2,
     "not_increasing"),
    ("history ends early", _with_history([0.0, 5.0, 8.0]), [0.0, 9.0], "history.t_s", None,
     "history_coverage"),
    ("history starts late", _with_history([1.0, 5.0, 9.0]), [0.0, 9.0], "history.t_s", None,
     "history_coverage"),
    ("history too strong", _with_history([0.0, 9.0], peak=2e4), [0.0, 9.0],
     "history.specific_force_ned_m_s2", 1, "out_of_range"),
    ("history one sample", _with_history([0.0]), [0.0], "history.t_s", None, "too_short"),
]  # fmt: skip


@pytest.mark.parametrize(("what", "model", "t", "parameter", "index", "kind"), CASES)
def test_preconditions_name_parameter_index_and_kind(
    what: str,
    model: core.PlatformModel,
    t: list[float],
    parameter: str,
    index: int | None,
    kind: str,
) -> None:
    estimate = lambda m, t: core.estimate_work(m, t, "auto", 1e-2)  # noqa: E731
    for check in (core.check_inputs, core.predict, estimate):
        with pytest.raises(core.InputError) as err:
            check(model, t)
        assert (err.value.parameter, err.value.index, err.value.kind) == (parameter, index, kind)
        again = pickle.loads(pickle.dumps(err.value))
        assert type(again) is type(err.value)
        assert (again.parameter, again.message, again.index, again.kind) == (
            parameter,
            err.value.message,
            index,
            kind,
        )


def test_estimate_work_refuses_an_unknown_method() -> None:
    with pytest.raises(core.InputError) as err:
        core.estimate_work(seed_scenario(), [0.0, 1.0], "bogus", 1e-2)  # type: ignore[arg-type]
    assert (err.value.parameter, err.value.kind) == ("method", "unknown_method")


def test_good_inputs_pass_and_return_the_grid() -> None:
    t = core.check_inputs(_with_history([0.0, 5.0, 9.0]), [0, 4.5, 9])
    assert t.dtype == np.float64 and t.tolist() == [0.0, 4.5, 9.0]


@pytest.mark.parametrize(
    ("q", "ok"),
    [
        ([1.0, 0.0, 0.0, 0.0], True),
        ([1.0 + 9e-4, 0.0, 0.0, 0.0], True),  # within 1e-3: normalized
        ([1.0 + 1.1e-3, 0.0, 0.0, 0.0], False),
        ([0.0, 0.0, 0.0, 0.0], False),
        ([1.0, 1.0, 1.0, 1.0], False),
    ],
)
def test_quaternion_norm_within_tolerance_is_normalized_else_refused(
    q: list[float], ok: bool
) -> None:
    if ok:
        dcm = core.dcm_from_quaternion(q)
        np.testing.assert_allclose(dcm.T @ dcm, np.eye(3), atol=1e-15)
        return
    with pytest.raises(core.InputError) as err:
        core.dcm_from_quaternion(q)
    assert err.value.kind == "quaternion_norm" and err.value.parameter == "quaternion"
    assert f"{core.QUATERNION_NORM_TOLERANCE:g}" in err.value.message


def test_work_limit_error_pickles_with_its_fields() -> None:
    exc = core.WorkLimitError("tolerance", "too many intervals", kind="work_limit")
    again = pickle.loads(pickle.dumps(exc))
    assert type(again) is core.WorkLimitError and again.kind == "work_limit"
