"""A validated identification or test-plan request in core terms (``core.identify``'s problem,
its cache key and cost) after the cross-field rules; the core's rejections at the fields named."""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np

import core
from api_schemas.cache_key import DOCUMENT_VERSION, cache_key
from api_schemas.errors import FieldError, InvalidRequest, core_errors_at
from api_schemas.identification.request import (
    _AXES,
    IDENTIFICATION_VERSION,
    AxisSigma,
    DriftModel,
    Experiment,
    IdentificationRequest,
    PlannedExperiment,
    TestPlanRequest,
    TumblePositions,
    _Common,
)
from api_schemas.limits import Limits
from api_schemas.to_core import (
    attitude_to_core,
    coefficient_unit,
    gravity_or_normal,
    history_to_core,
    output_grid,
    refuse_duplicate_powers,
    site_to_core,
)
from core import identify as ci
from core.arrays import BoolArray, FloatArray

__all__ = [
    "IdentificationKind",
    "IDENTIFICATION_VERSION",
    "CoreIdentification",
    "to_core_identification",
    "identification_invalid_request",
]


IdentificationKind = Literal["identification", "test_plan"]
"""What a request of this contract asks for: an identification, or a test plan."""


@dataclass(frozen=True)
class CoreIdentification:
    """A validated identification (or test plan) request in core terms, with its cache key."""

    key: str
    kind: IdentificationKind
    problem: ci.IdentificationProblem
    units: FloatArray
    term_units: FloatArray
    rate_unit: str
    acceleration_unit: str
    fixed: tuple[bool, ...]
    positions: tuple[tuple[str, FloatArray], ...]
    estimated_cost_s: float
    notes: tuple[str, ...] = ()


def _times(t_list: list[float], loc: tuple[str | int, ...], limits: Limits) -> FloatArray:
    with core_errors_at(
        {"t_s": loc, "t_s[i]": loc}
    ):  # the core owns the order, the sign, the last reading
        t = ci.check_reading_times(t_list)
    if t[-1] > limits.max_horizon_s:
        raise InvalidRequest.at(
            (*loc, len(t) - 1), f"at most {limits.max_horizon_s:g} s allowed", "horizon_too_long"
        )
    return t


def _sigma(sigma: float | AxisSigma, n: int) -> FloatArray:
    per_axis = [sigma.x, sigma.y, sigma.z] if isinstance(sigma, AxisSigma) else [sigma] * 3
    return np.tile(np.asarray(per_axis, dtype=np.float64), (n, 1))


def _terms(
    model: DriftModel, limits: Limits
) -> tuple[tuple[ci.IdentificationTerm, ...], FloatArray, tuple[bool, ...]]:
    if len(model.terms) > limits.max_terms:
        raise InvalidRequest.at(
            ("body", "model", "terms"), f"at most {limits.max_terms} terms allowed", "too_long"
        )
    refuse_duplicate_powers([t.powers for t in model.terms], ("body", "model", "terms"))
    out = []
    units = []
    fixed = []
    for k, term in enumerate(model.terms):
        loc = ("body", "model", "terms", k)
        powers = tuple(term.powers)
        order = sum(powers)
        if order > limits.max_polynomial_order:
            raise InvalidRequest.at(
                (*loc, "powers"),
                f"total order {order} is above the limit {limits.max_polynomial_order}",
                "order_too_high",
            )
        if term.fixed and term.coefficients is None:
            raise InvalidRequest.at(
                (*loc, "coefficients"), "a fixed term needs its coefficients", "missing"
            )
        if term.fixed and term.axes is not None:
            raise InvalidRequest.at(
                (*loc, "axes"), "a fixed term estimates no axis", "fixed_with_axes"
            )
        unit = coefficient_unit(model.rate_unit, model.acceleration_unit, order)
        axes = set(_AXES if term.axes is None else term.axes)
        estimate = (False, False, False) if term.fixed else tuple(a in axes for a in _AXES)
        coefs = (
            np.zeros(3)
            if term.coefficients is None
            else np.asarray(term.coefficients, dtype=np.float64) * unit
        )
        out.append(ci.IdentificationTerm((powers[0], powers[1], powers[2]), estimate, coefs))  # type: ignore[arg-type]
        units.append(unit)
        fixed.append(term.fixed)
    return tuple(out), np.asarray(units, dtype=np.float64), tuple(fixed)


def _site_and_gravity(req: _Common) -> tuple[core.GeodeticSite, float]:
    site = site_to_core(req.site)
    return site, gravity_or_normal(req.gravity_m_s2, site)


def _cost(experiments: tuple[ci.BenchExperiment, ...], parameters: int, iterations: int) -> float:
    """Rough CPU seconds: per evaluation and experiment a forward solve (~1 ms) and the
    variational sweep (~2e-7 s per node and parameter, ~16 nodes per reading and history sample)."""
    per_eval = 0.0
    for e in experiments:
        nodes = 16 * (e.t_s.size + (0 if e.history is None else e.history.t_s.size))
        per_eval += 1e-3 + 2e-7 * nodes * max(parameters, 1)
    return per_eval * (1 + iterations)


