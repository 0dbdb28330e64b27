"""v1.1 of the contract: method auto (the default) and picard, what the response says about how
it was made, and the small things a user hit (issue 7, defects 9 and 11)."""

from __future__ import annotations

import copy
import math
from typing import Any

import httpx
import numpy as np
import pytest

from api_schemas import Prediction

pytestmark = pytest.mark.anyio


def _xyz(series: dict[str, list[float]]) -> np.ndarray:
    return np.column_stack([series["x"], series["y"], series["z"]])


async def _predict(api: httpx.AsyncClient, request: dict[str, Any]) -> dict[str, Any]:
    response = await api.post("/v1/predictions", json=request)
    assert response.status_code == 200, response.text
    doc: dict[str, Any] = response.json()
    Prediction.model_validate(doc)  # the bytes follow the schema they are built from
    return doc


def _rate_table(seed: dict[str, Any], seconds: float = 60.0) -> dict[str, Any]:
    """2 g horizontal specific force turning at 6 rpm, sampled every second (linear)."""
    t = np.arange(0.0, seconds + 1.0, 1.0)
    spin = 2.0 * math.pi * 6.0 / 60.0 * t
    request = copy.deepcopy(seed)
    request["acceleration"] = {
        "t_s": t.tolist(),
        "a_n": (2.0 * np.cos(spin)).tolist(),
        "a_e": (2.0 * np.sin(spin)).tolist(),
        "a_d": [-1.0] * t.size,
        "unit": "g",
    }
    request["output"] = {"t_end_s": seconds, "step_s": 1.0}
    request.pop("method", None)
    return request


async def test_auto_is_the_default_and_names_the_method_it_used(
    api: httpx.AsyncClient, seed_request: dict[str, Any], vectors: dict[str, Any]
) -> None:
    request = copy.deepcopy(seed_request)
    request.pop("method")
    doc = await _predict(api, request)
    assert doc["method"] in ("analytic", "picard")  # never "auto"
    ref = vectors["horizon_1000s"]
    deviation = np.max(
        np.abs(_xyz(doc["omega_platform_rad_s"]) - _xyz(ref["omega_platform_rad_s"]))
    )
    # auto meets the request's tolerance (1e-2 of max nu) whichever method it took.
    assert deviation <= 1e-2 * max(ref["nu_rad_s"])
    assert (doc["intervals"] != []) == (doc["method"] == "analytic")


