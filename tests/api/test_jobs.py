"""``/v1/jobs`` in embedded mode (no Redis): jobs run in the app's own compute pool.

Sweep cases are checked against the same requests sent one by one to ``POST /v1/predictions``
(the requests written out here): both run the same deterministic computation and JSON carries
floats exactly, so the values must be equal (compared with 1e-12 relative, for float formatting
only). The Monte Carlo samples are checked against their definition (sigma: independent normal
draws, the sample mean and spread of the drawn coefficients).
"""

from __future__ import annotations

import copy
from collections.abc import AsyncIterator
from typing import Any

import httpx
import numpy as np
import orjson
import pytest

from tests.api.conftest import make_api

pytestmark = pytest.mark.anyio


@pytest.fixture
async def jobs_api(anyio_backend: str) -> AsyncIterator[httpx.AsyncClient]:
    """An app of the test's own, with jobs in its own pool: its job store and its cache start
    empty, so every job a test submits is new (and runs) whatever other tests submitted."""
    async with make_api(compute_processes=1, jobs_chunk_s=0.05, redis_url=None) as client:
        yield client


@pytest.fixture
def base(seed_request: dict[str, Any]) -> dict[str, Any]:
    request = copy.deepcopy(seed_request)
    request["method"] = "picard"
    return request


async def _done(client: httpx.AsyncClient, job_id: str) -> dict[str, Any]:
    for _ in range(60):
        r = await client.get(f"/v1/jobs/{job_id}", headers={"Prefer": "wait=5"})
        assert r.status_code == 200, r.text
        doc: dict[str, Any] = r.json()
        if doc["status"] in ("succeeded", "failed", "cancelled"):
            return doc
    raise AssertionError("job did not finish")


async def _single(client: httpx.AsyncClient, request: dict[str, Any]) -> dict[str, Any]:
    r = await client.post("/v1/predictions", json=request)
    assert r.status_code == 200, r.text
    doc: dict[str, Any] = r.json()
    return doc


def _assert_case_equals(case: dict[str, Any], single: dict[str, Any], times: list[float]) -> None:
    t = np.asarray(single["t_s"])
    idx = [int(np.argmin(np.abs(t - x))) for x in times]
    np.testing.assert_array_equal(case["t_s"], t[idx])
    for name in ("nu_rad_s", "rotation_angle_rad"):
        np.testing.assert_allclose(case[name], np.asarray(single[name])[idx], rtol=1e-12, atol=0)
    for a in "xyz":
        want = np.asarray(single["drift_angle_rad"][a])[idx]
        np.testing.assert_allclose(case["drift_angle_rad"][a], want, rtol=1e-12, atol=0)


async def test_vary_sweep_equals_the_cases_sent_one_by_one(
    jobs_api: httpx.AsyncClient, base: dict[str, Any]
) -> None:
    body = {
        "kind": "sweep",
        "request": {
            "base": base,
            "vary": [
                {"path": "attitude.yaw_deg", "values": [0.0, 45.0, 90.0]},
                {"path": "site.latitude_deg", "values": [0.0, 60.0]},
            ],
            "report_times_s": [100.0, 1000.0],
        },
    }
    r = await jobs_api.post("/v1/jobs", json=body)
    assert r.status_code == 202, r.text
    job = r.json()
    assert r.headers["location"] == f"/v1/jobs/{job['id']}"
    assert job["kind"] == "sweep" and job["cases"] == 6 and job["status"] in ("queued", "running")
    doc = await _done(jobs_api, job["id"])
    assert doc["status"] == "succeeded" and doc["progress"] == 1.0
    assert doc["created_at"] <= doc["started_at"] <= doc["finished_at"]
    assert doc["result_url"] == f"/v1/jobs/{job['id']}/result" and doc["error"] is None
    result = (await jobs_api.get(doc["result_url"])).json()
    n = 0
    for yaw in (0.0, 45.0, 90.0):  # the last path varies fastest
        for lat in (0.0, 60.0):
            case = result["cases"][n]
            assert case["values"] == {"attitude.yaw_deg": yaw, "site.latitude_deg": lat}
            request = copy.deepcopy(base)
            request["attitude"]["yaw_deg"] = yaw
            request["site"]["latitude_deg"] = lat
            _assert_case_equals(case, await _single(jobs_api, request), [100.0, 1000.0])
            n += 1
    csv = await jobs_api.get(doc["result_url"], headers={"Accept": "text/csv"})
    assert csv.status_code == 200 and csv.headers["content-type"].startswith("text/csv")
    lines = csv.text.strip().splitlines()
    assert lines[0].startswith("case,attitude.yaw_deg,site.latitude_deg,t_s,nu_rad_s")
    assert len(lines) == 1 + 6 * 2
    # Resubmission: the same job, by id; its document, not a new run.
    again = await jobs_api.post("/v1/jobs", json=body)
    assert again.status_code == 202 and again.json() == doc