class _Experiments:
    """The experiments of a request as they are converted: names unique, readings bounded."""

    def __init__(self, max_readings: int) -> None:
        self.max_readings = max_readings
        self.items: list[ci.BenchExperiment] = []
        self.names: dict[str, int] = {}
        self.readings = 0

    def add(self, loc: tuple[str | int, ...], exp: ci.BenchExperiment) -> None:
        if exp.name in self.names:
            raise InvalidRequest.at(
                (*loc, "name"),
                f"name already used by experiment {self.names[exp.name]}",
                "duplicate_name",
            )
        self.names[exp.name] = len(self.items)
        self.readings += int(exp.mask().sum())
        if self.readings > self.max_readings:
            raise InvalidRequest.at(
                loc, f"at most {self.max_readings} readings allowed in all", "too_many_readings"
            )
        self.items.append(exp)


def _experiment(
    e: Experiment | PlannedExperiment,
    loc: tuple[str | int, ...],
    t: FloatArray,
    notes: list[str],
    drift_angle_rad: FloatArray | None = None,
    read: BoolArray | None = None,
) -> ci.BenchExperiment:
    """A bench run at ``loc``: its attitude and history in SI (checked), with its readings."""
    return ci.BenchExperiment(
        e.name,
        attitude_to_core(e.attitude, (*loc, "attitude"), notes),
        t,
        _sigma(e.measurements.sigma_rad, t.size),
        drift_angle_rad,
        history_to_core(e.acceleration, float(t[-1]), (*loc, "acceleration")),
        read,
    )


def _measured(
    e: Experiment, loc: tuple[str | int, ...], limits: Limits, notes: list[str]
) -> ci.BenchExperiment:
    """An identification's experiment: the readings, NaN where an axis or a reading is absent."""
    mloc = (*loc, "measurements")
    t = _times(e.measurements.t_s, (*mloc, "t_s"), limits)
    phi = np.full((t.size, 3), np.nan)
    for j, axis in enumerate(_AXES):
        values = getattr(e.measurements.drift_angle_rad, axis)
        if values is None:
            continue
        if len(values) != t.size:
            raise InvalidRequest.at(
                (*mloc, "drift_angle_rad", axis),
                f"has {len(values)} readings but t_s has {t.size}",
                "length_mismatch",
            )
        phi[:, j] = [math.nan if v is None else v for v in values]
    if not np.any(np.isfinite(phi)):
        raise InvalidRequest.at(
            (*mloc, "drift_angle_rad"), "no readings in this experiment", "no_measurements"
        )
    if np.nanmax(np.abs(phi)) > 10.0:
        raise InvalidRequest.at(
            (*mloc, "drift_angle_rad"),
            "drift angles beyond 10 rad: are they in rad?",
            "out_of_range",
        )
    return _experiment(e, loc, t, notes, drift_angle_rad=phi)


def _planned(
    pe: PlannedExperiment, loc: tuple[str | int, ...], limits: Limits, notes: list[str]
) -> ci.BenchExperiment:
    """A test plan's experiment: which axes will be read, when."""
    t = _times(pe.measurements.t_s, (*loc, "measurements", "t_s"), limits)
    read = np.zeros((t.size, 3), dtype=bool)
    for axis in pe.measurements.axes or list(_AXES):
        read[:, _AXES.index(axis)] = True
    return _experiment(pe, loc, t, notes, read=read)


def _positions(req: TestPlanRequest, limits: Limits) -> list[ci.BenchExperiment]:
    """A test plan's ready-made positions (a set, or a tumble), all on one sampling."""
    if req.positions is None:
        if req.sampling is not None:
            raise InvalidRequest.at(
                ("body", "sampling"), "sampling applies to positions only", "unused"
            )
        return []
    if req.sampling is None:
        raise InvalidRequest.at(("body", "sampling"), "positions need their sampling", "missing")
    sloc = ("body", "sampling")
    s = req.sampling
    if s.t_s is not None:
        if s.t_end_s is not None or s.step_s is not None:
            raise InvalidRequest.at(
                sloc, "give either t_end_s with step_s, or t_s", "sampling_form"
            )
        t = _times(s.t_s, (*sloc, "t_s"), limits)
    elif s.t_end_s is not None and s.step_s is not None:
        if s.t_end_s > limits.max_horizon_s:
            raise InvalidRequest.at(
                (*sloc, "t_end_s"),
                f"at most {limits.max_horizon_s:g} s allowed",
                "horizon_too_long",
            )
        t = output_grid(s.t_end_s, s.step_s, limits.max_output_points)[1:]
    else:
        raise InvalidRequest.at(sloc, "give t_end_s with step_s, or t_s", "missing")
    if isinstance(req.positions, TumblePositions):
        tum = req.positions.tumble
        preset = ci.position_set("tumble", axis=tum.axis, steps=tum.steps)
    else:
        preset = ci.position_set(req.positions)
    return [ci.BenchExperiment(name, c, t, _sigma(s.sigma_rad, t.size)) for name, c in preset]


