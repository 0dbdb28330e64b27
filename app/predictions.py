"""One prediction, start to end: parse, key, look up, compute once per key, encode, cache.

The use case; where each step runs is the transport's business (``app.compute.pool``), and what
each step does is in the jobs (``app.compute.tasks``). A POST goes router ->
``PredictionService.predict`` -> ``WorkPool.run`` -> ``tasks.prepare``/``tasks.solve`` -> core.

Where the steps run, by size:

- a body up to ``LOOP_PARSE_BYTES`` is parsed here, on the event loop (under 1 ms for a
  typical request: a hop to a thread would cost more than it hides, as parsing holds the GIL
  either way); one up to ``inline_parse_bytes`` in a thread (a few ms: the loop keeps its turns
  at each GIL switch); a larger one, from its file, in a worker process;
- a request estimated under ``local_compute_s`` with a small body is computed in a thread of this
  process when that thread is free (no round trip to a worker); any other in a worker, admitted
  by its estimated cost (``app.compute.pool.Admission``).
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from pathlib import Path

from anyio import CapacityLimiter

from api_schemas import CoreRequest, is_prediction_document
from app.cache.tiered import CacheHit, Layer, ServedDocument, SingleFlight, TieredCache, is_key
from app.compute import tasks
from app.compute.pool import WorkPool
from app.http.body import ReceivedBody
from app.metrics import ANALYTIC_INTERVALS, COMPUTE_DURATION
from app.settings import Settings

__all__ = ["PredictionService", "PARSE_S_PER_BYTE", "LOOP_PARSE_BYTES"]

PARSE_S_PER_BYTE = 1.0e-8
"""Estimated CPU seconds to parse and validate one byte of body (0.72 s for an 82 MB body of
1e6 samples, measured on the 2-core lab machine)."""

LOOP_PARSE_BYTES = 64 * 1024
"""Bodies up to this size are parsed on the event loop itself (about 1-2 ms at 64 KiB)."""

Job = CoreRequest | tasks.Prepared


BODY_KEYS_REMEMBERED = 4096
"""Digests of recent inline bodies and their keys, kept so that a repeated request skips the
parse (about 64 bytes each)."""


class PredictionService:
    """What the routes call; owns the cache, the single-flight table and the pool."""

    def __init__(self, settings: Settings, cache: TieredCache, pool: WorkPool) -> None:
        self.limits = settings.limits()
        self.max_body_bytes = settings.max_body_bytes
        self.inline_bytes = settings.inline_parse_bytes
        self.compute_timeout_s = settings.compute_timeout_s
        self.local_compute_s = settings.local_compute_s
        self.cache = cache
        self.pool = pool
        self.flights: SingleFlight[tuple[bytes, Layer | None, bool | None]] = SingleFlight()
        self._local = CapacityLimiter(1)
        self._keys_by_body: OrderedDict[bytes, str] = OrderedDict()

    @property
    def spool(self) -> Path:
        """The directory where large bodies are written as they arrive."""
        return self.pool.scratch

    async def _prepare(self, body: ReceivedBody) -> Job:
        if body.path is None:
            assert body.data is not None
            if body.size <= LOOP_PARSE_BYTES:
                return tasks.prepare(body.data, self.limits)
            return await self.pool.run_in_thread(tasks.prepare, body.data, self.limits)
        try:
            return await self.pool.run(
                tasks.prepare_file,
                str(body.path),
                str(self.pool.scratch),
                self.limits,
                cost_s=body.size * PARSE_S_PER_BYTE,
                timeout_s=self.compute_timeout_s,
            )
        finally:
            body.path.unlink(missing_ok=True)

    def _known_key(self, digest: bytes) -> str | None:
        key = self._keys_by_body.get(digest)
        if key is not None:
            self._keys_by_body.move_to_end(digest)
        return key

    def _remember_key(self, digest: bytes, key: str) -> None:
        self._keys_by_body[digest] = key
        if len(self._keys_by_body) > BODY_KEYS_REMEMBERED:
            self._keys_by_body.popitem(last=False)

    async def predict(self, body: ReceivedBody) -> ServedDocument:
        """The ``Prediction`` document for a request body (from the cache when it can).

        A body sent before, byte for byte, is not parsed again: its digest names its key (the
        key is a function of the body and of this process's fixed limits), and a cache hit is
        answered from that alone.
        """
        digest = None
        if body.data is not None:
            digest = hashlib.blake2b(body.data, digest_size=32).digest()
            known = self._known_key(digest)
            if known is not None:
                hit = await self.cache.lookup(known)
                if hit is not None:
                    return ServedDocument(known, hit.value, hit.layer)
        job = await self._prepare(body)
        if digest is not None:
            self._remember_key(digest, job.key)
        leader = False
        try:
            hit = await self.cache.lookup(job.key)
            if hit is not None:
                return ServedDocument(job.key, hit.value, hit.layer)
            leader = not self.flights.running(job.key)
            (document, layer, stored), _ = await self.flights.run(
                job.key, lambda: self._compute(job)
            )
            return ServedDocument(job.key, document, layer, stored)
        finally:
            if not leader and isinstance(job, tasks.Prepared):
                Path(job.path).unlink(missing_ok=True)

    async def _compute(self, job: Job) -> tuple[bytes, Layer | None, bool | None]:
        """The flight of a key: it owns ``job`` (and its file) from here on. Returns the
        document, the cache layer it came from (``None``: computed) and, computed, whether the
        cache kept it."""
        try:
            # A flight of the same key may have finished between our miss and this one.
            hit: CacheHit | None = await self.cache.lookup(job.key)
            if hit is not None:
                return hit.value, hit.layer, None
            solved = await self._solve(job)
            COMPUTE_DURATION.labels(solved.method).observe(solved.compute_s)
            if solved.intervals is not None:
                ANALYTIC_INTERVALS.observe(solved.intervals)
            document = solved.document
            if isinstance(document, tasks.Spilled):
                path = Path(document.path)
                try:  # the kernel copies with the GIL released
                    document = await self.pool.run_in_thread(path.read_bytes)
                finally:
                    path.unlink(missing_ok=True)
            return document, None, await self.cache.put(job.key, document)
        finally:
            if isinstance(job, tasks.Prepared):
                Path(job.path).unlink(missing_ok=True)

    async def _solve(self, job: Job) -> tasks.Solved:
        cost_s = tasks.estimated_cost_s(job)
        scratch = str(self.pool.scratch)
        if (
            cost_s < self.local_compute_s
            and isinstance(job, CoreRequest)
            and self._local.available_tokens > 0
        ):
            return await self.pool.run_in_thread(
                tasks.solve,
                job,
                scratch,
                self.inline_bytes,
                timeout_s=self.compute_timeout_s,
                limiter=self._local,
            )
        return await self.pool.run(
            tasks.solve,
            job,
            scratch,
            self.inline_bytes,
            cost_s=cost_s,
            timeout_s=self.compute_timeout_s,
        )

    async def lookup(self, key: str) -> CacheHit | None:
        """A cached prediction by id; anything else under the key (an identification) is not,
        and ids that cannot be keys are not looked up anywhere."""
        if not is_key(key):
            return None
        hit = await self.cache.lookup(key)
        if hit is None or not is_prediction_document(key, hit.value):
            return None
        return hit
