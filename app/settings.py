"""Service settings, read from the environment with the ``GYRODRIFT_`` prefix."""

from __future__ import annotations

from typing import Literal

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from api_schemas import Limits

__all__ = ["Settings"]

MiB = 1024 * 1024


class Settings(BaseSettings):
    """Everything the service reads from its environment (``GYRODRIFT_MAX_BODY_BYTES=...``)."""

    model_config = SettingsConfigDict(env_prefix="GYRODRIFT_", extra="ignore")

    host: str = "127.0.0.1"
    port: int = Field(8000, ge=0, le=65535)
    workers: int = Field(1, ge=1, description="uvicorn worker processes (each has its own cache)")
    log_level: Literal["critical", "error", "warning", "info", "debug", "trace"] = "info"

    max_body_bytes: int = Field(128 * MiB, ge=1024)
    max_samples: int = Field(1_000_000, ge=2)
    max_output_points: int = Field(1_000_000, ge=1)
    max_polynomial_order: int = Field(6, ge=0, le=64)
    max_terms: int = Field(64, ge=1)
    max_horizon_s: float = Field(1.0e7, gt=0.0)

    cache_bytes: int = Field(256 * MiB, ge=0, description="in-process LRU bound, bytes")
    compute_processes: int = Field(
        2, ge=0, description="worker processes for parsing and numerics; 0: threads of the server"
    )
    inline_parse_bytes: int = Field(
        256 * 1024,
        ge=0,
        description=(
            "bodies and results up to this size pass in memory (bodies parsed in a thread); "
            "larger ones pass through spool files and are parsed in a worker process"
        ),
    )

    def limits(self) -> Limits:
        return Limits(
            max_samples=self.max_samples,
            max_output_points=self.max_output_points,
            max_polynomial_order=self.max_polynomial_order,
            max_terms=self.max_terms,
            max_horizon_s=self.max_horizon_s,
        )
