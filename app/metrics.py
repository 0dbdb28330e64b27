"""Prometheus instruments of the service, and the ``/metrics`` exposition.

With several uvicorn workers, ``PROMETHEUS_MULTIPROC_DIR`` must name an empty directory shared by
them before ``prometheus_client`` is first imported (``python -m app`` sees to it); every worker
then writes its samples there and ``/metrics`` on any of them adds them up. The numerics run in a
process pool whose workers never import this module: their figures (compute time, intervals) come
back with each result and are recorded here, in the web process.
"""

from __future__ import annotations

import os

from prometheus_client import (
    CONTENT_TYPE_LATEST,
    REGISTRY,
    CollectorRegistry,
    Counter,
    Gauge,
    Histogram,
    generate_latest,
    multiprocess,
)

from app.settings import MULTIPROC_ENV

__all__ = [
    "CONTENT_TYPE_LATEST",
    "HTTP_REQUESTS",
    "HTTP_DURATION",
    "HTTP_IN_FLIGHT",
    "CACHE_LOOKUPS",
    "CACHE_WRITES",
    "CACHE_MEMORY_BYTES",
    "COMPUTE_DURATION",
    "ANALYTIC_INTERVALS",
    "COMPUTE_TIMEOUTS",
    "POOL_RESTARTS",
    "REQUESTS_SHED",
    "REDIS_AVAILABLE",
    "JOB_QUEUE_DEPTH",
    "JOBS_BY_STATUS",
    "JOB_DURATION",
    "exposition",
    "mark_process_dead",
]

HTTP_REQUESTS = Counter(
    "gyrodrift_http_requests",
    "HTTP requests answered, by method, route template and status.",
    ["method", "route", "status"],
)
HTTP_DURATION = Histogram(
    "gyrodrift_http_request_duration_seconds",
    "Time from the request's arrival to the end of its response, s.",
    ["method", "route"],
    buckets=(0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60, 120),
)
HTTP_IN_FLIGHT = Gauge(
    "gyrodrift_http_requests_in_flight",
    "HTTP requests being served now.",
    multiprocess_mode="livesum",
)
CACHE_LOOKUPS = Counter(
    "gyrodrift_cache_lookups",
    "Result cache lookups by layer (memory, redis) and result (hit, miss, error, skipped, "
    "invalid: an entry that is not the document of its key, or a key of another type).",
    ["layer", "result"],
)
CACHE_WRITES = Counter(
    "gyrodrift_cache_writes",
    "Result cache writes by layer and result (stored, too_large, error, skipped).",
    ["layer", "result"],
)
CACHE_MEMORY_BYTES = Gauge(
    "gyrodrift_cache_memory_bytes",
    "Bytes held by the in-process result cache.",
    multiprocess_mode="livesum",
)
COMPUTE_DURATION = Histogram(
    "gyrodrift_compute_duration_seconds",
    "Time the numerics of one prediction took in a worker, s, by method (compare: both).",
    ["method"],
    buckets=(0.001, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 30, 60, 120, 300),
)
ANALYTIC_INTERVALS = Histogram(
    "gyrodrift_analytic_intervals",
    "Intervals of the analytic method per prediction.",
    buckets=(1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000, 10000, 100000),
)
COMPUTE_TIMEOUTS = Counter(
    "gyrodrift_compute_timeouts",
    "Computations abandoned after the compute time limit.",
)
POOL_RESTARTS = Counter(
    "gyrodrift_worker_pool_restarts",
    "Worker processes replaced, by reason (timeout: killed at the compute time limit; "
    "worker_died: exited while computing).",
    ["reason"],
)
REQUESTS_SHED = Counter(
    "gyrodrift_requests_shed",
    "Computations refused with 503 overloaded because the admission queues were full.",
)
REDIS_AVAILABLE = Gauge(
    "gyrodrift_redis_available",
    "1 while the shared Redis cache answers, 0 while its circuit is open (min over workers).",
    multiprocess_mode="livemin",
)

JOB_QUEUE_DEPTH = Gauge(
    "gyrodrift_job_queue_depth",
    "Job messages (sweep chunks, single jobs) waiting for a worker.",
    multiprocess_mode="max",
)
JOBS_BY_STATUS = Gauge(
    "gyrodrift_jobs",
    "Jobs held (within their TTL), by status.",
    ["status"],
    multiprocess_mode="max",
)
JOB_DURATION = Histogram(
    "gyrodrift_job_duration_seconds",
    "Time from a job's start to its end (succeeded or failed), s, by kind.",
    ["kind"],
    buckets=(0.01, 0.05, 0.1, 0.5, 1, 2.5, 5, 10, 30, 60, 120, 300, 600, 1800, 3600),
)


def exposition() -> bytes:
    """Every metric in the text format; summed over workers in multiprocess mode."""
    if os.environ.get(MULTIPROC_ENV):
        registry = CollectorRegistry()
        multiprocess.MultiProcessCollector(registry)  # type: ignore[no-untyped-call]
        return generate_latest(registry)
    return generate_latest(REGISTRY)


def mark_process_dead(pid: int) -> None:
    """Drop a finished worker's live gauges (multiprocess mode only)."""
    if os.environ.get(MULTIPROC_ENV):
        multiprocess.mark_process_dead(pid)  # type: ignore[no-untyped-call]
