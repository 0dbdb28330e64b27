"""``/v1/predictions``: compute a drift prediction, fetch a cached one by id."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Depends, Header, Path, Query
from starlette.requests import Request
from starlette.responses import Response

from api_schemas import SEED_SCENARIO_REQUEST, Prediction
from app.cache.tiered import Layer
from app.deps import ServiceDep
from app.histories import resolve_history_ids
from app.http.body import check_body_headers, read_limited_body
from app.http.caching import etag, etag_matches, result_headers
from app.http.errors import ProblemException
from app.http.openapi import documented_problem
from app.http.security import require_api_key
from app.predictions import PredictionService
from app.render.csv_format import (
    CSV_MEDIA_TYPE,
    AngleUnit,
    DisplayUnits,
    RateUnit,
    prediction_csv,
    wants_csv,
)

__all__ = ["router"]

router = APIRouter(
    prefix="/v1/predictions",
    tags=["predictions"],
    dependencies=[Depends(require_api_key("v1"))],
)

_RESULT_HEADERS = {
    "ETag": {"description": "The prediction id, quoted.", "schema": {"type": "string"}},
    "X-Cache": {
        "description": "hit: served from the cache; miss: computed for this request.",
        "schema": {"type": "string", "enum": ["hit", "miss"]},
    },
    "X-Cache-Layer": {
        "description": "On a hit, the layer that had it: memory (this replica) or redis (shared).",
        "schema": {"type": "string", "enum": ["memory", "redis"]},
    },
    "X-Cache-Stored": {
        "description": (
            "On a miss, whether the result was kept in a cache layer (yes) or not (no: larger "
            "than the largest entry a layer keeps, so fetching it by id will 404)."
        ),
        "schema": {"type": "string", "enum": ["yes", "no"]},
    },
}

_REQUEST_BODY = {
    "required": True,
    "description": "The prediction problem (JSON, at most the configured body size).",
    "content": {
        "application/json": {
            "schema": {"$ref": "#/components/schemas/PredictionRequest"},
            "examples": {
                "seed_scenario": {
                    "summary": "MODEL.md section 5: 47.23 deg N, yaw/pitch/roll 30/10/-5 deg",
                    "value": SEED_SCENARIO_REQUEST,
                }
            },
        }
    },
}


AngleUnitQuery = Annotated[
    AngleUnit,
    Query(description="CSV (Accept: text/csv) and plots: angles in rad, deg, arcmin or arcsec."),
]
RateUnitQuery = Annotated[
    RateUnit, Query(description="CSV (Accept: text/csv) and plots: rates in rad/s or deg/h.")
]
CSV_ON_LOOP_BYTES = 600_000
"""Prediction documents (JSON) smaller than this many bytes are written as CSV on the event loop;
larger ones in a thread. A document takes some 250-300 bytes per output time, so this is about
2,000 rows (2,001 rows, 506 kB, took about 3 ms to write on a 2-core machine)."""


async def _prediction_response(
    service: PredictionService,
    key: str,
    document: bytes,
    layer: Layer | None,
    stored: bool | None = None,
    *,
    csv: DisplayUnits | None = None,
) -> Response:
    """The document as JSON, or as CSV in the display units ``csv`` (same ETag: ``Vary``)."""
    headers = result_headers(key, f"{router.prefix}/{key}", layer, stored, vary="Accept")
    if csv is None:
        return Response(document, media_type="application/json", headers=headers)
    if len(document) < CSV_ON_LOOP_BYTES:
        text = prediction_csv(document, csv)
    else:
        text = await service.pool.run_in_thread(prediction_csv, document, csv)
    headers["Content-Disposition"] = f'inline; filename="prediction-{key[:12]}.csv"'
    return Response(text, media_type=f"{CSV_MEDIA_TYPE}; header=present", headers=headers)


_CSV_CONTENT = {
    CSV_MEDIA_TYPE: {
        "schema": {"type": "string"},
        "example": "t_s,nu_rad_s,omega_platform_x_rad_s,...\n0.0,1.2e-6,...\n",
    }
}
_RESULT_DESCRIPTION = (
    "The prediction: JSON (SI), or with Accept: text/csv one row per output time, columns "
    "named with their units (t_s, nu_rad_s or nu_deg_h, ..., drift_angle_x_arcsec...)."
)


@router.post(
    "",
    operation_id="predict_drift",
    summary="Predict the platform drift",
    response_model=None,
    responses={
        200: {
            "model": Prediction,
            "description": _RESULT_DESCRIPTION,
            "headers": _RESULT_HEADERS,
            "content": _CSV_CONTENT,
        },
        413: documented_problem("The body is larger than the configured limit."),
        415: documented_problem(
            "The body is not plain JSON: another media type, a charset other than UTF-8, or a "
            "Content-Encoding (gzip...)."
        ),
        401: documented_problem("An API key is required and was missing or wrong."),
        422: documented_problem("The request is invalid; errors name each field and the reason."),
        503: documented_problem(
            "The computation overran the compute time limit and was stopped (compute-timeout), "
            "the admission queues are full (overloaded, with Retry-After), or a worker process "
            "failed (worker-failed, with Retry-After: retry)."
        ),
    },
    openapi_extra={"requestBody": _REQUEST_BODY},
)
async def predict_drift(
    request: Request,
    service: ServiceDep,
    angle_unit: AngleUnitQuery = "rad",
    rate_unit: RateUnitQuery = "rad/s",
) -> Response:
    """Predict the platform drift over the output grid (cached by the request's hash, its id)."""
    check_body_headers(request, "application/json")
    body = await read_limited_body(
        request, service.max_body_bytes, service.spool, service.inline_bytes
    )
    body = await resolve_history_ids(service.cache, service.pool, body)
    result = await service.predict(body)
    csv = DisplayUnits(angle_unit, rate_unit) if wants_csv(request.headers.get("accept")) else None
    return await _prediction_response(
        service, result.key, result.document, result.layer, result.stored, csv=csv
    )


@router.get(
    "/{id}",
    operation_id="get_prediction",
    summary="Fetch a cached prediction",
    response_model=None,
    responses={
        200: {
            "model": Prediction,
            "description": _RESULT_DESCRIPTION,
            "headers": _RESULT_HEADERS,
            "content": _CSV_CONTENT,
        },
        304: {"description": "Not modified: If-None-Match names this prediction."},
        401: documented_problem("An API key is required and was missing or wrong."),
        404: documented_problem("No prediction with this id is cached."),
        422: documented_problem("Invalid parameters."),
    },
)
async def get_prediction(
    request: Request,
    service: ServiceDep,
    id: Annotated[str, Path(description="Prediction id (SHA-256 hex) from predict_drift.")],
    if_none_match: Annotated[
        str | None, Header(description="ETag(s) the client holds; a match answers 304.")
    ] = None,
    angle_unit: AngleUnitQuery = "rad",
    rate_unit: RateUnitQuery = "rad/s",
) -> Response:
    """Fetch a prediction computed earlier, by its id (it may have been evicted: then 404)."""
    hit = await service.lookup(id)
    if hit is None:
        raise ProblemException(404, "Not Found", "no cached prediction with this id")
    if if_none_match is not None and etag_matches(if_none_match, id):
        return Response(status_code=304, headers={"ETag": etag(id), "Vary": "Accept"})
    csv = DisplayUnits(angle_unit, rate_unit) if wants_csv(request.headers.get("accept")) else None
    return await _prediction_response(service, id, hit.value, hit.layer, csv=csv)
