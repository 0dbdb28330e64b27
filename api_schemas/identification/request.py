"""The v1 identification requests: the bodies of ``POST /v1/identifications`` (the monomials to
estimate and the bench experiments with their drift-angle readings) and ``POST /v1/test-plans``
(the same model and the experiments planned, ready-made positions or runs of their own).

Checks that need one field live here; checks across fields live in
``api_schemas.identification.to_core``.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import (
    Discriminator,
    Field,
    Tag,
    field_validator,
)

import core
from api_schemas.limits import Limits
from api_schemas.parse import PRESET_TAG, TUMBLE_TAG, StrictModel, parse_document
from api_schemas.request import (
    AccelerationInput,
    Attitude,
    Site,
)
from api_schemas.units import AccelerationUnit, RateUnit

__all__ = [
    "IDENTIFICATION_VERSION",
    "MAX_EXPERIMENTS",
    "MAX_ITERATIONS",
    "Axis",
    "ModelTerm",
    "DriftModel",
    "AxisReadings",
    "AxisSigma",
    "Sigma",
    "Measurements",
    "Experiment",
    "IdentificationRequest",
    "PlannedMeasurements",
    "PlannedExperiment",
    "Tumble",
    "TumblePositions",
    "Sampling",
    "TestPlanRequest",
    "parse_identification_request",
    "parse_test_plan_request",
]

IDENTIFICATION_VERSION = "gyrodrift-identify/1"
"""Changes whenever an identification of the same inputs may change; part of its cache key."""
MAX_EXPERIMENTS = 500
MAX_ITERATIONS = 100

Axis = Literal["x", "y", "z"]
_AXES: tuple[Axis, Axis, Axis] = ("x", "y", "z")


Powers = Annotated[list[Annotated[int, Field(ge=0)]], Field(min_length=3, max_length=3)]
Vector3 = Annotated[list[float], Field(min_length=3, max_length=3)]
PositiveSigma = Annotated[float, Field(gt=0.0)]


class ModelTerm(StrictModel):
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


class DriftModel(StrictModel):
    """The drift polynomial to identify: its monomials and the units of their coefficients."""

    rate_unit: RateUnit = Field(
        "rad/s", description="Rate unit of the coefficients: rad/s or deg/h."
    )
    acceleration_unit: AccelerationUnit = Field(
        "m/s^2", description="Acceleration unit of the coefficients: m/s^2 or g (9.80665 m/s^2)."
    )
    terms: list[ModelTerm] = Field(min_length=1, description="Monomials, each powers at most once.")


class AxisReadings(StrictModel):
    """Drift-angle readings per platform axis, rad, aligned with ``t_s``. An axis not read is
    omitted (or null); a single reading not taken is null."""

    x: list[float | None] | None = None
    y: list[float | None] | None = None
    z: list[float | None] | None = None


class AxisSigma(StrictModel):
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


class Measurements(StrictModel):
    """Drift-angle readings of one experiment: the rotation vector of ``C_ip(0)^T C_ip(t)`` in
    initial platform axes, zero at t = 0 by definition."""

    t_s: list[float] = Field(
        min_length=1, description="Strictly increasing reading times, s, >= 0."
    )
    drift_angle_rad: AxisReadings = Field(description="Readings per axis, rad.")
    sigma_rad: Sigma = Field(
        description="Standard deviation of one reading, rad: one number or per axis."
    )


class Experiment(StrictModel):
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


class _Common(StrictModel):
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


class PlannedMeasurements(StrictModel):
    """The sampling of a planned experiment: reading times and sigma (no values)."""

    t_s: list[float] = Field(
        min_length=1, description="Strictly increasing reading times, s, >= 0."
    )
    sigma_rad: Sigma
    axes: list[Axis] | None = Field(None, min_length=1, description="Axes read; omitted: all.")


class PlannedExperiment(StrictModel):
    name: str = Field(min_length=1, max_length=100)
    attitude: Attitude = Field(default_factory=Attitude)
    acceleration: AccelerationInput | None = None
    measurements: PlannedMeasurements


class Tumble(StrictModel):
    axis: Axis = Field(description="Platform axis held horizontal, pointing North.")
    steps: int = Field(8, ge=2, le=72, description="Equal steps of 360/steps deg about it.")


class TumblePositions(StrictModel):
    tumble: Tumble


class Sampling(StrictModel):
    """Reading times of every ready-made position: ``t_end_s`` with ``step_s`` (the grid step,
    2 step, ... up to t_end_s) or explicit ``t_s``; and the sigma of a reading."""

    t_end_s: float | None = Field(None, gt=0.0, description="Last reading, s.")
    step_s: float | None = Field(None, gt=0.0, description="Reading interval, s.")
    t_s: list[float] | None = Field(None, min_length=1, description="Explicit reading times, s.")
    sigma_rad: Sigma


def _positions_form(value: Any) -> str:
    return TUMBLE_TAG if isinstance(value, dict | TumblePositions) else PRESET_TAG


PositionsInput = Annotated[
    Annotated[Literal["six", "twelve", "twentyfour"], Tag(PRESET_TAG)]
    | Annotated[TumblePositions, Tag(TUMBLE_TAG)],
    Discriminator(_positions_form),
]
"""A preset's name, or a tumble; tagged so that an error names one form, not both."""


class TestPlanRequest(_Common):
    """A test before bench time: which coefficients it will determine, and how well.

    ``positions`` expands into experiments at rest: ``six`` (each platform axis up, then down),
    ``twelve`` (the six and each turned 90 deg in azimuth), ``twentyfour`` (every axis-aligned
    attitude: 6 axes up x 4 azimuths), or ``{"tumble": {"axis": "x", "steps": 8}}`` (the platform
    turned about its axis held horizontal, pointing North, in equal steps). Each position is read
    as ``sampling`` says. ``experiments`` adds planned runs of its own (a rate table...).
    """

    positions: PositionsInput | None = Field(
        None, description="A ready-made position set (see the description of the request)."
    )
    sampling: Sampling | None = Field(None, description="Sampling of every ready-made position.")
    experiments: list[PlannedExperiment] = Field(default_factory=list, max_length=MAX_EXPERIMENTS)


def parse_identification_request(body: bytes, limits: Limits) -> IdentificationRequest:
    req: IdentificationRequest = parse_document(body, IdentificationRequest, limits)
    return req


def parse_test_plan_request(body: bytes, limits: Limits) -> TestPlanRequest:
    req: TestPlanRequest = parse_document(body, TestPlanRequest, limits)
    return req