async def test_cases_sweep_merges_partial_requests(
    jobs_api: httpx.AsyncClient, base: dict[str, Any]
) -> None:
    cases = [{"attitude": {"roll_deg": 20.0}}, {"site": {"latitude_deg": -33.0}, "method": "auto"}]
    body = {"kind": "sweep", "request": {"base": base, "cases": cases}}
    job = (await jobs_api.post("/v1/jobs", json=body)).json()
    doc = await _done(jobs_api, job["id"])
    assert doc["status"] == "succeeded", doc
    result = (await jobs_api.get(doc["result_url"])).json()
    assert result["cases"][0]["values"] == {"attitude.roll_deg": 20.0}
    assert result["cases"][1]["values"] == {"site.latitude_deg": -33.0, "method": "auto"}
    first = copy.deepcopy(base)
    first["attitude"]["roll_deg"] = 20.0
    second = copy.deepcopy(base)
    second["site"]["latitude_deg"] = -33.0
    second["method"] = "auto"
    for case, request in zip(result["cases"], (first, second), strict=True):
        _assert_case_equals(case, await _single(jobs_api, request), [1000.0])


async def test_monte_carlo_sigma(jobs_api: httpx.AsyncClient, base: dict[str, Any]) -> None:
    terms = base["drift"]["terms"]
    sigma = [[0.0, 0.0, 0.0] for _ in terms]
    sigma[0] = [1e-7, 2e-7, 0.0]
    mc = {"samples": 40, "seed": 7, "coefficients": {"sigma": sigma}, "percentiles": [10, 90]}
    body: dict[str, Any] = {"kind": "sweep", "request": {"base": base, "monte_carlo": mc}}
    job = (await jobs_api.post("/v1/jobs", json=body)).json()
    doc = await _done(jobs_api, job["id"])
    assert doc["status"] == "succeeded", doc
    result = (await jobs_api.get(doc["result_url"])).json()
    cases = result["cases"]
    assert len(cases) == 40
    drawn = np.array([c["values"]["drift.terms.0.coefficients"] for c in cases])
    c0 = np.asarray(terms[0]["coefficients"])
    z = (drawn - c0)[:, :2] / np.array([1e-7, 2e-7])
    assert np.all(drawn[:, 2] == c0[2])  # sigma 0: untouched
    assert abs(z.mean()) < 4 / np.sqrt(80) and 0.6 < z.std() < 1.4  # N(0, 1), 80 draws
    summary = result["summary"]
    nu = np.array([c["nu_rad_s"][0] for c in cases])
    np.testing.assert_allclose(summary["nu_rad_s"]["mean"][0], nu.mean(), rtol=1e-12)
    np.testing.assert_allclose(summary["nu_rad_s"]["p90"][0], np.percentile(nu, 90), rtol=1e-12)
    # One case, sent alone, gives the same numbers.
    request = copy.deepcopy(base)
    request["drift"]["terms"][0]["coefficients"] = cases[3]["values"]["drift.terms.0.coefficients"]
    _assert_case_equals(cases[3], await _single(jobs_api, request), [1000.0])
    # The same seed, the same samples (the same job id); another seed, others.
    other = copy.deepcopy(body)
    other["request"]["monte_carlo"]["seed"] = 8
    other_job = (await jobs_api.post("/v1/jobs", json=other)).json()
    assert other_job["id"] != job["id"]
    other_doc = await _done(jobs_api, other_job["id"])
    other_cases = (await jobs_api.get(other_doc["result_url"])).json()["cases"]
    assert other_cases[0]["values"] != cases[0]["values"]


