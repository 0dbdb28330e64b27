"""The jobs a request needs, as plain functions a worker process can run.

``prepare``: body -> validated core request with its cache key (JSON parsing and validation hold
the GIL, so large bodies are prepared in a worker from a spool file, and the core request stays
in a file beside it). ``solve``: core request -> response bytes, spilled to a file when large,
with the figures the web process records as metrics (workers never touch the metrics).
Every exception leaving them pickles (``InvalidRequest``, ``ComputeFailure``).
"""

from __future__ import annotations

import os
import pickle
import signal
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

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
    "run_marked",
    "ping",
    "sleep",
    "init_worker",
    "Solved",
    "Spilled",
    "ComputeFailure",
]


T = TypeVar("T")


class ComputeFailure(RuntimeError):
    """A bug met in a worker, carried back as its formatted traceback."""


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
    """``analytic``, ``numerical``, or ``compare`` (both ran)."""
    compute_s: float
    intervals: int | None
    """Intervals of the analytic method, when it ran."""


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


def _solve(request: CoreRequest) -> tuple[bytes, str, int | None]:
    """The document, the solver that ran, and the interval count when it was the analytic one."""
    comparison = None
    if request.compare:
        comparison = core.compare(
            request.model,
            request.t_s,
            request.method,
            tolerance=request.tolerance,
            representation=request.representation,
        )
        solution = comparison.solution
    else:
        solution = core.predict(
            request.model,
            request.t_s,
            request.method,
            tolerance=request.tolerance,
            representation=request.representation,
        )
    intervals = len(solution.intervals) if solution.method == "analytic" else None
    return encode_prediction(request, solution, comparison), solution.method, intervals


def solve(request: CoreRequest | SpooledRequest, spill_path: str, spill_bytes: int) -> Solved:
    """The ``Prediction`` document; written to ``spill_path`` if longer than ``spill_bytes``."""
    started = time.perf_counter()
    try:
        if isinstance(request, SpooledRequest):
            with open(request.path, "rb") as f:
                request = pickle.load(f)
            assert isinstance(request, CoreRequest)
        document, used, intervals = _solve(request)
    except InvalidRequest:
        raise
    except core.InputError as exc:
        raise invalid_request_from_core(exc) from None
    except Exception:
        raise ComputeFailure(traceback.format_exc()) from None
    compute_s = time.perf_counter() - started
    method = "compare" if request.compare else used
    if len(document) <= spill_bytes:
        return Solved(document, method, compute_s, intervals)
    Path(spill_path).write_bytes(document)
    return Solved(Spilled(spill_path, len(document)), method, compute_s, intervals)


def run_marked(marker: str, fn: Callable[..., T], *args: Any) -> T:
    """``fn(*args)``, after creating the file ``marker``: it tells when the job really started."""
    os.close(os.open(marker, os.O_WRONLY | os.O_CREAT, 0o600))
    return fn(*args)


def ping() -> bool:
    """A no-op job: starts a worker, or shows that one answers."""
    return True


def sleep(seconds: float) -> float:
    """A job that only takes time (tests of the compute time limit)."""
    time.sleep(seconds)
    return seconds


WORKER_NICENESS = 10


def init_worker() -> None:
    """Worker initializer: on a busy machine the event loop's process gets the CPU first, and a
    Ctrl-C sent to the process group reaches the server alone, which then stops its workers
    after the running requests (not in the middle of them)."""
    os.nice(WORKER_NICENESS)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
