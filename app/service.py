"""Predictions with caching: validate in the pool, look up by key, compute once per key."""

from __future__ import annotations

from dataclasses import dataclass

from api_schemas import CoreRequest
from app import compute
from app.cache import ByteCache, SingleFlight
from app.settings import Settings
from app.workers import WorkPool

__all__ = ["PredictionService", "PredictionResult"]


@dataclass(frozen=True)
class PredictionResult:
    key: str
    document: bytes
    cache_hit: bool


class PredictionService:
    """What the routes call; owns the cache, the single-flight table and the work pool."""

    def __init__(self, settings: Settings, cache: ByteCache, pool: WorkPool) -> None:
        self.limits = settings.limits()
        self.max_body_bytes = settings.max_body_bytes
        self.inline_parse_bytes = settings.inline_parse_bytes
        self.cache = cache
        self.pool = pool
        self.flights = SingleFlight()
        self.computations = 0

    async def _prepare(self, body: bytes) -> CoreRequest:
        if len(body) <= self.inline_parse_bytes:
            return await self.pool.run_in_thread(compute.prepare, body, self.limits)
        return await self.pool.run(compute.prepare, body, self.limits)

    async def predict(self, body: bytes) -> PredictionResult:
        """The ``Prediction`` document for a raw request body (from the cache when it can)."""
        request = await self._prepare(body)
        document = await self.cache.get(request.key)
        if document is not None:
            return PredictionResult(request.key, document, cache_hit=True)
        document, _ = await self.flights.run(request.key, lambda: self._compute(request))
        return PredictionResult(request.key, document, cache_hit=False)

    async def _compute(self, request: CoreRequest) -> bytes:
        # A computation of the same key may have finished between our miss and this flight.
        document = await self.cache.get(request.key)
        if document is not None:
            return document
        self.computations += 1
        document = await self.pool.run(compute.solve, request)
        await self.cache.put(request.key, document)
        return document

    async def get(self, key: str) -> bytes | None:
        return await self.cache.get(key)
