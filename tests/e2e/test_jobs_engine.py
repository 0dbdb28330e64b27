"""Jobs on the real engine, on loopback: a private Redis, two web replicas, two
``python -m app.worker`` processes (one pool process each).

The sweep results are checked against the same cases computed one by one in this process
(``parse_prediction_request`` -> ``to_core_request`` -> ``core.predict``, with each case's
request written out here, not by the sweep code): the numbers are the same deterministic
computation, and JSON carries floats exactly (shortest round-trip repr), so they must agree to the
last bit; the comparison allows 1e-12 relative only so that a change of float formatting would
not fail it spuriously.
"""

from __future__ import annotations

import contextlib
import copy
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from typing import Any

import httpx
import numpy as np
import orjson
import pytest

import core
from api_schemas import Limits, parse_prediction_request, to_core_request
from tests import ci
from tests.api.conftest import load_vectors
from tests.e2e.conftest import REPO, Server, start_server, stop_server
from tests.e2e.redis_server import REDIS_SERVER, RedisServer

pytestmark = pytest.mark.timeout(150)

if REDIS_SERVER is None:
    ci.missing("redis-server is not installed")

VISIBILITY_S = 3


def _start_worker(redis_url: str) -> subprocess.Popen[bytes]:
    env = os.environ | {
        "GYRODRIFT_REDIS_URL": redis_url,
        "GYRODRIFT_JOBS_VISIBILITY_TIMEOUT_S": str(VISIBILITY_S),
        "GYRODRIFT_JOBS_WORKER_CONCURRENCY": "1",
        "GYRODRIFT_LOG_LEVEL": "warning",
    }
    return subprocess.Popen(
        [sys.executable, "-m", "app.worker"], cwd=REPO, env=env, start_new_session=True
    )


def _kill(process: subprocess.Popen[bytes]) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGKILL)
    process.wait(timeout=10)


class Lab:
    def __init__(self) -> None:
        self.redis = RedisServer()
        self.redis.start()
        env = {
            "GYRODRIFT_REDIS_URL": self.redis.url,
            "GYRODRIFT_COMPUTE_PROCESSES": "1",
            "GYRODRIFT_JOBS_VISIBILITY_TIMEOUT_S": str(VISIBILITY_S),
            "GYRODRIFT_JOBS_CHUNK_S": "0.2",
        }
        self.web: list[Server] = []
        self.workers: list[subprocess.Popen[bytes]] = []
        try:
            self.web = [start_server(env), start_server(env)]
            self.workers = [_start_worker(self.redis.url) for _ in range(2)]
        except Exception:
            self.close()
            raise

    def client(self, n: int) -> httpx.Client:
        return httpx.Client(base_url=self.web[n].base_url, timeout=30.0)

    def close(self) -> None:
        for w in self.workers:
            _kill(w)
        for s in self.web:
            stop_server(s)
        self.redis.close()


@pytest.fixture(scope="module")
def lab() -> Iterator[Lab]:
    lab = Lab()
    yield lab
    lab.close()


def _base(horizon: str = "horizon_1000s") -> dict[str, Any]:
    base: dict[str, Any] = copy.deepcopy(load_vectors()[horizon]["request"])
    base["method"] = "picard"
    return base


def _wait(client: httpx.Client, job_id: str, limit_s: float = 60.0) -> dict[str, Any]:
    deadline = time.monotonic() + limit_s
    while True:
        r = client.get(f"/v1/jobs/{job_id}", headers={"Prefer": "wait=5"})
        assert r.status_code == 200, r.text
        doc: dict[str, Any] = r.json()
        if doc["status"] in ("succeeded", "failed", "cancelled"):
            return doc
        assert time.monotonic() < deadline, f"job still {doc['status']} at {doc['progress']}"


def _single(request: dict[str, Any], indices: list[int]) -> dict[str, Any]:
    limits = Limits()
    req = to_core_request(parse_prediction_request(orjson.dumps(request), limits), limits)
    sol = core.predict(req.model, req.t_s, req.solver, tolerance=req.tolerance)
    return {
        "t_s": sol.t_s[indices],
        "nu_rad_s": sol.nu_rad_s[indices],
        "rotation_angle_rad": sol.rotation_angle_rad[indices],
        "drift_angle_rad": sol.drift_angle_rad[indices],
    }


YAWS = [float(y) for y in range(0, 200, 10)]  # 20 values
LATITUDES = [-60.0 + 12.0 * k for k in range(10)]  # 10 values


def _grid_sweep(base: dict[str, Any], yaws: list[float]) -> dict[str, Any]:
    return {
        "kind": "sweep",
        "request": {
            "base": base,
            "vary": [
                {"path": "attitude.yaw_deg", "values": yaws},
                {"path": "site.latitude_deg", "values": LATITUDES},
            ],
            "report_times_s": [500.0, 1000.0],
        },
    }


def _check_grid(result: dict[str, Any], base: dict[str, Any], yaws: list[float]) -> None:
    cases = result["cases"]
    assert len(cases) == len(yaws) * len(LATITUDES)
    n = 0
    for yaw in yaws:  # the last path varies fastest
        for lat in LATITUDES:
            case = cases[n]
            assert case["values"] == {"attitude.yaw_deg": yaw, "site.latitude_deg": lat}, n
            request = copy.deepcopy(base)
            request["attitude"]["yaw_deg"] = yaw
            request["site"]["latitude_deg"] = lat
            want = _single(request, [50, 100])  # t = 500 s, 1000 s on the 10 s grid
            np.testing.assert_array_equal(case["t_s"], want["t_s"])
            for name in ("nu_rad_s", "rotation_angle_rad"):
                np.testing.assert_allclose(case[name], want[name], rtol=1e-12, atol=0, err_msg=n)
            got = np.array([case["drift_angle_rad"][a] for a in "xyz"]).T
            np.testing.assert_allclose(got, want["drift_angle_rad"], rtol=1e-12, atol=0)
            n += 1


