"""The two jobs a request needs, as plain functions a worker process can run.

``prepare``: body bytes -> validated core request with its cache key (JSON parsing and validation
hold the GIL, so large bodies go to a worker process). ``solve``: core request -> response bytes.
Every exception leaving them pickles (``InvalidRequest``, ``ComputeFailure``).
"""

from __future__ import annotations

import traceback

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

__all__ = ["prepare", "solve", "ping", "ComputeFailure"]


class ComputeFailure(RuntimeError):
    """A bug met in a worker, carried back as its formatted traceback."""


def prepare(body: bytes, limits: Limits) -> CoreRequest:
    try:
        return to_core_request(parse_prediction_request(body, limits), limits)
    except (InvalidRequest, ComputeFailure):
        raise
    except core.InputError as exc:
        raise invalid_request_from_core(exc) from None
    except Exception:
        raise ComputeFailure(traceback.format_exc()) from None


def solve(request: CoreRequest) -> bytes:
    try:
        options = {"tolerance": request.tolerance, "representation": request.representation}
        if request.compare:
            comparison = core.compare(request.model, request.t_s, **options)
            solution = comparison.analytic if request.method == "analytic" else comparison.reference
            return encode_prediction(request.key, solution, comparison)
        solution = core.predict(request.model, request.t_s, request.method, **options)
        return encode_prediction(request.key, solution)
    except InvalidRequest:
        raise
    except core.InputError as exc:
        raise invalid_request_from_core(exc) from None
    except Exception:
        raise ComputeFailure(traceback.format_exc()) from None


def ping() -> bool:
    return True
