"""One identification (or test plan), start to end: parse, key, look up, compute once per key,
encode, cache; a test plan is computed for each request and never cached (it is cheap).

Where the steps run: the body is parsed and converted (``tasks.prepare_identification``) in this
process, on the event loop up to ``LOOP_PARSE_BYTES`` and in a thread above (a body spooled to a
file is read back first); the numerics (``tasks.solve_identification``, ``solve_test_plan``) run
in the worker pool, admitted by their estimated cost, and every exception leaving them pickles
(``InvalidRequest``, ``ComputeFailure``). ``IdentificationService`` is the use case the routes
call; it shares the prediction service's pool, cache and limits, and keeps identification
documents under their own keys (the canonical form carries ``"kind": "identification"``), so a
prediction id never finds an identification and ``GET /v1/identifications/{id}`` answers
identification documents only.
"""

from __future__ import annotations

from api_schemas.identification import (
    CoreIdentification,
    IdentificationKind,
    is_identification_document,
)
from app.cache.tiered import CacheHit, ServedDocument, SingleFlight, is_key
from app.compute import tasks
from app.http.body import ReceivedBody, body_bytes
from app.predictions import LOOP_PARSE_BYTES, PredictionService

__all__ = ["IdentificationService"]


class IdentificationService:
    """What the identification routes call; borrows the prediction service's pool and cache."""

    def __init__(self, service: PredictionService) -> None:
        self.service = service
        self.flights: SingleFlight[tuple[bytes, bool]] = SingleFlight()

    async def _prepare(self, body: ReceivedBody, kind: IdentificationKind) -> CoreIdentification:
        pool = self.service.pool
        limits = self.service.limits
        data = await body_bytes(body, pool)
        if len(data) <= LOOP_PARSE_BYTES:
            return tasks.prepare_identification(data, limits, kind)
        return await pool.run_in_thread(tasks.prepare_identification, data, limits, kind)

    async def _run(self, job: CoreIdentification) -> bytes:
        fn = tasks.solve_identification if job.kind == "identification" else tasks.solve_test_plan
        return await self.service.pool.run(
            fn, job, cost_s=job.estimated_cost_s, timeout_s=self.service.compute_timeout_s
        )

    async def identify(self, body: ReceivedBody) -> ServedDocument:
        """The ``Identification`` document for a body (from the cache when it can)."""
        job = await self._prepare(body, "identification")
        hit = await self.lookup(job.key)
        if hit is not None:
            return ServedDocument(job.key, hit.value, hit.layer)

        async def compute() -> tuple[bytes, bool]:
            again = await self.lookup(job.key)
            if again is not None:
                return again.value, True
            document = await self._run(job)
            return document, await self.service.cache.put(job.key, document)

        (document, stored), _ = await self.flights.run(job.key, compute)
        return ServedDocument(job.key, document, None, stored)

    async def plan(self, body: ReceivedBody) -> bytes:
        """The ``TestPlan`` document for a body (computed each time: it is cheap)."""
        return await self._run(await self._prepare(body, "test_plan"))

    async def lookup(self, key: str) -> CacheHit | None:
        """A cached identification by id; anything else under the key (a prediction) is not."""
        if not is_key(key):
            return None
        hit = await self.service.cache.lookup(key)
        if hit is None or not is_identification_document(key, hit.value):
            return None
        return hit
