"""Every error leaves the service as problem details (RFC 9457, ``application/problem+json``)."""

from __future__ import annotations

import logging
import math
from collections.abc import Mapping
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
from app.metrics import REQUESTS_SHED
from core.errors import GyrodriftError

__all__ = ["ProblemException", "problem_response", "install_error_handlers"]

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
    body: dict[str, Any] = {
        "type": PROBLEM_TYPES[problem] if problem else "about:blank",
        "title": title or HTTPStatus(status).phrase,
        "status": status,
    }
    if detail is not None:
        body["detail"] = detail
    if errors is not None:
        body["errors"] = [e.as_dict() for e in errors]
        body["error_count"] = error_count if error_count is not None else len(errors)
    return Response(
        orjson.dumps(body), status_code=status, media_type=PROBLEM_MEDIA_TYPE, headers=headers
    )


def invalid_request_response(exc: InvalidRequest) -> Response:
    more = exc.total - len(exc.errors)
    detail = str(exc) + (f" (and {more} more)" if more > 0 else "")
    return problem_response(
        422,
        detail,
        title="Invalid request",
        problem="invalid-request",
        errors=exc.errors,
        error_count=exc.total,
    )


async def _on_problem(_: Request, exc: Exception) -> Response:
    assert isinstance(exc, ProblemException)
    # An error raised before the body was read leaves the connection unusable for a next request.
    headers = {"Connection": "close"} if exc.status in (401, 413) else {}
    headers.update(exc.headers or {})
    return problem_response(
        exc.status, exc.detail, title=exc.title, problem=exc.problem, headers=headers
    )


async def _on_invalid_request(_: Request, exc: Exception) -> Response:
    assert isinstance(exc, InvalidRequest)
    return invalid_request_response(exc)


async def _on_request_validation(_: Request, exc: Exception) -> Response:
    assert isinstance(exc, RequestValidationError)
    errors = [
        FieldError(tuple(e.get("loc", ())), str(e.get("msg", "")), str(e.get("type", "")))
        for e in exc.errors()
    ]
    return invalid_request_response(InvalidRequest(errors))


async def _on_http_exception(_: Request, exc: Exception) -> Response:
    assert isinstance(exc, StarletteHTTPException)
    detail = exc.detail if isinstance(exc.detail, str) else None
    return problem_response(exc.status_code, detail, headers=exc.headers)


def _retry_after(seconds: float) -> dict[str, str]:
    return {"Retry-After": str(max(1, math.ceil(seconds)))}


async def _on_compute_error(request: Request, exc: Exception) -> Response:
    """The transport's errors (``app.compute.pool``): all 503, the service itself is fine."""
    if isinstance(exc, ComputeTimeout):
        return problem_response(
            503,
            f"{exc}; it was stopped: use method 'picard' (exact, and the fastest on long "
            "horizons and moving loads) or 'auto', or ask for fewer output points, a shorter "
            "horizon, fewer samples or a looser tolerance",
            title="Computation timed out",
            problem="compute-timeout",
        )
    if isinstance(exc, Overloaded):
        REQUESTS_SHED.inc()
        return problem_response(
            503,
            f"the service is at capacity: {exc}; retry later",
            title="Overloaded",
            problem="overloaded",
            headers=_retry_after(exc.retry_after_s),
        )
    if isinstance(exc, WorkerDied):
        return problem_response(
            503,
            "a worker process died while computing (it has been replaced); retry",
            problem="worker-failed",
            headers=_retry_after(1.0),
        )
    assert isinstance(exc, PoolStopped)
    return problem_response(503, str(exc), headers={"Connection": "close"} | _retry_after(1.0))


async def _on_compute_failure(request: Request, exc: Exception) -> Response:
    assert isinstance(exc, ComputeFailure)
    log.error("error in a computation on %s %s:\n%s", request.method, request.url.path, exc)
    return problem_response(500, "an unexpected error occurred; it has been logged")


async def _on_unexpected(request: Request, exc: Exception) -> Response:
    log.exception("unhandled error on %s %s", request.method, request.url.path, exc_info=exc)
    # Starlette raises the error again once this is sent, and uvicorn then closes the connection:
    # the client is told so.
    return problem_response(
        500, "an unexpected error occurred; it has been logged", headers={"Connection": "close"}
    )


async def _on_disconnect(request: Request, exc: Exception) -> Response:
    # The client went away while its body was being read: nobody is left to answer, and it is
    # not an error of the service.
    log.info("client disconnected during %s %s", request.method, request.url.path)
    return problem_response(400, "the client disconnected before sending the whole body")


def install_error_handlers(app: FastAPI) -> None:
    app.add_exception_handler(ClientDisconnect, _on_disconnect)
    app.add_exception_handler(ProblemException, _on_problem)
    app.add_exception_handler(InvalidRequest, _on_invalid_request)
    app.add_exception_handler(RequestValidationError, _on_request_validation)
    app.add_exception_handler(StarletteHTTPException, _on_http_exception)
    for error in (ComputeTimeout, Overloaded, WorkerDied, PoolStopped):
        app.add_exception_handler(error, _on_compute_error)
    app.add_exception_handler(ComputeFailure, _on_compute_failure)
    app.add_exception_handler(Exception, _on_unexpected)
