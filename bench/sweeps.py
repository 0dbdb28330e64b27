"""Sweep throughput on the real engine: cases per second with 1 and 2 workers, from one run.

A private Redis, one web replica (which computes nothing for jobs), and ``python -m app.worker``
processes with one pool process each. The same sweep (the seed scenario over 1000 s, picard,
``--cases`` attitude/latitude combinations, new values each round so that nothing is cached) is
submitted with 1 worker, then with 2; the time is from submission to the job's ``succeeded``
(job overhead included). Also prints the /healthz latency seen while the 2-worker sweep runs.

    .venv/bin/python bench/sweeps.py [--cases 2000]

On a 2-core machine the second worker can only help as far as the web process and Redis leave
the second core free.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import os
import signal
import statistics
import subprocess
import sys
import time
from pathlib import Path

import httpx

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from api_schemas import SEED_SCENARIO_REQUEST  # noqa: E402
from tests.e2e.conftest import REPO, start_server, stop_server  # noqa: E402
from tests.e2e.redis_server import RedisServer  # noqa: E402


def _worker(redis_url: str) -> subprocess.Popen[bytes]:
    env = os.environ | {
        "GYRODRIFT_REDIS_URL": redis_url,
        "GYRODRIFT_JOBS_WORKER_CONCURRENCY": "1",
        "GYRODRIFT_LOG_LEVEL": "warning",
    }
    return subprocess.Popen(
        [sys.executable, "-m", "app.worker"], cwd=REPO, env=env, start_new_session=True
    )


def _stop(process: subprocess.Popen[bytes]) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.killpg(process.pid, signal.SIGTERM)
    try:
        process.wait(timeout=15)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait(timeout=5)


def _sweep(cases: int, offset: float) -> dict[str, object]:
    base = copy.deepcopy(SEED_SCENARIO_REQUEST)
    base["method"] = "picard"
    base["output"] = {"t_end_s": 1000.0, "step_s": 10.0}
    lats = [-60.0 + 12.0 * k for k in range(10)]
    yaws = [offset + 300.0 * k / (cases // 10) for k in range(cases // 10)]
    return {
        "kind": "sweep",
        "request": {
            "base": base,
            "vary": [
                {"path": "attitude.yaw_deg", "values": yaws},
                {"path": "site.latitude_deg", "values": lats},
            ],
        },
    }


def _run(client: httpx.Client, body: dict[str, object], probe: bool) -> tuple[float, list[float]]:
    started = time.perf_counter()
    r = client.post("/v1/jobs", json=body)
    r.raise_for_status()
    job_id = r.json()["id"]
    health: list[float] = []
    while True:
        if probe:
            t = time.perf_counter()
            client.get("/healthz").raise_for_status()
            health.append(time.perf_counter() - t)
        doc = client.get(f"/v1/jobs/{job_id}", headers={"Prefer": "wait=0.5"}).json()
        if doc["status"] != "queued" and doc["status"] != "running":
            break
    elapsed = time.perf_counter() - started
    if doc["status"] != "succeeded":
        raise SystemExit(f"sweep {doc['status']}: {doc.get('error')}")
    return elapsed, health


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=2000)
    args = parser.parse_args()
    redis = RedisServer()
    redis.start()
    server = None
    workers: list[subprocess.Popen[bytes]] = []
    try:
        env = {"GYRODRIFT_REDIS_URL": redis.url, "GYRODRIFT_COMPUTE_PROCESSES": "1"}
        server = start_server(env)
        with httpx.Client(base_url=server.base_url, timeout=30.0) as client:
            workers.append(_worker(redis.url))
            _run(client, _sweep(20, 0.123), False)  # warm: the worker is up
            one, _ = _run(client, _sweep(args.cases, 0.5), False)
            workers.append(_worker(redis.url))
            _run(client, _sweep(20, 0.321), False)
            two, health = _run(client, _sweep(args.cases, 0.7), True)
        print(f"sweep of {args.cases} cases (seed scenario, 1000 s, picard, 101 output points)")
        print(f"1 worker : {one:7.2f} s  {args.cases / one:8.1f} cases/s")
        print(f"2 workers: {two:7.2f} s  {args.cases / two:8.1f} cases/s  (x{one / two:.2f})")
        if health:
            print(
                f"/healthz during the 2-worker sweep: median {statistics.median(health) * 1e3:.1f}"
                f" ms, max {max(health) * 1e3:.1f} ms over {len(health)} probes"
            )
    finally:
        for w in workers:
            _stop(w)
        if server is not None:
            stop_server(server)
        redis.close()


if __name__ == "__main__":
    main()
