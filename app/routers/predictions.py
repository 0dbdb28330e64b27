"""``/v1/predictions``: compute a drift prediction, fetch a cached one by id."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, Header, Path
from starlette.requests import Request
from starlette.responses import Response

from api_schemas import PROBLEM_MEDIA_TYPE, SEED_SCENARIO_REQUEST, Prediction
from app.body import read_limited_body
from app.cache import Layer
from app.deps import ServiceDep
from app.errors import ProblemException
from app.security import require_api_key

__all__ = ["router"]

router = APIRouter(
    prefix="/v1/predictions",
    tags=["predictions"],
    dependencies=[Depends(require_api_key("v1"))],
)

_PROBLEM_REF = {"$ref": "#/components/schemas/Problem"}


def _problem(description: str) -> dict[str, Any]:
    return {"description": description, "content": {PROBLEM_MEDIA_TYPE: {"schema": _PROBLEM_REF}}}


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


def _is_json(content_type: str | None) -> bool:
    if content_type is None:
        return True
    media = content_type.split(";", 1)[0].strip().lower()
    return media == "application/json" or (
        media.startswith("application/") and media.endswith("+json")
    )


def _etag(key: str) -> str:
    return f'"{key}"'


def _matches(if_none_match: str, key: str) -> bool:
    for tag in if_none_match.split(","):
        tag = tag.strip()
        if tag == "*":
            return True
        tag = tag.removeprefix("W/").strip('"')
        if tag == key:
            return True
    return False


def _prediction_response(
    key: str, document: bytes, layer: Layer | None, stored: bool | None = None
) -> Response:
    headers = {
        "ETag": _etag(key),
        "X-Cache": "miss" if layer is None else "hit",
        "Content-Location": f"{router.prefix}/{key}",
    }
    if layer is not None:
        headers["X-Cache-Layer"] = layer
    elif stored is not None:
        headers["X-Cache-Stored"] = "yes" if stored else "no"
    return Response(document, media_type="application/json", headers=headers)


@router.post(
    "",
    operation_id="predict_drift",
    summary="Predict the platform drift",
    response_model=None,
    responses={
        200: {"model": Prediction, "description": "The prediction.", "headers": _RESULT_HEADERS},
        413: _problem("The body is larger than the configured limit."),
        415: _problem("The body is not JSON."),
        401: _problem("An API key is required and was missing or wrong."),
        422: _problem("The request is invalid; errors name each field and the reason."),
        503: _problem(
            "The computation overran the compute time limit and was stopped "
            "(compute-timeout), or a worker process failed (retry)."
        ),
    },
    openapi_extra={"requestBody": _REQUEST_BODY},
)
async def predict_drift(request: Request, service: ServiceDep) -> Response:
    """Predict the platform drift over the output grid (cached by the request's hash, its id)."""
    if not _is_json(request.headers.get("content-type")):
        raise ProblemException(
            415,
            "Unsupported Media Type",
            "send the request as application/json",
            problem="unsupported-media-type",
        )
    body = await read_limited_body(
        request, service.max_body_bytes, service.spool, service.inline_bytes
    )
    result = await service.predict(body)
    stored: bool | None = None
    if result.layer is None:
        # What TieredCache.put answered, once the service passes it on; until then, the bound.
        reported = getattr(result, "stored", None)
        stored = (
            reported
            if isinstance(reported, bool)
            else service.cache.would_store(len(result.document))
        )
    return _prediction_response(result.key, result.document, result.layer, stored)


@router.get(
    "/{id}",
    operation_id="get_prediction",
    summary="Fetch a cached prediction",
    response_model=None,
    responses={
        200: {"model": Prediction, "description": "The prediction.", "headers": _RESULT_HEADERS},
        304: {"description": "Not modified: If-None-Match names this prediction."},
        401: _problem("An API key is required and was missing or wrong."),
        404: _problem("No prediction with this id is cached."),
        422: _problem("Invalid parameters."),
    },
)
async def get_prediction(
    service: ServiceDep,
    id: Annotated[str, Path(description="Prediction id (SHA-256 hex) from predict_drift.")],
    if_none_match: Annotated[
        str | None, Header(description="ETag(s) the client holds; a match answers 304.")
    ] = None,
) -> Response:
    """Fetch a prediction computed earlier, by its id (it may have been evicted: then 404)."""
    hit = await service.lookup(id)
    if hit is None:
        raise ProblemException(404, "Not Found", "no cached prediction with this id")
    if if_none_match is not None and _matches(if_none_match, id):
        return Response(status_code=304, headers={"ETag": _etag(id)})
    return _prediction_response(id, hit.value, hit.layer)
