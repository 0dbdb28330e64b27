"""The application factory and the ASGI app that ``uvicorn app.main:app`` serves."""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI

from api_schemas import DOCUMENT_VERSION
from app.cache import LruByteCache
from app.errors import install_error_handlers
from app.openapi import API_DESCRIPTION, build_openapi
from app.routers import health, predictions
from app.service import PredictionService
from app.settings import Settings
from app.spool import Spool
from app.workers import WorkPool

__all__ = ["create_app", "app"]


def create_app(settings: Settings | None = None) -> FastAPI:
    """A gyrodrift app; its worker pool and cache are built by the lifespan (start-up)."""
    settings = settings if settings is not None else Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        pool = WorkPool(settings.compute_processes)
        spool = Spool()
        pool.start()
        try:
            await pool.warm_up()
            cache = LruByteCache(settings.cache_bytes)
            app.state.service = PredictionService(settings, cache, pool, spool)
            yield
        finally:
            pool.close()
            spool.close()

    app = FastAPI(
        title="gyrodrift",
        version=DOCUMENT_VERSION.removeprefix("v"),
        summary="Drift of a three-axis gyrostabilized platform on the Earth, over HTTP.",
        description=API_DESCRIPTION,
        lifespan=lifespan,
        separate_input_output_schemas=False,
    )
    app.state.settings = settings
    install_error_handlers(app)
    app.include_router(health.router)
    app.include_router(predictions.router)
    app.openapi = lambda: build_openapi(app)  # type: ignore[method-assign]
    return app


app = create_app()
