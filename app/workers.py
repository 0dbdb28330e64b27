"""Where blocking work runs: a bounded pool of worker processes, so the event loop never stalls.

JSON parsing, validation, the numerics and serialization all hold the GIL for long stretches
(hundreds of ms for a 1e6-sample body), which a thread cannot hide from the event loop; a process
can. Small jobs that are known to be short may run in a thread instead.

A job may be given a time limit. One that overruns it is abandoned: a process pool cannot stop
one job, so the pool is replaced (its workers killed), and the other jobs that were running or
queued in it are submitted once more to the new pool, so that they do not fail for another
request's sake.
"""

from __future__ import annotations

import asyncio
import itertools
import logging
import multiprocessing
import os
import shutil
import tempfile
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import TypeVar

import anyio.to_thread
from anyio import CapacityLimiter

from app.compute import init_worker, ping, run_marked
from app.errors import ProblemException
from app.metrics import COMPUTE_TIMEOUTS, POOL_RESTARTS

__all__ = ["WorkPool", "ComputeTimeout"]

T = TypeVar("T")
log = logging.getLogger("gyrodrift.app")

_PRELOAD = ["app.compute"]
# How often a queued job is checked for having started (its time limit runs from then): a job
# with a limit creates a marker file when a worker takes it up.
_START_POLL_S = 0.05


class ComputeTimeout(ProblemException):
    """A job ran longer than its limit and was stopped (HTTP 503)."""

    def __init__(self, limit_s: float) -> None:
        super().__init__(
            503,
            "Computation timed out",
            f"the computation ran longer than the limit of {limit_s:g} s and was stopped; ask "
            "for fewer output points, a shorter horizon, fewer samples or a looser tolerance",
            problem="compute-timeout",
        )
        self.limit_s = limit_s


def _worker_died() -> ProblemException:
    return ProblemException(
        503, "Service Unavailable", "a worker process died while computing; retry"
    )


class WorkPool:
    """``processes`` worker processes (``0``: a few threads of this process instead)."""

    def __init__(self, processes: int) -> None:
        self.processes = processes
        self._pool: ProcessPoolExecutor | None = None
        self._thread_jobs = CapacityLimiter(max(processes, 2))
        self.restarts = 0
        self._markers = tempfile.mkdtemp(prefix="gyrodrift-jobs-") if processes > 0 else None
        self._marker_names = itertools.count()

    def start(self) -> None:
        if self.processes > 0:
            # forkserver: workers fork from a clean server that has imported the numerics once,
            # never from this multi-threaded process.
            context = multiprocessing.get_context("forkserver")
            context.set_forkserver_preload(_PRELOAD)
            self._pool = ProcessPoolExecutor(
                self.processes, mp_context=context, initializer=init_worker
            )

    async def warm_up(self) -> None:
        """Start every worker now rather than on the first request."""
        await asyncio.gather(*(self.run(ping) for _ in range(max(self.processes, 1))))

    @property
    def healthy(self) -> bool:
        return self.processes == 0 or (self._pool is not None and not _is_broken(self._pool))

    async def run_in_thread(
        self, fn: Callable[..., T], *args: object, timeout_s: float | None = None
    ) -> T:
        if timeout_s is None:
            return await anyio.to_thread.run_sync(fn, *args, limiter=self._thread_jobs)
        try:
            async with asyncio.timeout(timeout_s):
                # A thread cannot be stopped: on timeout it is abandoned and finishes unobserved.
                return await anyio.to_thread.run_sync(
                    fn, *args, limiter=self._thread_jobs, abandon_on_cancel=True
                )
        except TimeoutError:
            COMPUTE_TIMEOUTS.inc()
            raise ComputeTimeout(timeout_s) from None

    async def run(self, fn: Callable[..., T], *args: object, timeout_s: float | None = None) -> T:
        """``fn(*args)`` in a worker process (or a thread when there are none).

        With ``timeout_s``, a job still running that long after it started is stopped, and
        ``ComputeTimeout`` raised.
        """
        for attempt in range(2):
            pool = self._pool
            if pool is None and self.processes > 0:
                raise ProblemException(503, "Service Unavailable", "the service is stopping")
            if pool is None:
                return await self.run_in_thread(fn, *args, timeout_s=timeout_s)
            marker = None
            if timeout_s is not None and self._markers is not None:
                marker = os.path.join(self._markers, str(next(self._marker_names)))
            try:
                if marker is None:
                    future = pool.submit(fn, *args)
                else:
                    future = pool.submit(run_marked, marker, fn, *args)
            except (BrokenProcessPool, RuntimeError):
                self._replace(pool, "worker_died")
                continue
            try:
                return await self._wait(future, timeout_s, marker)
            except TimeoutError:
                COMPUTE_TIMEOUTS.inc()
                log.error("a computation overran the limit of %g s; replacing the pool", timeout_s)
                self._replace(pool, "timeout")
                raise ComputeTimeout(timeout_s or 0.0) from None
            except BrokenProcessPool:
                if self._pool is not pool and attempt == 0:
                    continue  # the pool was replaced under this job: run it again
                log.error("a worker process died; restarting the pool")
                self._replace(pool, "worker_died")
                raise _worker_died() from None
            finally:
                if marker is not None:
                    Path(marker).unlink(missing_ok=True)
        raise _worker_died()

    @staticmethod
    async def _wait(future: Future[T], timeout_s: float | None, marker: str | None) -> T:
        wrapped = asyncio.wrap_future(future)
        if timeout_s is None or marker is None:
            return await wrapped
        loop = asyncio.get_running_loop()
        started: float | None = None
        while True:
            if started is None and (future.done() or os.path.exists(marker)):
                started = loop.time()
            wait_s = _START_POLL_S if started is None else started + timeout_s - loop.time()
            if wait_s <= 0.0:
                wrapped.cancel()
                raise TimeoutError
            done, _ = await asyncio.wait({wrapped}, timeout=wait_s)
            if done:
                return wrapped.result()

    def _replace(self, pool: ProcessPoolExecutor, reason: str) -> None:
        """A new pool instead of ``pool``, unless that was done already; ``pool``'s workers are
        killed."""
        if self._pool is not pool:
            return
        self.restarts += 1
        POOL_RESTARTS.labels(reason).inc()
        self.start()
        _stop(pool)

    def close(self) -> None:
        pool, self._pool = self._pool, None
        if pool is not None:
            # Running jobs are not waited for: a worker busy with a long computation is stopped.
            for process in _stop(pool):
                process.join(timeout=5)
        if self._markers is not None:
            shutil.rmtree(self._markers, ignore_errors=True)


def _stop(pool: ProcessPoolExecutor) -> list[multiprocessing.Process]:
    processes: list[multiprocessing.Process] = list(getattr(pool, "_processes", {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        if process.is_alive():
            process.terminate()
    return processes


def _is_broken(pool: ProcessPoolExecutor) -> bool:
    return bool(getattr(pool, "_broken", False))
