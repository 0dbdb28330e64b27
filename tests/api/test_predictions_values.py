"""POST /v1/predictions against the reference answers of MODEL.md section 5 (seed_scenario.json)."""

from __future__ import annotations

import copy
import math
from typing import Any

import httpx
import numpy as np
import pytest

from api_schemas import Prediction

pytestmark = pytest.mark.anyio

# Of max nu (rates) or of max |drift angle| (angles): the JSON round trip is exact (shortest
# repr), so the service answers as the core does, whose reference agrees with the vectors to
# 3e-15 (rates) and 3e-13 (angles, 1e4 s); see tests/core/test_reference.py.
NUMERICAL_RTOL = 2e-12
ANALYTIC_DEVIATION = 1e-2  # the paper's 1 %


def _xyz(series: dict[str, list[float]]) -> np.ndarray:
    return np.column_stack([series["x"], series["y"], series["z"]])


def _deviations(doc: dict[str, Any], ref: dict[str, Any]) -> dict[str, float]:
    nu_ref = np.asarray(ref["nu_rad_s"])
    scale = nu_ref.max()
    phi_ref = _xyz(ref["drift_angle_rad"])
    return {
        "nu": float(np.abs(np.asarray(doc["nu_rad_s"]) - nu_ref).max() / scale),
        "omega": float(
            np.abs(_xyz(doc["omega_platform_rad_s"]) - _xyz(ref["omega_platform_rad_s"])).max()
            / scale
        ),
        "phi": float(
            np.linalg.norm(_xyz(doc["drift_angle_rad"]) - phi_ref, axis=1).max()
            / np.linalg.norm(phi_ref, axis=1).max()
        ),
    }


async def _predict(api: httpx.AsyncClient, request: dict[str, Any]) -> dict[str, Any]:
    response = await api.post("/v1/predictions", json=request)
    assert response.status_code == 200, response.text
    Prediction.model_validate_json(response.content)
    doc: dict[str, Any] = response.json()
    return doc


@pytest.mark.parametrize("horizon", ["horizon_1000s", "horizon_10000s"])
async def test_numerical_matches_reference_vectors(
    api: httpx.AsyncClient, vectors: dict[str, Any], horizon: str
) -> None:
    ref = vectors[horizon]
    doc = await _predict(api, ref["request"])
    assert doc["method"] == "numerical"
    assert doc["intervals"] == []
    np.testing.assert_allclose(doc["t_s"], ref["t_s"], rtol=0, atol=1e-9)
    assert doc["gravity_m_s2"] == pytest.approx(ref["gravity_m_s2_used"], rel=1e-9)
    dev = _deviations(doc, ref)
    assert dev["nu"] < NUMERICAL_RTOL
    assert dev["omega"] < NUMERICAL_RTOL
    assert dev["phi"] < NUMERICAL_RTOL
    # The inertial projection has the same magnitude; the rotation angle integrates nu.
    omega_i = _xyz(doc["omega_inertial_rad_s"])
    np.testing.assert_allclose(np.linalg.norm(omega_i, axis=1), doc["nu_rad_s"], rtol=1e-9)
    t, nu = np.asarray(ref["t_s"]), np.asarray(ref["nu_rad_s"])
    trapezoid = np.concatenate([[0.0], np.cumsum(np.diff(t) * (nu[1:] + nu[:-1]) / 2)])
    np.testing.assert_allclose(doc["rotation_angle_rad"], trapezoid, rtol=1e-6, atol=1e-15)


@pytest.mark.parametrize("horizon", ["horizon_1000s", "horizon_10000s"])
async def test_analytic_within_one_percent_of_reference(
    api: httpx.AsyncClient, vectors: dict[str, Any], horizon: str
) -> None:
    ref = vectors[horizon]
    request = copy.deepcopy(ref["request"]) | {"method": "analytic"}
    doc = await _predict(api, request)
    assert doc["method"] == "analytic"
    dev = _deviations(doc, ref)
    assert dev["omega"] < ANALYTIC_DEVIATION
    assert dev["nu"] < ANALYTIC_DEVIATION
    intervals = doc["intervals"]
    assert len(intervals) >= 1
    assert intervals[0]["t_start_s"] == 0.0
    assert intervals[-1]["t_end_s"] == pytest.approx(ref["t_s"][-1])
    for a, b in zip(intervals, intervals[1:], strict=False):
        assert b["t_start_s"] == pytest.approx(a["t_end_s"])
    for iv in intervals:
        assert math.isclose(float(np.linalg.norm(iv["axis"])), 1.0, rel_tol=1e-9)
        assert iv["branch"] in {"ch", "sh", "sin", "rational", "exponential", "zero", "elliptic"}


