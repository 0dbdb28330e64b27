"""The jobs contract (v1): ``POST /v1/jobs`` requests, job documents, sweep requests and results.

A job is ``{"kind", "request"}``: a prediction or identification request run in the background,
or a sweep: a base prediction request with one of ``vary`` (Cartesian product of values at
dotted paths such as ``attitude.yaw_deg`` or ``drift.terms.0.coefficients``), ``cases`` (partial
requests merged onto the base, JSON merge patch) or ``monte_carlo`` (coefficient samples).
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, Field, model_validator

from api_schemas.parse import StrictModel
from api_schemas.problem import Problem
from api_schemas.response import AxisSeries

__all__ = [
    "JobKind",
    "JobStatus",
    "TERMINAL_STATUSES",
    "JobRequest",
    "Job",
    "SweepVary",
    "MonteCarloCoefficients",
    "MonteCarlo",
    "SweepRequest",
    "SweepCase",
    "SweepResult",
    "PATH_PATTERN",
]

JobKind = Literal["prediction", "identification", "sweep"]
JobStatus = Literal["queued", "running", "succeeded", "failed", "cancelled"]
TERMINAL_STATUSES: frozenset[str] = frozenset({"succeeded", "failed", "cancelled"})

PATH_PATTERN = r"^[A-Za-z_][A-Za-z0-9_]*(\.([A-Za-z_][A-Za-z0-9_]*|[0-9]+))*$"
"""A dotted path into a prediction request: names, and list indices as integers."""


class JobRequest(StrictModel):
    """What ``submit_job`` takes. ``request`` is validated by kind (sweep: ``SweepRequest``)."""

    kind: JobKind = Field(description="prediction, identification or sweep.")
    request: dict[str, Any] = Field(
        description="A PredictionRequest, an IdentificationRequest or a SweepRequest, by kind."
    )


class Job(BaseModel):
    """A job document: where the work stands."""

    id: str = Field(description="Hash of the job's parameters: the same job gets the same id.")
    kind: JobKind
    status: JobStatus
    progress: float = Field(ge=0.0, le=1.0, description="Fraction done, 0..1, never decreasing.")
    created_at: str = Field(description="RFC 3339, UTC.")
    started_at: str | None = None
    finished_at: str | None = None
    cases: int | None = Field(None, description="Number of cases (sweeps).")
    result_url: str | None = Field(None, description="Where the result is, once succeeded.")
    error: Problem | None = Field(None, description="Why the job failed (problem details).")


class SweepVary(StrictModel):
    path: str = Field(
        pattern=PATH_PATTERN,
        max_length=200,
        description="Dotted path into the base request, e.g. attitude.yaw_deg.",
    )
    values: list[Any] = Field(min_length=1, description="Values taken at the path.")


class MonteCarloCoefficients(StrictModel):
    """One of: ``sigma`` (independent), ``covariance`` (with ``parameters`` in the order of an
    identification; default: every term's x, y, z in order), or ``identification_id``."""

    sigma: list[list[float]] | None = Field(
        None,
        description="Per drift term, the standard deviations of its x, y, z coefficients, in the "
        "base request's drift units.",
    )
    covariance: list[list[float]] | None = Field(
        None, description="Covariance of the parameters, in the base request's drift units."
    )
    parameters: list[dict[str, Any]] | None = Field(
        None,
        description="Order of the covariance: [{powers, axis}] as an identification gives it.",
    )
    identification_id: str | None = Field(
        None,
        pattern=r"^[0-9a-f]{64}$",
        description="Take parameters and covariance from this identification (cached).",
    )

    @model_validator(mode="after")
    def _one(self) -> MonteCarloCoefficients:
        given = [
            n for n in ("sigma", "covariance", "identification_id") if getattr(self, n) is not None
        ]
        if len(given) != 1:
            raise ValueError("give exactly one of sigma, covariance or identification_id")
        if self.parameters is not None and self.covariance is None:
            raise ValueError("parameters go with covariance")
        return self


class MonteCarlo(StrictModel):
    samples: int = Field(ge=1, description="Number of samples (cases).")
    seed: int = Field(0, ge=0, le=2**63 - 1, description="Seed: the same seed, the same samples.")
    coefficients: MonteCarloCoefficients
    percentiles: list[float] = Field(
        default_factory=lambda: [5.0, 50.0, 95.0],
        min_length=0,
        max_length=20,
        description="Percentiles of each series reported in summary, 0..100.",
    )

    @model_validator(mode="after")
    def _range(self) -> MonteCarlo:
        if any(not 0.0 <= p <= 100.0 for p in self.percentiles):
            raise ValueError("percentiles lie in 0..100")
        return self


class SweepRequest(StrictModel):
    base: dict[str, Any] = Field(description="A PredictionRequest: what every case starts from.")
    vary: list[SweepVary] | None = Field(
        None, min_length=1, max_length=16, description="Cartesian product of these values."
    )
    cases: list[dict[str, Any]] | None = Field(
        None, min_length=1, description="Partial requests merged onto base (JSON merge patch)."
    )
    monte_carlo: MonteCarlo | None = None
    report_times_s: list[float] | None = Field(
        None,
        min_length=1,
        max_length=1000,
        description="Times reported for each case, among the base's output times; default: the "
        "last output time.",
    )

    @model_validator(mode="after")
    def _one(self) -> SweepRequest:
        given = [n for n in ("vary", "cases", "monte_carlo") if getattr(self, n) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of vary, cases or monte_carlo")
        if self.vary is not None:
            paths = [v.path for v in self.vary]
            if len(set(paths)) != len(paths):
                raise ValueError("each path is varied once")
        return self


class AxisLists(AxisSeries):
    # AxisSeries under the name the sweep contract has always had (an OpenAPI component that
    # generated clients name): one definition of the fields, the contract unchanged. No
    # docstring, so that the component's schema stays what it was.
    pass


class SweepCase(BaseModel):
    values: dict[str, Any] = Field(description="What this case set: path -> value.")
    t_s: list[float]
    nu_rad_s: list[float]
    rotation_angle_rad: list[float]
    drift_angle_rad: AxisLists


class SweepResult(BaseModel):
    cases: list[SweepCase] = Field(description="In case order.")
    summary: dict[str, Any] | None = Field(
        None,
        description="Monte Carlo: per series, mean and percentiles (p5, p50...) at each time.",
    )