async def test_prediction_job_gives_the_prediction_document(
    jobs_api: httpx.AsyncClient, base: dict[str, Any]
) -> None:
    job = (await jobs_api.post("/v1/jobs", json={"kind": "prediction", "request": base})).json()
    assert job["cases"] is None
    doc = await _done(jobs_api, job["id"])
    assert doc["status"] == "succeeded"
    result = await jobs_api.get(doc["result_url"])
    assert result.json() == await _single(jobs_api, base)


async def test_events_stream_until_the_end(
    jobs_api: httpx.AsyncClient, base: dict[str, Any]
) -> None:
    body = {
        "kind": "sweep",
        "request": {"base": base, "vary": [{"path": "site.height_m", "values": [0.0, 10.0]}]},
    }
    job = (await jobs_api.post("/v1/jobs", json=body)).json()
    events: list[str] = []
    progress: list[float] = []
    async with jobs_api.stream("GET", f"/v1/jobs/{job['id']}/events") as r:
        assert r.headers["content-type"].startswith("text/event-stream")
        async for line in r.aiter_lines():
            if line.startswith("event: "):
                events.append(line.removeprefix("event: "))
            if line.startswith("data: "):
                progress.append(orjson.loads(line.removeprefix("data: "))["progress"])
    assert events[-1] == "succeeded"
    assert progress == sorted(progress) and progress[-1] == 1.0


async def test_cancel_stops_a_sweep(jobs_api: httpx.AsyncClient, base: dict[str, Any]) -> None:
    yaws = [float(k) / 3 for k in range(600)]  # 600 cases: still running when cancelled
    body = {
        "kind": "sweep",
        "request": {"base": base, "vary": [{"path": "attitude.yaw_deg", "values": yaws}]},
    }
    job = (await jobs_api.post("/v1/jobs", json=body)).json()
    r = await jobs_api.delete(f"/v1/jobs/{job['id']}")
    assert r.status_code == 200
    doc = r.json()
    assert doc["status"] == "cancelled" and doc["finished_at"] is not None
    later = await jobs_api.get(f"/v1/jobs/{job['id']}", headers={"Prefer": "wait=1"})
    assert later.json() == doc  # nothing moves after the cancel
    assert (await jobs_api.get(f"/v1/jobs/{job['id']}/result")).status_code == 409
    # A cancelled job submitted again runs again, to the end.
    again = await jobs_api.post("/v1/jobs", json=body)
    assert again.json()["id"] == job["id"] and again.json()["status"] in ("queued", "running")
    await jobs_api.delete(f"/v1/jobs/{job['id']}")


async def test_unknown_job_is_404(jobs_api: httpx.AsyncClient) -> None:
    for path in ("/v1/jobs/" + "0" * 64, "/v1/jobs/nope", "/v1/jobs/" + "0" * 64 + "/result"):
        r = await jobs_api.get(path)
        assert r.status_code == 404
        assert r.headers["content-type"].startswith("application/problem+json")
    assert (await jobs_api.delete("/v1/jobs/" + "1" * 64)).status_code == 404