def to_core_identification(
    req: IdentificationRequest | TestPlanRequest, limits: Limits
) -> CoreIdentification:
    """Validate the cross-field rules and convert to SI core inputs with the cache key.

    Raises
    ------
    InvalidRequest
        No readings, mismatched lengths, a term given twice, more unknowns than readings...
    """
    notes: list[str] = []
    terms, term_units, fixed = _terms(req.model, limits)
    site, gravity = _site_and_gravity(req)
    found = _Experiments(limits.max_output_points)
    if isinstance(req, IdentificationRequest):
        kind: IdentificationKind = "identification"
        for i, e in enumerate(req.experiments):
            loc: tuple[str | int, ...] = ("body", "experiments", i)
            found.add(loc, _measured(e, loc, limits, notes))
        iterations = 3 if req.robust is None else 8
    else:
        kind = "test_plan"
        for exp in _positions(req, limits):
            found.add(("body", "positions"), exp)
        for i, pe in enumerate(req.experiments):
            loc = ("body", "experiments", i)
            found.add(loc, _planned(pe, loc, limits, notes))
        if not found.items:
            raise InvalidRequest.at(
                ("body", "experiments"), "give positions or experiments", "no_experiments"
            )
        iterations = 0
    experiments = found.items
    readings_total = found.readings
    positions = [(e.name, e.attitude_np) for e in experiments]
    problem = ci.IdentificationProblem(
        site=site,
        terms=terms,
        experiments=tuple(experiments),
        gravity_m_s2=gravity,
        earth_rate_rad_s=req.earth_rate_rad_s,
    )
    if isinstance(req, IdentificationRequest):
        problem = replace(
            problem,
            scale_covariance=req.scale_covariance,
            robust=req.robust,
            max_iterations=req.max_iterations,
        )
    params = [(k, j) for k, t_ in enumerate(terms) for j in range(3) if t_.estimate[j]]
    if not params:
        raise InvalidRequest.at(
            ("body", "model", "terms"),
            "every term is fixed: nothing to estimate",
            "nothing_to_estimate",
        )
    if len(params) > readings_total:
        raise InvalidRequest.at(
            ("body", "model", "terms"),
            f"{len(params)} coefficients to estimate from only {readings_total} readings",
            "too_many_parameters",
        )
    units = np.array([term_units[k] for k, _ in params])
    canonical = {
        "kind": kind,
        "document": DOCUMENT_VERSION,
        "model_version": core.MODEL_VERSION,
        "identification_version": IDENTIFICATION_VERSION,
        "site": {"latitude_rad": site.latitude_rad, "height_m": site.height_m},
        "gravity_m_s2": gravity,
        "earth_rate_rad_s": req.earth_rate_rad_s,
        "units": [req.model.rate_unit, req.model.acceleration_unit],
        "terms": [
            {
                "powers": list(t_.powers),
                "estimate": list(t_.estimate),
                "coefficients": t_.coefficients,
                "fixed": f,
            }
            for t_, f in zip(terms, fixed, strict=True)
        ],
        "experiments": [
            {
                "name": e.name,
                "attitude_np": e.attitude_np,
                "t_s": e.t_s,
                "sigma_rad": e.sigma_rad,
                "read": e.mask().astype(np.int64),
                "drift_angle_rad": None
                if e.drift_angle_rad is None
                else np.nan_to_num(e.drift_angle_rad, nan=0.0),
                "history": None
                if e.history is None
                else {
                    "t_s": e.history.t_s,
                    "f": e.history.specific_force_ned_m_s2,
                    "interpolation": e.history.interpolation,
                },
            }
            for e in experiments
        ],
        "robust": problem.robust,
        "scale_covariance": problem.scale_covariance,
        "max_iterations": problem.max_iterations,
    }
    return CoreIdentification(
        key=cache_key(canonical),
        kind=kind,
        problem=problem,
        units=units,
        term_units=term_units,
        rate_unit=req.model.rate_unit,
        acceleration_unit=req.model.acceleration_unit,
        fixed=fixed,
        positions=tuple(positions),
        estimated_cost_s=_cost(problem.experiments, len(params), iterations),
        notes=tuple(notes),
    )


def identification_invalid_request(exc: core.InputError) -> InvalidRequest:
    """The core's rejection at the request field it names (``experiments.2.measurements.t_s``,
    ``terms.1.powers``, ``max_iterations``...)."""
    parts: list[str | int] = ["body"]
    for p in exc.parameter.split("."):
        parts.append(int(p) if p.isdigit() else p)
    if len(parts) > 1 and parts[1] == "terms":
        parts.insert(1, "model")
    if exc.index is not None:
        parts.append(exc.index)
    return InvalidRequest([FieldError(tuple(parts), exc.message, exc.kind)])
