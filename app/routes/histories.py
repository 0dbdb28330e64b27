"""``/v1/histories``: upload an acceleration history as CSV, for predictions to name by id."""

from __future__ import annotations

from typing import Annotated, Any

import orjson
from fastapi import APIRouter, Depends, Query
from fastapi import Path as PathParam
from starlette.requests import Request
from starlette.responses import Response

from api_schemas.histories import StoredHistory, parse_history_csv
from api_schemas.units import AccelerationUnit
from app.deps import ServiceDep
from app.histories import decode_history, encode_history, history_key, stored_history
from app.http.body import body_bytes, check_body_headers, read_limited_body
from app.http.errors import ProblemException
from app.http.openapi import documented_problem
from app.http.security import require_api_key

__all__ = ["router"]

router = APIRouter(
    prefix="/v1/histories",
    tags=["histories"],
    dependencies=[Depends(require_api_key("v1"))],
)

_EXAMPLE_CSV = "t_s,a_n_g,a_e_g,a_d_g\n0,0,0,-1\n10,0.001,0,-1\n20,0,0.001,-1\n"

_REQUEST_BODY = {
    "required": True,
    "description": (
        "CSV: a header t_s,a_n,a_e,a_d (any order; a_n_g... or a_n_m_s2... give the unit), then "
        "one sample per line. Blank lines and lines starting with # are skipped."
    ),
    "content": {"text/csv": {"schema": {"type": "string"}, "example": _EXAMPLE_CSV}},
}


@router.post(
    "",
    operation_id="upload_history",
    summary="Upload an acceleration history (CSV)",
    status_code=201,
    response_model=StoredHistory,
    responses={
        401: documented_problem("An API key is required and was missing or wrong."),
        413: documented_problem("The body is larger than the limit, or too large to keep."),
        415: documented_problem("The body is not text/csv."),
        422: documented_problem(
            "Bad CSV (a cell not a number, times not strictly increasing, a component beyond "
            "+-1e4 m/s^2): the error names the line and the column."
        ),
    },
    openapi_extra={"requestBody": _REQUEST_BODY},
)
async def upload_history(
    request: Request,
    service: ServiceDep,
    unit: Annotated[
        AccelerationUnit | None,
        Query(description="Unit of a_n, a_e, a_d when the header names do not say (m/s^2)."),
    ] = None,
) -> Response:
    """Keep a history in the cache (as predictions are kept) and answer its id."""
    check_body_headers(request, "text/csv")
    body = await read_limited_body(
        request, service.max_body_bytes, service.spool, service.inline_bytes
    )
    data = await body_bytes(body, service.pool)
    parsed = await service.pool.run_in_thread(
        parse_history_csv, data, unit, service.limits.max_samples
    )
    history_id, stored = await service.pool.run_in_thread(encode_history, parsed)
    if not await service.cache.put(history_key(history_id), stored):
        raise ProblemException(
            413,
            "Request body too large",
            f"the history takes {len(stored)} bytes, more than the cache keeps in one entry",
            problem="body-too-large",
        )
    summary = parsed.summary(history_id)
    return Response(
        orjson.dumps(summary),
        status_code=201,
        media_type="application/json",
        headers={"Location": f"{router.prefix}/{history_id}"},
    )


@router.get(
    "/{id}",
    operation_id="get_history",
    summary="Describe an uploaded history",
    response_model=StoredHistory,
    responses={
        401: documented_problem("An API key is required and was missing or wrong."),
        404: documented_problem("No history with this id is held (or it was evicted)."),
        422: documented_problem("Invalid parameters."),
    },
)
async def get_history(
    service: ServiceDep,
    id: Annotated[str, PathParam(description="History id from upload_history.")],
) -> dict[str, Any]:
    """Whether a history is still held, and what it holds."""
    value = await stored_history(service.cache, id)
    if value is None:
        raise ProblemException(404, "Not Found", "no history with this id is held")
    parsed = await service.pool.run_in_thread(decode_history, value)
    return parsed.summary(id)
