"""``/v1/jobs``: long work in the background (predictions, identifications, sweeps)."""

from __future__ import annotations

import re
from collections.abc import AsyncIterator, Callable
from typing import Annotated, Any

import orjson
from fastapi import APIRouter, Depends, FastAPI, Header, Path
from starlette.requests import Request
from starlette.responses import Response, StreamingResponse

from api_schemas.jobs import TERMINAL_STATUSES, Job, JobRequest, SweepRequest, SweepResult
from app.cache.tiered import is_key
from app.deps import JobsDep
from app.http.body import body_bytes, check_body_headers, read_limited_body
from app.http.errors import ProblemException
from app.http.openapi import documented_problem, extend_openapi
from app.http.security import require_api_key
from app.jobs.errors import JobGone, JobStoreUnavailable
from app.jobs.service import JobService
from app.jobs.sweep import sweep_csv
from app.render.csv_format import CSV_MEDIA_TYPE, wants_csv

__all__ = ["router", "install_openapi"]

router = APIRouter(prefix="/v1/jobs", tags=["jobs"], dependencies=[Depends(require_api_key("v1"))])

_PREFER_WAIT = re.compile(r"(?:^|[,;\s])wait\s*=\s*([0-9]+(?:\.[0-9]*)?)", re.IGNORECASE)
MAX_WAIT_S = 60.0
SSE_HEARTBEAT_S = 15.0


JobId = Annotated[str, Path(description="Job id (SHA-256 hex of its parameters).")]


def _json(
    doc: dict[str, Any], status: int = 200, headers: dict[str, str] | None = None
) -> Response:
    return Response(
        orjson.dumps(doc), status_code=status, media_type="application/json", headers=headers
    )


async def _doc(jobs: JobService, job_id: str) -> dict[str, Any]:
    """The job's document; ``JobGone`` (404) for an id no job can have, as for an unknown one.
    (``app.http.errors`` answers ``JobGone`` and ``JobStoreUnavailable``: 404 and 503.)"""
    if not is_key(job_id):
        raise JobGone(job_id)
    return await jobs.get(job_id)


@router.post(
    "",
    operation_id="submit_job",
    summary="Submit a job",
    status_code=202,
    response_model=None,
    responses={
        202: {
            "model": Job,
            "description": "Accepted (or already known: the same parameters give the same job).",
            "headers": {"Location": {"description": "/v1/jobs/{id}", "schema": {"type": "string"}}},
        },
        413: documented_problem("The body is larger than the configured limit."),
        415: documented_problem("The body is not plain JSON."),
        422: documented_problem(
            "The request is invalid; errors name each field (body.request...)."
        ),
    },
    openapi_extra={
        "requestBody": {
            "required": True,
            "content": {
                "application/json": {"schema": {"$ref": "#/components/schemas/JobRequest"}}
            },
        }
    },
)
async def submit_job(request: Request, jobs: JobsDep) -> Response:
    """Run a prediction, an identification or a sweep in the background; poll its document."""
    check_body_headers(request, "application/json")
    service = jobs.predictions
    body = await read_limited_body(
        request, service.max_body_bytes, service.spool, service.inline_bytes
    )
    data = await body_bytes(body, service.pool)
    job_id, doc = await jobs.submit(data)
    return _json(doc, 202, {"Location": f"{router.prefix}/{job_id}"})


@router.get(
    "/{id}",
    operation_id="get_job",
    summary="Where a job stands",
    response_model=None,
    responses={
        200: {"model": Job, "description": "The job document."},
        404: documented_problem("No such job (or it expired)."),
        422: documented_problem("Invalid parameters."),
        503: documented_problem("The job store (Redis) is not answering (Retry-After)."),
    },
)
async def get_job(
    jobs: JobsDep,
    id: JobId,
    prefer: Annotated[
        str | None,
        Header(description="wait=N: answer once the job is done, or after N s (at most 60)."),
    ] = None,
) -> Response:
    """The job's status, progress, timestamps, result URL or error."""
    doc = await _doc(jobs, id)
    match = _PREFER_WAIT.search(prefer or "")
    if match is None:
        return _json(doc)
    wait_s = min(float(match.group(1)), MAX_WAIT_S)
    doc = await jobs.wait(id, wait_s)
    return _json(doc, headers={"Preference-Applied": f"wait={match.group(1)}"})


@router.delete(
    "/{id}",
    operation_id="cancel_job",
    summary="Cancel a job",
    response_model=None,
    responses={
        200: {"model": Job, "description": "The job, cancelled (or already finished)."},
        404: documented_problem("No such job."),
        422: documented_problem("Invalid parameters."),
        503: documented_problem("The job store (Redis) is not answering (Retry-After)."),
    },
)
async def cancel_job(jobs: JobsDep, id: JobId) -> Response:
    """Cancel a queued or running job (its running work stops within a second)."""
    await _doc(jobs, id)
    return _json(await jobs.cancel(id))


