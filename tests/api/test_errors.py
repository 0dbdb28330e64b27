"""Bad input: 422/413/415/404/405 problem+json naming the field and the reason, never a 500.

The tables below are the bad-input catalogue (wrong types, NaN, huge arrays, bad steps, unknown
units, quaternion norms, orders and sizes over the limits, truncated or non-JSON bodies, wrong
media types): each case states the status, the field path and the error type it must get.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from typing import Any

import httpx
import pytest
from fastapi import FastAPI

from api_schemas import Problem
from app.main import create_app
from app.settings import Settings
from tests.api.conftest import serving

pytestmark = pytest.mark.anyio

Mutation = Callable[[dict[str, Any]], None]


def _set(path: str, value: Any) -> Mutation:
    def mutate(request: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        node: Any = request
        for part in parents:
            node = node[int(part)] if isinstance(node, list) else node.setdefault(part, {})
        if isinstance(node, list):
            node[int(last)] = value
        else:
            node[last] = value

    return mutate


def _delete(path: str) -> Mutation:
    def mutate(request: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        node: Any = request
        for part in parents:
            node = node[part]
        del node[last]

    return mutate


def _history(**fields: Any) -> Mutation:
    base = {
        "t_s": [0.0, 500.0, 1000.0],
        "a_n": [0.0, 0.0, 0.0],
        "a_e": [0.0, 0.0, 0.0],
        "a_d": [-9.8, -9.8, -9.8],
    }
    return _set("acceleration", base | fields)


def _dup_term(request: dict[str, Any]) -> None:
    request["drift"]["terms"].append(copy.deepcopy(request["drift"]["terms"][2]))


# (case id, mutation of the seed request, expected loc of the first error, expected type)
CASES: list[tuple[str, Mutation, list[Any], str]] = [
    (
        "latitude too high",
        _set("site.latitude_deg", 90.5),
        ["body", "site", "latitude_deg"],
        "less_than_equal",
    ),
    ("latitude missing", _delete("site.latitude_deg"), ["body", "site", "latitude_deg"], "missing"),
    (
        "latitude as string",
        _set("site.latitude_deg", "47.2"),
        ["body", "site", "latitude_deg"],
        "float_type",
    ),
    (
        "latitude as bool",
        _set("site.latitude_deg", True),
        ["body", "site", "latitude_deg"],
        "float_type",
    ),
    (
        "latitude null",
        _set("site.latitude_deg", None),
        ["body", "site", "latitude_deg"],
        "float_type",
    ),
    ("height absurd", _set("site.height_m", 1e9), ["body", "site", "height_m"], "less_than_equal"),
    (
        "unknown field",
        _set("site.longitude_deg", 1.0),
        ["body", "site", "longitude_deg"],
        "extra_forbidden",
    ),
    ("site not an object", _set("site", [1, 2]), ["body", "site"], "model_type"),
    (
        "both attitude forms",
        _set("attitude.quaternion", [1.0, 0.0, 0.0, 0.0]),
        ["body", "attitude"],
        "attitude_form",
    ),
    (
        "quaternion not unit",
        _set("attitude", {"quaternion": [1.0, 0.1, 0.0, 0.0]}),
        ["body", "attitude", "quaternion"],
        "quaternion_norm",
    ),
    (
        "quaternion 3 long",
        _set("attitude", {"quaternion": [1.0, 0.0, 0.0]}),
        ["body", "attitude", "quaternion"],
        "too_short",
    ),
    (
        "quaternion zero",
        _set("attitude", {"quaternion": [0.0, 0.0, 0.0, 0.0]}),
        ["body", "attitude", "quaternion"],
        "quaternion_norm",
    ),
    (
        "yaw absurd",
        _set("attitude.yaw_deg", 1e6),
        ["body", "attitude", "yaw_deg"],
        "less_than_equal",
    ),
    (
        "bad rate unit",
        _set("drift.rate_unit", "deg/s"),
        ["body", "drift", "rate_unit"],
        "literal_error",
    ),
    (
        "bad acceleration unit",
        _set("drift.acceleration_unit", "G"),
        ["body", "drift", "acceleration_unit"],
        "literal_error",
    ),
    ("no terms", _set("drift.terms", []), ["body", "drift", "terms"], "too_short"),
    (
        "negative power",
        _set("drift.terms.1.powers", [-1, 0, 0]),
        ["body", "drift", "terms", 1, "powers", 0],
        "greater_than_equal",
    ),
    (
        "fractional power",
        _set("drift.terms.1.powers", [0.5, 0, 0]),
        ["body", "drift", "terms", 1, "powers", 0],
        "int_type",
    ),
    (
        "two powers",
        _set("drift.terms.1.powers", [1, 0]),
        ["body", "drift", "terms", 1, "powers"],
        "too_short",
    ),
    (
        "order above limit",
        _set("drift.terms.1.powers", [3, 2, 2]),
        ["body", "drift", "terms", 1, "powers"],
        "order_too_high",
    ),
    ("duplicate powers", _dup_term, ["body", "drift", "terms", 6, "powers"], "duplicate_powers"),
    (
        "two coefficients",
        _set("drift.terms.0.coefficients", [1e-6, 0.0]),
        ["body", "drift", "terms", 0, "coefficients"],
        "too_short",
    ),
    (
        "string coefficient",
        _set("drift.terms.0.coefficients", [1e-6, "0", 0.0]),
        ["body", "drift", "terms", 0, "coefficients", 1],
        "float_type",
    ),
    ("output missing", _delete("output"), ["body", "output"], "missing"),
    ("output empty", _set("output", {}), ["body", "output", "t_s"], "missing"),
    ("step without end", _set("output", {"step_s": 1.0}), ["body", "output", "t_end_s"], "missing"),
    ("both output forms", _set("output.t_s", [0.0, 1.0]), ["body", "output"], "output_form"),
    ("negative step", _set("output.step_s", -1.0), ["body", "output", "step_s"], "greater_than"),
    ("zero end", _set("output.t_end_s", 0.0), ["body", "output", "t_end_s"], "greater_than"),
    (
        "too many points",
        _set("output.step_s", 1e-4),
        ["body", "output", "step_s"],
        "too_many_points",
    ),
    (
        "horizon too long",
        _set("output", {"t_end_s": 1e12, "step_s": 1e9}),
        ["body", "output", "t_end_s"],
        "horizon_too_long",
    ),
    (
        "times not increasing",
        _set("output", {"t_s": [0.0, 5.0, 5.0]}),
        ["body", "output", "t_s", 2],
        "not_increasing",
    ),
    (
        "times decreasing",
        _set("output", {"t_s": [0.0, 5.0, 4.0]}),
        ["body", "output", "t_s", 2],
        "not_increasing",
    ),
    (
        "negative time",
        _set("output", {"t_s": [-1.0, 5.0]}),
        ["body", "output", "t_s", 0],
        "negative_time",
    ),
    ("empty times", _set("output", {"t_s": []}), ["body", "output", "t_s"], "too_short"),
    ("bad method", _set("method", "exact"), ["body", "method"], "literal_error"),
    (
        "bad representation",
        _set("representation", "weierstrass"),
        ["body", "representation"],
        "literal_error",
    ),
    ("tolerance zero", _set("tolerance", 0.0), ["body", "tolerance"], "greater_than_equal"),
    ("tolerance one", _set("tolerance", 1.0), ["body", "tolerance"], "less_than_equal"),
    ("compare as string", _set("compare", "yes"), ["body", "compare"], "bool_type"),
    (
        "negative gravity",
        _set("gravity_m_s2", -9.8),
        ["body", "gravity_m_s2"],
        "greater_than_equal",
    ),
    (
        "earth rate absurd",
        _set("earth_rate_rad_s", 1.0),
        ["body", "earth_rate_rad_s"],
        "less_than_equal",
    ),
    (
        "history too short",
        _history(t_s=[0.0], a_n=[0.0], a_e=[0.0], a_d=[-9.8]),
        ["body", "acceleration", "t_s"],
        "too_short",
    ),
    (
        "history lengths differ",
        _history(a_e=[0.0, 0.0]),
        ["body", "acceleration", "a_e"],
        "length_mismatch",
    ),
    (
        "history not increasing",
        _history(t_s=[0.0, 1000.0, 1000.0]),
        ["body", "acceleration", "t_s", 2],
        "not_increasing",
    ),
    (
        "history ends early",
        _history(t_s=[0.0, 500.0, 999.0]),
        ["body", "acceleration", "t_s"],
        "history_coverage",
    ),
    (
        "history starts late",
        _history(t_s=[1.0, 500.0, 1000.0]),
        ["body", "acceleration", "t_s"],
        "history_coverage",
    ),
    (
        "history bad interpolation",
        _history(interpolation="spline"),
        ["body", "acceleration", "interpolation"],
        "literal_error",
    ),
    (
        "history bad unit",
        _history(unit="ft/s^2"),
        ["body", "acceleration", "unit"],
        "literal_error",
    ),
    (
        "history absurd force",
        _history(a_n=[0.0, 1e6, 0.0]),
        ["body", "acceleration"],
        "out_of_range",
    ),
    (
        "history absurd time",
        _history(t_s=[-1e12, 500.0, 1000.0]),
        ["body", "acceleration", "t_s"],
        "out_of_range",
    ),
    # Wrong types, units, norms and orders the cases above do not cover.
    ("step as string", _set("output.step_s", "10"), ["body", "output", "step_s"], "float_type"),
    ("zero step", _set("output.step_s", 0.0), ["body", "output", "step_s"], "greater_than"),
    (
        "null in times",
        _set("output", {"t_s": [0.0, None, 2.0]}),
        ["body", "output", "t_s", 1],
        "float_type",
    ),
    (
        "rate unit per minute",
        _set("drift.rate_unit", "rad/min"),
        ["body", "drift", "rate_unit"],
        "literal_error",
    ),
    (
        "acceleration unit m/s2",
        _set("drift.acceleration_unit", "m/s2"),
        ["body", "drift", "acceleration_unit"],
        "literal_error",
    ),
    (
        "quaternion norm just over",
        _set("attitude", {"quaternion": [1.0 + 1.1e-3, 0.0, 0.0, 0.0]}),
        ["body", "attitude", "quaternion"],
        "quaternion_norm",
    ),
    (
        "quaternion norm two",
        _set("attitude", {"quaternion": [1.0, 1.0, 1.0, 1.0]}),
        ["body", "attitude", "quaternion"],
        "quaternion_norm",
    ),
    (
        "quaternion 5 long",
        _set("attitude", {"quaternion": [1.0, 0.0, 0.0, 0.0, 0.0]}),
        ["body", "attitude", "quaternion"],
        "too_long",
    ),
    (
        "quaternion string",
        _set("attitude", {"quaternion": [1.0, "0", 0.0, 0.0]}),
        ["body", "attitude", "quaternion", 1],
        "float_type",
    ),
    (
        "order 7 over the default 6",
        _set("drift.terms.1.powers", [7, 0, 0]),
        ["body", "drift", "terms", 1, "powers"],
        "order_too_high",
    ),
    (
        "65 terms over the default 64",
        _set(
            "drift.terms",
            [{"powers": [k, 0, 0], "coefficients": [0.0, 0.0, 0.0]} for k in range(65)],
        ),
        ["body", "drift", "terms"],
        "too_long",
    ),
    (
        "million and one output times",
        _set("output", {"t_s": [float(k) for k in range(1_000_001)]}),
        ["body", "output", "t_s"],
        "too_long",
    ),
    (
        "million and one history samples",
        _history(t_s=[float(k) for k in range(1_000_001)]),
        ["body", "acceleration", "t_s"],
        "too_long",
    ),
    (
        "power past 64 bits",
        _set("drift.terms.0.powers", [10**20, 0, 0]),
        ["body", "drift", "terms", 0, "powers", 0],
        "int_type",
    ),
    (
        "coefficient absurdly large",
        _set("drift.terms.2.coefficients", [3e-8, 1.1e-7, -5.9e14]),
        ["body", "drift"],
        "rotation_too_large",
    ),
    (
        "order 6 in g with huge coefficient",
        _set("drift.terms.1", {"powers": [0, 0, 6], "coefficients": [1e-3, 0.0, 0.0]}),
        ["body", "drift"],
        "rotation_too_large",
    ),
    ("method null", _set("method", None), ["body", "method"], "literal_error"),
    ("tolerance as string", _set("tolerance", "0.01"), ["body", "tolerance"], "float_type"),
    ("compare as 1", _set("compare", 1), ["body", "compare"], "bool_type"),
    (
        "latitude as list",
        _set("site.latitude_deg", [47.0]),
        ["body", "site", "latitude_deg"],
        "float_type",
    ),
    (
        "terms not a list",
        _set("drift.terms", {"powers": [0, 0, 0]}),
        ["body", "drift", "terms"],
        "list_type",
    ),
    ("attitude a string", _set("attitude", "level"), ["body", "attitude"], "model_type"),
]


@pytest.mark.parametrize(
    ("mutate", "loc", "type_"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
async def test_invalid_request_is_422_naming_the_field(
    api: httpx.AsyncClient,
    seed_request: dict[str, Any],
    mutate: Mutation,
    loc: list[Any],
    type_: str,
) -> None:
    mutate(seed_request)
    response = await api.post("/v1/predictions", json=seed_request)
    assert response.status_code == 422, response.text
    assert response.headers["content-type"] == "application/problem+json"
    problem = Problem.model_validate_json(response.content)
    assert problem.status == 422
    assert problem.type == "urn:gyrodrift:problem:invalid-request"
    assert problem.errors
    assert [(e.loc, e.type) for e in problem.errors][0] == (loc, type_), problem.errors
    assert problem.detail and ".".join(map(str, loc)) in problem.detail


def _seed_bytes() -> bytes:
    import json

    from api_schemas import SEED_SCENARIO_REQUEST

    return json.dumps(SEED_SCENARIO_REQUEST).encode()


_SEED = _seed_bytes()


@pytest.mark.parametrize(
    ("body", "type_"),
    [
        (b"", "json_invalid"),
        (b"{", "json_invalid"),
        (b"[1, 2]", "model_type"),
        (b'"text"', "model_type"),
        (b"null", "model_type"),
        (b"42", "model_type"),
        (b'{"site": {"latitude_deg": NaN}}', "json_invalid"),
        (b'{"site": {"latitude_deg": Infinity}}', "json_invalid"),
        (b'{"site": {"latitude_deg": -Infinity}}', "json_invalid"),
        (b'{"site": {"latitude_deg": 1e999}}', "json_invalid"),
        (b"\xff\xfe", "json_invalid"),
        (_SEED[: len(_SEED) // 2], "json_invalid"),  # truncated in the middle
        (_SEED[:-1], "json_invalid"),  # the last brace missing
        (b"[" * 2000 + b"]" * 2000, "json_invalid"),  # nested past the parser's limit
        (b"\xef\xbb\xbf" + _SEED, "json_invalid"),  # a byte-order mark
        (_SEED.replace(b'"site"', b"site", 1), "json_invalid"),
    ],
    ids=[
        "empty",
        "open brace",
        "array",
        "string",
        "null",
        "number",
        "NaN",
        "Infinity",
        "-Infinity",
        "1e999",
        "not utf-8",
        "truncated",
        "last brace missing",
        "nested 2000 deep",
        "byte-order mark",
        "unquoted key",
    ],
)
async def test_bodies_that_are_not_a_json_object(
    api: httpx.AsyncClient, body: bytes, type_: str
) -> None:
    response = await api.post(
        "/v1/predictions", content=body, headers={"content-type": "application/json"}
    )
    assert response.status_code == 422
    problem = Problem.model_validate_json(response.content)
    assert problem.errors and problem.errors[0].loc == ["body"] and problem.errors[0].type == type_
    assert problem.detail and problem.detail.startswith("body: ")
    if type_ == "json_invalid":
        assert "invalid JSON" in problem.detail


async def test_an_empty_object_names_every_missing_field(api: httpx.AsyncClient) -> None:
    response = await api.post("/v1/predictions", json={})
    assert response.status_code == 422
    problem = response.json()
    assert {tuple(e["loc"]) for e in problem["errors"]} == {
        ("body", "site"),
        ("body", "drift"),
        ("body", "output"),
    }
    assert problem["error_count"] == 3
    assert all(e["type"] == "missing" for e in problem["errors"])


async def test_large_invalid_input_is_not_echoed(
    api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    n = 200_000
    seed_request["acceleration"] = {
        "t_s": ["s"] * n,
        "a_n": [0.0] * n,
        "a_e": [0.0] * n,
        "a_d": [-9.8] * n,
    }
    seed_request["site"]["x" * 10_000] = 1
    response = await api.post("/v1/predictions", json=seed_request)
    assert response.status_code == 422
    assert len(response.content) < 10_000
    problem = response.json()
    assert problem["error_count"] > len(problem["errors"]) == 20
    assert "more" in problem["detail"]


@pytest.mark.parametrize(
    "content_type",
    [
        "application/x-www-form-urlencoded",
        "text/plain",
        "multipart/form-data; boundary=x",
        "application/xml",
        "application/jsonl",
        "text/json",
    ],
)
async def test_not_json_media_type_is_415(api: httpx.AsyncClient, content_type: str) -> None:
    response = await api.post(
        "/v1/predictions", content=_SEED, headers={"content-type": content_type}
    )
    assert response.status_code == 415
    assert response.headers["content-type"] == "application/problem+json"
    problem = Problem.model_validate_json(response.content)
    assert problem.type == "urn:gyrodrift:problem:unsupported-media-type"
    assert problem.detail and "application/json" in problem.detail


@pytest.mark.parametrize(
    "content_type", ["application/json; charset=utf-8", "APPLICATION/JSON", "application/x+json"]
)
async def test_json_media_types_are_accepted(api: httpx.AsyncClient, content_type: str) -> None:
    response = await api.post(
        "/v1/predictions", content=_SEED, headers={"content-type": content_type}
    )
    assert response.status_code == 200


async def test_body_over_the_limit_is_413(
    small_api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    limit = small_api.app.state.settings.max_body_bytes  # type: ignore[attr-defined]
    declared = await small_api.post(
        "/v1/predictions", content=b" " * (limit + 1), headers={"content-type": "application/json"}
    )
    assert declared.status_code == 413
    assert declared.headers["content-type"] == "application/problem+json"
    assert (
        Problem.model_validate_json(declared.content).type == "urn:gyrodrift:problem:body-too-large"
    )

    async def chunks() -> Any:
        for _ in range(limit // 1000 + 2):
            yield b" " * 1000

    streamed = await small_api.post(
        "/v1/predictions", content=chunks(), headers={"content-type": "application/json"}
    )
    assert streamed.status_code == 413
    at_limit = await small_api.post(
        "/v1/predictions",
        content=b" " * (limit - 2) + b"{}",
        headers={"content-type": "application/json"},
    )
    assert at_limit.status_code == 422  # read whole, then invalid


LIMIT_CASES: list[tuple[str, Mutation, list[Any], str]] = [
    (
        "samples",
        _history(
            t_s=[float(k) * 20 for k in range(51)], a_n=[0.0] * 51, a_e=[0.0] * 51, a_d=[-9.8] * 51
        ),
        ["body", "acceleration", "t_s"],
        "too_long",
    ),
    (
        "output points",
        _set("output", {"t_s": [float(k) for k in range(201)]}),
        ["body", "output", "t_s"],
        "too_long",
    ),
    (
        "grid points",
        _set("output", {"t_end_s": 1000.0, "step_s": 1.0}),
        ["body", "output", "step_s"],
        "too_many_points",
    ),
    (
        "order",
        _set("drift.terms.1.powers", [2, 1, 1]),
        ["body", "drift", "terms", 1, "powers"],
        "order_too_high",
    ),
    (
        "terms",
        _set(
            "drift.terms",
            [{"powers": [k, 0, 0], "coefficients": [0.0, 0.0, 0.0]} for k in range(9)],
        ),
        ["body", "drift", "terms"],
        "too_long",
    ),
    (
        "horizon",
        _set("output", {"t_end_s": 3.0e4, "step_s": 1000.0}),
        ["body", "output", "t_end_s"],
        "horizon_too_long",
    ),
]


@pytest.mark.parametrize(
    ("mutate", "loc", "type_"), [c[1:] for c in LIMIT_CASES], ids=[c[0] for c in LIMIT_CASES]
)
async def test_limits_from_settings(
    small_api: httpx.AsyncClient,
    seed_request: dict[str, Any],
    mutate: Mutation,
    loc: list[Any],
    type_: str,
) -> None:
    mutate(seed_request)
    response = await small_api.post("/v1/predictions", json=seed_request)
    assert response.status_code == 422, response.text
    problem = Problem.model_validate_json(response.content)
    assert problem.errors and (problem.errors[0].loc, problem.errors[0].type) == (loc, type_)


async def test_within_small_limits_it_computes(
    small_api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    seed_request["drift"]["terms"] = seed_request["drift"]["terms"][:4]
    seed_request["output"] = {"t_end_s": 1000.0, "step_s": 10.0}
    response = await small_api.post("/v1/predictions", json=seed_request)
    assert response.status_code == 200, response.text


async def test_unknown_route_and_method_are_problems(api: httpx.AsyncClient) -> None:
    missing = await api.get("/v2/nothing")
    assert missing.status_code == 404
    assert missing.headers["content-type"] == "application/problem+json"
    wrong = await api.put("/v1/predictions")
    assert wrong.status_code == 405
    assert wrong.headers["content-type"] == "application/problem+json"


async def test_a_true_bug_is_a_500_problem_without_internals() -> None:
    app: FastAPI = create_app(Settings(compute_processes=0))

    async def broken() -> None:
        raise RuntimeError("secret internal state")

    app.add_api_route("/broken", broken)
    async with app.router.lifespan_context(app):
        transport = httpx.ASGITransport(app=app, raise_app_exceptions=False)
        async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
            response = await client.get("/broken")
    assert response.status_code == 500
    assert response.headers["content-type"] == "application/problem+json"
    assert "secret" not in response.text
    assert response.json()["status"] == 500


async def test_a_bug_in_a_worker_process_is_a_500(monkeypatch: pytest.MonkeyPatch) -> None:
    """ComputeFailure carries a worker's traceback back; the client sees only a 500 problem."""
    from app.compute import tasks

    def explode(body: bytes, limits: Any) -> Any:
        raise tasks.ComputeFailure("Traceback: secret")

    app = create_app(Settings(compute_processes=0))
    async with serving(app) as _:
        monkeypatch.setattr(tasks, "prepare", explode)
        transport = httpx.ASGITransport(app=app, raise_app_exceptions=False)
        async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
            response = await client.post("/v1/predictions", json={})
    assert response.status_code == 500
    assert "secret" not in response.text
