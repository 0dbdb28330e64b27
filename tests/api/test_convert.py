"""api_schemas.to_core and cache_key: the output grid, unit conversion at the edge, the cache key,
and the core's errors at the request's fields."""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
import orjson
import pytest

import core
from api_schemas import (
    SEED_SCENARIO_REQUEST,
    InvalidRequest,
    Limits,
    invalid_request_from_core,
    output_grid,
    parse_prediction_request,
    to_core_request,
)


def _core(request: dict[str, Any]) -> Any:
    limits = Limits()
    return to_core_request(parse_prediction_request(orjson.dumps(request), limits), limits)


@pytest.mark.parametrize(
    ("t_end_s", "step_s", "expected"),
    [
        (30.0, 10.0, [0.0, 10.0, 20.0, 30.0]),
        (25.0, 10.0, [0.0, 10.0, 20.0, 25.0]),  # t_end off the grid: added after 20
        (0.3, 0.1, [0.0, 0.1, 0.2, 0.3]),  # 0.3 / 0.1 = 2.9999999999999996: on the grid
        (5.0, 10.0, [0.0, 5.0]),
        (1000.0, 30.0, [*(30.0 * np.arange(34)), 1000.0]),
        (1.0, 1.0, [0.0, 1.0]),
        (1e-12, 1.0, [0.0, 1e-12]),  # shorter than a step by more than round-off: from 0 still
        (0.0, 1.0, [0.0]),
    ],
)
def test_output_grid(t_end_s: float, step_s: float, expected: list[float]) -> None:
    t = output_grid(t_end_s, step_s, max_points=100)
    np.testing.assert_allclose(t, expected, rtol=0, atol=1e-15)
    assert t[-1] == expected[-1]  # the end is exact, not accumulated
    assert np.all(np.diff(t) > 0)


@pytest.mark.parametrize(("t_end_s", "step_s"), [(100.0, 1.0), (1e9, 1e-300), (1.0, 5e-324)])
def test_output_grid_over_the_point_limit(t_end_s: float, step_s: float) -> None:
    with pytest.raises(InvalidRequest) as info:
        output_grid(t_end_s, step_s, max_points=100)
    assert info.value.errors[0].type == "too_many_points"
    assert output_grid(99.0, 1.0, max_points=100).size == 100


def test_units_are_converted_once_to_si() -> None:
    request = copy.deepcopy(SEED_SCENARIO_REQUEST)
    request["drift"] = {
        "rate_unit": "deg/h",
        "acceleration_unit": "g",
        "terms": [
            {"powers": [0, 0, 2], "coefficients": [1.0, 0.0, 0.0]},
            {"powers": [0, 0, 0], "coefficients": [0.0, 2.0, 0.0]},
            {"powers": [1, 0, 0], "coefficients": [0.0, 0.0, 3.0]},
        ],
    }
    request["acceleration"] = {
        "t_s": [0.0, 2000.0], "a_n": [0.0, 0.0], "a_e": [0.5, 0.5], "a_d": [-1.0, -1.0],
        "unit": "g",
    }  # fmt: skip
    req = _core(request)
    deg_h = math.pi / 180 / 3600
    g = 9.80665
    powers = req.model.drift.powers.tolist()
    assert powers == [[0, 0, 0], [0, 0, 2], [1, 0, 0]]  # canonical order
    k = req.model.drift.coefficients
    assert k[0, 1] == pytest.approx(2.0 * deg_h, rel=1e-15)
    assert k[1, 0] == pytest.approx(1.0 * deg_h / g**2, rel=1e-15)
    assert k[2, 2] == pytest.approx(3.0 * deg_h / g, rel=1e-15)
    np.testing.assert_allclose(
        req.model.history.specific_force_ned_m_s2, [[0.0, 0.5 * g, -g]] * 2, rtol=1e-15
    )
    assert req.model.gravity_m_s2 is None  # a history replaces the at-rest gravity


def test_attitude_and_site_conversion() -> None:
    req = _core(SEED_SCENARIO_REQUEST)
    expected = core.dcm_from_ypr(*np.radians([30.0, 10.0, -5.0]))
    np.testing.assert_allclose(req.model.attitude_np, expected, rtol=0, atol=1e-15)
    assert req.model.site.latitude_rad == math.radians(47.23)
    assert req.model.gravity_m_s2 == pytest.approx(9.80821448581026, rel=1e-12)
    q = _core(
        copy.deepcopy(SEED_SCENARIO_REQUEST)
        | {"attitude": {"quaternion": [2**-0.5, 0, 0, 2**-0.5]}}
    )
    np.testing.assert_allclose(q.model.attitude_np, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-15)


def test_cache_key_is_deterministic_and_order_free() -> None:
    a = _core(SEED_SCENARIO_REQUEST)
    reordered = dict(reversed(list(copy.deepcopy(SEED_SCENARIO_REQUEST).items())))
    b = _core(reordered)
    assert a.key == b.key
    bumped = copy.deepcopy(SEED_SCENARIO_REQUEST)
    bumped["drift"]["terms"][0]["coefficients"][0] = math.nextafter(1e-6, 1.0)
    assert _core(bumped).key != a.key  # one ulp is a different request


def test_core_errors_are_reported_at_request_fields() -> None:
    cases = {
        # core parameter: (request path, named exactly by the table)
        "history.t_s": (["body", "acceleration", "t_s"], True),
        "site.latitude_rad": (["body", "site", "latitude_deg"], True),
        "quaternion": (["body", "attitude", "quaternion"], True),
        "t_s": (["body", "output"], True),
        "drift.powers": (["body", "drift", "terms"], True),
        "history.something_new": (["body", "acceleration"], False),
        "unheard_of": (["body"], False),
    }
    for parameter, (loc, exact) in cases.items():
        error = invalid_request_from_core(core.InputError(parameter, "bad")).errors[0]
        assert list(error.loc) == loc
        assert error.type == "model_precondition"
        # A field the path names needs no core name; a parent is told which part of it.
        assert error.msg == ("bad" if exact else f"{parameter}: bad")


def test_core_errors_at_an_element_end_their_path_with_its_index_and_type() -> None:
    cases = {
        "history.t_s": ["body", "acceleration", "t_s", 7],
        "t_s": ["body", "output", "t_s", 7],  # an element of the grid is one of t_s
    }
    for parameter, loc in cases.items():
        exc = core.InputError(parameter, "bad", index=7, kind="not_increasing")
        error = invalid_request_from_core(exc).errors[0]
        assert (list(error.loc), error.type) == (loc, "not_increasing")
