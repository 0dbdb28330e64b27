"""Where blocking work runs: worker processes (``pebble``), admitted through two lanes.

The transport of the service, knowing nothing of HTTP or of predictions:

- ``Admission`` decides which job runs next and which is refused. Jobs carry an up-front
  estimate of their CPU seconds. Those under ``fast_lane_s`` go to the fast lane and never wait
  behind costlier ones: the main lane may hold at most all workers but ``fast_lane_workers``, and
  a freed worker takes a fast job first. Each lane queues at most ``max_queued_jobs``; the main
  lane also at most ``max_queued_work_s`` estimated seconds. Past a bound a job is refused at
  once (``Overloaded``, with a retry delay) rather than queued for minutes.
- ``WorkPool`` runs admitted jobs in a ``pebble.ProcessPool``: a job's time limit runs from the
  moment a worker takes it up, and an overrunning job's worker alone is killed (and replaced);
  the other jobs are untouched. A worker that dies (OOM killer, segfault) fails its own job
  (``WorkerDied``) and is replaced. Workers fork from a forkserver that has imported the
  numerics, never from this multi-threaded process. With ``processes=0`` jobs run in threads.

Errors are plain exceptions (``ComputeError`` and subclasses); ``app.http.errors`` maps them
to HTTP.
"""

from __future__ import annotations

import asyncio
import collections
import logging
import math
import multiprocessing
import shutil
import tempfile
import threading
from collections.abc import Callable
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, TypeVar

import anyio.to_thread
from anyio import CapacityLimiter
from pebble import ProcessExpired, ProcessPool

from app.compute import tasks
from app.metrics import COMPUTE_TIMEOUTS, POOL_RESTARTS
from core.errors import GyrodriftError

__all__ = [
    "WorkPool",
    "Admission",
    "AdmissionPolicy",
    "Ticket",
    "ComputeError",
    "ComputeTimeout",
    "WorkerDied",
    "Overloaded",
    "PoolStopped",
]

T = TypeVar("T")
Lane = Literal["fast", "main"]
_LANES: tuple[Lane, ...] = ("fast", "main")
log = logging.getLogger("gyrodrift.app")

_PRELOAD = ["app.compute.tasks"]
_WARM_HOLD_S = 0.1
"""A warm-up job holds its worker this long after its run, so each worker takes one."""


class ComputeError(GyrodriftError):
    """A job did not produce its result for a reason of the transport, not of its input."""


class ComputeTimeout(ComputeError):
    """The job ran longer than its limit (from its start) and its worker was stopped."""

    def __init__(self, limit_s: float) -> None:
        super().__init__(f"the computation ran longer than the limit of {limit_s:g} s")
        self.limit_s = limit_s


class WorkerDied(ComputeError):
    """The worker process running the job died (killed by the OOM killer, a crash, ...)."""

    def __init__(self, exitcode: int | None) -> None:
        super().__init__(f"a worker process died while computing (exit code {exitcode})")
        self.exitcode = exitcode


class Overloaded(ComputeError):
    """The job was refused: its lane's queue is at its bound. Retry after ``retry_after_s``."""

    def __init__(self, detail: str, retry_after_s: float) -> None:
        super().__init__(detail)
        self.retry_after_s = retry_after_s


class PoolStopped(ComputeError):
    """The pool is stopping (or failed to restart): no job is taken."""


@dataclass(frozen=True)
class AdmissionPolicy:
    fast_lane_s: float = 0.25
    """Jobs estimated under this many CPU seconds take the fast lane."""
    fast_lane_workers: int = 1
    """Workers the main lane leaves to the fast lane (at most all workers but one)."""
    max_queued_jobs: int = 64
    """Jobs waiting in each lane, at most."""
    max_queued_work_s: float = 120.0
    """Estimated CPU seconds waiting in the main lane, at most (a lone job is always queued)."""
    unknown_cost_s: float = 1.0
    """What a job without an estimate is taken to cost: medium, in the main lane."""


@dataclass
class Ticket:
    """A job's place: its lane, estimated cost, and whether it holds a worker."""

    lane: Lane
    cost_s: float
    granted: asyncio.Future[None] | None = None


