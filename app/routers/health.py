"""Liveness and readiness probes."""

from __future__ import annotations

from fastapi import APIRouter
from starlette.responses import Response

from api_schemas import Health
from app.deps import ServiceDep

__all__ = ["router"]

router = APIRouter(tags=["health"])

_OK = b'{"status":"ok"}'
_UNAVAILABLE = b'{"status":"unavailable"}'


@router.get(
    "/healthz",
    operation_id="healthz",
    summary="Liveness probe",
    response_model=None,
    responses={200: {"model": Health, "description": "The process is alive."}},
)
async def healthz() -> Response:
    """Liveness: the server answers (no dependency is checked)."""
    return Response(_OK, media_type="application/json")


@router.get(
    "/readyz",
    operation_id="readyz",
    summary="Readiness probe",
    response_model=None,
    responses={
        200: {"model": Health, "description": "Ready to serve predictions."},
        503: {"model": Health, "description": "Not ready (worker pool down)."},
    },
)
async def readyz(service: ServiceDep) -> Response:
    """Readiness: the worker pool is up and the service can take predictions."""
    if service.pool.healthy:
        return Response(_OK, media_type="application/json")
    return Response(_UNAVAILABLE, status_code=503, media_type="application/json")
