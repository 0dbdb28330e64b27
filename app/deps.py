"""Dependencies of the routes, as ``Annotated`` aliases."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends
from starlette.requests import Request

from app.identifications import IdentificationService
from app.jobs.service import JobService
from app.predictions import PredictionService

__all__ = ["ServiceDep", "IdentificationDep", "JobsDep"]


async def get_service(request: Request) -> PredictionService:
    # async: a plain function dependency would cost a thread hop on every request.
    service: PredictionService = request.app.state.service
    return service


ServiceDep = Annotated[PredictionService, Depends(get_service)]


async def get_identifications(request: Request) -> IdentificationService:
    identifications: IdentificationService = request.app.state.identifications
    return identifications


IdentificationDep = Annotated[IdentificationService, Depends(get_identifications)]


async def get_jobs(request: Request) -> JobService:
    jobs: JobService = request.app.state.jobs
    return jobs


JobsDep = Annotated[JobService, Depends(get_jobs)]
