"""The jobs that run in the pool, as plain functions a worker process (or a thread) runs: a
prediction's, and an identification's or a test plan's (``prepare_identification``,
``solve_identification``, ``solve_test_plan``).

``prepare``: body -> validated core request with its cache key and estimated cost (JSON parsing
and validation hold the GIL: a large body is prepared in a worker from its file by
``prepare_file``, and the core request waits in a file beside it). ``solve``: core request ->
the response bytes (computed and encoded), spilled to a file when large, with the figures the web
process records as metrics (workers never touch the metrics).

This module imports no web code: the forkserver preloads it, and every worker forks from there.
Every exception leaving a job pickles (``InvalidRequest``, ``ComputeFailure``).
"""

from __future__ import annotations

import copy
import json
import os
import pickle
import signal
import tempfile
import time
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import core
from api_schemas import (
    SEED_SCENARIO_REQUEST,
    CoreRequest,
    InvalidRequest,
    Limits,
    encode_prediction,
    invalid_request_from_core,
    parse_prediction_request,
    to_core_request,
)
from api_schemas.identification import (
    CoreIdentification,
    IdentificationKind,
    encode_identification,
    encode_test_plan,
    identification_invalid_request,
    parse_identification_request,
    parse_test_plan_request,
    to_core_identification,
)
from core import identify as ci
from core.errors import GyrodriftError

__all__ = [
    "prepare",
    "prepare_file",
    "prepare_identification",
    "solve_identification",
    "solve_test_plan",
    "predict",
    "solve",
    "estimated_cost_s",
    "ping",
    "sleep",
    "warm",
    "init_worker",
    "Prepared",
    "Solved",
    "Spilled",
    "ComputeFailure",
]


class ComputeFailure(GyrodriftError):
    """A bug met in a job, carried back as its formatted traceback."""


@dataclass(frozen=True)
class Spilled:
    """A result written to ``path`` (``size`` bytes) instead of being returned."""

    path: str
    size: int


@dataclass(frozen=True)
class Solved:
    """What ``solve`` returns: the document (or where it was spilled) and how it was made."""

    document: bytes | Spilled
    method: str
    """The method that produced the numbers (``auto`` resolved), or ``compare``."""
    compute_s: float
    intervals: int | None
    """Intervals of the analytic method, when it ran."""


@dataclass(frozen=True)
class Prepared:
    """A request prepared in a worker; its core inputs wait, pickled, in ``path``."""

    key: str
    estimated_cost_s: float
    path: str


def estimated_cost_s(request: CoreRequest | Prepared) -> float:
    """The up-front estimate of the request's CPU seconds."""
    return float(request.estimated_cost_s)


@contextmanager
def contract_errors(
    locate: Callable[[core.InputError], InvalidRequest] = invalid_request_from_core,
) -> Iterator[None]:
    """What a job may raise, and only that: the contract's ``InvalidRequest`` (a core
    ``InputError`` reported at its request field by ``locate``: a prediction's by default), or
    ``ComputeFailure`` (a bug, carried back as its traceback). Both pickle, so they cross the
    process boundary intact."""
    try:
        yield
    except (InvalidRequest, ComputeFailure):
        raise
    except core.InputError as exc:
        raise locate(exc) from None
    except Exception:
        raise ComputeFailure(traceback.format_exc()) from None


def prepare_identification(
    body: bytes, limits: Limits, kind: IdentificationKind
) -> CoreIdentification:
    """An identification or test-plan body, parsed, validated and converted (no numerics)."""
    with contract_errors(identification_invalid_request):
        if kind == "identification":
            return to_core_identification(parse_identification_request(body, limits), limits)
        return to_core_identification(parse_test_plan_request(body, limits), limits)


def solve_identification(request: CoreIdentification) -> bytes:
    """The ``Identification`` document of a prepared request."""
    with contract_errors(identification_invalid_request):  # WorkLimitError included
        return encode_identification(request, ci.identify(request.problem, request.units))


