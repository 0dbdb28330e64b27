"""A job worker: ``python -m app.worker`` (reads ``GYRODRIFT_REDIS_URL``; any machine that reaches
that Redis can run one).

A Celery worker on the jobs queue with a prefork pool of ``GYRODRIFT_JOBS_WORKER_CONCURRENCY``
processes (default: one per CPU), one message at a time per process, acknowledged after it ran:
a worker killed mid-chunk leaves its message to be run again by another after the visibility
timeout (see ``app.jobs.engine``).
"""

from __future__ import annotations

import logging
import os
import socket
import sys

import orjson

from api_schemas import InvalidRequest
from app.compute.tasks import ComputeFailure
from app.jobs import work
from app.jobs.engine import CHUNK_TASK, QUEUE, SINGLE_TASK, make_celery
from app.jobs.store import RedisJobStore
from app.logs import configure_logging, logging_config
from app.settings import Settings

__all__ = ["main", "celery"]

log = logging.getLogger("gyrodrift.jobs")

settings = Settings()
if not settings.redis_url:
    sys.exit("app.worker: set GYRODRIFT_REDIS_URL (redis://host:port/db), the jobs' Redis")
celery = make_celery(settings)
limits = settings.limits()
store = RedisJobStore(settings.redis_url, settings.redis_key_prefix, settings.jobs_ttl_s, QUEUE)


@celery.task(name=CHUNK_TASK, acks_late=True, reject_on_worker_lost=True)  # type: ignore[untyped-decorator]
def chunk_task(job_id: str, run: str, chunk: int) -> str:
    """One chunk of a sweep into the store."""
    return work.run_chunk(store, job_id, run, chunk, limits)


@celery.task(name=SINGLE_TASK, acks_late=True, reject_on_worker_lost=True)  # type: ignore[untyped-decorator]
def single_task(job_id: str, run: str) -> str:
    """A prediction or identification job."""
    job = store.get(job_id)
    if job is None or job.get("run") != run:
        return "gone"
    if job["status"] not in ("queued", "running"):
        return job["status"]
    work.mark_running(store, job_id, run)
    spec = orjson.loads(store.spec(job_id) or b"{}")
    try:
        document = work.run_single(job["kind"], spec["request"], limits)  # type: ignore[arg-type]
    except (InvalidRequest, ComputeFailure) as exc:
        work.fail(store, job_id, run, job["kind"], exc)
        return "failed"
    work.finish(store, job_id, run, job["kind"], document)
    return "done"


def main(argv: list[str] | None = None) -> None:
    concurrency = settings.jobs_worker_concurrency or os.cpu_count() or 1
    # The service's logging (JSON lines by default, GYRODRIFT_LOG_FORMAT / _LEVEL), as the web
    # process has it; Celery's own loggers at the same level.
    configure_logging(settings)
    level = logging_config(settings)["loggers"]["gyrodrift"]["level"]
    args = [
        "worker",
        f"--loglevel={level}",
        "--queues",
        QUEUE,
        "--concurrency",
        str(concurrency),
        "--pool",
        "prefork",
        "--hostname",
        f"gyrodrift-{socket.gethostname()}-{os.getpid()}@%h",
        "--without-gossip",
        "--without-mingle",
        "-O",
        "fair",
        *(argv if argv is not None else sys.argv[1:]),
    ]
    celery.worker_main(args)


if __name__ == "__main__":
    main()
