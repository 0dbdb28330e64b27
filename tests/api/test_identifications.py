"""``POST /v1/identifications``, ``GET /v1/identifications/{id}``, ``POST /v1/test-plans``."""

from __future__ import annotations

import copy
import math
from typing import Any

import httpx
import numpy as np
import pytest

import core
from api_schemas.identification import Identification
from api_schemas.identification import TestPlan as PlanDocument
from tests.core.test_identify import LINEAR5, QUAD4, SIGMA, TRUE4, TRUE5, truth

pytestmark = pytest.mark.anyio

G0 = core.STANDARD_GRAVITY_M_S2


def _ypr(c: np.ndarray) -> dict[str, float]:
    from api_schemas.identification import ypr_deg

    y, p, r = ypr_deg(c)
    return {"yaw_deg": y, "pitch_deg": p, "roll_deg": r}


def bench_request(
    powers: tuple[tuple[int, int, int], ...], seed: int, *, table: bool = False
) -> dict[str, Any]:
    """A request in deg/h and g from the synthetic benches of the core tests."""
    rng = np.random.default_rng(seed)
    experiments = []
    for name, c, t, phi, hist in truth(powers, table):
        noisy = phi + rng.normal(0.0, SIGMA, phi.shape)
        exp: dict[str, Any] = {
            "name": name,
            "attitude": _ypr(c),
            "measurements": {
                "t_s": t.tolist(),
                "drift_angle_rad": {a: noisy[:, j].tolist() for j, a in enumerate("xyz")},
                "sigma_rad": SIGMA,
            },
        }
        if hist is not None:
            f = hist.specific_force_ned_m_s2
            exp["acceleration"] = {
                "t_s": hist.t_s.tolist(),
                "a_n": f[:, 0].tolist(),
                "a_e": f[:, 1].tolist(),
                "a_d": f[:, 2].tolist(),
            }
        experiments.append(exp)
    return {
        "site": {"latitude_deg": 47.23},
        "model": {
            "rate_unit": "deg/h",
            "acceleration_unit": "g",
            "terms": [{"powers": list(p)} for p in powers],
        },
        "experiments": experiments,
    }


@pytest.fixture(scope="module")
def twelve() -> dict[str, Any]:
    return bench_request(LINEAR5, 31)


async def test_identification_in_request_units_cached_by_id(
    own_api: httpx.AsyncClient, twelve: dict[str, Any]
) -> None:
    api = own_api  # an empty cache: the first answer is a miss whatever ran before
    first = await api.post("/v1/identifications", json=twelve)
    assert first.status_code == 200, first.text
    doc = first.json()
    Identification.model_validate(doc)
    key = doc["id"]
    assert first.headers["etag"] == f'"{key}"' and first.headers["x-cache"] == "miss"
    assert first.headers["content-location"] == f"/v1/identifications/{key}"
    assert doc["kind"] == "identification" and doc["converged"] is True
    assert doc["covariance_scaling"] == "none"
    assert doc["dof"] == 12 * 30 * 3 - 15 and abs(doc["reduced_chi2"] - 1.0) < 0.14
    assert doc["observability"]["rank"] == 15 and doc["observability"]["unidentifiable"] == []
    for k, term in enumerate(doc["terms"]):
        assert term["powers"] == list(LINEAR5[k])
        z = (np.array(term["coefficients"]) - TRUE5[k]) / np.array(term["standard_errors"])
        assert np.abs(z).max() < 4.0  # deg/h, deg/h/g, deg/h/g^2 as requested
    assert len(doc["covariance"]) == 15 and doc["correlation"][0][0] == pytest.approx(1.0)
    assert [r["name"] for r in doc["residuals"]][:2] == ["x-up-0deg", "x-down-0deg"]
    assert all(r["rejected"] == [] for r in doc["residuals"])

    again = await api.post("/v1/identifications", json=twelve)
    assert again.headers["x-cache"] == "hit" and again.content == first.content
    got = await api.get(f"/v1/identifications/{key}")
    assert got.status_code == 200 and got.content == first.content
    assert (
        await api.get(f"/v1/identifications/{key}", headers={"If-None-Match": f'"{key}"'})
    ).status_code == 304


