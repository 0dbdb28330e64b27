"""Service settings, read from the environment with the ``GYRODRIFT_`` prefix."""

from __future__ import annotations

import json
from typing import Annotated, Any, Literal

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from api_schemas import Limits

__all__ = ["Settings", "MULTIPROC_ENV"]

MULTIPROC_ENV = "PROMETHEUS_MULTIPROC_DIR"
"""Where prometheus_client keeps the samples of several workers (read when it is first imported)."""

MiB = 1024 * 1024


def _string_list(value: Any) -> Any:
    """A JSON list, or comma-separated items; blanks dropped."""
    if isinstance(value, str):
        text = value.strip()
        value = json.loads(text) if text.startswith("[") else text.split(",")
    if isinstance(value, list | tuple):
        return [item.strip() if isinstance(item, str) else item for item in value if item != ""]
    return value


class Settings(BaseSettings):
    """Everything the service reads from its environment (``GYRODRIFT_MAX_BODY_BYTES=...``)."""

    model_config = SettingsConfigDict(env_prefix="GYRODRIFT_", extra="ignore")

    host: str = "127.0.0.1"
    port: int = Field(8000, ge=0, le=65535)
    workers: int = Field(1, ge=1, description="uvicorn worker processes (each has its own cache)")
    log_level: Literal["critical", "error", "warning", "info", "debug", "trace"] = "info"
    log_format: Literal["json", "text"] = Field(
        "json", description="json: one JSON object per line; text: plain lines for a terminal"
    )
    graceful_shutdown_s: float = Field(
        30.0, gt=0.0, description="on SIGTERM, how long running requests may take to finish"
    )
    header_timeout_s: float = Field(
        10.0,
        gt=0.0,
        description=(
            "a connection must send a request's whole head (line and headers) within this time "
            "of opening or of its first byte; else 408 (or, if it sent nothing, closed)"
        ),
    )
    body_timeout_s: float = Field(
        30.0,
        gt=0.0,
        description=(
            "time allowed for a request body on top of body_min_rate_bytes_s: the body must have "
            "arrived by body_timeout_s + bytes_received / body_min_rate_bytes_s; else 408"
        ),
    )
    body_min_rate_bytes_s: float = Field(
        16384.0, gt=0.0, description="slowest sustained body upload accepted, bytes/s"
    )
    keepalive_timeout_s: float = Field(
        5.0, gt=0.0, description="an idle keep-alive connection is closed after this time, s"
    )
    max_connections: int = Field(
        256,
        ge=1,
        description=(
            "per server process: with more open connections (or requests in progress), a new "
            "request gets 503 and its connection is closed"
        ),
    )
    max_header_bytes: int = Field(
        32 * 1024, ge=1024, description="largest request head (line and headers); larger: 431"
    )

    max_body_bytes: int = Field(128 * MiB, ge=1024)
    max_samples: int = Field(1_000_000, ge=2)
    max_output_points: int = Field(1_000_000, ge=1)
    max_polynomial_order: int = Field(6, ge=0, le=64)
    max_terms: int = Field(64, ge=1)
    max_horizon_s: float = Field(1.0e7, gt=0.0)
    max_rotation_rad: float = Field(
        1.0e4, gt=0.0, description="bound on the drift rotation by the last output time, rad"
    )

    cache_bytes: int = Field(256 * MiB, ge=0, description="in-process LRU bound, bytes")
    cache_max_entry_bytes: int | None = Field(
        None,
        ge=0,
        description=(
            "largest result the in-process LRU keeps, bytes; unset: cache_bytes/8 (larger results "
            "are served, with X-Cache-Stored: no, but not kept)"
        ),
    )
    compute_processes: int = Field(
        2, ge=0, description="worker processes for parsing and numerics; 0: threads of the server"
    )
    inline_parse_bytes: int = Field(
        256 * 1024,
        ge=0,
        description=(
            "bodies and results up to this size pass in memory (bodies parsed in the server: "
            "up to 64 KiB on the event loop, larger in a thread); larger ones pass through "
            "temporary files and are parsed in a worker process"
        ),
    )
    compute_timeout_s: float = Field(
        120.0, gt=0.0, description="a computation running longer is abandoned (503)"
    )
    fast_lane_s: float = Field(
        0.25,
        ge=0.0,
        description="computations estimated under this many CPU seconds take the fast lane: "
        "they never wait behind costlier ones",
    )
    fast_lane_workers: int = Field(
        1, ge=0, description="worker processes that costlier work leaves to the fast lane"
    )
    max_queued_jobs: int = Field(
        64, ge=0, description="computations waiting for a worker, per lane; more: 503 overloaded"
    )
    max_queued_work_s: float = Field(
        120.0,
        ge=0.0,
        description="estimated CPU seconds of costlier computations waiting; more: 503 overloaded",
    )
    local_compute_s: float = Field(
        0.01,
        ge=0.0,
        description="small requests estimated under this many CPU seconds are computed in a "
        "thread of the server (no round trip to a worker); 0: never",
    )

    redis_url: str | None = Field(
        None, description="redis://host:port/db of a cache shared by replicas; unset: none"
    )
    redis_ttl_s: int = Field(24 * 3600, ge=1, description="lifetime of a result in Redis, s")
    redis_max_value_bytes: int = Field(
        16 * MiB, ge=0, description="results larger than this are kept out of Redis"
    )
    redis_timeout_s: float = Field(
        0.25, gt=0.0, description="connect and socket timeout of every Redis call, s"
    )
    redis_retry_s: float = Field(
        1.0, gt=0.0, description="after a Redis failure, calls skip Redis this long (then doubling)"
    )
    redis_key_prefix: str = Field("gyrodrift:", description="prefix of every key in Redis")
    jobs_ttl_s: int = Field(
        24 * 3600, ge=1, description="lifetime of a job's state and result (Redis or memory), s"
    )
    jobs_visibility_timeout_s: float = Field(
        30.0,
        gt=0.0,
        description="a job message taken by a worker that died is run again after this time, s "
        "(keep it above the longest chunk: jobs_chunk_s)",
    )
    jobs_chunk_s: float = Field(
        0.5, gt=0.0, description="estimated CPU seconds of one chunk of sweep cases"
    )
    jobs_min_chunks: int = Field(
        8,
        ge=1,
        description="a sweep with this many cases or more is split into at least this "
        "many chunks (spread over the workers)",
    )
    jobs_max_cases: int = Field(100_000, ge=1, description="most cases in one sweep")
    jobs_worker_concurrency: int = Field(
        0, ge=0, description="python -m app.worker: pool processes; 0: one per CPU"
    )

    api_keys: Annotated[list[SecretStr], NoDecode] = Field(
        default_factory=list,
        description="keys accepted on /v1 (comma-separated or a JSON list); empty: no auth",
    )
    protect_health: bool = Field(False, description="with api_keys: /healthz, /readyz need a key")
    protect_metrics: bool = Field(False, description="with api_keys: /metrics needs a key")
    cors_origins: Annotated[list[str], NoDecode] = Field(
        default_factory=list, description="origins allowed by CORS; empty: CORS off"
    )

    @field_validator("api_keys", "cors_origins", mode="before")
    @classmethod
    def _split(cls, value: Any) -> Any:
        return _string_list(value)

    def limits(self) -> Limits:
        return Limits(
            max_samples=self.max_samples,
            max_output_points=self.max_output_points,
            max_polynomial_order=self.max_polynomial_order,
            max_terms=self.max_terms,
            max_horizon_s=self.max_horizon_s,
            max_rotation_rad=self.max_rotation_rad,
        )
