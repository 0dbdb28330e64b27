"""Admission control and worker failures, with real worker processes and sleep jobs.

Ordering and refusals are asserted, not wall times: the jobs only sleep, so what the tests see
does not depend on the machine's speed.
"""

from __future__ import annotations

import asyncio
import os
import signal
import time
from typing import Any

import pytest

from app.compute import tasks
from app.compute.pool import (
    Admission,
    AdmissionPolicy,
    Overloaded,
    WorkerDied,
    WorkPool,
)
from app.main import create_app
from app.settings import Settings
from tests.api.conftest import serving

pytestmark = pytest.mark.anyio

EXPENSIVE_S = 5.0  # estimated costs given to the sleep jobs
CHEAP_S = 0.01


def die_after(seconds: float) -> None:
    """A job whose worker is killed under it (as by the OOM killer)."""
    time.sleep(seconds)
    os.kill(os.getpid(), signal.SIGKILL)


def pid_after(seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


async def _finish_order(jobs: dict[str, asyncio.Future[Any]]) -> list[str]:
    order: list[str] = []

    def finished(name: str) -> Any:
        return lambda _: order.append(name)

    for name, job in jobs.items():
        job.add_done_callback(finished(name))
    await asyncio.gather(*jobs.values(), return_exceptions=True)
    return order


async def test_cheap_jobs_never_wait_behind_expensive_ones() -> None:
    pool = WorkPool(2, AdmissionPolicy(fast_lane_s=0.25, fast_lane_workers=1))
    pool.start()
    try:
        await pool.warm_up()
        jobs: dict[str, asyncio.Future[Any]] = {}
        for k in range(3):
            jobs[f"expensive{k}"] = asyncio.ensure_future(
                pool.run(tasks.sleep, 0.6, cost_s=EXPENSIVE_S)
            )
        await asyncio.sleep(0.1)
        # One expensive job runs, two wait; the second worker stays free for the fast lane.
        assert pool.admission.running == {"fast": 0, "main": 1}
        assert len(pool.admission.waiting["main"]) == 2
        assert pool.admission.queued_work_s == pytest.approx(2 * EXPENSIVE_S)
        for k in range(4):
            jobs[f"cheap{k}"] = asyncio.ensure_future(pool.run(tasks.sleep, 0.05, cost_s=CHEAP_S))
        order = await _finish_order(jobs)
        assert order[:4] == ["cheap0", "cheap1", "cheap2", "cheap3"], order
        assert order[4:] == ["expensive0", "expensive1", "expensive2"], order
        assert pool.admission.running == {"fast": 0, "main": 0}
        assert pool.admission.queued_work_s == 0.0
    finally:
        pool.close()


async def test_a_freed_worker_takes_a_waiting_cheap_job_first() -> None:
    pool = WorkPool(1)  # one worker: nothing can be reserved, but the fast lane goes first
    pool.start()
    try:
        await pool.warm_up()
        jobs: dict[str, asyncio.Future[Any]] = {
            "running": asyncio.ensure_future(pool.run(tasks.sleep, 0.3, cost_s=EXPENSIVE_S))
        }
        await asyncio.sleep(0.05)
        jobs["expensive"] = asyncio.ensure_future(pool.run(tasks.sleep, 0.1, cost_s=EXPENSIVE_S))
        await asyncio.sleep(0.05)
        jobs["cheap"] = asyncio.ensure_future(pool.run(tasks.sleep, 0.01, cost_s=CHEAP_S))
        assert await _finish_order(jobs) == ["running", "cheap", "expensive"]
    finally:
        pool.close()


async def test_expensive_work_is_shed_past_the_queue_bounds() -> None:
    policy = AdmissionPolicy(max_queued_jobs=2, max_queued_work_s=12.0)
    pool = WorkPool(2, policy)
    pool.start()
    try:
        await pool.warm_up()
        running = asyncio.ensure_future(pool.run(tasks.sleep, 0.5, cost_s=EXPENSIVE_S))
        await asyncio.sleep(0.05)
        queued = [
            asyncio.ensure_future(pool.run(tasks.sleep, 0.01, cost_s=EXPENSIVE_S)) for _ in range(2)
        ]
        await asyncio.sleep(0.05)
        with pytest.raises(Overloaded) as by_count:
            await pool.run(tasks.sleep, 0.01, cost_s=1.0)
        assert "2 long computations are already waiting" in str(by_count.value)
        assert by_count.value.retry_after_s >= 1.0
        # The fast lane is bounded on its own: a cheap job is still taken.
        assert await pool.run(tasks.sleep, 0.01, cost_s=CHEAP_S) == 0.01
        assert await asyncio.gather(running, *queued) == [0.5, 0.01, 0.01]

        running = asyncio.ensure_future(pool.run(tasks.sleep, 0.5, cost_s=EXPENSIVE_S))
        await asyncio.sleep(0.05)
        first = asyncio.ensure_future(pool.run(tasks.sleep, 0.01, cost_s=10.0))
        await asyncio.sleep(0.05)
        with pytest.raises(Overloaded) as by_work:
            await pool.run(tasks.sleep, 0.01, cost_s=3.0)  # 10 + 3 > 12 estimated seconds
        assert "at most 12 s may wait" in str(by_work.value)
        assert by_work.value.retry_after_s == 10.0  # the queued work over the one main worker
        assert list(await asyncio.gather(running, first)) == [0.5, 0.01]
    finally:
        pool.close()


async def test_a_lone_job_over_the_work_bound_is_still_queued() -> None:
    admission = Admission(1, AdmissionPolicy(max_queued_work_s=1.0))
    first = await admission.acquire(EXPENSIVE_S)
    waiting = asyncio.ensure_future(admission.acquire(50.0))
    await asyncio.sleep(0)
    assert not waiting.done() and admission.queued_work_s == 50.0
    admission.release(first)
    second = await waiting
    assert admission.running["main"] == 1 and admission.queued_work_s == 0.0
    admission.release(second)


async def test_unknown_cost_is_medium_and_a_waiter_that_leaves_frees_its_place() -> None:
    policy = AdmissionPolicy(unknown_cost_s=1.0, max_queued_jobs=1)
    admission = Admission(2, policy)
    assert admission.lane_of(None) == ("main", 1.0)
    assert admission.lane_of(0.1) == ("fast", 0.1)
    held = await admission.acquire(None)  # main lane: one of two workers (one kept for fast)
    waiter = asyncio.ensure_future(admission.acquire(None))
    await asyncio.sleep(0)
    with pytest.raises(Overloaded):
        await admission.acquire(None)
    waiter.cancel()
    with pytest.raises(asyncio.CancelledError):
        await waiter
    assert not admission.waiting["main"] and admission.queued_work_s == 0.0
    again = asyncio.ensure_future(admission.acquire(None))  # its place is free again
    await asyncio.sleep(0)
    admission.release(held)
    admission.release(await again)
    assert admission.running == {"fast": 0, "main": 0}


async def test_a_worker_killed_mid_job_fails_that_job_alone() -> None:
    pool = WorkPool(2, AdmissionPolicy(fast_lane_workers=0))
    pool.start()
    try:
        await pool.warm_up()
        doomed = asyncio.ensure_future(pool.run(die_after, 0.2, cost_s=EXPENSIVE_S))
        beside = asyncio.ensure_future(pool.run(tasks.sleep, 0.8, cost_s=EXPENSIVE_S))
        await asyncio.sleep(0.05)
        queued = [
            asyncio.ensure_future(pool.run(tasks.sleep, 0.1, cost_s=EXPENSIVE_S)) for _ in range(3)
        ]
        with pytest.raises(WorkerDied) as died:
            await doomed
        assert died.value.exitcode == -signal.SIGKILL
        assert await beside == 0.8
        assert await asyncio.gather(*queued) == [0.1, 0.1, 0.1]
        assert pool.healthy and pool.worker_deaths == 1
        assert await pool.run(tasks.ping) is True
    finally:
        pool.close()


async def test_the_pool_recovers_when_every_worker_dies_idle() -> None:
    pool = WorkPool(2)
    pool.start()
    try:
        await pool.warm_up()
        pids = set(
            await asyncio.gather(*(pool.run(pid_after, 0.3, cost_s=CHEAP_S) for _ in range(2)))
        )
        assert len(pids) == 2 and os.getpid() not in pids
        for pid in pids:
            os.kill(pid, signal.SIGKILL)
        await asyncio.sleep(0.3)  # pebble sees them gone (and its pool break) within 0.1 s
        assert pool.healthy  # the broken pool is replaced for the readiness probe
        assert await pool.run(tasks.ping) is True
        assert await pool.run(tasks.sleep, 0.01) == 0.01
        assert pool.healthy
    finally:
        pool.close()


async def test_a_refused_request_is_a_503_problem_with_retry_after(
    seed_request: dict[str, Any],
) -> None:
    settings = Settings(compute_processes=1, max_queued_jobs=0, local_compute_s=0.0)
    app = create_app(settings)
    async with serving(app) as api:
        pool: WorkPool = app.state.service.pool
        busy = asyncio.ensure_future(pool.run(tasks.sleep, 1.0, cost_s=CHEAP_S))
        await asyncio.sleep(0.05)
        response = await api.post("/v1/predictions", json=seed_request)
        assert response.status_code == 503, response.text
        assert response.headers["content-type"] == "application/problem+json"
        assert int(response.headers["retry-after"]) >= 1
        problem = response.json()
        assert problem["type"] == "urn:gyrodrift:problem:overloaded"
        assert "at capacity" in problem["detail"]
        assert await busy == 1.0
        assert (await api.post("/v1/predictions", json=seed_request)).status_code == 200


async def test_a_worker_death_is_a_503_problem_and_the_next_request_is_served(
    seed_request: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    app = create_app(Settings(compute_processes=1, local_compute_s=0.0))
    async with serving(app) as api:
        pool: WorkPool = app.state.service.pool
        real_run = pool.run

        async def run_dying(fn: Any, *args: Any, **kwargs: Any) -> Any:
            if fn is tasks.solve:
                return await real_run(die_after, 0.0, **kwargs)
            return await real_run(fn, *args, **kwargs)

        monkeypatch.setattr(pool, "run", run_dying)
        response = await api.post("/v1/predictions", json=seed_request)
        assert response.status_code == 503, response.text
        assert response.headers["content-type"] == "application/problem+json"
        assert response.headers["retry-after"] == "1"
        assert response.json()["type"] == "urn:gyrodrift:problem:worker-failed"
        monkeypatch.undo()
        assert (await api.post("/v1/predictions", json=seed_request)).status_code == 200
        assert (await api.get("/readyz")).json()["status"] == "ok"
