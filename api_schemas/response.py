"""The v1 response documents: a ``Prediction`` and its parts.

These models are the one definition of the document: the OpenAPI schema comes from them, and
``api_schemas.encode`` builds the JSON from them (constructed without validation around the result
arrays, then serialized by orjson, so a 1e6-point answer costs no per-float validation).
"""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field

from core.types import Branch, EndReason, SolverName

__all__ = [
    "AxisSeries",
    "EllipticCoefficients",
    "Interval",
    "Comparison",
    "Prediction",
    "Health",
    "Branch",
    "EndReason",
    "Solver",
]


class AxisSeries(BaseModel):
    """A 3-vector time series, one array per axis, aligned with ``t_s``."""

    x: list[float]
    y: list[float]
    z: list[float]


Solver = SolverName  # the core's Literals, one definition (core.types)


class EllipticCoefficients(BaseModel):
    """Eq. (7), ``y'' + p e^-y - r e^y = 0`` (``y = ln nu``), i.e.
    ``nu'^2 = 2 r nu^3 + 2 h nu^2 + 2 p nu``, identified from ``nu`` and its first three
    derivatives at the interval start."""

    r: float = Field(description="Coefficient of e^y, 1/(rad s) (c0 of eq. 8 when p = 0).")
    h: float = Field(description="Energy constant, 1/s^2.")
    p: float = Field(description="Coefficient of e^-y, rad/s^3.")


class Interval(BaseModel):
    """One interval of the analytic method, on which the rotation axis is held fixed.

    Law of ``nu(t)`` by ``branch``: ``ch`` ``c1 ch^-2(W/2)`` (c0 < 0); ``sh`` ``c1 sh^-2(W/2)``
    (c0 > 0, c1 > 0); ``sin`` ``|c1| / sin^2(|c1|^(1/2) beta (t - c2) / 2)`` (c0 > 0, c1 < 0);
    ``rational`` ``2 / (c0 (t - c2)^2)`` (c1 = 0); ``exponential`` (c0 = 0); ``zero`` (no drift);
    ``elliptic`` (eq. 7). ``W = c1^(1/2) beta (t - c2)``, ``beta = (2 |c0|)^(1/2)``.
    """

    t_start_s: float = Field(description="Start of the interval, s.")
    t_end_s: float = Field(description="End of the interval, s.")
    branch: Branch = Field(
        description="Closed-form law used on the interval (see the schema text)."
    )
    c0: float = Field(description="c0 of y'' = c0 e^y, y = ln nu; 1/(rad s).")
    c1: float | None = Field(description="c1 of eq. (8), rad/s; null where the branch has none.")
    c2: float | None = Field(description="c2 of eq. (8), s; null where the branch has none.")
    axis: list[float] = Field(description="Unit rotation axis [x, y, z] in platform axes.")
    rotation_angle_rad: float = Field(description="Finite rotation angle over the interval, rad.")
    nu0_rad_s: float = Field(description="Drift-rate magnitude at the interval start, rad/s.")
    end_reason: EndReason = Field(
        description=(
            "Why it ended: tolerance, max_length, discontinuity, singularity, end, or min_length"
            " (a short step taken where the miss exceeded the tolerance at once, e.g. nu0 = 0)."
        )
    )
    elliptic: EllipticCoefficients | None = Field(
        None, description="Coefficients of eq. (7) where branch is elliptic; null otherwise."
    )


class Comparison(BaseModel):
    """The method that produced the prediction against the numerical reference, same grid."""

    method: Solver = Field(description="The method compared with the reference (the one used).")
    max_projection_deviation: float = Field(
        description="max_t max_j |w_j - w_j_ref| / max_t nu_ref, platform axes (dimensionless)."
    )
    max_inertial_projection_deviation: float = Field(
        description="The same in inertial axes (dimensionless)."
    )
    max_nu_deviation: float = Field(
        description="max_t |nu - nu_ref| / max_t nu_ref (dimensionless)."
    )
    max_drift_angle_deviation_rad: float = Field(
        description=(
            "max_t of the angle of the rotation between the two drift attitudes, "
            "angle(E^T E_ref), rad."
        )
    )
    method_wall_time_s: float = Field(description="Wall time of the method, s.")
    reference_wall_time_s: float = Field(description="Wall time of the numerical reference, s.")
    method_peak_memory_bytes: int = Field(description="Peak traced memory, the method, bytes.")
    reference_peak_memory_bytes: int = Field(description="Peak traced memory, reference, bytes.")
    time_ratio: float = Field(description="reference_wall_time_s / method_wall_time_s.")
    memory_ratio: float = Field(
        description="reference_peak_memory_bytes / method_peak_memory_bytes."
    )


class Prediction(BaseModel):
    """The drift of the platform on the requested grid.

    Frames: platform axes X, Y, Z; inertial axes = NED at t = 0. Signs: right-handed rotations,
    the drift rate is the platform's angular velocity relative to inertial space. The series and
    the interval table are all present unless the request's ``output.include`` left some out
    (those are then absent, never null).
    """

    id: str = Field(
        description="SHA-256 (hex) of the canonical request: the cache key and the ETag."
    )
    method: Solver = Field(
        description="The method that produced the numbers (auto resolved: never auto)."
    )
    model_version: str = Field(description="Version of the numeric model that computed it.")
    gravity_m_s2: float | None = Field(
        description=(
            "Gravity magnitude of the at-rest history, m/s^2; null with an acceleration history "
            "(which gives the whole specific force)."
        )
    )
    t_s: list[float] = Field(description="Output times, s.")
    nu_rad_s: list[float] | None = Field(None, description="Drift-rate magnitude |omega|, rad/s.")
    omega_platform_rad_s: AxisSeries | None = Field(
        None, description="Drift rate projected on the platform axes X, Y, Z, rad/s."
    )
    omega_inertial_rad_s: AxisSeries | None = Field(
        None, description="Drift rate projected on the inertial axes (NED at t = 0), rad/s."
    )
    rotation_angle_rad: list[float] | None = Field(
        None, description="Cumulative finite rotation angle, integral of nu from 0 to t, rad."
    )
    drift_angle_rad: AxisSeries | None = Field(
        None,
        description=(
            "Rotation vector of the platform from its initial inertial attitude, "
            "C_ip(0)^T C_ip(t), in initial platform axes, rad."
        ),
    )
    intervals: list[Interval] | None = Field(
        None,
        description="Interval table of the analytic method; empty for numerical and picard.",
    )
    notes: list[str] = Field(
        default_factory=list,
        description="What was done to the request as written (e.g. a quaternion normalized).",
    )
    units: dict[str, str] = Field(description="Unit of each numeric field.")
    comparison: Comparison | None = Field(
        None,
        description="Present when the request set compare: the method used against numerical.",
    )


class Health(BaseModel):
    """Liveness or readiness.

    ``degraded``: the service computes and answers, but a dependency that only speeds it up (the
    shared Redis cache) is failing; the replica is still ready.
    """

    status: Literal["ok", "degraded", "unavailable"]
    checks: dict[str, Literal["ok", "failing"]] | None = Field(
        None, description="Readiness: the state of each part (workers, redis when configured)."
    )