@pytest.mark.parametrize(
    ("request_", "loc"),
    [
        ({"kind": "sweep", "request": {"vary": []}}, ["body", "request", "base"]),
        (
            {"kind": "sweep", "request": {"BASE": {"vary": [{"path": "a", "values": [1]}]}}},
            ["body", "request", "BASE"],
        ),
        ({"kind": "sweep", "request": {"vary": [{"path": "x..y", "values": [1]}]}}, None),
        ({"kind": "nope", "request": {}}, ["body", "kind"]),
    ],
)
async def test_bad_job_requests_are_422(
    jobs_api: httpx.AsyncClient, request_: dict[str, Any], loc: list[Any] | None
) -> None:
    r = await jobs_api.post("/v1/jobs", json=request_)
    assert r.status_code == 422, r.text
    if loc is not None:
        assert loc in [e["loc"] for e in r.json()["errors"]]


async def test_bad_sweep_paths_and_values_are_422_with_their_field_paths(
    jobs_api: httpx.AsyncClient, base: dict[str, Any]
) -> None:
    def sweep(**extra: Any) -> dict[str, Any]:
        return {"kind": "sweep", "request": {"base": base, **extra}}

    cases: list[tuple[dict[str, Any], list[Any]]] = [
        (sweep(vary=[{"path": "attitude.yawdeg", "values": [1.0]}]), ["vary", 0, "path"]),
        (
            sweep(vary=[{"path": "site.latitude_deg", "values": [0.0, 95.0]}]),
            ["vary", 0, "values", 1],
        ),
        (
            sweep(vary=[{"path": "drift.terms.9.coefficients", "values": [[0, 0, 0]]}]),
            ["vary", 0, "path"],
        ),
        (
            sweep(
                vary=[
                    {"path": "attitude.yaw_deg", "values": [0.0]},
                    {"path": "attitude.pitch_deg", "values": [0.0, "ten"]},
                ]
            ),
            ["vary", 1, "values", 1],
        ),
        (
            sweep(cases=[{}, {"site": {"latitude_deg": 100.0}}]),
            ["cases", 1, "site", "latitude_deg"],
        ),
        (
            sweep(vary=[{"path": "site.height_m", "values": [1.0]}], report_times_s=[3.0]),
            ["report_times_s", 0],
        ),
        (
            sweep(monte_carlo={"samples": 3, "coefficients": {"sigma": [[1e-9, 0, 0]]}}),
            ["monte_carlo", "coefficients", "sigma"],
        ),
        (
            sweep(monte_carlo={"samples": 3, "coefficients": {"covariance": [[1.0]]}}),
            ["monte_carlo", "coefficients", "covariance"],
        ),
        (
            sweep(
                vary=[
                    {"path": "site.height_m", "values": [float(k) for k in range(1000)]},
                    {"path": "attitude.yaw_deg", "values": [k / 10 for k in range(1000)]},
                ]
            ),
            ["vary"],
        ),
        (
            sweep(vary=[{"path": "site.height_m", "values": [1.0]}] * 2),
            [],
        ),
        ({"kind": "prediction", "request": {**base, "method": "best"}}, ["method"]),
    ]
    for body, tail in cases:
        r = await jobs_api.post("/v1/jobs", json=body)
        assert r.status_code == 422, (tail, r.text)
        locs = [e["loc"] for e in r.json()["errors"]]
        assert any(loc[: 2 + len(tail)] == ["body", "request", *tail] for loc in locs), (tail, locs)


async def test_job_metrics(jobs_api: httpx.AsyncClient, base: dict[str, Any]) -> None:
    body = {
        "kind": "sweep",
        "request": {"base": base, "vary": [{"path": "attitude.yaw_deg", "values": [0.0, 90.0]}]},
    }
    job = (await jobs_api.post("/v1/jobs", json=body)).json()
    assert (await _done(jobs_api, job["id"]))["status"] == "succeeded"  # this app's own job
    app = jobs_api.app  # type: ignore[attr-defined]
    await app.state.jobs.update_metrics()
    text = (await jobs_api.get("/metrics")).text
    assert 'gyrodrift_jobs{status="succeeded"}' in text
    assert "gyrodrift_job_queue_depth" in text
    assert 'gyrodrift_job_duration_seconds_count{kind="sweep"}' in text


