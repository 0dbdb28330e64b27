"""``/metrics``: Prometheus text exposition (summed over workers in multiprocess mode)."""

from __future__ import annotations

from fastapi import APIRouter, Depends
from starlette.responses import Response

from app.http.security import require_api_key
from app.metrics import CONTENT_TYPE_LATEST, exposition

__all__ = ["router"]

router = APIRouter(tags=["metrics"], dependencies=[Depends(require_api_key("metrics"))])


@router.get("/metrics", include_in_schema=False)
async def metrics() -> Response:
    """Prometheus metrics of this replica."""
    return Response(exposition(), media_type=CONTENT_TYPE_LATEST)
