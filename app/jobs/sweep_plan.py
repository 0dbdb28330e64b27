"""What a sweep request means, as plain data and pure functions: validation, the plan, its cases.

A ``SweepPlan`` is the validated sweep (picklable, JSON-serializable through ``to_json``); case
``i`` is a function of the plan and ``i`` alone (the Cartesian index decoded, the ``i``-th merge
patch, or the Monte Carlo sample drawn from ``(seed, i)``), so chunks can run anywhere in any
order and are re-run after a worker's death with the same numbers. Running the cases and
assembling the result is ``app.jobs.sweep``.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import orjson
from pydantic import ValidationError

from api_schemas import FieldError, InvalidRequest, Limits
from api_schemas.jobs import SweepRequest
from api_schemas.to_core import CoreRequest
from api_schemas.units import M_S2_PER_ACCELERATION_UNIT, RAD_S_PER_RATE_UNIT
from app.compute.tasks import prepare

__all__ = [
    "SweepPlan",
    "build_plan",
    "case_request",
    "set_path",
    "merge_patch",
    "plan_from_json",
    "relocated",
    "report_indices",
    "AXES",
]

AXES = ("x", "y", "z")
Loc = tuple[str | int, ...]
_ROOT: Loc = ("body", "request")


@dataclass(frozen=True)
class SweepPlan:
    base: dict[str, Any]
    mode: str
    """vary, cases or monte_carlo"""
    n_cases: int
    vary: list[tuple[str, list[Any]]] = field(default_factory=list)
    cases: list[dict[str, Any]] = field(default_factory=list)
    mc_seed: int = 0
    mc_sqrt: list[list[float]] = field(default_factory=list)
    """A square root ``L`` of the covariance (``delta = L z``, ``z`` standard normal)."""
    mc_slots: list[tuple[int, int]] = field(default_factory=list)
    """(term index, axis index) of each parameter."""
    percentiles: list[float] = field(default_factory=list)
    report_times_s: list[float] | None = None
    cost_per_case_s: float = 1e-3

    def to_json(self) -> bytes:
        return orjson.dumps(asdict(self))


def plan_from_json(data: bytes) -> SweepPlan:
    raw = orjson.loads(data)
    raw["vary"] = [(p, v) for p, v in raw["vary"]]
    raw["mc_slots"] = [(k, j) for k, j in raw["mc_slots"]]
    return SweepPlan(**raw)


# -- paths and patches ------------------------------------------------------------------------


class PathError(ValueError):
    pass


def set_path(tree: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    """A deep copy of ``tree`` with ``value`` at the dotted ``path`` (missing objects are made;
    an integer part indexes an existing list)."""
    out = copy.deepcopy(tree)
    node: Any = out
    parts = path.split(".")
    for depth, part in enumerate(parts):
        last = depth == len(parts) - 1
        if isinstance(node, list):
            if not part.isdigit() or int(part) >= len(node):
                raise PathError(f"{'.'.join(parts[:depth]) or 'base'} has no item {part}")
            index = int(part)
            if last:
                node[index] = copy.deepcopy(value)
            else:
                node = node[index]
            continue
        if not isinstance(node, dict):
            raise PathError(f"{'.'.join(parts[:depth])} is not an object or a list")
        if part.isdigit():
            raise PathError(f"{'.'.join(parts[:depth]) or 'base'} is not a list")
        if last:
            node[part] = copy.deepcopy(value)
        else:
            node = node.setdefault(part, {})
    return out


def merge_patch(target: Any, patch: Any) -> Any:
    """RFC 7386 JSON merge patch: objects merge, ``null`` removes, anything else replaces."""
    if not isinstance(patch, dict):
        return copy.deepcopy(patch)
    out = dict(target) if isinstance(target, dict) else {}
    for key, value in patch.items():
        if value is None:
            out.pop(key, None)
        else:
            out[key] = merge_patch(out.get(key), value)
    return out


def _leaves(tree: Any, prefix: str = "") -> Iterator[tuple[str, Any]]:
    if isinstance(tree, dict) and tree:
        for key, value in tree.items():
            yield from _leaves(value, f"{prefix}.{key}" if prefix else str(key))
    else:
        yield prefix, tree


# -- validation -------------------------------------------------------------------------------


def relocated(exc: InvalidRequest, loc: Loc, inner: bool = True) -> InvalidRequest:
    """``exc``'s errors moved from the body root to ``loc`` (``inner``: keeping their path)."""
    errors = [FieldError((*loc, *(e.loc[1:] if inner else ())), e.msg, e.type) for e in exc.errors]
    return InvalidRequest(errors, exc.total)


def report_indices(request: CoreRequest, report_times_s: list[float] | None) -> list[int]:
    t = np.asarray(request.t_s, dtype=np.float64)
    if report_times_s is None:
        return [len(t) - 1]
    out = []
    for k, rt in enumerate(report_times_s):
        j = int(np.argmin(np.abs(t - rt)))
        if abs(float(t[j]) - rt) > 1e-9 * max(1.0, abs(rt)):
            raise InvalidRequest.at(
                (*_ROOT, "report_times_s", k),
                f"{rt:g} s is not one of the output times of the case",
                "report_time_not_in_output",
            )
        out.append(j)
    return out


