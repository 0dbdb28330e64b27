"""The application factory and the ASGI app that ``uvicorn app.main:app`` serves."""

from __future__ import annotations

import os
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from starlette.middleware.cors import CORSMiddleware

from api_schemas import DOCUMENT_VERSION
from app.cache.redis import RedisByteCache
from app.cache.tiered import LruByteCache, TieredCache
from app.compute.pool import AdmissionPolicy, WorkPool
from app.http.errors import install_error_handlers
from app.http.middleware import REQUEST_ID_HEADER, RequestFraming, RequestObservation
from app.http.openapi import API_DESCRIPTION, build_openapi
from app.http.security import ApiKeys
from app.identifications import IdentificationService
from app.jobs.service import JobService
from app.logs import configure_logging
from app.metrics import mark_process_dead
from app.predictions import PredictionService
from app.routes import health, histories, identifications, metrics, pages, plots, predictions
from app.routes import jobs as job_routes
from app.settings import Settings

__all__ = ["create_app", "app"]

_EXPOSED_HEADERS = [
    "ETag",
    "X-Cache",
    "X-Cache-Layer",
    "X-Cache-Stored",
    "Content-Location",
    REQUEST_ID_HEADER,
]


def _cache(settings: Settings) -> TieredCache:
    shared = None
    if settings.redis_url:
        shared = RedisByteCache(
            settings.redis_url,
            ttl_s=settings.redis_ttl_s,
            max_value_bytes=settings.redis_max_value_bytes,
            timeout_s=settings.redis_timeout_s,
            retry_s=settings.redis_retry_s,
            prefix=settings.redis_key_prefix,
        )
    return TieredCache(LruByteCache(settings.cache_bytes, settings.cache_max_entry_bytes), shared)


def _admission_policy(settings: Settings) -> AdmissionPolicy:
    return AdmissionPolicy(
        fast_lane_s=settings.fast_lane_s,
        fast_lane_workers=settings.fast_lane_workers,
        max_queued_jobs=settings.max_queued_jobs,
        max_queued_work_s=settings.max_queued_work_s,
    )


def create_app(settings: Settings | None = None) -> FastAPI:
    """A gyrodrift app; its worker pool and cache are built by the lifespan (start-up)."""
    settings = settings if settings is not None else Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        configure_logging(settings)
        pool = WorkPool(settings.compute_processes, _admission_policy(settings))
        pool.start()
        cache: TieredCache | None = None
        jobs: JobService | None = None
        try:
            await pool.warm_up()
            cache = _cache(settings)
            app.state.service = PredictionService(settings, cache, pool)
            app.state.identifications = IdentificationService(app.state.service)
            jobs = JobService(settings, app.state.service)
            app.state.jobs = jobs
            await jobs.start()
            yield
        finally:
            if jobs is not None:
                await jobs.close()
            pool.close()
            if cache is not None:
                await cache.close()
            mark_process_dead(os.getpid())

    app = FastAPI(
        title="gyrodrift",
        version=DOCUMENT_VERSION.removeprefix("v"),
        summary="Drift of a three-axis gyrostabilized platform on the Earth, over HTTP.",
        description=API_DESCRIPTION,
        lifespan=lifespan,
        separate_input_output_schemas=False,
        docs_url=None,  # served by app.routes.pages without a CDN
        redoc_url=None,
    )
    app.state.settings = settings
    app.state.api_keys = ApiKeys(
        settings.api_keys,
        protect_health=settings.protect_health,
        protect_metrics=settings.protect_metrics,
    )
    install_error_handlers(app)
    app.include_router(health.router)
    app.include_router(metrics.router)
    app.include_router(predictions.router)
    app.include_router(histories.router)
    app.include_router(plots.router)
    app.include_router(identifications.router)
    app.include_router(identifications.plans)
    app.include_router(job_routes.router)
    app.include_router(pages.router)  # the bench page, /docs and /redoc from vendored assets
    pages.mount_static(app)
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["GET", "POST", "DELETE"],  # DELETE: cancel a job
            allow_headers=[
                "Content-Type",
                "If-None-Match",
                "X-API-Key",
                "Authorization",
                REQUEST_ID_HEADER,
            ],
            expose_headers=_EXPOSED_HEADERS,
            max_age=600,
        )
    app.add_middleware(
        RequestFraming,
        body_timeout_s=settings.body_timeout_s,
        min_rate_bytes_s=settings.body_min_rate_bytes_s,
    )
    app.add_middleware(RequestObservation)  # outermost: sees every request, preflights too
    app.openapi = lambda: build_openapi(app)  # type: ignore[method-assign]
    identifications.install_openapi(app)
    job_routes.install_openapi(app)
    return app


app = create_app()