class Admission:
    """Which job takes the next free worker of ``workers``, and which jobs are refused."""

    def __init__(self, workers: int, policy: AdmissionPolicy) -> None:
        self.workers = workers
        self.policy = policy
        reserved = min(policy.fast_lane_workers, workers - 1)
        self.main_lane_workers = workers - max(reserved, 0)
        self.running: dict[Lane, int] = {"fast": 0, "main": 0}
        self.waiting: dict[Lane, collections.deque[Ticket]] = {
            "fast": collections.deque(),
            "main": collections.deque(),
        }
        self.queued_work_s = 0.0
        """Estimated seconds waiting in the main lane."""

    def _may_start(self, lane: Lane) -> bool:
        if self.running["fast"] + self.running["main"] >= self.workers:
            return False
        return lane == "fast" or self.running["main"] < self.main_lane_workers

    def lane_of(self, cost_s: float | None) -> tuple[Lane, float]:
        cost = self.policy.unknown_cost_s if cost_s is None else max(cost_s, 0.0)
        return ("fast" if cost < self.policy.fast_lane_s else "main"), cost

    async def acquire(self, cost_s: float | None) -> Ticket:
        """A worker for a job of ``cost_s`` estimated seconds (``None``: unknown), once its turn
        comes; ``Overloaded`` at once if its lane is full."""
        lane, cost = self.lane_of(cost_s)
        ticket = Ticket(lane, cost)
        queue = self.waiting[lane]
        if not queue and self._may_start(lane):
            self.running[lane] += 1
            return ticket
        self._refuse_if_full(lane, cost)
        ticket.granted = asyncio.get_running_loop().create_future()
        queue.append(ticket)
        if lane == "main":
            self.queued_work_s += cost
        try:
            await ticket.granted
        except asyncio.CancelledError:
            if ticket.granted.done() and not ticket.granted.cancelled():
                self.release(ticket)  # granted just as the waiter went away
            else:
                queue.remove(ticket)
                if lane == "main":
                    self.queued_work_s -= cost
            raise
        return ticket

    def _refuse_if_full(self, lane: Lane, cost: float) -> None:
        queue = self.waiting[lane]
        workers = self.workers if lane == "fast" else self.main_lane_workers
        if len(queue) >= self.policy.max_queued_jobs:
            queued_s = (
                len(queue) * self.policy.fast_lane_s if lane == "fast" else self.queued_work_s
            )
            raise Overloaded(
                f"{len(queue)} {'short' if lane == 'fast' else 'long'} computations are "
                f"already waiting (at most {self.policy.max_queued_jobs})",
                _retry_after(queued_s, workers),
            )
        if lane == "main" and queue and self.queued_work_s + cost > self.policy.max_queued_work_s:
            raise Overloaded(
                f"about {self.queued_work_s:.3g} s of computation is already waiting and this "
                f"one is estimated at {cost:.3g} s (at most {self.policy.max_queued_work_s:g} s "
                "may wait)",
                _retry_after(self.queued_work_s, workers),
            )

    def release(self, ticket: Ticket) -> None:
        """The job of ``ticket`` left its worker: give it to the next job."""
        self.running[ticket.lane] -= 1
        for lane in _LANES:
            queue = self.waiting[lane]
            while queue and self._may_start(lane):
                nxt = queue.popleft()
                if lane == "main":
                    self.queued_work_s -= nxt.cost_s
                assert nxt.granted is not None
                if nxt.granted.cancelled():
                    continue
                self.running[lane] += 1
                nxt.granted.set_result(None)
        if not self.waiting["main"]:
            self.queued_work_s = 0.0  # no float drift across a long run


def _retry_after(queued_s: float, workers: int) -> float:
    return float(max(1, math.ceil(queued_s / max(workers, 1))))