def test_an_identifications_covariance_is_taken_into_the_bases_units() -> None:
    """An identification in deg/h and g, a sweep base in rad/s and m/s^2: each parameter's
    standard error scales by (deg/h in rad/s) / g^order."""
    import math

    from app.jobs.sweep_plan import _in_base_units

    parameters = [{"powers": [0, 0, 0], "axis": "x"}, {"powers": [1, 0, 0], "axis": "y"}]
    covariance = [[4.0, 1.0], [1.0, 9.0]]
    found = {"rate_unit": "deg/h", "acceleration_unit": "g"}
    base = {"terms": []}  # rad/s and m/s^2 by default
    out = _in_base_units(covariance, parameters, found, base)
    r = math.pi / 180.0 / 3600.0
    s = [r, r / 9.80665]
    for i in range(2):
        for j in range(2):
            assert out[i][j] == pytest.approx(covariance[i][j] * s[i] * s[j], rel=1e-15)
    same = _in_base_units(
        covariance, parameters, found, {"rate_unit": "deg/h", "acceleration_unit": "g"}
    )
    assert same == covariance


# -- the body path shared with POST /v1/predictions (review findings) ------------------------

_T = np.linspace(0.0, 1000.0, 201)


def _history_csv() -> str:
    a_n, a_e, a_d = 0.002 * np.sin(_T / 37.0), -0.0015 * np.cos(_T / 53.0), -1.0 + 0 * _T
    rows = zip(_T, a_n, a_e, a_d, strict=True)
    return "t_s,a_n_g,a_e_g,a_d_g\n" + "".join(
        ",".join(repr(float(v)) for v in row) + "\n" for row in rows
    )


async def _held_history(client: httpx.AsyncClient) -> str:
    r = await client.post(
        "/v1/histories", content=_history_csv(), headers={"Content-Type": "text/csv"}
    )
    assert r.status_code == 201, r.text
    history_id: str = r.json()["id"]
    return history_id


async def test_jobs_name_a_held_history_by_id_as_predictions_do(
    jobs_api: httpx.AsyncClient, base: dict[str, Any]
) -> None:
    history_id = await _held_history(jobs_api)
    by_id = {**base, "acceleration": {"history_id": history_id, "interpolation": "cubic"}}
    single = await _single(jobs_api, by_id)  # /v1/predictions takes it: 200
    r = await jobs_api.post("/v1/jobs", json={"kind": "prediction", "request": by_id})
    assert r.status_code == 202, r.text
    doc = await _done(jobs_api, r.json()["id"])
    assert doc["status"] == "succeeded", doc
    assert (await jobs_api.get(doc["result_url"])).json() == single
    # A sweep: its base by id, and a case naming the history by id.
    sweep = {
        "kind": "sweep",
        "request": {
            "base": by_id,
            "cases": [
                {},
                {"acceleration": {"history_id": history_id, "interpolation": "previous"}},
            ],
            "report_times_s": [1000.0],
        },
    }
    r = await jobs_api.post("/v1/jobs", json=sweep)
    assert r.status_code == 202, r.text
    doc = await _done(jobs_api, r.json()["id"])
    assert doc["status"] == "succeeded", doc
    cases = (await jobs_api.get(doc["result_url"])).json()["cases"]
    _assert_case_equals(cases[0], single, [1000.0])
    previous = {"history_id": history_id, "interpolation": "previous"}
    _assert_case_equals(
        cases[1], await _single(jobs_api, {**base, "acceleration": previous}), [1000.0]
    )
    # An id not held: 422 at its field, as for /v1/predictions.
    unknown = {**base, "acceleration": {"history_id": "0" * 64}}
    r = await jobs_api.post("/v1/jobs", json={"kind": "prediction", "request": unknown})
    assert r.status_code == 422, r.text
    assert r.json()["errors"][0]["loc"] == ["body", "request", "acceleration", "history_id"]


