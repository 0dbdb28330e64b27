"""In-process API fixtures: the app under its lifespan, driven by httpx over ASGI."""

from __future__ import annotations

import copy
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager
from typing import Any

import httpx
import pytest
from fastapi import FastAPI

from app.main import create_app
from app.settings import Settings
from tests.vectors import load_vectors

__all__ = ["load_vectors", "make_api", "serving"]


@pytest.fixture(scope="session")
def anyio_backend() -> str:
    return "asyncio"


@pytest.fixture(scope="session")
def vectors() -> dict[str, Any]:
    return load_vectors()


@pytest.fixture
def seed_request(vectors: dict[str, Any]) -> dict[str, Any]:
    """The MODEL.md section 5 request over 1e3 s (method numerical), a fresh copy per test."""
    return copy.deepcopy(vectors["horizon_1000s"]["request"])


@asynccontextmanager
async def serving(app: FastAPI) -> AsyncIterator[httpx.AsyncClient]:
    async with app.router.lifespan_context(app):
        transport = httpx.ASGITransport(app=app)
        async with httpx.AsyncClient(transport=transport, base_url="http://test") as client:
            yield client


@pytest.fixture(scope="session")
async def api(anyio_backend: str) -> AsyncIterator[httpx.AsyncClient]:
    """The app with default settings and one worker process, shared by the session."""
    app = create_app(Settings(compute_processes=1))
    async with serving(app) as client:
        client.app = app  # type: ignore[attr-defined]
        yield client


@asynccontextmanager
async def make_api(**settings: Any) -> AsyncIterator[httpx.AsyncClient]:
    """A new app with these settings (computing in threads unless ``compute_processes`` says
    otherwise), served for the ``async with`` block: its cache and job store start empty, so a
    test needs no unusual input to keep clear of other tests' entries. ``client.app`` is the app.
    """
    app = create_app(Settings(**({"compute_processes": 0} | settings)))
    async with serving(app) as client:
        client.app = app  # type: ignore[attr-defined]
        yield client


@pytest.fixture
async def own_api(anyio_backend: str) -> AsyncIterator[httpx.AsyncClient]:
    """An app of the test's own with default settings (computing in threads): nothing is
    cached before the test."""
    async with make_api() as client:
        yield client


SMALL_LIMITS = Settings(
    compute_processes=0,
    max_body_bytes=64 * 1024,
    max_samples=50,
    max_output_points=200,
    max_polynomial_order=3,
    max_terms=8,
    max_horizon_s=2.0e4,
    cache_bytes=100_000,
)


@pytest.fixture(scope="session")
async def small_api(anyio_backend: str) -> AsyncIterator[httpx.AsyncClient]:
    """The app with small limits (computing in threads), shared by the session."""
    app = create_app(SMALL_LIMITS)
    async with serving(app) as client:
        client.app = app  # type: ignore[attr-defined]
        yield client
