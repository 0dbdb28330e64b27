"""Dependencies of the routes, as ``Annotated`` aliases."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends
from starlette.requests import Request

from app.predictions import PredictionService

__all__ = ["ServiceDep"]


async def get_service(request: Request) -> PredictionService:
    # async: a plain function dependency would cost a thread hop on every request.
    service: PredictionService = request.app.state.service
    return service


ServiceDep = Annotated[PredictionService, Depends(get_service)]