def _in_base_units(
    covariance: list[list[float]],
    parameters: list[dict[str, Any]],
    identification: dict[str, Any],
    drift: dict[str, Any],
) -> list[list[float]]:
    """An identification's covariance (in its own ``rate_unit`` per ``acceleration_unit`` to each
    term's order) in the units of the sweep's base drift, where the samples are added.

    ``K_base = K_id (R_id / R_base) (A_base / A_id)^order`` with ``R`` the rate unit and ``A`` the
    acceleration unit in SI, so each covariance entry scales by the product of its two factors.
    """
    rate_id = RAD_S_PER_RATE_UNIT[identification.get("rate_unit", "rad/s")]
    accel_id = M_S2_PER_ACCELERATION_UNIT[identification.get("acceleration_unit", "m/s^2")]
    rate_base = RAD_S_PER_RATE_UNIT[drift.get("rate_unit", "rad/s")]
    accel_base = M_S2_PER_ACCELERATION_UNIT[drift.get("acceleration_unit", "m/s^2")]
    scale = np.array(
        [(rate_id / rate_base) * (accel_base / accel_id) ** sum(p["powers"]) for p in parameters]
    )
    scaled: list[list[float]] = (
        np.asarray(covariance, dtype=np.float64) * np.outer(scale, scale)
    ).tolist()
    return scaled


def _parameter_slots(
    base: dict[str, Any], parameters: list[dict[str, Any]] | None, loc: Loc
) -> list[tuple[int, int]]:
    terms = base["drift"]["terms"]
    if parameters is None:
        return [(k, j) for k in range(len(terms)) for j in range(3)]
    slots = []
    for n, ref in enumerate(parameters):
        powers, axis = ref.get("powers"), ref.get("axis")
        matches = [k for k, term in enumerate(terms) if term.get("powers") == powers]
        if not matches or axis not in AXES or set(ref) - {"powers", "axis"}:
            raise InvalidRequest.at(
                (*loc, "parameters", n),
                "each parameter is {powers, axis} of a term of the base request's drift",
                "unknown_parameter",
            )
        slots.append((matches[0], AXES.index(axis)))
    if len(set(slots)) != len(slots):
        raise InvalidRequest.at((*loc, "parameters"), "a parameter is given twice", "duplicate")
    return slots


def _covariance_sqrt(cov: list[list[float]], p: int, loc: Loc) -> list[list[float]]:
    matrix = np.asarray(cov, dtype=np.float64)
    if matrix.shape != (p, p):
        raise InvalidRequest.at(
            loc, f"the covariance must be {p} x {p} (one row per parameter)", "shape"
        )
    if not np.allclose(matrix, matrix.T, rtol=1e-9, atol=0.0):
        raise InvalidRequest.at(loc, "the covariance must be symmetric", "not_symmetric")
    w, v = np.linalg.eigh(matrix)
    if w.min(initial=0.0) < -1e-9 * max(float(np.abs(w).max(initial=0.0)), 1e-300):
        raise InvalidRequest.at(
            loc, "the covariance must be positive semi-definite", "not_positive_semidefinite"
        )
    sqrt = v * np.sqrt(np.clip(w, 0.0, None))
    return [[float(x) for x in row] for row in sqrt]


