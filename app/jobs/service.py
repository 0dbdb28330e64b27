"""The jobs use case in a web process: submit, read, wait, cancel, result; the ``Job`` document.

Where the work runs is ``JobService.backend`` (``app.jobs.backends``): Celery workers when
``GYRODRIFT_REDIS_URL`` is set, else the web process's own compute pool.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import logging
import secrets
import time
from collections.abc import Callable
from typing import Any, TypeVar

import anyio.to_thread
import kombu.exceptions
import orjson
import redis

from api_schemas import FieldError, InvalidRequest, Limits
from api_schemas.jobs import TERMINAL_STATUSES, JobKind, JobRequest
from api_schemas.parse import parse_document
from app.compute import tasks
from app.histories import resolve_history_ids
from app.http.body import ReceivedBody
from app.jobs import work
from app.jobs.backends import CeleryBackend, EmbeddedBackend
from app.jobs.engine import QUEUE
from app.jobs.errors import JobGone, JobStoreUnavailable
from app.jobs.store import RESTARTABLE, JobStore, MemoryJobStore, RedisJobStore
from app.jobs.sweep import chunk_bounds
from app.jobs.sweep_plan import SweepPlan, build_plan
from app.metrics import JOB_DURATION, JOB_QUEUE_DEPTH, JOBS_BY_STATUS
from app.predictions import PredictionService
from app.settings import Settings

__all__ = ["JobService", "job_document", "JobGone"]

log = logging.getLogger("gyrodrift.jobs")
T = TypeVar("T")
JOB_ID_VERSION = "jobs-v1"


_STORE_ERRORS = (redis.RedisError, kombu.exceptions.OperationalError, OSError)
"""Redis (the job store, the broker) not answering: ``JobStoreUnavailable``, never a guess."""


def _relocated(exc: InvalidRequest, root: tuple[str | int, ...]) -> InvalidRequest:
    errors = [FieldError((*root, *e.loc[1:]), e.msg, e.type) for e in exc.errors]
    return InvalidRequest(errors, exc.total)


def job_document(job_id: str, job: dict[str, str]) -> dict[str, Any]:
    """The ``Job`` document of a stored job."""
    doc: dict[str, Any] = {
        "id": job_id,
        "kind": job["kind"],
        "status": job["status"],
        "progress": min(1.0, float(job.get("progress") or 0.0)),
        "created_at": job["created_at"],
        "started_at": job.get("started_at"),
        "finished_at": job.get("finished_at"),
        "cases": int(job["cases"]) if job["kind"] == "sweep" else None,
        "result_url": job.get("result_url") if job["status"] == "succeeded" else None,
        "error": orjson.loads(job["error"]) if job.get("error") else None,
    }
    if job["status"] == "cancelled" and doc["finished_at"] is None:
        doc["finished_at"] = job.get("cancelled_at")
    return doc


class JobService:
    """What the job routes call."""

    def __init__(self, settings: Settings, predictions: PredictionService) -> None:
        self.settings = settings
        self.limits: Limits = settings.limits()
        self.predictions = predictions
        self.store: JobStore
        self.backend: EmbeddedBackend | CeleryBackend
        if settings.redis_url:
            self.store = RedisJobStore(
                settings.redis_url, settings.redis_key_prefix, settings.jobs_ttl_s, QUEUE
            )
            self.backend = CeleryBackend(settings)
            self.chunk_hint = settings.jobs_min_chunks
        else:
            self.store = MemoryJobStore(settings.jobs_ttl_s)
            processes = max(predictions.pool.processes, 1)
            self.backend = EmbeddedBackend(self, predictions, processes)
            self.chunk_hint = max(processes, 1) * 2
        self._metrics_task: asyncio.Task[None] | None = None

    @property
    def embedded(self) -> bool:
        return isinstance(self.backend, EmbeddedBackend)

    async def _call(self, fn: Callable[..., T], *args: Any) -> T:
        """A call of the store (``JobStoreUnavailable`` when Redis does not answer)."""
        try:
            if self.embedded:
                return fn(*args)  # memory: microseconds under a lock
            return await anyio.to_thread.run_sync(fn, *args)
        except _STORE_ERRORS:
            raise JobStoreUnavailable() from None

    # -- submit ---------------------------------------------------------------------------

    async def submit(self, body: bytes) -> tuple[str, dict[str, Any]]:
        """Parse a ``JobRequest`` body as every POST is parsed (``parse_document``: keys given
        twice refused, the service's limits), write the held histories it names by id inline,
        store the job and enqueue its work."""
        job_request = await self.predictions.pool.run_in_thread(
            parse_document, body, JobRequest, self.limits
        )
        kind = job_request.kind
        request = await self._inline_histories(kind, job_request.request)
        canonical = {"v": JOB_ID_VERSION, "kind": kind, "request": request}
        job_id = hashlib.sha256(orjson.dumps(canonical, option=orjson.OPT_SORT_KEYS)).hexdigest()
        existing = await self._call(self.store.get, job_id)
        if existing is not None and existing["status"] not in RESTARTABLE:
            return job_id, job_document(job_id, existing)

        chunks, cases, chunk_size = 0, 0, 0
        spec: dict[str, Any] = {"kind": kind}
        if kind == "sweep":
            plan = await self._plan(request)
            bounds = chunk_bounds(plan, self.settings.jobs_chunk_s, self.chunk_hint)
            chunks, cases, chunk_size = len(bounds), plan.n_cases, bounds[0][1] - bounds[0][0]
            spec["plan"] = plan.to_json().decode()
        else:
            await anyio.to_thread.run_sync(self._validate_single, kind, request)
            spec["request"] = request
        run = secrets.token_hex(6)
        fields = {
            "kind": kind,
            "status": "queued",
            "progress": "0.0",
            "created_at": work.now_iso(),
            "created_ts": repr(time.time()),
            "run": run,
            "chunks": str(chunks),
            "cases": str(cases),
            "chunk_size": str(chunk_size),
        }
        created = await self._call(self.store.create, job_id, fields, orjson.dumps(spec))
        if created:
            try:
                await self.backend.enqueue(job_id, run, kind, chunks)
            except _STORE_ERRORS:
                raise JobStoreUnavailable() from None
        job = await self._call(self.store.get, job_id)
        if job is None:
            raise JobStoreUnavailable("the job store lost the job")
        return job_id, job_document(job_id, job)

    async def _inline_histories(self, kind: JobKind, request: dict[str, Any]) -> dict[str, Any]:
        """The request with every ``acceleration.history_id`` naming a held history replaced by
        its samples, as ``POST /v1/predictions`` and ``/v1/identifications`` do: a prediction's
        or an identification's request; a sweep's ``base`` and each of its ``cases`` (merge
        patches, resolved before they are merged). Ids not held are left for validation to
        refuse at their field (``unknown_history``)."""
        if kind != "sweep":
            return await self._inline(request)
        out = dict(request)
        if isinstance(out.get("base"), dict):
            out["base"] = await self._inline(out["base"])
        cases = out.get("cases")
        if isinstance(cases, list):
            out["cases"] = [await self._inline(c) if isinstance(c, dict) else c for c in cases]
        return out

    async def _inline(self, tree: dict[str, Any]) -> dict[str, Any]:
        data = orjson.dumps(tree)
        received = ReceivedBody(len(data), data=data)
        resolved = await resolve_history_ids(
            self.predictions.cache, self.predictions.pool, received
        )
        if resolved is received or resolved.data is None:
            return tree
        inlined: dict[str, Any] = orjson.loads(resolved.data)
        return inlined

    def _validate_single(self, kind: JobKind, request: dict[str, Any]) -> None:
        body = orjson.dumps(request)
        try:
            if kind == "prediction":
                tasks.prepare(body, self.limits)
            else:
                tasks.prepare_identification(body, self.limits, "identification")
        except InvalidRequest as exc:
            raise _relocated(exc, ("body", "request")) from None

    async def _plan(self, request: dict[str, Any]) -> SweepPlan:
        known: dict[str, dict[str, Any]] = {}
        mc = request.get("monte_carlo")
        coefficients = mc.get("coefficients") if isinstance(mc, dict) else None
        ident = coefficients.get("identification_id") if isinstance(coefficients, dict) else None
        if isinstance(ident, str):
            from app.identifications import IdentificationService

            hit = await IdentificationService(self.predictions).lookup(ident)
            if hit is not None:
                known[ident] = orjson.loads(hit.value)
        return await anyio.to_thread.run_sync(
            build_plan, request, self.limits, self.settings.jobs_max_cases, known.get
        )

    # -- read -----------------------------------------------------------------------------

    async def get(self, job_id: str) -> dict[str, Any]:
        job = await self._call(self.store.get, job_id)
        if job is None:
            raise JobGone(job_id)
        return job_document(job_id, job)

    async def wait(
        self, job_id: str, seconds: float, since: dict[str, Any] | None = None
    ) -> dict[str, Any]:
        """The job once terminal, or once it differs from ``since``, or after ``seconds``."""
        deadline = time.monotonic() + seconds
        doc = await self.get(job_id)
        while doc["status"] not in TERMINAL_STATUSES and time.monotonic() < deadline:
            if since is not None and doc != since:
                return doc
            await asyncio.sleep(min(0.2, max(0.0, deadline - time.monotonic())))
            doc = await self.get(job_id)
        return doc

    async def cancel(self, job_id: str) -> dict[str, Any]:
        job = await self._call(self.store.get, job_id)
        if job is None:
            raise JobGone(job_id)
        stamp = work.now_iso()
        cancelled = await self._call(
            self.store.transition,
            job_id,
            ("queued", "running"),
            {"status": "cancelled", "finished_at": stamp},
            job["run"],
        )
        if cancelled:
            await self.backend.cancel(job_id, job["run"], int(job.get("chunks") or 0))
        return await self.get(job_id)

    async def result(self, job_id: str) -> tuple[str, bytes] | None:
        """(kind, document) of a succeeded job; ``None`` if it has not succeeded; ``JobGone``
        when there is no such job or its result is no longer held."""
        job = await self._call(self.store.get, job_id)
        if job is None:
            raise JobGone(job_id)
        if job["status"] != "succeeded":
            return None
        document = await self._call(self.store.result, job_id)
        if document is None:
            raise JobGone(job_id)
        return job["kind"], document

    # -- lifecycle and metrics ------------------------------------------------------------

    async def start(self) -> None:
        self._metrics_task = asyncio.create_task(self._metrics_loop(), name="jobs-metrics")

    async def _metrics_loop(self) -> None:
        while True:
            try:
                await self.update_metrics()
            except Exception:
                log.debug("job metrics not updated", exc_info=True)
            await asyncio.sleep(2.0)

    async def update_metrics(self) -> None:
        counts = await self._call(self.store.counts)
        for status, n in counts.items():
            JOBS_BY_STATUS.labels(status).set(n)
        depth = self.backend.queue_depth()
        if depth is None:
            depth = await self._call(self.store.queue_depth)
        JOB_QUEUE_DEPTH.set(depth or 0)
        for kind, seconds in await self._call(self.store.drain_durations):
            JOB_DURATION.labels(kind).observe(seconds)

    async def close(self) -> None:
        if self._metrics_task is not None:
            self._metrics_task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._metrics_task
        await self.backend.close()
        await anyio.to_thread.run_sync(self.store.close)