def test_sweep_of_200_cases_equals_200_single_predictions(lab: Lab) -> None:
    base = _base()
    with lab.client(0) as a, lab.client(1) as b:
        r = a.post("/v1/jobs", json=_grid_sweep(base, YAWS))
        assert r.status_code == 202, r.text
        job_id = r.json()["id"]
        assert r.headers["location"] == f"/v1/jobs/{job_id}"
        again = b.post("/v1/jobs", json=_grid_sweep(base, YAWS))  # the other replica
        assert again.status_code == 202 and again.json()["id"] == job_id
        doc = _wait(b, job_id)
        assert doc["status"] == "succeeded", doc
        assert doc["progress"] == 1.0 and doc["cases"] == 200
        result = a.get(doc["result_url"])
        assert result.status_code == 200
        _check_grid(result.json(), base, YAWS)
        csv = b.get(doc["result_url"], headers={"Accept": "text/csv"})
        assert csv.headers["content-type"].startswith("text/csv")
        assert len(csv.text.strip().splitlines()) == 1 + 200 * 2


def test_a_sweep_survives_a_worker_killed_mid_sweep(lab: Lab) -> None:
    base = _base()
    yaws = [y + 0.5 for y in YAWS] + [y + 0.25 for y in YAWS]  # 400 cases, not seen before
    with lab.client(0) as a:
        job_id = a.post("/v1/jobs", json=_grid_sweep(base, yaws)).json()["id"]
        deadline = time.monotonic() + 30
        while True:
            doc = a.get(f"/v1/jobs/{job_id}").json()
            if doc["status"] == "running" and doc["progress"] > 0.0:
                break
            assert doc["status"] in ("queued", "running") and time.monotonic() < deadline, doc
            time.sleep(0.05)
        assert doc["progress"] < 0.7, "the sweep ran too fast to kill a worker in the middle"
        victim = lab.workers.pop(0)
        _kill(victim)  # SIGKILL to the worker and its pool process: its chunk is never acked
        # One worker left does the rest, and the killed chunk once its visibility timeout ends:
        # about 20 s here, more on a loaded 2-core machine (the test's own limit is 150 s).
        doc = _wait(a, job_id, limit_s=110)
        assert doc["status"] == "succeeded", doc
        _check_grid(a.get(doc["result_url"]).json(), base, yaws)
    lab.workers.append(_start_worker(lab.redis.url))


def test_cancel_stops_the_work(lab: Lab) -> None:
    base = _base()
    big = {
        "kind": "sweep",
        "request": {
            "base": base,
            "vary": [
                {"path": "attitude.yaw_deg", "values": [float(y) / 7 for y in range(500)]},
                {"path": "site.latitude_deg", "values": LATITUDES},
            ],
        },
    }  # 5000 cases: about 12 s of CPU
    with lab.client(0) as a, lab.client(1) as b:
        job_id = a.post("/v1/jobs", json=big).json()["id"]
        deadline = time.monotonic() + 30
        while a.get(f"/v1/jobs/{job_id}").json()["progress"] == 0.0:
            assert time.monotonic() < deadline
            time.sleep(0.05)
        for _ in range(5):  # the web replicas stay responsive while the sweep runs
            started = time.monotonic()
            assert b.get("/healthz").status_code == 200
            assert time.monotonic() - started < 1.0
        r = b.delete(f"/v1/jobs/{job_id}")
        assert r.status_code == 200 and r.json()["status"] == "cancelled"
        time.sleep(1.0)
        frozen = a.get(f"/v1/jobs/{job_id}").json()
        assert frozen["status"] == "cancelled" and frozen["progress"] < 1.0
        # The workers are free again: a small job runs at once, not after the 5000 cases.
        small = {"kind": "prediction", "request": base | {"output": {"t_s": [0.0, 10.0]}}}
        started = time.monotonic()
        small_id = a.post("/v1/jobs", json=small).json()["id"]
        assert _wait(a, small_id, limit_s=20)["status"] == "succeeded"
        assert time.monotonic() - started < 8.0
        assert a.get(f"/v1/jobs/{job_id}").json() == frozen
        assert a.get(f"/v1/jobs/{job_id}/result").status_code == 409


def test_after_a_redis_restart_a_result_is_right_or_a_clear_404(lab: Lab) -> None:
    base = _base()
    body = _grid_sweep(base, YAWS[:3])
    with lab.client(0) as a, lab.client(1) as b:
        job_id = a.post("/v1/jobs", json=body).json()["id"]
        doc = _wait(a, job_id)
        assert doc["status"] == "succeeded"
        lab.redis.stop()
        down = b.get(f"/v1/jobs/{job_id}")
        assert down.status_code == 503, down.text
        lab.redis.start()  # no persistence: it comes back empty
        for client in (a, b):
            for path in (f"/v1/jobs/{job_id}", f"/v1/jobs/{job_id}/result"):
                r = client.get(path)
                assert r.status_code == 404, r.text
                assert r.headers["content-type"].startswith("application/problem+json")
        # Submitted again, it is computed again, with the same numbers.
        deadline = time.monotonic() + 30
        while True:
            r = b.post("/v1/jobs", json=body)
            if r.status_code == 202:
                break
            assert r.status_code == 503 and time.monotonic() < deadline, r.text
            time.sleep(0.5)
        assert r.json()["id"] == job_id
        doc = _wait(b, job_id)
        assert doc["status"] == "succeeded", doc
        _check_grid(a.get(doc["result_url"]).json(), base, YAWS[:3])