def build_plan(
    raw: dict[str, Any],
    limits: Limits,
    max_cases: int,
    identification: Callable[[str], dict[str, Any] | None] | None = None,
) -> SweepPlan:
    """Validate a sweep request (errors at ``body.request...``) and make its plan.

    Every varied value is checked in a request of its own (vary: the base with that one value;
    cases: every merged case), so a bad path or value is a 422 naming it; combinations of
    values that are each valid but not together fail the job at the case that breaks.
    ``identification``: id -> identification document, for ``identification_id``.
    """
    try:
        sweep = SweepRequest.model_validate(raw)
    except ValidationError as exc:
        invalid = InvalidRequest.from_validation_error(exc)
        raise relocated(invalid, _ROOT) from None
    try:
        base_core = prepare(orjson.dumps(sweep.base), limits)
    except InvalidRequest as exc:
        raise relocated(exc, (*_ROOT, "base")) from None
    report_indices(base_core, sweep.report_times_s)
    cost = float(base_core.estimated_cost_s) + 1e-3
    common = {"base": sweep.base, "report_times_s": sweep.report_times_s, "cost_per_case_s": cost}

    if sweep.vary is not None:
        n = math.prod(len(v.values) for v in sweep.vary)
        _check_count(n, max_cases, (*_ROOT, "vary"))
        for k, v in enumerate(sweep.vary):
            for j, value in enumerate(v.values):
                _check_case(sweep.base, {v.path: value}, limits, (*_ROOT, "vary", k), j)
        vary = [(v.path, v.values) for v in sweep.vary]
        return SweepPlan(mode="vary", n_cases=n, vary=vary, **common)  # type: ignore[arg-type]

    if sweep.cases is not None:
        _check_count(len(sweep.cases), max_cases, (*_ROOT, "cases"))
        for i, patch in enumerate(sweep.cases):
            try:
                prepare(orjson.dumps(merge_patch(sweep.base, patch)), limits)
            except InvalidRequest as exc:
                raise relocated(exc, (*_ROOT, "cases", i)) from None
        return SweepPlan(
            mode="cases",
            n_cases=len(sweep.cases),
            cases=sweep.cases,
            **common,  # type: ignore[arg-type]
        )

    mc = sweep.monte_carlo
    assert mc is not None
    loc = (*_ROOT, "monte_carlo", "coefficients")
    _check_count(mc.samples, max_cases, (*_ROOT, "monte_carlo", "samples"))
    terms = sweep.base["drift"]["terms"]
    c = mc.coefficients
    if c.sigma is not None:
        if len(c.sigma) != len(terms) or any(len(s) != 3 for s in c.sigma):
            raise InvalidRequest.at(
                (*loc, "sigma"), f"give [sx, sy, sz] for each of the {len(terms)} terms", "shape"
            )
        if any(s < 0 or not math.isfinite(s) for row in c.sigma for s in row):
            raise InvalidRequest.at((*loc, "sigma"), "sigmas are finite and >= 0", "negative")
        slots = [(k, j) for k in range(len(terms)) for j in range(3)]
        sqrt = np.diag([s for row in c.sigma for s in row]).tolist()
    else:
        parameters, covariance = c.parameters, c.covariance
        if c.identification_id is not None:
            found = identification(c.identification_id) if identification else None
            if found is None:
                raise InvalidRequest.at(
                    (*loc, "identification_id"), "no cached identification with this id", "unknown"
                )
            parameters, covariance = found["parameters"], found["covariance"]
            if any(x is None for row in covariance for x in row):
                raise InvalidRequest.at(
                    (*loc, "identification_id"),
                    "the identification leaves some parameters not estimable (null covariance)",
                    "not_estimable",
                )
            covariance = _in_base_units(covariance, parameters, found, sweep.base["drift"])
        assert covariance is not None
        slots = _parameter_slots(sweep.base, parameters, loc)
        sqrt = _covariance_sqrt(covariance, len(slots), (*loc, "covariance"))
    plan = SweepPlan(
        mode="monte_carlo",
        n_cases=mc.samples,
        mc_seed=mc.seed,
        mc_sqrt=sqrt,
        mc_slots=slots,
        percentiles=mc.percentiles,
        **common,  # type: ignore[arg-type]
    )
    try:
        prepare(orjson.dumps(case_request(plan, 0)[0]), limits)
    except InvalidRequest as exc:
        raise relocated(exc, (*_ROOT, "monte_carlo")) from None
    return plan


def _check_count(n: int, max_cases: int, loc: Loc) -> None:
    if n > max_cases:
        raise InvalidRequest.at(loc, f"{n} cases; at most {max_cases} are allowed", "too_many")


def _check_case(
    base: dict[str, Any], values: dict[str, Any], limits: Limits, loc: Loc, j: int
) -> None:
    ((path, value),) = values.items()
    try:
        request = set_path(base, path, value)
    except PathError as exc:
        raise InvalidRequest.at((*loc, "path"), str(exc), "invalid_path") from None
    try:
        prepare(orjson.dumps(request), limits)
    except InvalidRequest as exc:
        # Unknown names land at the path, bad values at the value.
        unknown = any(e.type == "extra_forbidden" for e in exc.errors)
        if unknown:
            raise relocated(exc, (*loc, "path"), inner=False) from None
        raise relocated(exc, (*loc, "values", j), inner=False) from None


# -- cases ------------------------------------------------------------------------------------


def _vary_values(plan: SweepPlan, i: int) -> dict[str, Any]:
    values: dict[str, Any] = {}
    for path, options in reversed(plan.vary):  # the last path varies fastest
        i, r = divmod(i, len(options))
        values[path] = options[r]
    return dict(reversed(list(values.items())))


def case_request(plan: SweepPlan, i: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """The full prediction request of case ``i`` and what it set (path -> value)."""
    if plan.mode == "vary":
        values = _vary_values(plan, i)
        request = plan.base
        for path, value in values.items():
            request = set_path(request, path, value)
        return request, values
    if plan.mode == "cases":
        patch = plan.cases[i]
        return merge_patch(plan.base, patch), dict(_leaves(patch))
    rng = np.random.default_rng([plan.mc_seed, i])
    sqrt = np.asarray(plan.mc_sqrt, dtype=np.float64)
    delta = sqrt @ rng.standard_normal(sqrt.shape[1])
    terms = copy.deepcopy(plan.base["drift"]["terms"])
    touched: set[int] = set()
    for (k, j), d in zip(plan.mc_slots, delta, strict=True):
        terms[k]["coefficients"][j] = float(terms[k]["coefficients"][j] + d)
        touched.add(k)
    request = set_path(plan.base, "drift.terms", terms)
    values = {f"drift.terms.{k}.coefficients": terms[k]["coefficients"] for k in sorted(touched)}
    return request, values
