"""The jobs a request needs, as plain functions a worker process can run.

``prepare``: body -> validated core request with its cache key (JSON parsing and validation hold
the GIL, so large bodies are prepared in a worker from a spool file, and the core request stays
in a file beside it). ``solve``: core request -> response bytes, spilled to a file when large.
Every exception leaving them pickles (``InvalidRequest``, ``ComputeFailure``).
"""

from __future__ import annotations

import os
import pickle
import traceback
from dataclasses import dataclass
from pathlib import Path

import core
from api_schemas import (
    CoreRequest,
    InvalidRequest,
    Limits,
    encode_prediction,
    invalid_request_from_core,
    parse_prediction_request,
    to_core_request,
)

__all__ = [
    "prepare",
    "prepare_spooled",
    "solve",
    "ping",
    "lower_priority",
    "Spilled",
    "ComputeFailure",
]


class ComputeFailure(RuntimeError):
    """A bug met in a worker, carried back as its formatted traceback."""


@dataclass(frozen=True)
class Spilled:
    """A result written to ``path`` (``size`` bytes) instead of being returned."""

    path: str
    size: int


@dataclass(frozen=True)
class SpooledRequest:
    """A prepared request whose core inputs wait in ``path`` for ``solve``."""

    key: str
    path: str


def prepare(body: bytes, limits: Limits) -> CoreRequest:
    try:
        return to_core_request(parse_prediction_request(body, limits), limits)
    except (InvalidRequest, ComputeFailure):
        raise
    except core.InputError as exc:
        raise invalid_request_from_core(exc) from None
    except Exception:
        raise ComputeFailure(traceback.format_exc()) from None


def prepare_spooled(body_path: str, core_path: str, limits: Limits) -> SpooledRequest:
    """``prepare`` from a body file; the core request is pickled to ``core_path``."""
    request = prepare(Path(body_path).read_bytes(), limits)
    with open(core_path, "wb") as f:
        pickle.dump(request, f, protocol=pickle.HIGHEST_PROTOCOL)
    return SpooledRequest(request.key, core_path)


def _solve(request: CoreRequest) -> bytes:
    if request.compare:
        comparison = core.compare(
            request.model,
            request.t_s,
            tolerance=request.tolerance,
            representation=request.representation,
        )
        solution = comparison.analytic if request.method == "analytic" else comparison.reference
        return encode_prediction(request.key, solution, comparison)
    solution = core.predict(
        request.model,
        request.t_s,
        request.method,
        tolerance=request.tolerance,
        representation=request.representation,
    )
    return encode_prediction(request.key, solution)


def solve(
    request: CoreRequest | SpooledRequest, spill_path: str, spill_bytes: int
) -> bytes | Spilled:
    """The ``Prediction`` document; written to ``spill_path`` if longer than ``spill_bytes``."""
    try:
        if isinstance(request, SpooledRequest):
            with open(request.path, "rb") as f:
                request = pickle.load(f)
            assert isinstance(request, CoreRequest)
        document = _solve(request)
    except InvalidRequest:
        raise
    except core.InputError as exc:
        raise invalid_request_from_core(exc) from None
    except Exception:
        raise ComputeFailure(traceback.format_exc()) from None
    if len(document) <= spill_bytes:
        return document
    Path(spill_path).write_bytes(document)
    return Spilled(spill_path, len(document))


def ping() -> bool:
    """A no-op job: starts a worker, or shows that one answers."""
    return True


WORKER_NICENESS = 10


def lower_priority() -> None:
    """Worker initializer: on a busy machine the event loop's process gets the CPU first."""
    os.nice(WORKER_NICENESS)