class WorkPool:
    """``processes`` worker processes (``0``: two threads of this process instead).

    ``scratch`` is a private directory through which large bodies, prepared requests and results
    pass between the processes (a file path costs nothing to hand over; copying 100 MB through
    a pipe holds the GIL, and with it the event loop); ``close`` removes it.
    """

    def __init__(self, processes: int, policy: AdmissionPolicy | None = None) -> None:
        self.processes = processes
        self.admission = Admission(processes if processes > 0 else 2, policy or AdmissionPolicy())
        self.scratch = Path(tempfile.mkdtemp(prefix="gyrodrift-"))
        self._pool: ProcessPool | None = None
        self._closed = False
        self._threads = CapacityLimiter(2)
        self.worker_deaths = 0

    def start(self) -> None:
        if self.processes > 0:
            self._pool = self._new_pool()

    def _new_pool(self) -> ProcessPool:
        # forkserver: workers fork from a clean server that has imported the numerics once,
        # never from this multi-threaded process; a replaced worker forks from it in ms.
        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload(_PRELOAD)
        return ProcessPool(self.processes, initializer=tasks.init_worker, context=context)

    async def warm_up(self) -> None:
        """Start every worker, and run a small prediction in each and in this process (whose
        threads compute small requests), before the first request."""
        here = anyio.to_thread.run_sync(tasks.warm, 0.0)
        if self.processes == 0:
            await here
            return
        assert self._pool is not None
        futures = [self._pool.schedule(tasks.warm, (_WARM_HOLD_S,)) for _ in range(self.processes)]
        await asyncio.gather(here, *(asyncio.wrap_future(f) for f in futures))

    @property
    def healthy(self) -> bool:
        """Whether jobs can run; a pool found broken (every worker died while idle) is replaced
        here, so that a readiness probe does not keep the replica out of service for it."""
        if self._closed:
            return False
        if self.processes == 0:
            return True
        pool = self._pool
        if pool is not None and not pool.active:
            self._replace(pool)
        return self._pool is not None and self._pool.active

    async def run(
        self,
        fn: Callable[..., T],
        *args: object,
        cost_s: float | None = None,
        timeout_s: float | None = None,
    ) -> T:
        """``fn(*args)`` in a worker, once admitted (``cost_s``: its estimated CPU seconds).

        Raises ``Overloaded`` (refused), ``ComputeTimeout`` (ran past ``timeout_s`` from its
        start), ``WorkerDied``, ``PoolStopped``, or what ``fn`` raised.
        """
        if self._closed:
            raise PoolStopped("the service is stopping")
        ticket = await self.admission.acquire(cost_s)
        try:
            if self.processes == 0:
                return await self.run_in_thread(fn, *args, timeout_s=timeout_s)
            return await self._run_in_process(fn, args, timeout_s)
        finally:
            self.admission.release(ticket)

    async def run_in_thread(
        self,
        fn: Callable[..., T],
        *args: object,
        timeout_s: float | None = None,
        limiter: CapacityLimiter | None = None,
    ) -> T:
        """``fn(*args)`` in a thread of this process (not admitted: for short jobs)."""
        limiter = limiter or self._threads
        if timeout_s is None:
            return await anyio.to_thread.run_sync(fn, *args, limiter=limiter)
        try:
            async with asyncio.timeout(timeout_s):
                # A thread cannot be stopped: on timeout it is abandoned and finishes unobserved.
                return await anyio.to_thread.run_sync(
                    fn, *args, limiter=limiter, abandon_on_cancel=True
                )
        except TimeoutError:
            COMPUTE_TIMEOUTS.inc()
            raise ComputeTimeout(timeout_s) from None

    async def _run_in_process(
        self, fn: Callable[..., T], args: tuple[object, ...], timeout_s: float | None
    ) -> T:
        for attempt in range(2):
            pool = self._pool
            if pool is None or self._closed:
                raise PoolStopped("the service is stopping")
            try:
                future = pool.schedule(fn, args, timeout=timeout_s)
            except RuntimeError:  # the pool broke (pebble: every worker died while idle)
                self._replace(pool)
                continue
            try:
                return await asyncio.wrap_future(future)
            except ProcessExpired as exc:
                self.worker_deaths += 1
                POOL_RESTARTS.labels("worker_died").inc()
                log.error("a worker process died (exit code %s); it is replaced", exc.exitcode)
                raise WorkerDied(exc.exitcode) from None
            except BrokenProcessPool:
                # pebble fails every not-yet-started job when all its workers die idle: this
                # one never ran, so it is run once more on a new pool.
                self._replace(pool)
                if attempt == 0:
                    continue
                raise WorkerDied(None) from None
            except TimeoutError as exc:
                if exc.args[:1] != ("Task timeout",):
                    raise
                COMPUTE_TIMEOUTS.inc()
                POOL_RESTARTS.labels("timeout").inc()
                log.error(
                    "a computation overran the limit of %g s; its worker is replaced", timeout_s
                )
                raise ComputeTimeout(timeout_s or 0.0) from None
        raise PoolStopped("the worker pool could not be restarted")

    def _replace(self, pool: ProcessPool) -> None:
        """A new pool instead of ``pool`` (broken), unless that was done already."""
        if self._pool is not pool or self._closed:
            return
        log.error("the worker pool broke; starting a new one")
        POOL_RESTARTS.labels("worker_died").inc()
        self._pool = self._new_pool()
        _stop_in_background(pool)

    def close(self) -> None:
        self._closed = True
        pool, self._pool = self._pool, None
        if pool is not None:
            # Running jobs are not waited for: a worker busy with a long computation is stopped.
            pool.stop()  # type: ignore[no-untyped-call]
            pool.join(timeout=10)
        shutil.rmtree(self.scratch, ignore_errors=True)


def _stop_in_background(pool: ProcessPool) -> None:
    def stop() -> None:
        pool.stop()  # type: ignore[no-untyped-call]
        pool.join(timeout=10)

    threading.Thread(target=stop, name="gyrodrift-pool-stop", daemon=True).start()
