"""The v1 identification responses: the ``Identification`` and ``TestPlan`` documents.

The models describe the documents (their OpenAPI schema); ``api_schemas.identification.encode``
writes their bytes.
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field

from api_schemas.identification.request import Axis
from api_schemas.units import AccelerationUnit, RateUnit

__all__ = [
    "ParameterRef",
    "WeightedParameter",
    "Combination",
    "Observability",
    "EstimatedTerm",
    "RejectedReading",
    "ExperimentResidual",
    "Identification",
    "PlannedPosition",
    "TestPlan",
]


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
