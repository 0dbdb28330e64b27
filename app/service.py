"""Predictions with caching: validate off the event loop, look up by key, compute once per key."""

from __future__ import annotations

from dataclasses import dataclass

from api_schemas import CoreRequest
from app import compute
from app.body import ReceivedBody
from app.cache import ByteCache, SingleFlight
from app.settings import Settings
from app.spool import Spool, read_whole_file
from app.workers import WorkPool

__all__ = ["PredictionService", "PredictionResult"]


@dataclass(frozen=True)
class PredictionResult:
    key: str
    document: bytes
    cache_hit: bool


Job = CoreRequest | compute.SpooledRequest


class PredictionService:
    """What the routes call; owns the cache, the single-flight table, the pool and the spool."""

    def __init__(self, settings: Settings, cache: ByteCache, pool: WorkPool, spool: Spool) -> None:
        self.limits = settings.limits()
        self.max_body_bytes = settings.max_body_bytes
        self.inline_bytes = settings.inline_parse_bytes
        self.cache = cache
        self.pool = pool
        self.spool = spool
        self.flights = SingleFlight()
        self.computations = 0

    async def _prepare(self, body: ReceivedBody) -> Job:
        if body.path is None:
            assert body.data is not None
            return await self.pool.run_in_thread(compute.prepare, body.data, self.limits)
        try:
            core_path = self.spool.new_path(".core")
            return await self.pool.run(
                compute.prepare_spooled, str(body.path), str(core_path), self.limits
            )
        finally:
            self.spool.remove(body.path)

    async def predict(self, body: ReceivedBody) -> PredictionResult:
        """The ``Prediction`` document for a request body (from the cache when it can)."""
        job = await self._prepare(body)
        leader = False
        try:
            document = await self.cache.get(job.key)
            if document is not None:
                return PredictionResult(job.key, document, cache_hit=True)
            leader = not self.flights.running(job.key)
            document, _ = await self.flights.run(job.key, lambda: self._compute(job))
            return PredictionResult(job.key, document, cache_hit=False)
        finally:
            if not leader and isinstance(job, compute.SpooledRequest):
                self.spool.remove(job.path)

    async def _compute(self, job: Job) -> bytes:
        """The flight of a key: it owns ``job`` (and its spool file) from here on."""
        spill = self.spool.new_path(".json")
        try:
            # A flight of the same key may have finished between our miss and this one.
            document = await self.cache.get(job.key)
            if document is None:
                self.computations += 1
                result = await self.pool.run(compute.solve, job, str(spill), self.inline_bytes)
                if isinstance(result, compute.Spilled):
                    result = await self.pool.run_in_thread(
                        read_whole_file, result.path, result.size
                    )
                document = result
                await self.cache.put(job.key, document)
            return document
        finally:
            self.spool.remove(spill, job.path if isinstance(job, compute.SpooledRequest) else None)

    async def get(self, key: str) -> bytes | None:
        return await self.cache.get(key)
