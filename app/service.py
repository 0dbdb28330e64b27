"""Predictions with caching: validate off the event loop, look up by key, compute once per key."""

from __future__ import annotations

import re
from dataclasses import dataclass

from api_schemas import CoreRequest
from app import compute
from app.body import ReceivedBody
from app.cache import CacheHit, Layer, SingleFlight, TieredCache
from app.metrics import ANALYTIC_INTERVALS, COMPUTE_DURATION
from app.settings import Settings
from app.spool import Spool, read_whole_file
from app.workers import WorkPool

__all__ = ["PredictionService", "PredictionResult"]

_KEY = re.compile(r"[0-9a-f]{64}")


@dataclass(frozen=True)
class PredictionResult:
    key: str
    document: bytes
    layer: Layer | None
    """Where it came from: a cache layer, or ``None`` when computed for this request."""

    @property
    def cache_hit(self) -> bool:
        return self.layer is not None


Job = CoreRequest | compute.SpooledRequest


class PredictionService:
    """What the routes call; owns the cache, the single-flight table, the pool and the spool."""

    def __init__(
        self, settings: Settings, cache: TieredCache, pool: WorkPool, spool: Spool
    ) -> None:
        self.limits = settings.limits()
        self.max_body_bytes = settings.max_body_bytes
        self.inline_bytes = settings.inline_parse_bytes
        self.compute_timeout_s = settings.compute_timeout_s
        self.cache = cache
        self.pool = pool
        self.spool = spool
        self.flights: SingleFlight[tuple[bytes, Layer | None]] = SingleFlight()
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
            hit = await self.cache.lookup(job.key)
            if hit is not None:
                return PredictionResult(job.key, hit.value, hit.layer)
            leader = not self.flights.running(job.key)
            (document, layer), _ = await self.flights.run(job.key, lambda: self._compute(job))
            return PredictionResult(job.key, document, layer)
        finally:
            if not leader and isinstance(job, compute.SpooledRequest):
                self.spool.remove(job.path)

    async def _compute(self, job: Job) -> tuple[bytes, Layer | None]:
        """The flight of a key: it owns ``job`` (and its spool file) from here on."""
        spill = self.spool.new_path(".json")
        try:
            # A flight of the same key may have finished between our miss and this one.
            hit: CacheHit | None = await self.cache.lookup(job.key)
            if hit is not None:
                return hit.value, hit.layer
            self.computations += 1
            solved = await self.pool.run(
                compute.solve,
                job,
                str(spill),
                self.inline_bytes,
                timeout_s=self.compute_timeout_s,
            )
            COMPUTE_DURATION.labels(solved.method).observe(solved.compute_s)
            if solved.intervals is not None:
                ANALYTIC_INTERVALS.observe(solved.intervals)
            document = solved.document
            if isinstance(document, compute.Spilled):
                document = await self.pool.run_in_thread(
                    read_whole_file, document.path, document.size
                )
            await self.cache.put(job.key, document)
            return document, None
        finally:
            self.spool.remove(spill, job.path if isinstance(job, compute.SpooledRequest) else None)

    async def lookup(self, key: str) -> CacheHit | None:
        """A cached document by id; ids that cannot be keys are not looked up anywhere."""
        if _KEY.fullmatch(key) is None:
            return None
        return await self.cache.lookup(key)
