"""Every error leaves the service as problem details (RFC 9457, ``application/problem+json``).

``problem_of`` is the one mapping from the project's exceptions to a problem (status, type,
title, detail, field errors, headers): the exception handlers answer it, and a job that fails
carries its document (``app.jobs.work.fail``), so a job that times out reports what the same
request over HTTP would (503 compute-timeout).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from http import HTTPStatus
from typing import Any

import orjson
from fastapi import FastAPI
from fastapi.exceptions import RequestValidationError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.requests import ClientDisconnect, Request
from starlette.responses import Response

from api_schemas import PROBLEM_MEDIA_TYPE, PROBLEM_TYPES, FieldError, InvalidRequest
from app.compute.pool import ComputeTimeout, Overloaded, PoolStopped, WorkerDied
from app.compute.tasks import ComputeFailure
from app.jobs.errors import JobGone, JobStoreUnavailable
from app.metrics import REQUESTS_SHED
from core.errors import GyrodriftError

__all__ = [
    "ProblemException",
    "ProblemDetails",
    "problem_of",
    "problem_response",
    "install_error_handlers",
]

log = logging.getLogger("gyrodrift.app")


class ProblemException(GyrodriftError):
    """An HTTP error to report as problem details.

    Parameters
    ----------
    status : int
    title : str
    detail : str
    problem : str, optional
        Key of ``api_schemas.PROBLEM_TYPES``; ``about:blank`` when omitted.
    headers : dict, optional
    """

    def __init__(
        self,
        status: int,
        title: str,
        detail: str,
        *,
        problem: str | None = None,
        headers: dict[str, str] | None = None,
    ) -> None:
        super().__init__(detail)
        self.status = status
        self.title = title
        self.detail = detail
        self.problem = problem
        self.headers = headers


@dataclass(frozen=True)
class ProblemDetails:
    """What an error is reported as: the problem document's fields, and the response's headers
    (``Retry-After``...) when it is answered over HTTP."""

    status: int
    detail: str | None = None
    title: str | None = None
    problem: str | None = None
    """Key of ``api_schemas.PROBLEM_TYPES``; ``about:blank`` when ``None``."""
    errors: tuple[FieldError, ...] | None = None
    error_count: int | None = None
    headers: Mapping[str, str] | None = None

    def document(self) -> dict[str, Any]:
        """The problem document (``type``, ``title``, ``status``, ``detail``, ``errors``)."""
        body: dict[str, Any] = {
            "type": PROBLEM_TYPES[self.problem] if self.problem else "about:blank",
            "title": self.title or HTTPStatus(self.status).phrase,
            "status": self.status,
        }
        if self.detail is not None:
            body["detail"] = self.detail
        if self.errors is not None:
            body["errors"] = [e.as_dict() for e in self.errors]
            body["error_count"] = (
                self.error_count if self.error_count is not None else len(self.errors)
            )
        return body

    def response(self, extra_headers: Mapping[str, str] | None = None) -> Response:
        headers = {**(extra_headers or {}), **(self.headers or {})}
        return Response(
            orjson.dumps(self.document()),
            status_code=self.status,
            media_type=PROBLEM_MEDIA_TYPE,
            headers=headers or None,
        )


def problem_response(
    status: int,
    detail: str | None = None,
    *,
    title: str | None = None,
    problem: str | None = None,
    errors: tuple[FieldError, ...] | None = None,
    error_count: int | None = None,
    headers: Mapping[str, str] | None = None,
) -> Response:
    return ProblemDetails(status, detail, title, problem, errors, error_count, headers).response()


def _retry_after(seconds: float) -> dict[str, str]:
    return {"Retry-After": str(max(1, math.ceil(seconds)))}


_UNEXPECTED = "an unexpected error occurred; it has been logged"


def _invalid_request(exc: InvalidRequest) -> ProblemDetails:
    more = exc.total - len(exc.errors)
    detail = str(exc) + (f" (and {more} more)" if more > 0 else "")
    return ProblemDetails(
        422,
        detail,
        title="Invalid request",
        problem="invalid-request",
        errors=tuple(exc.errors),
        error_count=exc.total,
    )


def problem_of(exc: BaseException) -> ProblemDetails:
    """The problem ``exc`` is reported as, over HTTP or in a failed job's document.

    No side effects (logging, metrics): the callers do those. Anything not one of the project's
    errors (nor Starlette's, FastAPI's) is a 500 that says nothing of its cause.
    """
    if isinstance(exc, ProblemException):
        return ProblemDetails(
            exc.status, exc.detail, title=exc.title, problem=exc.problem, headers=exc.headers
        )
    if isinstance(exc, InvalidRequest):
        return _invalid_request(exc)
    if isinstance(exc, RequestValidationError):
        errors = [
            FieldError(tuple(e.get("loc", ())), str(e.get("msg", "")), str(e.get("type", "")))
            for e in exc.errors()
        ]
        return _invalid_request(InvalidRequest(errors))
    if isinstance(exc, StarletteHTTPException):
        detail = exc.detail if isinstance(exc.detail, str) else None
        return ProblemDetails(exc.status_code, detail, headers=exc.headers)
    # The transport's errors (``app.compute.pool``): all 503, the service itself is fine.
    if isinstance(exc, ComputeTimeout):
        return ProblemDetails(
            503,
            f"{exc}; it was stopped: use method 'picard' (exact, and the fastest on long "
            "horizons and moving loads) or 'auto', or ask for fewer output points, a shorter "
            "horizon, fewer samples or a looser tolerance",
            title="Computation timed out",
            problem="compute-timeout",
        )
    if isinstance(exc, Overloaded):
        return ProblemDetails(
            503,
            f"the service is at capacity: {exc}; retry later",
            title="Overloaded",
            problem="overloaded",
            headers=_retry_after(exc.retry_after_s),
        )
    if isinstance(exc, WorkerDied):
        return ProblemDetails(
            503,
            "a worker process died while computing (it has been replaced); retry",
            problem="worker-failed",
            headers=_retry_after(1.0),
        )
    if isinstance(exc, PoolStopped):
        return ProblemDetails(503, str(exc), headers={"Connection": "close"} | _retry_after(1.0))
    if isinstance(exc, JobGone):
        return ProblemDetails(
            404,
            "no job with this id (never submitted, expired after its TTL, or lost with the store)",
        )
    if isinstance(exc, JobStoreUnavailable):
        return ProblemDetails(503, exc.detail, headers=_retry_after(2.0))
    if isinstance(exc, ClientDisconnect):
        return ProblemDetails(400, "the client disconnected before sending the whole body")
    return ProblemDetails(500, _UNEXPECTED)  # ComputeFailure (a bug met in a job) and the rest


async def _on_error(request: Request, exc: Exception) -> Response:
    """Every handled error: its problem, and what its kind calls for beside (a log line, a
    metric, closing the connection)."""
    extra: dict[str, str] = {}
    if isinstance(exc, ProblemException) and exc.status in (401, 413):
        # An error raised before the body was read leaves the connection unusable for a next
        # request.
        extra["Connection"] = "close"
    elif isinstance(exc, Overloaded):
        REQUESTS_SHED.inc()
    elif isinstance(exc, ComputeFailure):
        log.error("error in a computation on %s %s:\n%s", request.method, request.url.path, exc)
    elif isinstance(exc, ClientDisconnect):
        # The client went away while its body was being read: nobody is left to answer, and it
        # is not an error of the service.
        log.info("client disconnected during %s %s", request.method, request.url.path)
    return problem_of(exc).response(extra)


async def _on_unexpected(request: Request, exc: Exception) -> Response:
    log.exception("unhandled error on %s %s", request.method, request.url.path, exc_info=exc)
    # Starlette raises the error again once this is sent, and uvicorn then closes the connection:
    # the client is told so.
    return problem_of(exc).response({"Connection": "close"})


_HANDLED: tuple[type[Exception], ...] = (
    ClientDisconnect,
    ProblemException,
    InvalidRequest,
    RequestValidationError,
    StarletteHTTPException,
    ComputeTimeout,
    Overloaded,
    WorkerDied,
    PoolStopped,
    ComputeFailure,
    JobGone,
    JobStoreUnavailable,
)


def install_error_handlers(app: FastAPI) -> None:
    for error in _HANDLED:
        app.add_exception_handler(error, _on_error)
    app.add_exception_handler(Exception, _on_unexpected)