async def test_a_key_given_twice_in_a_job_is_refused(
    jobs_api: httpx.AsyncClient, base: dict[str, Any]
) -> None:
    request = orjson.dumps(base).decode()
    for body in (
        '{"kind": "prediction", "kind": "sweep", "request": ' + request + "}",
        '{"kind": "prediction", "request": ' + request[:-1] + ', "method": "auto"}}',
    ):
        r = await jobs_api.post(
            "/v1/jobs", content=body, headers={"Content-Type": "application/json"}
        )
        assert r.status_code == 422, r.text
        assert r.json()["errors"][0]["type"] == "duplicate_key"


async def test_two_content_types_are_refused(
    jobs_api: httpx.AsyncClient, base: dict[str, Any]
) -> None:
    body = orjson.dumps({"kind": "prediction", "request": base})
    headers = [("content-type", "application/json"), ("content-type", "text/plain")]
    for path in ("/v1/predictions", "/v1/jobs"):
        content = orjson.dumps(base) if path == "/v1/predictions" else body
        r = await jobs_api.post(path, content=content, headers=headers)
        assert r.status_code == 415, (path, r.text)
        assert r.json()["type"] == "urn:gyrodrift:problem:unsupported-media-type"


# -- a job's errors are the HTTP errors (review findings) -----------------------------------


async def test_a_job_that_times_out_carries_the_problem_http_answers(
    base: dict[str, Any],
) -> None:
    slow = copy.deepcopy(base)
    slow["method"] = "numerical"
    slow["output"] = {"t_s": [0.0, 1.0e7]}  # seconds of integration
    async with make_api(compute_processes=1, compute_timeout_s=0.5, redis_url=None) as client:
        over_http = await client.post("/v1/predictions", json=slow)
        assert over_http.status_code == 503, over_http.text
        r = await client.post("/v1/jobs", json={"kind": "prediction", "request": slow})
        assert r.status_code == 202, r.text
        doc = await _done(client, r.json()["id"])
    assert doc["status"] == "failed"
    assert doc["error"] == over_http.json()
    assert doc["error"]["type"] == "urn:gyrodrift:problem:compute-timeout"


def test_a_failed_jobs_problem_is_the_one_http_gives() -> None:
    """``(and N more)`` and the error count, as app.http.errors writes them."""
    from api_schemas import FieldError, InvalidRequest
    from app.http.errors import problem_of
    from app.jobs import work
    from app.jobs.store import MemoryJobStore

    errors = [FieldError(("body", "x", i), "bad", "value_error") for i in range(3)]
    exc = InvalidRequest(errors, total=30)
    store = MemoryJobStore(60)
    fields = {"kind": "prediction", "status": "running", "run": "r1", "created_at": "now"}
    assert store.create("j" * 64, fields, b"{}")
    work.fail(store, "j" * 64, "r1", "prediction", exc)
    error = orjson.loads((store.get("j" * 64) or {})["error"])
    assert error == problem_of(exc).document()
    assert error["status"] == 422 and error["detail"].endswith("(and 27 more)")
    assert error["error_count"] == 30 and len(error["errors"]) == 3


def test_job_errors_are_the_projects_and_are_mapped_once() -> None:
    from app.http.errors import problem_of
    from app.jobs.errors import JobGone, JobStoreUnavailable
    from core.errors import GyrodriftError

    assert issubclass(JobGone, GyrodriftError) and issubclass(JobStoreUnavailable, GyrodriftError)
    assert problem_of(JobGone("x")).status == 404
    unavailable = problem_of(JobStoreUnavailable())
    assert unavailable.status == 503 and unavailable.headers == {"Retry-After": "2"}


