"""Where blocking work runs: a bounded pool of worker processes, so the event loop never stalls.

JSON parsing, validation, the numerics and serialization all hold the GIL for long stretches
(hundreds of ms for a 1e6-sample body), which a thread cannot hide from the event loop; a process
can. Small jobs that are known to be short may run in a thread instead.
"""

from __future__ import annotations

import asyncio
import logging
import multiprocessing
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import TypeVar

import anyio.to_thread
from anyio import CapacityLimiter

from app.compute import lower_priority, ping
from app.errors import ProblemException

__all__ = ["WorkPool"]

T = TypeVar("T")
log = logging.getLogger("gyrodrift.app")

_PRELOAD = ["app.compute"]


class WorkPool:
    """``processes`` worker processes (``0``: a few threads of this process instead)."""

    def __init__(self, processes: int) -> None:
        self.processes = processes
        self._pool: ProcessPoolExecutor | None = None
        self._thread_jobs = CapacityLimiter(max(processes, 2))

    def start(self) -> None:
        if self.processes > 0:
            # forkserver: workers fork from a clean server that has imported the numerics once,
            # never from this multi-threaded process.
            context = multiprocessing.get_context("forkserver")
            context.set_forkserver_preload(_PRELOAD)
            self._pool = ProcessPoolExecutor(
                self.processes, mp_context=context, initializer=lower_priority
            )

    async def warm_up(self) -> None:
        """Start every worker now rather than on the first request."""
        await asyncio.gather(*(self.run(ping) for _ in range(max(self.processes, 1))))

    @property
    def healthy(self) -> bool:
        return self.processes == 0 or (self._pool is not None and not _is_broken(self._pool))

    async def run_in_thread(self, fn: Callable[..., T], *args: object) -> T:
        return await anyio.to_thread.run_sync(fn, *args, limiter=self._thread_jobs)

    async def run(self, fn: Callable[..., T], *args: object) -> T:
        """``fn(*args)`` in a worker process (or a thread when there are none)."""
        if self._pool is None:
            return await self.run_in_thread(fn, *args)
        try:
            return await asyncio.wrap_future(self._pool.submit(fn, *args))
        except BrokenProcessPool:
            log.error("a worker process died; restarting the pool")
            self._restart()
            raise ProblemException(
                503, "Service Unavailable", "a worker process died while computing; retry"
            ) from None

    def _restart(self) -> None:
        old = self._pool
        self.start()
        if old is not None:
            old.shutdown(wait=False, cancel_futures=True)

    def close(self) -> None:
        pool, self._pool = self._pool, None
        if pool is None:
            return
        # Running jobs are not waited for: a worker busy with a long computation is stopped.
        processes = list(getattr(pool, "_processes", {}).values())
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            if process.is_alive():
                process.terminate()
        for process in processes:
            process.join(timeout=5)


def _is_broken(pool: ProcessPoolExecutor) -> bool:
    return bool(getattr(pool, "_broken", False))