@router.api_route("/{id}", methods=["POST", "PUT", "PATCH", "OPTIONS"], include_in_schema=False)
async def job_other_methods(id: JobId) -> Response:
    """405 naming both methods of the resource (Starlette's own 405 names only the first
    route's)."""
    raise ProblemException(
        405, "Method Not Allowed", "Method Not Allowed", headers={"Allow": "GET, DELETE"}
    )


@router.get(
    "/{id}/events",
    operation_id="job_events",
    summary="Job progress as server-sent events",
    response_model=None,
    responses={
        200: {
            "description": "text/event-stream: an event per change (event: queued, running, "
            "succeeded, failed, cancelled; data: the job document), until the job ends.",
            "content": {"text/event-stream": {"schema": {"type": "string"}}},
        },
        404: documented_problem("No such job."),
        422: documented_problem("Invalid parameters."),
        503: documented_problem("The job store (Redis) is not answering (Retry-After)."),
    },
)
async def job_events(jobs: JobsDep, id: JobId) -> Response:
    """Stream the job document on each change of status or progress."""
    first = await _doc(jobs, id)

    async def events() -> AsyncIterator[bytes]:
        doc: dict[str, Any] | None = first
        last: dict[str, Any] | None = None
        while doc is not None:
            if doc != last:
                yield (
                    b"event: " + doc["status"].encode() + b"\ndata: " + orjson.dumps(doc) + b"\n\n"
                )
                last = doc
            else:
                yield b": keep-alive\n\n"
            if doc["status"] in TERMINAL_STATUSES:
                return
            try:
                doc = await jobs.wait(id, SSE_HEARTBEAT_S, since=last)
            except JobStoreUnavailable:
                yield b'event: error\ndata: {"detail":"the job store is not answering"}\n\n'
                return
            except JobGone:
                yield b'event: gone\ndata: {"detail":"the job is no longer held"}\n\n'
                return

    return StreamingResponse(
        events(),
        media_type="text/event-stream",
        headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"},
    )


@router.get(
    "/{id}/result",
    operation_id="get_job_result",
    summary="A finished job's result",
    response_model=None,
    responses={
        200: {
            "description": "The result: a Prediction, an Identification, or a SweepResult (also "
            "as CSV with Accept: text/csv: one line per case and report time).",
            "content": {
                "application/json": {"schema": {"$ref": "#/components/schemas/SweepResult"}},
                CSV_MEDIA_TYPE: {"schema": {"type": "string"}},
            },
        },
        404: documented_problem("No such job, or its result is no longer held."),
        422: documented_problem("Invalid parameters."),
        503: documented_problem("The job store (Redis) is not answering (Retry-After)."),
        409: documented_problem("The job has not succeeded (yet): see its status."),
    },
)
async def get_job_result(request: Request, jobs: JobsDep, id: JobId) -> Response:
    """The result of a succeeded job."""
    await _doc(jobs, id)
    found = await jobs.result(id)
    if found is None:
        doc = await _doc(jobs, id)
        raise ProblemException(409, "Conflict", f"the job is {doc['status']}, not succeeded")
    kind, document = found
    if kind == "sweep" and wants_csv(request.headers.get("accept")):
        text = await jobs.predictions.pool.run_in_thread(sweep_csv, document)
        return Response(
            text,
            media_type=f"{CSV_MEDIA_TYPE}; header=present",
            headers={"Content-Disposition": f'inline; filename="sweep-{id[:12]}.csv"'},
        )
    return Response(document, media_type="application/json")


def install_openapi(app: FastAPI) -> None:
    """Add the jobs contract's schemas (JobRequest, SweepRequest, SweepResult...) to OpenAPI,
    with ``JobRequest.request`` as what it is: one of the three requests, by kind."""
    extend_openapi(app, [JobRequest, SweepRequest, SweepResult])
    previous: Callable[[], dict[str, Any]] = app.openapi

    def document() -> dict[str, Any]:
        doc = previous()
        schemas = doc["components"]["schemas"]
        kinds = ["PredictionRequest", "IdentificationRequest", "SweepRequest"]
        schemas["JobRequest"]["properties"]["request"] = {
            "description": (
                "A PredictionRequest, an IdentificationRequest or a SweepRequest, by kind."
            ),
            "anyOf": [
                {"$ref": f"#/components/schemas/{name}"} for name in kinds if name in schemas
            ],
        }
        return doc

    app.openapi = document  # type: ignore[method-assign]