async def test_auto_takes_picard_on_a_rate_table(
    api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    doc = await _predict(api, _rate_table(seed_request))
    assert doc["method"] == "picard" and doc["intervals"] == []
    reference = await _predict(api, _rate_table(seed_request) | {"method": "numerical"})
    scale = max(reference["nu_rad_s"])
    for name in ("omega_platform_rad_s", "omega_inertial_rad_s", "drift_angle_rad"):
        a, b = _xyz(doc[name]), _xyz(reference[name])
        assert np.max(np.abs(a - b)) <= 1e-9 * (scale if "omega" in name else np.max(np.abs(b)))


async def test_picard_agrees_with_the_vectors(
    api: httpx.AsyncClient, seed_request: dict[str, Any], vectors: dict[str, Any]
) -> None:
    doc = await _predict(api, seed_request | {"method": "picard"})
    ref = vectors["horizon_1000s"]
    assert doc["method"] == "picard"
    scale = max(ref["nu_rad_s"])
    assert np.max(np.abs(np.asarray(doc["nu_rad_s"]) - ref["nu_rad_s"])) <= 1e-9 * scale
    phi = _xyz(ref["drift_angle_rad"])
    assert np.max(np.abs(_xyz(doc["drift_angle_rad"]) - phi)) <= 1e-9 * np.max(np.abs(phi))


async def test_compare_puts_the_method_used_beside_numerical(
    api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    doc = await _predict(api, seed_request | {"method": "picard", "compare": True})
    cmp = doc["comparison"]
    assert cmp["method"] == doc["method"] == "picard"
    assert cmp["max_projection_deviation"] < 1e-9
    assert cmp["max_drift_angle_deviation_rad"] < 1e-12
    assert cmp["time_ratio"] == pytest.approx(
        cmp["reference_wall_time_s"] / cmp["method_wall_time_s"]
    )


async def test_elliptic_intervals_carry_their_coefficients(
    api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    doc = await _predict(api, seed_request | {"method": "analytic", "representation": "elliptic"})
    elliptic = [iv for iv in doc["intervals"] if iv["branch"] == "elliptic"]
    assert elliptic, "MODEL.md's scenario is identifiable by eq. (7)"
    for iv in elliptic:
        r, h, p = (iv["elliptic"][k] for k in ("r", "h", "p"))
        nu0 = iv["nu0_rad_s"]
        # nu'^2 = 2 r nu^3 + 2 h nu^2 + 2 p nu >= 0 at the start of the interval.
        assert 2 * r * nu0**3 + 2 * h * nu0**2 + 2 * p * nu0 >= -1e-30
    liouville = await _predict(api, seed_request | {"method": "analytic"})
    assert all(iv["elliptic"] is None for iv in liouville["intervals"])


async def test_gravity_is_null_with_a_history(
    api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    at_rest = await _predict(api, seed_request)
    assert at_rest["gravity_m_s2"] == pytest.approx(9.80821448581026, rel=1e-15)
    doc = await _predict(api, _rate_table(seed_request, 10.0) | {"method": "picard"})
    assert doc["gravity_m_s2"] is None


async def test_a_hand_typed_quaternion_is_normalized_and_noted(
    api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    request = copy.deepcopy(seed_request)
    request["attitude"] = {"quaternion": [0.9515, 0.0381, 0.0954, 0.2897]}  # 4 digits
    doc = await _predict(api, request)
    assert len(doc["notes"]) == 1 and "normalized" in doc["notes"][0]
    exact = copy.deepcopy(seed_request)
    exact["attitude"] = {"quaternion": [1.0, 0.0, 0.0, 0.0]}
    assert (await _predict(api, exact))["notes"] == []


async def test_quaternion_norm_error_states_the_numbers(
    api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    request = copy.deepcopy(seed_request)
    request["attitude"] = {"quaternion": [1.0, 0.1, 0.0, 0.0]}
    response = await api.post("/v1/predictions", json=request)
    assert response.status_code == 422
    msg = response.json()["errors"][0]["msg"]
    assert "1.00498756" in msg and "0.001" in msg and "{" not in msg


async def test_the_grid_always_ends_at_t_end(
    api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    doc = await _predict(api, seed_request | {"output": {"t_end_s": 100.0, "step_s": 30.0}})
    assert doc["t_s"] == [0.0, 30.0, 60.0, 90.0, 100.0]


async def test_negative_zero_shares_the_id_of_zero(
    api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    a = copy.deepcopy(seed_request)
    a["attitude"] = {"yaw_deg": 0.0, "pitch_deg": 0.0, "roll_deg": 0.0}
    b = copy.deepcopy(seed_request)
    b["attitude"] = {"yaw_deg": -0.0, "pitch_deg": -0.0, "roll_deg": -0.0}
    assert (await _predict(api, a))["id"] == (await _predict(api, b))["id"]


@pytest.mark.parametrize(
    ("body", "loc"),
    [
        (b'{"site": {"latitude_deg": 10, "latitude_deg": 20}}', ["body", "site", "latitude_deg"]),
        (b'{"method": "picard", "method": "numerical"}', ["body", "method"]),
    ],
)
async def test_a_key_given_twice_is_refused(
    api: httpx.AsyncClient, body: bytes, loc: list[Any]
) -> None:
    response = await api.post(
        "/v1/predictions", content=body, headers={"content-type": "application/json"}
    )
    assert response.status_code == 422
    error = response.json()["errors"][0]
    assert error["type"] == "duplicate_key" and error["loc"] == loc


async def test_unknown_method_is_422(api: httpx.AsyncClient, seed_request: dict[str, Any]) -> None:
    response = await api.post("/v1/predictions", json=seed_request | {"method": "fast"})
    assert response.status_code == 422
    assert response.json()["errors"][0]["loc"] == ["body", "method"]


async def test_a_null_quaternion_is_refused(
    api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    request = copy.deepcopy(seed_request)
    request["attitude"] = {"yaw_deg": 10.0, "quaternion": None}
    response = await api.post("/v1/predictions", json=request)
    assert response.status_code == 422
    error = response.json()["errors"][0]
    assert error["loc"] == ["body", "attitude", "quaternion"] and error["type"] == "quaternion_null"


async def test_a_normalized_quaternion_keeps_its_note_whatever_came_first(
    own_api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    api = own_api  # an empty cache: whichever comes first is computed
    exact = copy.deepcopy(seed_request)
    exact["attitude"] = {"yaw_deg": 0.0}
    typed = copy.deepcopy(exact)
    typed["attitude"] = {"quaternion": [1.0002, 0.0, 0.0, 0.0]}
    first = await _predict(api, exact)
    second = await _predict(api, typed)
    assert first["notes"] == [] and len(second["notes"]) == 1
    assert first["id"] != second["id"]
    assert first["drift_angle_rad"] == second["drift_angle_rad"]  # the same attitude
