"""``app.http.errors`` alone turns the transport's plain exceptions into HTTP problems."""

from __future__ import annotations

import httpx
import pytest
from fastapi import FastAPI

from app.compute.pool import ComputeTimeout, Overloaded, PoolStopped, WorkerDied
from app.compute.tasks import ComputeFailure
from app.http.errors import install_error_handlers

pytestmark = pytest.mark.anyio

CASES = [
    (ComputeTimeout(2.5), "compute-timeout", None, "limit of 2.5 s"),
    (Overloaded("3 long computations are already waiting", 7.2), "overloaded", "8", "waiting"),
    (WorkerDied(-9), "worker-failed", "1", "worker process died"),
]


def _app_raising(exc: BaseException) -> FastAPI:
    app = FastAPI()
    install_error_handlers(app)

    async def fail() -> None:
        raise exc

    app.add_api_route("/fail", fail)
    return app


async def _get(app: FastAPI) -> httpx.Response:
    transport = httpx.ASGITransport(app=app, raise_app_exceptions=False)
    async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
        return await client.get("/fail")


@pytest.mark.parametrize(("exc", "problem", "retry_after", "detail"), CASES)
async def test_compute_errors_are_503_problems(
    exc: Exception, problem: str, retry_after: str | None, detail: str
) -> None:
    response = await _get(_app_raising(exc))
    assert response.status_code == 503
    assert response.headers["content-type"] == "application/problem+json"
    assert response.headers.get("retry-after") == retry_after
    assert "connection" not in response.headers  # the connection stays usable
    body = response.json()
    assert body["type"] == f"urn:gyrodrift:problem:{problem}"
    assert body["status"] == 503 and detail in body["detail"]


async def test_a_stopping_pool_is_a_503_that_closes_the_connection() -> None:
    response = await _get(_app_raising(PoolStopped("the service is stopping")))
    assert response.status_code == 503
    assert response.headers["content-type"] == "application/problem+json"
    assert response.headers["connection"] == "close"
    assert response.headers["retry-after"] == "1"


async def test_a_bug_in_a_job_is_a_500_problem_without_internals() -> None:
    response = await _get(_app_raising(ComputeFailure("Traceback: secret state")))
    assert response.status_code == 500
    assert response.headers["content-type"] == "application/problem+json"
    assert "secret" not in response.text
    assert "connection" not in response.headers  # handled: the server keeps the connection


async def test_an_unhandled_error_is_a_500_problem_that_says_the_connection_closes() -> None:
    # Starlette raises the error again after the response, and uvicorn closes the connection.
    response = await _get(_app_raising(RuntimeError("secret")))
    assert response.status_code == 500
    assert response.headers["content-type"] == "application/problem+json"
    assert response.headers["connection"] == "close"
    assert "secret" not in response.text