def solve_test_plan(request: CoreIdentification) -> bytes:
    """The ``TestPlan`` document of a prepared request."""
    with contract_errors(identification_invalid_request):
        return encode_test_plan(request, ci.plan_test(request.problem, request.units))


def prepare(body: bytes, limits: Limits) -> CoreRequest:
    with contract_errors():
        return to_core_request(parse_prediction_request(body, limits), limits)


def prepare_file(body_path: str, scratch: str, limits: Limits) -> Prepared:
    """``prepare`` from a body file; the core request is pickled to a new file in ``scratch``."""
    request = prepare(Path(body_path).read_bytes(), limits)
    fd, path = tempfile.mkstemp(suffix=".core", dir=scratch)
    with os.fdopen(fd, "wb") as f:
        pickle.dump(request, f, protocol=pickle.HIGHEST_PROTOCOL)
    return Prepared(request.key, estimated_cost_s(request), path)


def predict(request: CoreRequest) -> core.DriftSolution:
    """The core's solution of ``request`` (its method, tolerance, representation): what a
    prediction without ``compare`` computes, and each case of a sweep (so that a sweep's results
    equal those of its cases sent one by one). Raises what the core raises; callers run it under
    ``contract_errors``."""
    return core.predict(
        request.model,
        request.t_s,
        request.solver,
        tolerance=request.tolerance,
        representation=request.representation,
    )


def _solve(request: CoreRequest) -> tuple[bytes, str, int | None]:
    """The document, the method that produced its numbers, and its analytic interval count."""
    comparison = None
    if request.compare:
        comparison = core.compare(
            request.model,
            request.t_s,
            request.solver,
            tolerance=request.tolerance,
            representation=request.representation,
        )
        solution = comparison.solution
    else:
        solution = predict(request)
    intervals = len(solution.intervals) if solution.method == "analytic" else None
    return encode_prediction(request, solution, comparison), solution.method, intervals


def solve(request: CoreRequest | Prepared, scratch: str, spill_bytes: int) -> Solved:
    """The ``Prediction`` document; written to a file in ``scratch`` if over ``spill_bytes``."""
    started = time.perf_counter()
    with contract_errors():
        if isinstance(request, Prepared):
            with open(request.path, "rb") as f:
                request = pickle.load(f)
            assert isinstance(request, CoreRequest)
        document, method, intervals = _solve(request)
    compute_s = time.perf_counter() - started
    if request.compare:
        method = "compare"
    if len(document) <= spill_bytes:
        return Solved(document, method, compute_s, intervals)
    fd, path = tempfile.mkstemp(suffix=".json", dir=scratch)
    with os.fdopen(fd, "wb") as f:
        f.write(document)
    return Solved(Spilled(path, len(document)), method, compute_s, intervals)


def ping() -> bool:
    """A no-op job: shows that a worker answers."""
    return True


def sleep(seconds: float) -> float:
    """A job that only takes time (tests of the time limit and of admission)."""
    time.sleep(seconds)
    return seconds


def warm(hold_s: float) -> bool:
    """A small prediction, so that the first request finds every lazy import and cache done;
    then ``hold_s`` of idling, so that concurrent warm-ups land on distinct workers."""
    request = copy.deepcopy(SEED_SCENARIO_REQUEST)
    request["output"] = {"t_s": [0.0, 10.0]}
    solve(prepare(json.dumps(request).encode(), Limits()), tempfile.gettempdir(), 1 << 30)
    time.sleep(hold_s)
    return True


WORKER_NICENESS = 10


def init_worker() -> None:
    """Worker initializer: on a busy machine the event loop's process gets the CPU first, and a
    Ctrl-C sent to the process group reaches the server alone, which then stops its workers
    after the running requests (not in the middle of them)."""
    os.nice(WORKER_NICENESS)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
