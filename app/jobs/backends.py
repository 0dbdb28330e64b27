"""Where a job's work runs, seen from the web process (``JobService.backend``).

- ``CeleryBackend`` (``GYRODRIFT_REDIS_URL`` set): the web process only validates, stores the job
  in Redis and sends messages; ``python -m app.worker`` processes tasks. A web replica never
  computes a job, so its event loop and compute pool stay free for /healthz and predictions.
- ``EmbeddedBackend`` (no Redis): an asyncio task per job runs its work in the web process's own
  compute pool (``WorkPool``), a few chunks at a time, with the state in memory; ``make serve``
  alone gives the whole API. Cancelling the task cancels its pool futures (pebble stops the
  worker process running one).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from typing import TYPE_CHECKING

import anyio.to_thread
import orjson

from api_schemas.jobs import JobKind
from app.jobs import work
from app.jobs.engine import CHUNK_TASK, QUEUE, SINGLE_TASK, make_celery, task_id
from app.jobs.sweep import compute_chunk
from app.jobs.sweep_plan import plan_from_json
from app.predictions import PredictionService
from app.settings import Settings

if TYPE_CHECKING:
    from app.jobs.service import JobService

__all__ = ["CeleryBackend", "EmbeddedBackend"]

log = logging.getLogger("gyrodrift.jobs")


class EmbeddedBackend:
    """Jobs as asyncio tasks of this process, computing in its ``WorkPool``."""

    def __init__(self, service: JobService, predictions: PredictionService, parallel: int) -> None:
        self.jobs = service
        self.pool = predictions.pool
        self.parallel = max(1, parallel)
        self.tasks: dict[str, asyncio.Task[None]] = {}
        self.waiting_chunks = 0

    async def enqueue(self, job_id: str, run: str, kind: JobKind, chunks: int) -> None:
        old = self.tasks.pop(job_id, None)
        if old is not None:
            old.cancel()
        task = asyncio.create_task(self._run(job_id, run, kind, chunks), name=f"job-{job_id}")
        self.tasks[job_id] = task
        task.add_done_callback(lambda t: self._forget(job_id, t))

    def _forget(self, job_id: str, task: asyncio.Task[None]) -> None:
        if self.tasks.get(job_id) is task:
            del self.tasks[job_id]

    async def cancel(self, job_id: str, run: str, chunks: int) -> None:
        task = self.tasks.pop(job_id, None)
        if task is not None:
            task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task

    async def _run(self, job_id: str, run: str, kind: JobKind, chunks: int) -> None:
        store = self.jobs.store
        limits = self.jobs.limits
        timeout = self.jobs.settings.compute_timeout_s
        work.mark_running(store, job_id, run)
        try:
            if kind != "sweep":
                spec = orjson.loads(store.spec(job_id) or b"{}")
                document = await self.pool.run(
                    work.run_single, kind, spec["request"], limits, timeout_s=timeout
                )
                work.finish(store, job_id, run, kind, document)
                return
            job = store.get(job_id)
            spec = store.spec(job_id)
            if job is None or spec is None:
                return
            plan = plan_from_json(orjson.loads(spec)["plan"].encode())
            queue: asyncio.Queue[int] = asyncio.Queue()
            for chunk in range(chunks):
                queue.put_nowait(chunk)
            self.waiting_chunks += chunks

            async def lane() -> None:
                while not queue.empty():
                    chunk = queue.get_nowait()
                    self.waiting_chunks -= 1
                    start, stop = work.chunk_range(job, chunk)
                    rows = await self.pool.run(
                        compute_chunk,
                        plan,
                        start,
                        stop,
                        limits,
                        cost_s=plan.cost_per_case_s * (stop - start),
                        timeout_s=timeout,
                    )
                    if store.add_rows(job_id, run, rows) < 0:
                        return
                    store.chunk_done(job_id, run, chunk)

            try:
                await asyncio.gather(*(lane() for _ in range(min(self.parallel, chunks))))
            finally:
                self.waiting_chunks -= queue.qsize()
            await self.pool.run_in_thread(work.finish_sweep, store, job_id, run, plan)
        except asyncio.CancelledError:
            raise
        except Exception as exc:  # InvalidRequest, ComputeFailure, ComputeError (timeout...)
            work.fail(store, job_id, run, kind, exc)

    def queue_depth(self) -> int:
        return max(0, self.waiting_chunks)

    async def close(self) -> None:
        tasks = list(self.tasks.values())
        for task in tasks:
            task.cancel()
        for task in tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task


class CeleryBackend:
    """Jobs sent to Celery workers (``python -m app.worker``); this process computes none."""

    def __init__(self, settings: Settings) -> None:
        self.celery = make_celery(settings)

    async def enqueue(self, job_id: str, run: str, kind: JobKind, chunks: int) -> None:
        def send() -> None:
            if kind != "sweep":
                self.celery.send_task(
                    SINGLE_TASK, args=[job_id, run], task_id=task_id(job_id, run), queue=QUEUE
                )
                return
            with self.celery.producer_or_acquire() as producer:
                for chunk in range(chunks):
                    self.celery.send_task(
                        CHUNK_TASK,
                        args=[job_id, run, chunk],
                        task_id=task_id(job_id, run, chunk),
                        queue=QUEUE,
                        producer=producer,
                    )

        await anyio.to_thread.run_sync(send)

    async def cancel(self, job_id: str, run: str, chunks: int) -> None:
        ids = [task_id(job_id, run, c) for c in range(chunks)] if chunks else [task_id(job_id, run)]

        def revoke() -> None:
            # Queued messages of these ids are dropped; a running one's pool process is
            # signalled. The chunks also see the status and stop on their own (< flush_s).
            self.celery.control.revoke(ids, terminate=True, signal="SIGTERM")

        try:
            await anyio.to_thread.run_sync(revoke)
        except Exception:  # the status is already cancelled: workers stop on it
            log.warning("revoke of job %s failed", job_id, exc_info=True)

    def queue_depth(self) -> int | None:
        return None  # from the store (LLEN of the queue)

    async def close(self) -> None:
        await anyio.to_thread.run_sync(self.celery.close)
