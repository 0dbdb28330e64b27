"""What a job does, the same wherever it runs (a Celery worker, or the embedded runner).

``run_single`` computes a prediction or an identification document. ``run_chunk`` computes one
chunk of a sweep into the store (rows keyed by case index), marks it done, and the chunk that
completes the set assembles the result: finishing is idempotent (a chunk run twice after a
worker's death writes the same rows and finds the same result), and conditional on the job still
running in the same run (a cancelled job stays cancelled).
"""

from __future__ import annotations

import datetime
import logging
import time
import traceback
from typing import Any

import orjson

from api_schemas import InvalidRequest, Limits
from api_schemas.jobs import JobKind
from app.compute import tasks
from app.jobs.errors import JobStoreUnavailable
from app.jobs.store import JobStore
from app.jobs.sweep import assemble, compute_chunk
from app.jobs.sweep_plan import SweepPlan, plan_from_json
from core.errors import GyrodriftError

__all__ = [
    "now_iso",
    "run_single",
    "run_chunk",
    "finish",
    "fail",
    "chunk_range",
    "mark_running",
]

log = logging.getLogger("gyrodrift.jobs")


def now_iso() -> str:
    return (
        datetime.datetime.now(datetime.UTC)
        .isoformat(timespec="milliseconds")
        .replace("+00:00", "Z")
    )


def _error_document(exc: BaseException) -> str:
    """The problem document a job that failed with ``exc`` carries: what ``app.http.errors``
    answers for the same error over HTTP (one mapping; a timeout is 503 compute-timeout)."""
    # Imported here, not at the top: this module is also imported by every compute worker
    # process (``run_single`` runs there), which never fails a job and has no use for the web
    # layer's imports (FastAPI, Starlette). The layers allow app.jobs to import app.http.
    from app.http.errors import problem_of

    if isinstance(exc, tasks.ComputeFailure):
        log.error("a job failed: %s", exc)
    elif not isinstance(exc, GyrodriftError):
        log.error("a job failed: %s", "".join(traceback.format_exception(exc)))
    return orjson.dumps(problem_of(exc).document()).decode()


def run_single(kind: JobKind, request: dict[str, Any], limits: Limits) -> bytes:
    """The document of a prediction or identification job (raises ``InvalidRequest`` or
    ``ComputeFailure``)."""
    body = orjson.dumps(request)
    if kind == "prediction":
        solved = tasks.solve(tasks.prepare(body, limits), "/tmp", 1 << 62)
        assert isinstance(solved.document, bytes)
        return solved.document
    return tasks.solve_identification(tasks.prepare_identification(body, limits, "identification"))


def chunk_range(job: dict[str, str], chunk: int) -> tuple[int, int]:
    size, n = int(job["chunk_size"]), int(job["cases"])
    return chunk * size, min(n, (chunk + 1) * size)


def mark_running(store: JobStore, job_id: str, run: str) -> None:
    store.transition(
        job_id,
        ("queued",),
        {"status": "running", "started_at": now_iso(), "started_ts": repr(time.time())},
        run,
    )


def finish(store: JobStore, job_id: str, run: str, kind: str, document: bytes) -> bool:
    """Store the result and mark the job succeeded (if it is still this run, not cancelled)."""
    if not store.put_result(job_id, run, document):
        return False
    job = store.get(job_id) or {}
    done = store.transition(
        job_id,
        ("running", "queued"),
        {
            "status": "succeeded",
            "progress": "1.0",
            "finished_at": now_iso(),
            "result_url": f"/v1/jobs/{job_id}/result",
        },
        run,
    )
    if done:
        started = float(job.get("started_ts") or job.get("created_ts") or time.time())
        store.record_duration(kind, max(0.0, time.time() - started))
    return done


def fail(store: JobStore, job_id: str, run: str, kind: str, exc: BaseException) -> None:
    job = store.get(job_id) or {}
    done = store.transition(
        job_id,
        ("running", "queued"),
        {
            "status": "failed",
            "finished_at": now_iso(),
            "error": _error_document(exc),
        },
        run,
    )
    if done:
        started = float(job.get("started_ts") or job.get("created_ts") or time.time())
        store.record_duration(kind, max(0.0, time.time() - started))


_PLANS: dict[tuple[str, str], SweepPlan] = {}


def plan_of(store: JobStore, job_id: str, run: str) -> SweepPlan | None:
    """The job's sweep plan (parsed once per process and run)."""
    plan = _PLANS.get((job_id, run))
    if plan is None:
        spec = store.spec(job_id)
        if spec is None:
            return None
        plan = plan_from_json(orjson.loads(spec)["plan"].encode())
        if len(_PLANS) > 64:
            _PLANS.clear()
        _PLANS[(job_id, run)] = plan
    return plan


def run_chunk(store: JobStore, job_id: str, run: str, chunk: int, limits: Limits) -> str:
    """Compute ``chunk`` of the sweep ``job_id`` into ``store``; what happened, in a word."""
    job = store.get(job_id)
    if job is None or job.get("run") != run:
        return "gone"
    if job["status"] not in ("queued", "running"):
        return job["status"]
    mark_running(store, job_id, run)
    plan = plan_of(store, job_id, run)
    if plan is None:
        return "gone"
    start, stop = chunk_range(job, chunk)
    stopped = False

    def deliver(rows: dict[int, bytes]) -> bool:
        nonlocal stopped
        stopped = store.add_rows(job_id, run, rows) < 0
        return not stopped

    try:
        compute_chunk(plan, start, stop, limits, on_rows=deliver)
    except (InvalidRequest, tasks.ComputeFailure) as exc:
        fail(store, job_id, run, "sweep", exc)
        return "failed"
    if stopped:
        return "stopped"
    done = store.chunk_done(job_id, run, chunk)
    if done == int(job["chunks"]):
        finish_sweep(store, job_id, run, plan)
    return "done"


def finish_sweep(store: JobStore, job_id: str, run: str, plan: SweepPlan) -> None:
    rows = store.rows(job_id, plan.n_cases)
    missing = [i for i, r in enumerate(rows) if r is None]
    if missing:  # the job's rows expired or Redis lost them: no partial answer
        lost = JobStoreUnavailable(f"{len(missing)} case rows were lost: submit the job again")
        fail(store, job_id, run, "sweep", lost)
        return
    finish(store, job_id, run, "sweep", assemble(plan, [r for r in rows if r is not None]))