async def test_a_store_that_does_not_answer_is_a_503_with_retry_after(
    jobs_api: httpx.AsyncClient, monkeypatch: pytest.MonkeyPatch
) -> None:
    import redis

    store = jobs_api.app.state.jobs.store  # type: ignore[attr-defined]

    def down(*_: Any) -> None:
        raise redis.ConnectionError("connection refused")

    monkeypatch.setattr(store, "get", down)
    for method, path in (
        ("GET", "/v1/jobs/" + "0" * 64),
        ("GET", "/v1/jobs/" + "0" * 64 + "/result"),
        ("DELETE", "/v1/jobs/" + "0" * 64),
    ):
        r = await jobs_api.request(method, path)
        assert r.status_code == 503, (path, r.text)
        assert r.headers["retry-after"] == "2"
        assert r.headers["content-type"] == "application/problem+json"


def test_the_worker_logs_as_the_service_does() -> None:
    """``python -m app.worker`` configures the project's logging (JSON lines), not its own."""
    import subprocess
    import sys

    script = (
        "import logging, app.worker as w\n"
        "w.celery.worker_main = lambda args: print(' '.join(args))\n"
        "w.main([])\n"
        "logging.getLogger('gyrodrift.jobs').debug('a line from a worker')\n"
    )
    env = {
        "PATH": "/usr/bin:/bin",
        "GYRODRIFT_REDIS_URL": "redis://127.0.0.1:1/0",  # never reached
        "GYRODRIFT_LOG_LEVEL": "trace",
    }
    done = subprocess.run(
        [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 0, done.stderr
    assert "--loglevel=DEBUG" in done.stdout
    line = orjson.loads(done.stderr.strip().splitlines()[-1])
    assert line["logger"] == "gyrodrift.jobs" and line["message"] == "a line from a worker"
    assert line["level"] == "debug"


async def test_one_name_for_each_thing_in_the_jobs_contract(jobs_api: httpx.AsyncClient) -> None:
    """A sweep case's drift angles are the prediction's ``AxisSeries`` fields under the
    contract's name ``AxisLists`` (defined once); the store protocol closes; the restartable
    statuses are spelled once."""
    import inspect

    from api_schemas import AxisSeries
    from api_schemas.jobs import SweepCase
    from app.jobs import service, store

    lists = SweepCase.model_fields["drift_angle_rad"].annotation
    assert isinstance(lists, type) and issubclass(lists, AxisSeries)
    assert set(vars(lists).get("__annotations__", {})) == set()  # no fields of its own
    schemas = (await jobs_api.get("/openapi.json")).json()["components"]["schemas"]
    ref = schemas["SweepCase"]["properties"]["drift_angle_rad"]["$ref"]
    assert ref == "#/components/schemas/AxisLists"
    assert schemas["AxisLists"]["properties"] == schemas["AxisSeries"]["properties"]
    assert "close" in vars(store.JobStore)
    assert '("failed", "cancelled")' not in inspect.getsource(service)
    from app.jobs import backends

    assert '("failed", "cancelled")' not in inspect.getsource(backends)


def test_a_sweep_case_runs_the_functions_a_prediction_runs(base: dict[str, Any]) -> None:
    """The promise that a sweep's results equal its cases sent one by one is kept by one
    computation, not a copy: a case is ``tasks.prepare`` then ``tasks.predict``, the same
    ``predict`` ``POST /v1/predictions`` solves with (when it does not compare)."""
    import inspect

    from api_schemas import Limits
    from app.compute import tasks
    from app.jobs import sweep, sweep_plan

    assert sweep.predict is tasks.predict and sweep.prepare is tasks.prepare
    assert sweep_plan.prepare is tasks.prepare
    for module in (sweep, sweep_plan):
        source = inspect.getsource(module)
        assert "core.predict(" not in source and "to_core_request(" not in source
    assert "predict(request)" in inspect.getsource(tasks._solve)

    limits = Limits()
    request = tasks.prepare(orjson.dumps(base), limits)
    document = orjson.loads(tasks._solve(request)[0])
    solution = tasks.predict(request)
    assert document["method"] == solution.method
    assert document["t_s"] == solution.t_s.tolist()
