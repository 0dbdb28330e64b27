"""A real server when computations overrun or a worker process is killed under a request.

Issue 7 defect 2: with a 3 s compute limit, two heavy requests then four cheap ones 0.5 s later
gave the cheap ones a bare ``500 text/plain``. Now the heavy ones get their 503 problem and the
cheap ones their answer; and a worker killed by the kernel (SIGKILL, as the OOM killer does)
fails its own request alone, with a 503 problem, while the pool goes on serving.
"""

from __future__ import annotations

import copy
import os
import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from api_schemas import SEED_SCENARIO_REQUEST
from tests.e2e.conftest import Server, start_server, stop_server

TIMEOUT_S = 3.0


@pytest.fixture(scope="module")
def server() -> Iterator[Server]:
    s = start_server(
        {"GYRODRIFT_COMPUTE_PROCESSES": "2", "GYRODRIFT_COMPUTE_TIMEOUT_S": str(TIMEOUT_S)}
    )
    yield s
    stop_server(s)


def _heavy() -> dict[str, Any]:
    """Far more than the limit of numerical integration (1e7 s horizon, compared, twice)."""
    request = copy.deepcopy(SEED_SCENARIO_REQUEST)
    request["method"] = "numerical"
    request["compare"] = True
    request["output"] = {"t_s": [0.0, 1.0e7]}
    return request


def _cheap(latitude_deg: float, step_s: float = 10.0) -> dict[str, Any]:
    request = copy.deepcopy(SEED_SCENARIO_REQUEST)
    request["site"]["latitude_deg"] = latitude_deg
    request["output"] = {"t_end_s": 1000.0, "step_s": step_s}
    return request


def _post_in_thread(
    base_url: str, body: dict[str, Any], into: list[httpx.Response]
) -> threading.Thread:
    def send() -> None:
        with httpx.Client(base_url=base_url, timeout=60) as client:
            into.append(client.post("/v1/predictions", json=body))

    thread = threading.Thread(target=send)
    thread.start()
    return thread


def test_cheap_requests_are_answered_while_heavy_ones_time_out(server: Server) -> None:
    heavy: list[httpx.Response] = []
    cheap: list[httpx.Response] = []
    threads = [_post_in_thread(server.base_url, _heavy(), heavy) for _ in range(2)]
    time.sleep(0.5)
    threads += [_post_in_thread(server.base_url, _cheap(5.0 + k), cheap) for k in range(4)]
    for thread in threads:
        thread.join(timeout=60)
    assert [r.status_code for r in cheap] == [200] * 4, [r.text[:200] for r in cheap]
    assert [r.status_code for r in heavy] == [503, 503], [r.text[:200] for r in heavy]
    for response in heavy:
        assert response.headers["content-type"] == "application/problem+json"
        assert response.json()["type"] == "urn:gyrodrift:problem:compute-timeout"
    assert httpx.get(f"{server.base_url}/readyz", timeout=5).json()["status"] == "ok"


def _children(pid: int) -> list[int]:
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                found.append(int(entry.name))
    return found


def _cpu_ticks(pid: int) -> int:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return int(fields[11]) + int(fields[12])  # utime + stime


def _busiest_worker(server_pid: int) -> int:
    """The worker process (a child of the forkserver, a child of the server) using the CPU."""
    workers = [w for child in _children(server_pid) for w in _children(child)]
    assert workers, "no worker processes found"
    before = {w: _cpu_ticks(w) for w in workers}
    time.sleep(0.5)
    return max(workers, key=lambda w: _cpu_ticks(w) - before[w])


def test_a_worker_killed_under_a_request_fails_that_request_alone(server: Server) -> None:
    heavy: list[httpx.Response] = []
    thread = _post_in_thread(server.base_url, _heavy(), heavy)
    time.sleep(0.3)
    victim = _busiest_worker(server.process.pid)
    os.kill(victim, signal.SIGKILL)
    thread.join(timeout=30)
    (response,) = heavy
    assert response.status_code == 503, response.text
    assert response.headers["content-type"] == "application/problem+json"
    assert response.headers["retry-after"] == "1"
    assert response.json()["type"] == "urn:gyrodrift:problem:worker-failed"
    # 10,001 points: estimated above the in-server threshold, so computed by a worker.
    with httpx.Client(base_url=server.base_url, timeout=30) as client:
        after = client.post("/v1/predictions", json=_cheap(33.0, step_s=0.1))
        assert after.status_code == 200, after.text
        assert client.get("/readyz").json()["status"] == "ok"
    assert victim not in [w for c in _children(server.process.pid) for w in _children(c)]
