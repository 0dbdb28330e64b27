"""Running a sweep and assembling its result: one chunk of cases, the chunks, the document, CSV.

Each case is computed by the functions ``POST /v1/predictions`` runs on the merged request
(``app.compute.tasks``: ``prepare``, then ``predict`` on the case's own output grid), and its
values are read at the report times: the results equal those of the same cases sent one by one.
What the cases are is the plan's (``app.jobs.sweep_plan``).

The core has no batched form of ``predict`` (one model per call), so a chunk is a loop over its
cases; what chunking saves is the per-task transport and bookkeeping, not numerics.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
import orjson

from api_schemas import InvalidRequest, Limits
from app.compute.tasks import contract_errors, predict, prepare
from app.jobs.sweep_plan import AXES, SweepPlan, case_request, relocated, report_indices

__all__ = ["compute_chunk", "chunk_bounds", "assemble", "sweep_csv"]


# -- chunks -----------------------------------------------------------------------------------


def _case_row(plan: SweepPlan, i: int, limits: Limits) -> bytes:
    request, values = case_request(plan, i)
    try:
        req = prepare(orjson.dumps(request), limits)
        with contract_errors():
            solution = predict(req)
        idx = report_indices(req, plan.report_times_s)
    except InvalidRequest as exc:
        raise relocated(exc, ("case", i)) from None
    drift = solution.drift_angle_rad[idx]
    row = {
        "values": values,
        "t_s": solution.t_s[idx].tolist(),
        "nu_rad_s": solution.nu_rad_s[idx].tolist(),
        "rotation_angle_rad": solution.rotation_angle_rad[idx].tolist(),
        "drift_angle_rad": {a: drift[:, n].tolist() for n, a in enumerate(AXES)},
    }
    return orjson.dumps(row)


def compute_chunk(
    plan: SweepPlan,
    start: int,
    stop: int,
    limits: Limits,
    on_rows: Callable[[dict[int, bytes]], bool] | None = None,
    flush_s: float = 0.25,
) -> dict[int, bytes]:
    """Rows of cases ``start..stop-1`` (case index -> row JSON).

    ``on_rows`` (if given) receives the rows every ``flush_s`` and at the end, and returns
    whether to go on (``False``: stop, the job was cancelled); it then gets only new rows and the
    return value is what was not yet handed over (nothing).
    """
    rows: dict[int, bytes] = {}
    last = time.monotonic()
    for i in range(start, stop):
        rows[i] = _case_row(plan, i, limits)
        if on_rows is not None and time.monotonic() - last >= flush_s:
            go_on = on_rows(rows)
            rows, last = {}, time.monotonic()
            if not go_on:
                return {}
    if on_rows is not None and rows:
        on_rows(rows)
        return {}
    return rows


def chunk_bounds(plan: SweepPlan, chunk_s: float, max_chunks_hint: int) -> list[tuple[int, int]]:
    """Case ranges of about ``chunk_s`` estimated seconds each, at least ``max_chunks_hint``
    of them when there are that many cases (so that every worker gets some)."""
    n = plan.n_cases
    size = max(1, int(chunk_s / max(plan.cost_per_case_s, 1e-6)))
    size = min(size, max(1, math.ceil(n / max_chunks_hint)), 2000)
    return [(s, min(s + size, n)) for s in range(0, n, size)]


# -- result -----------------------------------------------------------------------------------


def _summary(plan: SweepPlan, cases: list[dict[str, Any]]) -> dict[str, Any]:
    def stats(matrix: np.ndarray) -> dict[str, Any]:
        out: dict[str, Any] = {"mean": matrix.mean(axis=0).tolist()}
        for p in plan.percentiles:
            out[f"p{p:g}"] = np.percentile(matrix, p, axis=0).tolist()
        return out

    summary: dict[str, Any] = {"samples": len(cases), "percentiles": plan.percentiles}
    summary["t_s"] = cases[0]["t_s"]
    for name in ("nu_rad_s", "rotation_angle_rad"):
        summary[name] = stats(np.array([c[name] for c in cases]))
    summary["drift_angle_rad"] = {
        a: stats(np.array([c["drift_angle_rad"][a] for c in cases])) for a in AXES
    }
    return summary


def assemble(plan: SweepPlan, rows: list[bytes]) -> bytes:
    """The sweep result document from the rows in case order."""
    body = b'{"cases":[' + b",".join(rows) + b"]"
    if plan.mode == "monte_carlo":
        cases = [orjson.loads(r) for r in rows]
        body += b',"summary":' + orjson.dumps(_summary(plan, cases))
    return body + b"}"


def _flat(values: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for path, value in values.items():
        if isinstance(value, list):
            for n, item in enumerate(value):
                out[f"{path}.{n}"] = item
        else:
            out[path] = value
    return out


def sweep_csv(document: bytes) -> str:
    """One line per case and report time: case, the values set, t_s and the series (SI)."""
    cases = orjson.loads(document)["cases"]
    columns: list[str] = []
    for case in cases:
        for name in _flat(case["values"]):
            if name not in columns:
                columns.append(name)
    header = ["case", *columns, "t_s", "nu_rad_s", "rotation_angle_rad"]
    header += [f"drift_angle_{a}_rad" for a in AXES]
    lines = [",".join(header)]
    for n, case in enumerate(cases):
        flat = _flat(case["values"])
        fixed = [str(n), *(_cell(flat.get(c, "")) for c in columns)]
        for k, t in enumerate(case["t_s"]):
            series = [case["nu_rad_s"][k], case["rotation_angle_rad"][k]]
            series += [case["drift_angle_rad"][a][k] for a in AXES]
            lines.append(",".join([*fixed, repr(float(t)), *(repr(float(v)) for v in series)]))
    return "\n".join(lines) + "\n"


def _cell(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return repr(value)
    text = value if isinstance(value, str) else orjson.dumps(value).decode()
    if any(ch in text for ch in ',"\n'):
        return '"' + text.replace('"', '""') + '"'
    return text
