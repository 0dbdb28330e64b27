"""One identification (or test plan), start to end: parse, key, look up, compute once per key,
encode, cache; a test plan is computed for each request and never cached (it is cheap).

Where the steps run: the body is parsed and converted (``prepare``) in this process, on the
event loop up to ``LOOP_PARSE_BYTES`` and in a thread above (a body spooled to a file is read
back first); the numerics (``solve_identification``, ``solve_test_plan``) run in the worker
pool, admitted by their estimated cost, and every exception leaving them pickles
(``InvalidRequest``, ``ComputeFailure``). ``IdentificationService`` is the use case the routes
call; it shares the prediction service's pool, cache and limits, and keeps identification
documents under their own keys (the canonical form carries ``"kind": "identification"``), so a
prediction id never finds an identification and ``GET /v1/identifications/{id}`` answers
identification documents only.
"""

from __future__ import annotations

import traceback
from typing import Literal

from fastapi import Request

import core
from api_schemas import InvalidRequest, Limits
from api_schemas.identification import (
    CoreIdentification,
    encode_identification,
    encode_test_plan,
    identification_invalid_request,
    is_identification_document,
    parse_identification_request,
    parse_test_plan_request,
    to_core_identification,
)
from app.cache.tiered import CacheHit, ServedDocument, SingleFlight, is_key
from app.compute.tasks import ComputeFailure
from app.http.body import ReceivedBody, body_bytes
from app.predictions import LOOP_PARSE_BYTES, PredictionService
from core import identify as ci

__all__ = [
    "prepare",
    "solve_identification",
    "solve_test_plan",
    "IdentificationService",
    "get_identification_service",
]

Kind = Literal["identification", "test_plan"]


def prepare(body: bytes, limits: Limits, kind: Kind) -> CoreIdentification:
    """Parse, validate and convert a body (no numerics beyond the unit conversion)."""
    try:
        if kind == "identification":
            return to_core_identification(parse_identification_request(body, limits), limits)
        return to_core_identification(parse_test_plan_request(body, limits), limits)
    except (InvalidRequest, ComputeFailure):
        raise
    except core.InputError as exc:
        raise identification_invalid_request(exc) from None
    except Exception:
        raise ComputeFailure(traceback.format_exc()) from None


def solve_identification(request: CoreIdentification) -> bytes:
    """The ``Identification`` document of a prepared request (runs in a worker)."""
    try:
        return encode_identification(request, ci.identify(request.problem, request.units))
    except InvalidRequest:
        raise
    except core.InputError as exc:  # WorkLimitError included
        raise identification_invalid_request(exc) from None
    except Exception:
        raise ComputeFailure(traceback.format_exc()) from None


def solve_test_plan(request: CoreIdentification) -> bytes:
    """The ``TestPlan`` document of a prepared request (runs in a worker)."""
    try:
        return encode_test_plan(request, ci.plan_test(request.problem, request.units))
    except InvalidRequest:
        raise
    except core.InputError as exc:
        raise identification_invalid_request(exc) from None
    except Exception:
        raise ComputeFailure(traceback.format_exc()) from None


class IdentificationService:
    """What the identification routes call; borrows the prediction service's pool and cache."""

    def __init__(self, service: PredictionService) -> None:
        self.service = service
        self.flights: SingleFlight[tuple[bytes, bool]] = SingleFlight()

    async def _prepare(self, body: ReceivedBody, kind: Kind) -> CoreIdentification:
        pool = self.service.pool
        limits = self.service.limits
        data = await body_bytes(body, pool)
        if len(data) <= LOOP_PARSE_BYTES:
            return prepare(data, limits, kind)
        return await pool.run_in_thread(prepare, data, limits, kind)

    async def _run(self, job: CoreIdentification) -> bytes:
        fn = solve_identification if job.kind == "identification" else solve_test_plan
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


def get_identification_service(request: Request) -> IdentificationService:
    """The app's identification service, made on first use around the current prediction
    service (a new lifespan makes a new prediction service, and so a new one of these)."""
    service: PredictionService = request.app.state.service
    current = getattr(request.app.state, "identifications", None)
    if not isinstance(current, IdentificationService) or current.service is not service:
        current = IdentificationService(service)
        request.app.state.identifications = current
    return current
