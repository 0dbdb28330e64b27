"""The jobs' own errors: plain exceptions under ``core.errors.GyrodriftError``, with no HTTP in
them (``app.http.errors`` alone turns them into problem documents: 404 and 503)."""

from __future__ import annotations

from core.errors import GyrodriftError

__all__ = ["JobGone", "JobStoreUnavailable"]


class JobGone(GyrodriftError):
    """No job with this id (never submitted, expired, or lost with Redis)."""


class JobStoreUnavailable(GyrodriftError):
    """The job store or the broker (Redis) is not answering, or lost what a job needs."""

    def __init__(self, detail: str = "the job store (Redis) is not answering; retry shortly"):
        super().__init__(detail)
        self.detail = detail
