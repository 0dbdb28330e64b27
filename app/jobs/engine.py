"""The task engine: Celery over the service's Redis.

Why Celery (over arq, RQ, Dask distributed):

- late acknowledgement is built in: with ``task_acks_late`` and ``task_reject_on_worker_lost`` a
  message is acknowledged only after its task ran; a worker killed with SIGKILL leaves it in
  Redis's unacked set, and the transport puts it back on the queue after the visibility timeout
  (kept short here: ``jobs_visibility_timeout_s``), so another worker runs it. RQ has no late
  acks (a dead worker's job goes to a failed registry), arq retries on a timer but runs in one
  asyncio process per worker with no process isolation for CPU-bound numerics, Dask keeps task
  state in a scheduler process that is one more thing to run and lose;
- cancellation: ``revoke(terminate=True)`` signals the pool process that runs a chunk, and
  revoked ids waiting in the queue are dropped by every worker;
- a prefork pool of processes per worker, one core each, and workers anywhere that reach Redis.

Progress and results do not go through Celery's result backend: chunks write rows and progress
to the job store (``app.jobs.store``), so state survives a web replica's restart and a
resubmitted job is found by id. Messages carry only ``(job_id, run, chunk)``; the plan is in
the store.
"""

from __future__ import annotations

import logging
from typing import Any

from celery import Celery

from app.settings import Settings

__all__ = ["make_celery", "QUEUE", "CHUNK_TASK", "SINGLE_TASK", "task_id"]

log = logging.getLogger("gyrodrift.jobs")

QUEUE = "gyrodrift-jobs"
CHUNK_TASK = "gyrodrift.jobs.chunk"
SINGLE_TASK = "gyrodrift.jobs.single"


def task_id(job_id: str, run: str, chunk: int | None = None) -> str:
    return f"{job_id}.{run}" + ("" if chunk is None else f".{chunk}")


def make_celery(settings: Settings) -> Celery:
    """The Celery app of the web process (it sends and revokes) and of the workers."""
    assert settings.redis_url
    visibility = settings.jobs_visibility_timeout_s
    app = Celery("gyrodrift", broker=settings.redis_url, set_as_current=False)
    transport: dict[str, Any] = {
        "visibility_timeout": visibility,
        # the periodic sweep that puts back the messages of a dead worker
        "unacked_restore_interval": max(1, int(visibility // 3)),
        "unacked_restore_throttle": 1,
        "socket_timeout": 10,
        "socket_connect_timeout": 5,
    }
    app.conf.update(
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        worker_prefetch_multiplier=1,
        broker_transport_options=transport,
        broker_connection_retry_on_startup=True,
        task_default_queue=QUEUE,
        task_ignore_result=True,
        result_backend=None,
        task_serializer="json",
        accept_content=["json"],
        worker_hijack_root_logger=False,
        worker_redirect_stdouts=False,
        task_track_started=False,
        broker_pool_limit=4,
    )
    return app