async def test_get_answers_identification_documents_only(
    api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    prediction = await api.post("/v1/predictions", json=seed_request)
    assert prediction.status_code == 200
    pid = prediction.json()["id"]
    assert (await api.get(f"/v1/identifications/{pid}")).status_code == 404
    assert (await api.get("/v1/identifications/" + "0" * 64)).status_code == 404
    assert (await api.get("/v1/identifications/not-a-key")).status_code == 404


async def test_prediction_routes_answer_prediction_documents_only(
    own_api: httpx.AsyncClient, twelve: dict[str, Any]
) -> None:
    """An identification's id is a 64-hex key like a prediction's: GET /v1/predictions/{id},
    its CSV and its plot answer 404 for it (the plot used to fail with a 500)."""
    ident = await own_api.post("/v1/identifications", json=twelve)
    assert ident.status_code == 200
    iid = ident.json()["id"]
    for path in (f"/v1/predictions/{iid}", f"/v1/predictions/{iid}/plot.png"):
        assert (await own_api.get(path)).status_code == 404, path
    csv = await own_api.get(f"/v1/predictions/{iid}", headers={"Accept": "text/csv"})
    assert csv.status_code == 404


async def test_static_quadratic_bench_names_the_unidentifiable_combinations(
    api: httpx.AsyncClient,
) -> None:
    response = await api.post("/v1/identifications", json=bench_request(QUAD4, 41))
    assert response.status_code == 200, response.text
    doc = response.json()
    obs = doc["observability"]
    assert obs["rank"] == 9 and len(obs["unidentifiable"]) == 3
    g = core.normal_gravity(math.radians(47.23), 0.0)
    for j, combo in enumerate(obs["unidentifiable"]):
        weights = {(tuple(p["powers"]), p["axis"]): p["weight"] for p in combo["parameters"]}
        axis = "xyz"[j]
        assert weights[((0, 0, 0), axis)] == pytest.approx(1.0)
        for sq in ((2, 0, 0), (0, 2, 0), (0, 0, 2)):
            assert weights[(sq, axis)] == pytest.approx(-((G0 / g) ** 2), rel=1e-9)
        assert len(weights) == 4
    for term in doc["terms"]:
        assert term["standard_errors"] == [None, None, None]
        assert term["estimable"] == [False, False, False] and "not estimable" in term["note"]
    assert all(v is None for row in doc["covariance"] for v in row)
    with_table = await api.post("/v1/identifications", json=bench_request(QUAD4, 41, table=True))
    doc = with_table.json()
    assert doc["observability"]["rank"] == 12 and doc["observability"]["unidentifiable"] == []
    for k, term in enumerate(doc["terms"]):
        z = (np.array(term["coefficients"]) - TRUE4[k]) / np.array(term["standard_errors"])
        assert np.abs(z).max() < 4.0


async def test_robust_and_scaled_covariance_say_what_they_did(
    api: httpx.AsyncClient, twelve: dict[str, Any]
) -> None:
    req = copy.deepcopy(twelve)
    req["experiments"][3]["measurements"]["drift_angle_rad"]["y"][7] += 50 * SIGMA
    req["robust"] = "3sigma"
    req["scale_covariance"] = True
    doc = (await api.post("/v1/identifications", json=req)).json()
    assert doc["covariance_scaling"] == "reduced_chi2"
    rejected = doc["residuals"][3]["rejected"]
    assert any(r["index"] == 7 and r["axis"] == "y" and r["weight"] == 0.0 for r in rejected)


async def test_missing_readings_fixed_terms_and_axes(
    api: httpx.AsyncClient, twelve: dict[str, Any]
) -> None:
    req = copy.deepcopy(twelve)
    for exp in req["experiments"]:
        z = exp["measurements"]["drift_angle_rad"]["z"]
        exp["measurements"]["drift_angle_rad"]["z"] = [
            None if i % 3 == 0 else v for i, v in enumerate(z)
        ]
    req["experiments"][0]["measurements"]["drift_angle_rad"].pop("x")
    req["model"]["terms"][4] = {
        "powers": [0, 0, 2],
        "coefficients": TRUE5[4].tolist(),
        "fixed": True,
    }
    req["model"]["terms"][3]["axes"] = ["x", "z"]
    req["model"]["terms"][3]["coefficients"] = [0.0, TRUE5[3][1], 0.0]
    doc = (await api.post("/v1/identifications", json=req)).json()
    assert len(doc["parameters"]) == 11
    assert doc["terms"][4]["fixed"] is True and doc["terms"][4]["standard_errors"] == [None] * 3
    assert doc["terms"][3]["estimated_axes"] == ["x", "z"]
    assert doc["terms"][3]["coefficients"][1] == pytest.approx(TRUE5[3][1], rel=1e-12)
    assert doc["terms"][3]["standard_errors"][1] is None


def _loc(response: httpx.Response) -> list[Any]:
    assert response.status_code == 422, response.text
    loc: list[Any] = response.json()["errors"][0]["loc"]
    return loc


async def test_bad_input_is_422_with_the_field_path(
    api: httpx.AsyncClient, twelve: dict[str, Any]
) -> None:
    def variant() -> dict[str, Any]:
        req = copy.deepcopy(twelve)
        req["experiments"] = req["experiments"][:2]
        return req

    req = variant()
    req["experiments"] = []
    assert _loc(await api.post("/v1/identifications", json=req)) == ["body", "experiments"]
    req = variant()
    req["experiments"][1]["measurements"]["sigma_rad"] = 0.0
    assert _loc(await api.post("/v1/identifications", json=req))[:5] == [
        "body",
        "experiments",
        1,
        "measurements",
        "sigma_rad",
    ]
    req = variant()
    req["experiments"][0]["measurements"]["sigma_rad"] = {"x": 1e-6, "y": -1e-6, "z": 1e-6}
    assert _loc(await api.post("/v1/identifications", json=req))[-1] == "y"
    req = variant()
    req["model"]["terms"].append({"powers": [1, 0, 0]})
    assert _loc(await api.post("/v1/identifications", json=req)) == [
        "body",
        "model",
        "terms",
        5,
        "powers",
    ]
    req = variant()
    req["experiments"][1]["measurements"]["drift_angle_rad"]["z"].pop()
    assert _loc(await api.post("/v1/identifications", json=req)) == [
        "body",
        "experiments",
        1,
        "measurements",
        "drift_angle_rad",
        "z",
    ]
    req = variant()
    req["experiments"] = req["experiments"][:1]
    m = req["experiments"][0]["measurements"]
    m["t_s"] = m["t_s"][:4]
    m["drift_angle_rad"] = {"x": m["drift_angle_rad"]["x"][:4]}
    response = await api.post("/v1/identifications", json=req)
    assert _loc(response) == ["body", "model", "terms"]
    assert "15 coefficients to estimate from only 4 readings" in response.json()["errors"][0]["msg"]
    req = variant()
    req["experiments"][0]["measurements"]["drift_angle_rad"] = {"x": [None] * 30}
    assert _loc(await api.post("/v1/identifications", json=req))[:4] == [
        "body",
        "experiments",
        0,
        "measurements",
    ]
    req = variant()
    req["experiments"][1]["name"] = req["experiments"][0]["name"]
    assert _loc(await api.post("/v1/identifications", json=req)) == [
        "body",
        "experiments",
        1,
        "name",
    ]
    req = variant()
    req["experiments"][0]["measurements"]["t_s"][5] = 1.0
    error = (await api.post("/v1/identifications", json=req)).json()["errors"][0]
    assert error["loc"] == ["body", "experiments", 0, "measurements", "t_s", 5]
    assert error["type"] == "not_increasing"  # the core's check, at the reading at fault
    req = variant()
    req["experiments"][1]["acceleration"] = {"t_s": [0.0, 1.0], "a_n": [0.0, 0.0],
                                             "a_e": [0.0, 0.0], "a_d": [-9.8, "x"]}  # fmt: skip
    error = (await api.post("/v1/identifications", json=req)).json()["errors"][0]
    # No union tag ("inline") in the path, as in a prediction's acceleration.
    assert error["loc"] == ["body", "experiments", 1, "acceleration", "a_d", 1]
    req = variant()
    req["experiments"][1]["attitude"] = {"quaternion": [1.0, 0.1, 0.0, 0.0]}
    error = (await api.post("/v1/identifications", json=req)).json()["errors"][0]
    assert error["loc"] == ["body", "experiments", 1, "attitude", "quaternion"]
    assert error["type"] == "quaternion_norm" and "0.001" in error["msg"]


async def test_test_plan_with_ready_made_positions(api: httpx.AsyncClient) -> None:
    req: dict[str, Any] = {
        "site": {"latitude_deg": 47.23},
        "model": {
            "rate_unit": "deg/h",
            "acceleration_unit": "g",
            "terms": [{"powers": list(p)} for p in QUAD4],
        },
        "positions": "twelve",
        "sampling": {"t_end_s": 1800.0, "step_s": 60.0, "sigma_rad": SIGMA},
    }
    response = await api.post("/v1/test-plans", json=req)
    assert response.status_code == 200, response.text
    doc = response.json()
    PlanDocument.model_validate(doc)
    assert len(doc["experiments"]) == 12 and doc["readings"] == 12 * 30 * 3
    assert doc["observability"]["rank"] == 9 and len(doc["observability"]["unidentifiable"]) == 3
    # A rate-table run added as an experiment of its own separates them.
    _, c, t, _, hist = truth(QUAD4, True)[-1]
    assert hist is not None
    f = hist.specific_force_ned_m_s2
    req["experiments"] = [
        {
            "name": "rate-table",
            "attitude": _ypr(c),
            "acceleration": {
                "t_s": hist.t_s.tolist(),
                "a_n": f[:, 0].tolist(),
                "a_e": f[:, 1].tolist(),
                "a_d": f[:, 2].tolist(),
            },
            "measurements": {"t_s": t.tolist(), "sigma_rad": SIGMA},
        }
    ]
    doc = (await api.post("/v1/test-plans", json=req)).json()
    assert doc["observability"]["rank"] == 12
    assert all(se is not None for term in doc["terms"] for se in term["standard_errors"])
    # The plan's standard errors are those of the fit (the Jacobian at zero drift vs at the
    # estimate differ by the drift's feedback, a fraction of a percent).
    fit = (await api.post("/v1/identifications", json=bench_request(QUAD4, 41, table=True))).json()
    for planned, fitted in zip(doc["terms"], fit["terms"], strict=True):
        ratio = np.array(planned["standard_errors"]) / np.array(fitted["standard_errors"])
        assert np.abs(ratio - 1.0).max() < 0.02
    tumble = dict(req, positions={"tumble": {"axis": "x", "steps": 8}}, experiments=[])
    doc = (await api.post("/v1/test-plans", json=tumble)).json()
    assert [e["name"] for e in doc["experiments"]][:2] == ["tumble-x-0deg", "tumble-x-45deg"]
    bad = dict(req, positions="six", sampling=None, experiments=[])
    assert _loc(await api.post("/v1/test-plans", json=bad)) == ["body", "sampling"]


async def test_openapi_declares_the_operations(api: httpx.AsyncClient) -> None:
    doc = (await api.get("/openapi.json")).json()
    ops = {op["operationId"] for item in doc["paths"].values() for op in item.values()}
    assert {"identify_drift", "get_identification", "plan_test"} <= ops
    schemas = doc["components"]["schemas"]
    assert {"IdentificationRequest", "TestPlanRequest", "Identification", "TestPlan"} <= set(
        schemas
    )
    body = doc["paths"]["/v1/identifications"]["post"]["requestBody"]
    assert body["content"]["application/json"]["schema"]["$ref"].endswith("/IdentificationRequest")


async def test_an_experiment_names_an_uploaded_history_by_id(api: httpx.AsyncClient) -> None:
    """Issue 11: an identification (or test-plan) experiment takes ``history_id`` as a
    prediction does, with the same result as the samples inline; an unknown id is a 422 at it."""
    _, c, t, _, hist = truth(QUAD4, True)[-1]
    assert hist is not None
    f = hist.specific_force_ned_m_s2
    rows = "\n".join(
        ",".join(repr(float(x)) for x in (ts, *a)) for ts, a in zip(hist.t_s, f, strict=True)
    )
    uploaded = await api.post(
        "/v1/histories",
        content=f"t_s,a_n,a_e,a_d\n{rows}\n".encode(),
        headers={"content-type": "text/csv"},
    )
    assert uploaded.status_code == 201, uploaded.text
    inline = {
        "t_s": hist.t_s.tolist(),
        "a_n": f[:, 0].tolist(),
        "a_e": f[:, 1].tolist(),
        "a_d": f[:, 2].tolist(),
    }

    def plan(acceleration: dict[str, Any]) -> dict[str, Any]:
        return {
            "site": {"latitude_deg": 47.23},
            "model": {"terms": [{"powers": list(p)} for p in QUAD4]},
            "experiments": [
                {
                    "name": "rate-table",
                    "attitude": _ypr(c),
                    "acceleration": acceleration,
                    "measurements": {"t_s": t.tolist(), "sigma_rad": SIGMA},
                }
            ],
        }

    by_id = await api.post("/v1/test-plans", json=plan({"history_id": uploaded.json()["id"]}))
    written = await api.post("/v1/test-plans", json=plan(inline))
    assert by_id.status_code == 200, by_id.text
    assert by_id.content == written.content
    unknown = await api.post("/v1/test-plans", json=plan({"history_id": "history-" + "0" * 64}))
    assert unknown.status_code == 422
    assert unknown.json()["errors"][0]["loc"][-1] == "history_id"


@pytest.mark.parametrize(
    ("positions", "loc"),
    [
        ("bogus", ["body", "positions"]),
        (5, ["body", "positions"]),
        ({"tumble": {"axis": "q"}}, ["body", "positions", "tumble", "axis"]),
    ],
)
async def test_a_bad_position_set_is_one_error_at_its_path(
    api: httpx.AsyncClient, positions: Any, loc: list[Any]
) -> None:
    """positions is a tagged union (a preset's name, or a tumble): one error, at the request's
    path, with no pydantic branch names in it."""
    req = {
        "site": {"latitude_deg": 47.23},
        "model": {"rate_unit": "deg/h", "acceleration_unit": "g", "terms": [{"powers": [0, 0, 0]}]},
        "positions": positions,
        "sampling": {"t_end_s": 600.0, "step_s": 60.0, "sigma_rad": SIGMA},
    }
    response = await api.post("/v1/test-plans", json=req)
    assert response.status_code == 422
    assert [e["loc"] for e in response.json()["errors"]] == [loc]