async def test_compare_reports_deviations_against_reference(
    api: httpx.AsyncClient, vectors: dict[str, Any]
) -> None:
    ref = vectors["horizon_1000s"]
    request = copy.deepcopy(ref["request"]) | {"method": "analytic", "compare": True}
    doc = await _predict(api, request)
    cmp = doc["comparison"]
    own = _deviations(doc, ref)
    # The service's reference agrees with the vectors, so its deviation is the one we measure.
    assert cmp["max_projection_deviation"] == pytest.approx(own["omega"], rel=1e-3, abs=1e-8)
    assert cmp["max_nu_deviation"] == pytest.approx(own["nu"], rel=1e-3, abs=1e-8)
    assert 0 < cmp["max_projection_deviation"] < ANALYTIC_DEVIATION
    assert cmp["max_drift_angle_deviation_rad"] >= 0
    assert cmp["method"] == doc["method"] == "analytic"
    assert cmp["method_wall_time_s"] > 0 and cmp["reference_wall_time_s"] > 0
    assert cmp["time_ratio"] == pytest.approx(
        cmp["reference_wall_time_s"] / cmp["method_wall_time_s"]
    )
    assert cmp["memory_ratio"] == pytest.approx(
        cmp["reference_peak_memory_bytes"] / cmp["method_peak_memory_bytes"]
    )


async def test_numerical_with_compare_reports_the_reference_series(
    api: httpx.AsyncClient, vectors: dict[str, Any]
) -> None:
    ref = vectors["horizon_1000s"]
    doc = await _predict(api, copy.deepcopy(ref["request"]) | {"compare": True})
    assert doc["method"] == "numerical" and doc["intervals"] == []
    assert _deviations(doc, ref)["omega"] < NUMERICAL_RTOL
    assert doc["comparison"]["max_projection_deviation"] < ANALYTIC_DEVIATION


async def test_quaternion_attitude_equals_yaw_pitch_roll(
    api: httpx.AsyncClient, vectors: dict[str, Any]
) -> None:
    ref = vectors["horizon_1000s"]
    request = copy.deepcopy(ref["request"])
    yaw, pitch, roll = (math.radians(a) for a in (30.0, 10.0, -5.0))
    # Hamilton product qz(yaw) * qy(pitch) * qx(roll), scalar first: C_np = Rz Ry Rx.
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    q = [
        cy * cp * cr + sy * sp * sr,
        cy * cp * sr - sy * sp * cr,
        cy * sp * cr + sy * cp * sr,
        sy * cp * cr - cy * sp * sr,
    ]
    request["attitude"] = {"quaternion": q}
    doc = await _predict(api, request)
    assert _deviations(doc, ref)["omega"] < NUMERICAL_RTOL


async def test_deg_per_hour_per_g_units_give_the_same_drift(
    api: httpx.AsyncClient, vectors: dict[str, Any]
) -> None:
    ref = vectors["horizon_1000s"]
    request = copy.deepcopy(ref["request"])
    deg_h = math.pi / 180 / 3600
    g = 9.80665
    for term in request["drift"]["terms"]:
        order = sum(term["powers"])
        term["coefficients"] = [k / deg_h * g**order for k in term["coefficients"]]
    request["drift"]["rate_unit"] = "deg/h"
    request["drift"]["acceleration_unit"] = "g"
    doc = await _predict(api, request)
    assert _deviations(doc, ref)["omega"] < NUMERICAL_RTOL


async def test_acceleration_history_at_rest_equals_the_static_default(
    api: httpx.AsyncClient, vectors: dict[str, Any]
) -> None:
    ref = vectors["horizon_1000s"]
    request = copy.deepcopy(ref["request"])
    g_in_g = ref["gravity_m_s2_used"] / 9.80665
    request["acceleration"] = {
        "t_s": [0.0, 500.0, 1000.0],
        "a_n": [0.0, 0.0, 0.0],
        "a_e": [0.0, 0.0, 0.0],
        "a_d": [-g_in_g] * 3,
        "unit": "g",
        "interpolation": "linear",
    }
    doc = await _predict(api, request)
    assert _deviations(doc, ref)["omega"] < NUMERICAL_RTOL


async def test_explicit_output_times(api: httpx.AsyncClient, vectors: dict[str, Any]) -> None:
    ref = vectors["horizon_1000s"]
    request = copy.deepcopy(ref["request"])
    picked = [0, 7, 50, 100]
    request["output"] = {"t_s": [ref["t_s"][i] for i in picked]}
    doc = await _predict(api, request)
    assert doc["t_s"] == [ref["t_s"][i] for i in picked]
    nu_ref = np.asarray(ref["nu_rad_s"])
    np.testing.assert_allclose(
        doc["nu_rad_s"], nu_ref[picked], rtol=0, atol=NUMERICAL_RTOL * nu_ref.max()
    )


@pytest.mark.parametrize("representation", ["elliptic", "auto"])
async def test_other_representations_stay_within_one_percent(
    api: httpx.AsyncClient, vectors: dict[str, Any], representation: str
) -> None:
    ref = vectors["horizon_1000s"]
    request = copy.deepcopy(ref["request"]) | {
        "method": "analytic",
        "representation": representation,
    }
    doc = await _predict(api, request)
    assert _deviations(doc, ref)["omega"] < ANALYTIC_DEVIATION
