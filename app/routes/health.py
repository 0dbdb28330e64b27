"""Liveness and readiness probes."""

from __future__ import annotations

from fastapi import APIRouter, Depends
from starlette.responses import Response

from api_schemas import Health
from app.deps import ServiceDep
from app.http.security import require_api_key

__all__ = ["router"]

router = APIRouter(tags=["health"], dependencies=[Depends(require_api_key("health"))])

_OK = b'{"status":"ok"}'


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
        200: {
            "model": Health,
            "description": "Ready: ok, or degraded (Redis failing; served from memory and by "
            "computing).",
        },
        503: {"model": Health, "description": "Not ready (worker pool down)."},
    },
)
async def readyz(service: ServiceDep) -> Response:
    """Readiness: the worker pool is up (and, when configured, whether Redis answers)."""
    checks: dict[str, str] = {"workers": "ok" if service.pool.healthy else "failing"}
    shared = service.cache.shared
    if shared is not None:
        checks["redis"] = "ok" if await shared.ping() else "failing"
    if checks["workers"] != "ok":
        status, code = "unavailable", 503
    elif "failing" in checks.values():
        status, code = "degraded", 200
    else:
        status, code = "ok", 200
    body = Health.model_validate({"status": status, "checks": checks})
    return Response(
        body.model_dump_json().encode(), status_code=code, media_type="application/json"
    )
