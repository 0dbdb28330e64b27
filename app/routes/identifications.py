"""``/v1/identifications`` and ``/v1/test-plans``: drift coefficients from bench readings, and
what a test will determine before it is run."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Depends, FastAPI, Header, Path
from starlette.requests import Request
from starlette.responses import Response

from api_schemas.identification import (
    Identification,
    IdentificationRequest,
    TestPlan,
    TestPlanRequest,
)
from app.cache.tiered import Layer
from app.deps import IdentificationDep, ServiceDep
from app.histories import resolve_history_ids
from app.http.body import check_body_headers, read_limited_body
from app.http.caching import etag, etag_matches, result_headers
from app.http.errors import ProblemException
from app.http.openapi import documented_problem, extend_openapi
from app.http.security import require_api_key

__all__ = ["router", "plans", "install_openapi"]

_PREFIX = "/v1/identifications"
router = APIRouter(
    prefix=_PREFIX, tags=["identification"], dependencies=[Depends(require_api_key("v1"))]
)
plans = APIRouter(
    prefix="/v1/test-plans", tags=["identification"], dependencies=[Depends(require_api_key("v1"))]
)


_ERRORS: dict[int | str, dict[str, Any]] = {
    401: documented_problem("An API key is required and was missing or wrong."),
    413: documented_problem("The body is larger than the configured limit."),
    415: documented_problem("The body is not plain JSON in UTF-8."),
    422: documented_problem(
        "The request is invalid (no readings, a sigma <= 0, a term given twice, more unknowns "
        "than readings, mismatched lengths...) or needs more work than allowed; errors name "
        "each field."
    ),
    503: documented_problem(
        "The computation overran the time limit, the service is overloaded, or a worker failed."
    ),
}


def _with_errors(ok: dict[str, Any]) -> dict[int | str, dict[str, Any]]:
    return {200: ok, **_ERRORS}


_HEADERS = {
    "ETag": {"description": "The identification id, quoted.", "schema": {"type": "string"}},
    "X-Cache": {"schema": {"type": "string", "enum": ["hit", "miss"]}},
    "Content-Location": {"schema": {"type": "string"}},
}


def _body(name: str, description: str) -> dict[str, Any]:
    return {
        "required": True,
        "description": description,
        "content": {"application/json": {"schema": {"$ref": f"#/components/schemas/{name}"}}},
    }


async def _read(request: Request, service: ServiceDep) -> Any:
    check_body_headers(request, "application/json")
    body = await read_limited_body(
        request, service.max_body_bytes, service.spool, service.inline_bytes
    )
    return await resolve_history_ids(service.cache, service.pool, body)


def _result(key: str, document: bytes, layer: Layer | None, stored: bool | None) -> Response:
    headers = result_headers(key, f"{_PREFIX}/{key}", layer, stored)
    return Response(document, media_type="application/json", headers=headers)


@router.post(
    "",
    operation_id="identify_drift",
    summary="Estimate drift coefficients from bench readings",
    response_model=None,
    responses=_with_errors(
        {"model": Identification, "headers": _HEADERS, "description": "The fit."}
    ),
    openapi_extra={
        "requestBody": _body(
            "IdentificationRequest", "The terms to estimate and the experiments with readings."
        )
    },
)
async def identify_drift(
    request: Request, service: ServiceDep, identifications: IdentificationDep
) -> Response:
    """Weighted least squares of the chosen drift coefficients through the exact model, with
    their covariance, residuals and observability (cached by the request's hash, its id)."""
    body = await _read(request, service)
    result = await identifications.identify(body)
    return _result(result.key, result.document, result.layer, result.stored)


@router.get(
    "/{id}",
    operation_id="get_identification",
    summary="Fetch a cached identification",
    response_model=None,
    responses={
        200: {"model": Identification, "headers": _HEADERS, "description": "The fit."},
        304: {"description": "Not modified: If-None-Match names this identification."},
        401: _ERRORS[401],
        404: documented_problem("No identification with this id is cached."),
        422: documented_problem("Invalid parameters."),
    },
)
async def get_identification(
    identifications: IdentificationDep,
    id: Annotated[str, Path(description="Identification id (SHA-256 hex) from identify_drift.")],
    if_none_match: Annotated[str | None, Header()] = None,
) -> Response:
    """An identification computed earlier, by its id (404 once evicted, or for other ids)."""
    hit = await identifications.lookup(id)
    if hit is None:
        raise ProblemException(404, "Not Found", "no cached identification with this id")
    if if_none_match is not None and etag_matches(if_none_match, id):
        return Response(status_code=304, headers={"ETag": etag(id)})
    return _result(id, hit.value, hit.layer, None)


@plans.post(
    "",
    operation_id="plan_test",
    summary="Predict what a test will determine",
    response_model=None,
    responses=_with_errors({"model": TestPlan, "description": "The plan."}),
    openapi_extra={
        "requestBody": _body(
            "TestPlanRequest", "The terms to estimate, and ready-made positions or experiments."
        )
    },
)
async def plan_test(
    request: Request, service: ServiceDep, identifications: IdentificationDep
) -> Response:
    """Predicted standard errors, rank and unidentifiable combinations of a test design."""
    body = await _read(request, service)
    return Response(await identifications.plan(body), media_type="application/json")


def install_openapi(app: FastAPI) -> None:
    """Add the request schemas of these raw-body routes to the app's OpenAPI document."""
    extend_openapi(app, [IdentificationRequest, TestPlanRequest])
