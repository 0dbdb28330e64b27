"""The compute time limit: an overrunning job's worker alone is stopped, the service lives."""

from __future__ import annotations

import asyncio
import copy
import time
from typing import Any

import pytest

from app.compute import tasks
from app.compute.pool import AdmissionPolicy, ComputeTimeout, WorkPool
from tests.api.conftest import make_api

pytestmark = pytest.mark.anyio

# Every job in the main lane of two workers, none reserved: the tests here are about the limit.
_NO_LANES = AdmissionPolicy(fast_lane_s=0.0, fast_lane_workers=0)


async def test_an_overrunning_job_is_stopped_and_a_job_beside_it_runs_on() -> None:
    pool = WorkPool(2, _NO_LANES)
    pool.start()
    try:
        await pool.warm_up()
        started = time.perf_counter()
        slow = asyncio.ensure_future(pool.run(tasks.sleep, 30.0, timeout_s=0.5))
        beside = asyncio.ensure_future(pool.run(tasks.sleep, 1.5))
        with pytest.raises(ComputeTimeout) as caught:
            await slow
        assert time.perf_counter() - started < 2.0  # stopped at the limit, not after 30 s
        assert caught.value.limit_s == 0.5 and "0.5 s" in str(caught.value)
        assert await beside == 1.5  # its worker was not touched: it ran once, to its end
        assert time.perf_counter() - started < 2.5
        assert pool.healthy
        assert await pool.run(tasks.ping, timeout_s=5.0) is True
    finally:
        pool.close()


async def test_a_queued_job_has_its_full_limit_once_it_starts() -> None:
    pool = WorkPool(1)
    pool.start()
    try:
        await pool.warm_up()
        first = asyncio.ensure_future(pool.run(tasks.sleep, 0.6))
        await asyncio.sleep(0.05)
        # Waits ~0.6 s behind the first, then runs 0.4 s: within its 0.8 s limit.
        second = asyncio.ensure_future(pool.run(tasks.sleep, 0.4, timeout_s=0.8))
        assert list(await asyncio.gather(first, second)) == [0.6, 0.4]
    finally:
        pool.close()


async def test_thread_jobs_time_out_too() -> None:
    pool = WorkPool(0)
    try:
        started = time.perf_counter()
        with pytest.raises(ComputeTimeout):
            await pool.run(tasks.sleep, 1.0, timeout_s=0.1)
        assert time.perf_counter() - started < 0.5
    finally:
        pool.close()


def _slow_request(seed_request: dict[str, Any]) -> dict[str, Any]:
    """Seconds of numerical integration (1e7 s horizon) for two output points."""
    request = copy.deepcopy(seed_request)
    request["method"] = "numerical"
    request["output"] = {"t_s": [0.0, 1.0e7]}
    return request


async def test_overrunning_request_is_a_503_problem_and_the_service_stays_healthy(
    seed_request: dict[str, Any],
) -> None:
    async with make_api(compute_processes=1, compute_timeout_s=0.5) as api:
        cached = await api.post("/v1/predictions", json=seed_request)  # milliseconds
        assert cached.status_code == 200

        started = time.perf_counter()
        response = await api.post("/v1/predictions", json=_slow_request(seed_request))
        assert time.perf_counter() - started < 3.0
        assert response.status_code == 503, response.text
        assert response.headers["content-type"] == "application/problem+json"
        problem = response.json()
        assert problem["type"] == "urn:gyrodrift:problem:compute-timeout"
        assert "limit of 0.5 s" in problem["detail"]

        assert (await api.get("/readyz")).json()["status"] == "ok"
        again = await api.post("/v1/predictions", json=seed_request)
        assert again.headers["x-cache"] == "hit" and again.content == cached.content
        # Another request on purpose (a shorter grid: another id), not in the cache: computed
        # after the timeout too.
        other = copy.deepcopy(seed_request)
        other["output"] = {"t_end_s": 100.0, "step_s": 10.0}
        computed = await api.post("/v1/predictions", json=other)
        assert computed.status_code == 200 and computed.headers["x-cache"] == "miss"
