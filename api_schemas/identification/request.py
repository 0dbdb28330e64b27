"""The v1 identification contract: ``POST /v1/identifications`` and ``POST /v1/test-plans``.

Requests name the monomials to estimate and the bench experiments (attitude, optional
acceleration history, drift-angle readings with their sigma); responses give the coefficients and
standard errors in the request's units, the covariance, the fit statistics, the residuals and the
observability of every parameter. Angles are SI radians throughout; coefficients and standard
errors are in ``rate_unit`` per ``acceleration_unit`` to the term's total order.

Data flow as for predictions: JSON -> :func:`parse_identification_request` /
:func:`parse_test_plan_request` -> :func:`to_core_identification` (SI core inputs and the cache
key) -> ``core.identify`` -> :func:`encode_identification` / :func:`encode_test_plan`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Any, Literal

import numpy as np
import orjson
from numpy.typing import NDArray
from pydantic import (
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    Tag,
    field_validator,
)

import core
from api_schemas.cache_key import DOCUMENT_VERSION, cache_key
from api_schemas.errors import FieldError, InvalidRequest
from api_schemas.limits import Limits
from api_schemas.request import (
    AccelerationInput,
    Attitude,
    Site,
    parse_document,
)
from api_schemas.to_core import history_to_core, output_grid
from api_schemas.units import (
    M_S2_PER_ACCELERATION_UNIT,
    RAD_S_PER_RATE_UNIT,
    AccelerationUnit,
    RateUnit,
)
from core import identify as ci
from core.arrays import FloatArray

__all__ = [
    "IDENTIFICATION_VERSION",
    "MAX_EXPERIMENTS",
    "IdentificationRequest",
    "TestPlanRequest",
    "Identification",
    "TestPlan",
    "CoreIdentification",
    "parse_identification_request",
    "parse_test_plan_request",
    "to_core_identification",
    "encode_identification",
    "encode_test_plan",
    "identification_invalid_request",
    "is_identification_document",
]

IDENTIFICATION_VERSION = "gyrodrift-identify/1"
"""Changes whenever an identification of the same inputs may change; part of its cache key."""
MAX_EXPERIMENTS = 500
MAX_ITERATIONS = 100

Axis = Literal["x", "y", "z"]
_AXES: tuple[Axis, Axis, Axis] = ("x", "y", "z")


class _Strict(BaseModel):
    model_config = ConfigDict(strict=True, extra="forbid", allow_inf_nan=False)


Powers = Annotated[list[Annotated[int, Field(ge=0)]], Field(min_length=3, max_length=3)]
Vector3 = Annotated[list[float], Field(min_length=3, max_length=3)]
PositiveSigma = Annotated[float, Field(gt=0.0)]


# ------------------------------------------------------------------------------------------
# Requests


class ModelTerm(_Strict):
    """A monomial ``fX**a1 fY**a2 fZ**a3`` of the drift polynomial and what is known of it."""

    powers: Powers = Field(description="Exponents [a1, a2, a3] of fX, fY, fZ (platform axes).")
    axes: list[Axis] | None = Field(
        None,
        min_length=1,
        max_length=3,
        description=(
            "Platform axes whose coefficient of this term is estimated; omitted: all three. "
            "The other axes are held at their `coefficients` (0 by default)."
        ),
    )
    coefficients: Vector3 | None = Field(
        None,
        description=(
            "[kX, kY, kZ] in rate_unit per acceleration_unit**(a1 + a2 + a3): the known values "
            "when `fixed`, otherwise the starting values of the estimated axes (and the held "
            "values of the others). Omitted: zeros."
        ),
    )
    fixed: bool = Field(
        False, description="The term is known: its coefficients are used, none is estimated."
    )

    @field_validator("axes")
    @classmethod
    def _distinct(cls, axes: list[Axis] | None) -> list[Axis] | None:
        if axes is not None and len(set(axes)) != len(axes):
            raise ValueError("each axis at most once")
        return axes


class DriftModel(_Strict):
    """The drift polynomial to identify: its monomials and the units of their coefficients."""

    rate_unit: RateUnit = Field(
        "rad/s", description="Rate unit of the coefficients: rad/s or deg/h."
    )
    acceleration_unit: AccelerationUnit = Field(
        "m/s^2", description="Acceleration unit of the coefficients: m/s^2 or g (9.80665 m/s^2)."
    )
    terms: list[ModelTerm] = Field(min_length=1, description="Monomials, each powers at most once.")


class AxisReadings(_Strict):
    """Drift-angle readings per platform axis, rad, aligned with ``t_s``. An axis not read is
    omitted (or null); a single reading not taken is null."""

    x: list[float | None] | None = None
    y: list[float | None] | None = None
    z: list[float | None] | None = None


class AxisSigma(_Strict):
    """Standard deviation of the readings of each axis, rad."""

    x: PositiveSigma
    y: PositiveSigma
    z: PositiveSigma


def _sigma_form(value: Any) -> str:
    return "axes" if isinstance(value, dict | AxisSigma) else "number"


Sigma = Annotated[
    Annotated[PositiveSigma, Tag("number")] | Annotated[AxisSigma, Tag("axes")],
    Discriminator(_sigma_form),
]
"""One sigma for every reading, or one per axis: errors point at the number or at x/y/z."""


class Measurements(_Strict):
    """Drift-angle readings of one experiment: the rotation vector of ``C_ip(0)^T C_ip(t)`` in
    initial platform axes, zero at t = 0 by definition."""

    t_s: list[float] = Field(
        min_length=1, description="Strictly increasing reading times, s, >= 0."
    )
    drift_angle_rad: AxisReadings = Field(description="Readings per axis, rad.")
    sigma_rad: Sigma = Field(
        description="Standard deviation of one reading, rad: one number or per axis."
    )


class Experiment(_Strict):
    """One bench run: the platform in one attitude (at rest, or on a rate table)."""

    name: str = Field(min_length=1, max_length=100, description="Name, unique in the request.")
    attitude: Attitude = Field(default_factory=Attitude)
    acceleration: AccelerationInput | None = Field(
        None,
        description=(
            "Specific-force history in NED, inline or by the id of an uploaded one "
            "(history_id); omitted: at rest, (0, 0, -gravity)."
        ),
    )
    measurements: Measurements


class _Common(_Strict):
    site: Site
    gravity_m_s2: float | None = Field(
        None,
        ge=0.0,
        le=100.0,
        description=(
            "Local gravity of the at-rest experiments, m/s^2; omitted: WGS-84 normal gravity."
        ),
    )
    earth_rate_rad_s: float = Field(
        core.EARTH_RATE_RAD_S, ge=-1.0e-3, le=1.0e-3, description="Earth rotation rate, rad/s."
    )
    model: DriftModel


class IdentificationRequest(_Common):
    """Estimate drift coefficients from bench readings (weighted least squares through the exact
    forward model, Gauss-Newton with a variational Jacobian)."""

    experiments: list[Experiment] = Field(min_length=1, max_length=MAX_EXPERIMENTS)
    robust: Literal["huber", "3sigma"] | None = Field(
        None,
        description=(
            "Outlier handling: huber (weights min(1, 1.345/|z|), z = residual/sigma) or 3sigma "
            "(readings with |z| > 3 dropped), refitted until the weights settle; the readings "
            "affected are listed in residuals[].rejected. Omitted: plain least squares."
        ),
    )
    scale_covariance: bool = Field(
        False,
        description=(
            "false (default): covariance (J^T W J)^-1 with the sigmas taken as known; true: "
            "multiplied by the reduced chi-square. The response's covariance_scaling says which."
        ),
    )
    max_iterations: int = Field(
        20, ge=1, le=MAX_ITERATIONS, description="Gauss-Newton iterations, at most."
    )


class PlannedMeasurements(_Strict):
    """The sampling of a planned experiment: reading times and sigma (no values)."""

    t_s: list[float] = Field(
        min_length=1, description="Strictly increasing reading times, s, >= 0."
    )
    sigma_rad: Sigma
    axes: list[Axis] | None = Field(None, min_length=1, description="Axes read; omitted: all.")


class PlannedExperiment(_Strict):
    name: str = Field(min_length=1, max_length=100)
    attitude: Attitude = Field(default_factory=Attitude)
    acceleration: AccelerationInput | None = None
    measurements: PlannedMeasurements


class Tumble(_Strict):
    axis: Axis = Field(description="Platform axis held horizontal, pointing North.")
    steps: int = Field(8, ge=2, le=72, description="Equal steps of 360/steps deg about it.")


class TumblePositions(_Strict):
    tumble: Tumble


class Sampling(_Strict):
    """Reading times of every ready-made position: ``t_end_s`` with ``step_s`` (the grid step,
    2 step, ... up to t_end_s) or explicit ``t_s``; and the sigma of a reading."""

    t_end_s: float | None = Field(None, gt=0.0, description="Last reading, s.")
    step_s: float | None = Field(None, gt=0.0, description="Reading interval, s.")
    t_s: list[float] | None = Field(None, min_length=1, description="Explicit reading times, s.")
    sigma_rad: Sigma


class TestPlanRequest(_Common):
    """A test before bench time: which coefficients it will determine, and how well.

    ``positions`` expands into experiments at rest: ``six`` (each platform axis up, then down),
    ``twelve`` (the six and each turned 90 deg in azimuth), ``twentyfour`` (every axis-aligned
    attitude: 6 axes up x 4 azimuths), or ``{"tumble": {"axis": "x", "steps": 8}}`` (the platform
    turned about its axis held horizontal, pointing North, in equal steps). Each position is read
    as ``sampling`` says. ``experiments`` adds planned runs of its own (a rate table...).
    """

    positions: Literal["six", "twelve", "twentyfour"] | TumblePositions | None = Field(
        None, description="A ready-made position set (see the description of the request)."
    )
    sampling: Sampling | None = Field(None, description="Sampling of every ready-made position.")
    experiments: list[PlannedExperiment] = Field(default_factory=list, max_length=MAX_EXPERIMENTS)


# ------------------------------------------------------------------------------------------
# Responses


class ParameterRef(BaseModel):
    powers: list[int] = Field(description="Exponents of the term.")
    axis: Axis = Field(description="Platform axis of the coefficient.")


class WeightedParameter(ParameterRef):
    weight: float = Field(description="Weight per unit of the parameter (request units).")


class Combination(BaseModel):
    parameters: list[WeightedParameter]
    description: str


class Observability(BaseModel):
    """Observability from the SVD of the whitened, column-scaled Jacobian."""

    rank: int
    parameters: list[ParameterRef]
    condition_number: float | None = Field(
        description="Largest over smallest singular value within the rank (the estimable part)."
    )
    singular_values: list[float] = Field(description="Descending, of the column-scaled Jacobian.")
    rank_threshold: float = Field(description="Relative threshold below which a value is zero.")
    unidentifiable: list[Combination] = Field(
        description=(
            "Combinations the data cannot see: moving the estimate by any multiple of the "
            "weights changes no predicted reading. Weights in request units, largest 1. Every "
            "parameter in one has no standard error: only combinations orthogonal to all of "
            "them are estimable."
        )
    )


class EstimatedTerm(BaseModel):
    powers: list[int]
    coefficients: list[float] = Field(description="[kX, kY, kZ], request units.")
    standard_errors: list[float | None] = Field(
        description="Per axis, request units; null where not estimated or not estimable alone."
    )
    fixed: bool
    estimated_axes: list[Axis]
    estimable: list[bool | None] = Field(
        description="Per axis: estimable on its own; null where not estimated."
    )
    note: str | None = None


class RejectedReading(BaseModel):
    index: int = Field(description="Index in the experiment's t_s.")
    t_s: float
    axis: Axis
    normalized_residual: float = Field(description="(reading - model) / sigma.")
    weight: float = Field(description="Weight it was given: 0 (dropped) or the Huber weight.")


class ExperimentResidual(BaseModel):
    name: str
    rms_rad: float
    max_rad: float
    readings: int
    rejected: list[RejectedReading]


class Identification(BaseModel):
    """Estimated drift coefficients with their uncertainty."""

    id: str
    kind: Literal["identification"]
    model_version: str
    rate_unit: RateUnit
    acceleration_unit: AccelerationUnit
    terms: list[EstimatedTerm]
    parameters: list[ParameterRef] = Field(description="Order of covariance and correlation.")
    covariance: list[list[float | None]] = Field(
        description="Request units; null rows/columns for parameters not estimable alone."
    )
    correlation: list[list[float | None]]
    covariance_scaling: Literal["none", "reduced_chi2"]
    chi2: float
    dof: int
    reduced_chi2: float | None
    iterations: int
    converged: bool
    forward_solves: int
    residuals: list[ExperimentResidual]
    observability: Observability
    method: str
    notes: list[str]


class PlannedPosition(BaseModel):
    name: str
    yaw_deg: float
    pitch_deg: float
    roll_deg: float


class TestPlan(BaseModel):
    """Predicted standard errors and observability of a test, from its design alone."""

    kind: Literal["test_plan"]
    model_version: str
    rate_unit: RateUnit
    acceleration_unit: AccelerationUnit
    experiments: list[PlannedPosition] = Field(
        description="Every experiment of the plan, ready-made positions expanded (at rest)."
    )
    readings: int
    terms: list[EstimatedTerm]
    parameters: list[ParameterRef]
    covariance: list[list[float | None]]
    correlation: list[list[float | None]]
    observability: Observability
    notes: list[str]


# ------------------------------------------------------------------------------------------
# Parsing and conversion


def parse_identification_request(body: bytes, limits: Limits) -> IdentificationRequest:
    req: IdentificationRequest = parse_document(body, IdentificationRequest, limits)
    return req


def parse_test_plan_request(body: bytes, limits: Limits) -> TestPlanRequest:
    req: TestPlanRequest = parse_document(body, TestPlanRequest, limits)
    return req


@dataclass(frozen=True)
class CoreIdentification:
    """A validated identification (or test plan) request in core terms, with its cache key."""

    key: str
    kind: Literal["identification", "test_plan"]
    problem: ci.IdentificationProblem
    units: FloatArray
    term_units: FloatArray
    rate_unit: str
    acceleration_unit: str
    fixed: tuple[bool, ...]
    positions: tuple[tuple[str, FloatArray], ...]
    estimated_cost_s: float
    notes: tuple[str, ...] = ()


def _attitude(att: Attitude, loc: tuple[str | int, ...], notes: list[str]) -> FloatArray:
    if att.quaternion is not None:
        given = {"yaw_deg", "pitch_deg", "roll_deg"} & att.model_fields_set
        if given:
            raise InvalidRequest.at(
                loc, "give either yaw/pitch/roll or quaternion, not both", "attitude_form"
            )
        q = np.asarray(att.quaternion, dtype=np.float64)
        norm = float(np.linalg.norm(q))
        if abs(norm - 1.0) > 1e-12:
            notes.append(
                f"{'.'.join(map(str, loc[1:]))}.quaternion had norm {norm:.9g}; normalized"
            )
        return np.asarray(core.dcm_from_quaternion(q / norm), dtype=np.float64)
    yaw, pitch, roll = np.radians([att.yaw_deg, att.pitch_deg, att.roll_deg])
    return np.asarray(core.dcm_from_ypr(float(yaw), float(pitch), float(roll)), dtype=np.float64)


def _times(t_list: list[float], loc: tuple[str | int, ...], limits: Limits) -> FloatArray:
    t = np.asarray(t_list, dtype=np.float64)
    if t[0] < 0.0:
        raise InvalidRequest.at((*loc, 0), "reading times start at 0 or later", "negative_time")
    bad = np.flatnonzero(np.diff(t) <= 0.0)
    if bad.size:
        raise InvalidRequest.at(
            (*loc, int(bad[0]) + 1), "times must be strictly increasing", "not_increasing"
        )
    if t[-1] <= 0.0:
        raise InvalidRequest.at(loc, "the last reading must be after t = 0", "no_information")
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
    rate = RAD_S_PER_RATE_UNIT[model.rate_unit]
    accel = M_S2_PER_ACCELERATION_UNIT[model.acceleration_unit]
    seen: dict[tuple[int, ...], int] = {}
    out = []
    units = []
    fixed = []
    for k, term in enumerate(model.terms):
        loc = ("body", "model", "terms", k)
        powers = tuple(term.powers)
        if powers in seen:
            raise InvalidRequest.at(
                (*loc, "powers"),
                f"powers {list(powers)} already given in term {seen[powers]}",
                "duplicate_powers",
            )
        seen[powers] = k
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
        unit = rate / accel**order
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


def _site_and_gravity(req: _Common) -> tuple[core.Site, float]:
    site = core.Site(latitude_rad=math.radians(req.site.latitude_deg), height_m=req.site.height_m)
    g = (
        req.gravity_m_s2
        if req.gravity_m_s2 is not None
        else float(core.normal_gravity(site.latitude_rad, site.height_m))
    )
    return site, g


def _cost(experiments: tuple[ci.BenchExperiment, ...], parameters: int, iterations: int) -> float:
    """Rough CPU seconds: per evaluation and experiment a forward solve (~1 ms) and the
    variational sweep (~2e-7 s per node and parameter, ~16 nodes per reading and history sample)."""
    per_eval = 0.0
    for e in experiments:
        nodes = 16 * (e.t_s.size + (0 if e.history is None else e.history.t_s.size))
        per_eval += 1e-3 + 2e-7 * nodes * max(parameters, 1)
    return per_eval * (1 + iterations)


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
    experiments: list[ci.BenchExperiment] = []
    positions: list[tuple[str, FloatArray]] = []
    names: dict[str, int] = {}
    readings_total = 0

    def add(name: str, loc: tuple[str | int, ...], exp: ci.BenchExperiment) -> None:
        nonlocal readings_total
        if name in names:
            raise InvalidRequest.at(
                (*loc, "name"), f"name already used by experiment {names[name]}", "duplicate_name"
            )
        names[name] = len(experiments)
        readings_total += int(exp.mask().sum())
        if readings_total > limits.max_output_points:
            raise InvalidRequest.at(
                loc,
                f"at most {limits.max_output_points} readings allowed in all",
                "too_many_readings",
            )
        experiments.append(exp)
        positions.append((name, exp.attitude_np))

    if isinstance(req, IdentificationRequest):
        kind: Literal["identification", "test_plan"] = "identification"
        for i, e in enumerate(req.experiments):
            loc: tuple[str | int, ...] = ("body", "experiments", i)
            mloc = (*loc, "measurements")
            t = _times(e.measurements.t_s, (*mloc, "t_s"), limits)
            phi = np.full((t.size, 3), np.nan)
            given = 0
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
                given += 1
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
            att = _attitude(e.attitude, (*loc, "attitude"), notes)
            hist = history_to_core(
                e.acceleration, float(t[-1]), (*loc, "acceleration"), "the readings"
            )
            exp = ci.BenchExperiment(
                e.name, att, t, _sigma(e.measurements.sigma_rad, t.size), phi, hist
            )
            add(e.name, loc, exp)
        problem = ci.IdentificationProblem(
            site=site,
            terms=terms,
            experiments=tuple(experiments),
            gravity_m_s2=gravity,
            earth_rate_rad_s=req.earth_rate_rad_s,
            scale_covariance=req.scale_covariance,
            robust=req.robust,
            max_iterations=req.max_iterations,
        )
        iterations = 3 if req.robust is None else 8
    else:
        kind = "test_plan"
        if req.positions is not None:
            if req.sampling is None:
                raise InvalidRequest.at(
                    ("body", "sampling"), "positions need their sampling", "missing"
                )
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
            for name, c in preset:
                add(
                    name,
                    ("body", "positions"),
                    ci.BenchExperiment(name, c, t, _sigma(s.sigma_rad, t.size)),
                )
        elif req.sampling is not None:
            raise InvalidRequest.at(
                ("body", "sampling"), "sampling applies to positions only", "unused"
            )
        for i, pe in enumerate(req.experiments):
            loc = ("body", "experiments", i)
            t = _times(pe.measurements.t_s, (*loc, "measurements", "t_s"), limits)
            read = np.zeros((t.size, 3), dtype=bool)
            for axis in pe.measurements.axes or list(_AXES):
                read[:, _AXES.index(axis)] = True
            att = _attitude(pe.attitude, (*loc, "attitude"), notes)
            hist = history_to_core(
                pe.acceleration, float(t[-1]), (*loc, "acceleration"), "the readings"
            )
            exp = ci.BenchExperiment(
                pe.name, att, t, _sigma(pe.measurements.sigma_rad, t.size), None, hist, read
            )
            add(pe.name, loc, exp)
        if not experiments:
            raise InvalidRequest.at(
                ("body", "experiments"), "give positions or experiments", "no_experiments"
            )
        problem = ci.IdentificationProblem(
            site=site,
            terms=terms,
            experiments=tuple(experiments),
            gravity_m_s2=gravity,
            earth_rate_rad_s=req.earth_rate_rad_s,
        )
        iterations = 0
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
    return InvalidRequest([FieldError(tuple(parts), exc.message, "model_precondition")])


# ------------------------------------------------------------------------------------------
# Encoding


def _matrix(m: FloatArray) -> list[list[float | None]]:
    return [[None if not math.isfinite(v) else float(v) for v in row] for row in m.tolist()]


def _ref(powers: tuple[int, int, int], axis: int) -> dict[str, Any]:
    return {"powers": list(powers), "axis": _AXES[axis]}


def _observability(
    req: CoreIdentification, obs: ci.Observability, params: tuple[tuple[int, int], ...]
) -> dict[str, Any]:
    terms = req.problem.terms
    combos = []
    for row in obs.null_space:
        members = [
            {**_ref(terms[k].powers, j), "weight": float(w)}
            for (k, j), w in zip(params, row, strict=True)
            if w != 0.0
        ]
        text = " ".join(
            f"{'+' if m['weight'] >= 0 else '-'} {abs(m['weight']):.6g} K{m['powers']}.{m['axis']}"
            for m in members
        ).removeprefix("+ ")
        combos.append(
            {
                "parameters": members,
                "description": (
                    f"adding t * ({text}) (request units) to the estimate, for any t, changes no "
                    "predicted reading: these coefficients are not separable by this test"
                ),
            }
        )
    return {
        "rank": obs.rank,
        "parameters": [_ref(terms[k].powers, j) for k, j in params],
        "condition_number": float(obs.condition_number)
        if math.isfinite(obs.condition_number)
        else None,
        "singular_values": [float(s) for s in obs.singular_values],
        "rank_threshold": obs.threshold,
        "unidentifiable": combos,
    }


def _terms_out(
    req: CoreIdentification,
    coefficients: FloatArray,
    params: tuple[tuple[int, int], ...],
    se: FloatArray,
    estimable: NDArray[np.bool_],
) -> list[dict[str, Any]]:
    out = []
    for k, term in enumerate(req.problem.terms):
        unit = req.term_units[k]
        ses: list[float | None] = [None, None, None]
        est: list[bool | None] = [None, None, None]
        for p, (kk, j) in enumerate(params):
            if kk == k:
                est[j] = bool(estimable[p])
                ses[j] = float(se[p] / unit) if estimable[p] else None
        note = None
        if any(e is False for e in est):
            note = (
                "some coefficients of this term are not estimable on their own (see "
                "observability.unidentifiable): their values are the minimum-norm split of what "
                "the test determines, not a measurement; their standard errors are null"
            )
        out.append(
            {
                "powers": list(term.powers),
                "coefficients": [float(c / unit) for c in coefficients[k]],
                "standard_errors": ses,
                "fixed": req.fixed[k],
                "estimated_axes": [a for a, e in zip(_AXES, term.estimate, strict=True) if e],
                "estimable": est,
                "note": note,
            }
        )
    return out


def _cov_out(cov: FloatArray, corr: FloatArray, units: FloatArray) -> tuple[Any, Any]:
    return _matrix(cov / units[:, None] / units[None, :]), _matrix(corr)


METHOD_TEXT = (
    "weighted least squares: linear first step (first-order design matrix), then Gauss-Newton "
    "with step halving on the exact model (Chebyshev-Picard forward solves), Jacobian from the "
    "variational equations along the current drift attitude"
)


def encode_identification(req: CoreIdentification, fit: ci.Identification) -> bytes:
    """The ``Identification`` document (``id`` first, then ``kind``: what the cache checks)."""
    cov, corr = _cov_out(fit.covariance, fit.correlation, req.units)
    doc = {
        "id": req.key,
        "kind": "identification",
        "model_version": core.MODEL_VERSION,
        "rate_unit": req.rate_unit,
        "acceleration_unit": req.acceleration_unit,
        "terms": _terms_out(
            req, fit.coefficients, fit.parameters, fit.standard_errors, fit.observability.estimable
        ),
        "parameters": [_ref(req.problem.terms[k].powers, j) for k, j in fit.parameters],
        "covariance": cov,
        "correlation": corr,
        "covariance_scaling": "reduced_chi2" if fit.covariance_scaled else "none",
        "chi2": fit.chi2,
        "dof": fit.dof,
        "reduced_chi2": fit.reduced_chi2 if math.isfinite(fit.reduced_chi2) else None,
        "iterations": fit.iterations,
        "converged": fit.converged,
        "forward_solves": fit.forward_solves,
        "residuals": [
            {
                "name": r.name,
                "rms_rad": r.rms_rad,
                "max_rad": r.max_rad,
                "readings": r.readings,
                "rejected": [
                    {
                        "index": p.index,
                        "t_s": p.t_s,
                        "axis": _AXES[p.axis],
                        "normalized_residual": p.normalized_residual,
                        "weight": p.weight,
                    }
                    for p in r.rejected
                ],
            }
            for r in fit.residuals
        ],
        "observability": _observability(req, fit.observability, fit.parameters),
        "method": METHOD_TEXT,
        "notes": list(req.notes),
    }
    return orjson.dumps(doc)


def _ypr_deg(c: FloatArray) -> tuple[float, float, float]:
    """Yaw, pitch, roll (deg) of ``C_np = Rz(yaw) Ry(pitch) Rx(roll)``; at pitch +-90 deg (gimbal
    lock) yaw is 0 and ``C = Ry(pitch) Rx(roll)``, whose row 1 is ``(0, cos r, -sin r)``."""
    s20 = max(-1.0, min(1.0, float(c[2, 0])))
    pitch = math.asin(-s20)
    if abs(s20) > 1.0 - 1e-12:
        yaw, roll = 0.0, math.atan2(-float(c[1, 2]), float(c[1, 1]))
    else:
        yaw = math.atan2(float(c[1, 0]), float(c[0, 0]))
        roll = math.atan2(float(c[2, 1]), float(c[2, 2]))
    y, p, r = (round(math.degrees(a), 12) + 0.0 for a in (yaw, pitch, roll))
    return y, p, r


def encode_test_plan(req: CoreIdentification, plan: ci.TestPlan) -> bytes:
    """The ``TestPlan`` document."""
    cov, corr = _cov_out(plan.covariance, plan.correlation, req.units)
    coefs = np.array([t.coefficients for t in req.problem.terms])
    positions = []
    for name, c in req.positions:
        yaw, pitch, roll = _ypr_deg(c)
        positions.append({"name": name, "yaw_deg": yaw, "pitch_deg": pitch, "roll_deg": roll})
    doc = {
        "kind": "test_plan",
        "model_version": core.MODEL_VERSION,
        "rate_unit": req.rate_unit,
        "acceleration_unit": req.acceleration_unit,
        "experiments": positions,
        "readings": plan.readings,
        "terms": _terms_out(
            req, coefs, plan.parameters, plan.standard_errors, plan.observability.estimable
        ),
        "parameters": [_ref(req.problem.terms[k].powers, j) for k, j in plan.parameters],
        "covariance": cov,
        "correlation": corr,
        "observability": _observability(req, plan.observability, plan.parameters),
        "notes": list(req.notes)
        + [
            "standard errors from the exact-model Jacobian at the starting coefficients, "
            "sigmas as given"
        ],
    }
    return orjson.dumps(doc)


def is_identification_document(key: str, value: bytes) -> bool:
    """Whether ``value`` is the ``Identification`` document of ``key`` (its first two members)."""
    return value.startswith(
        b'{"id":"' + key.encode("ascii", "replace") + b'","kind":"identification"'
    )
