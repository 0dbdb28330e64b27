"""Problem details (RFC 9457), the body of every error response."""

from __future__ import annotations

from pydantic import BaseModel, Field

__all__ = ["Problem", "ProblemFieldError", "PROBLEM_MEDIA_TYPE", "PROBLEM_TYPES"]

PROBLEM_MEDIA_TYPE = "application/problem+json"

PROBLEM_TYPES: dict[str, str] = {
    "invalid-request": "urn:gyrodrift:problem:invalid-request",
    "body-too-large": "urn:gyrodrift:problem:body-too-large",
    "unsupported-media-type": "urn:gyrodrift:problem:unsupported-media-type",
    "unauthorized": "urn:gyrodrift:problem:unauthorized",
    "compute-timeout": "urn:gyrodrift:problem:compute-timeout",
    "overloaded": "urn:gyrodrift:problem:overloaded",
    "worker-failed": "urn:gyrodrift:problem:worker-failed",
    "request-timeout": "urn:gyrodrift:problem:request-timeout",
    "header-too-large": "urn:gyrodrift:problem:header-too-large",
    "transfer-coding-not-implemented": "urn:gyrodrift:problem:transfer-coding-not-implemented",
    "too-many-connections": "urn:gyrodrift:problem:too-many-connections",
    "bad-request": "urn:gyrodrift:problem:bad-request",
}
"""Every problem type the service sends, by name (``type`` is the URN). ``about:blank`` is used
where the status says it all: 404, 405, 409, and the 500s and 503s that carry no more than their
status (an unexpected error, a stopped pool, an unavailable job store)."""


class ProblemFieldError(BaseModel):
    """Why one field is invalid."""

    loc: list[str | int] = Field(
        description='Path of the field from the root, e.g. ["body", "site", "latitude_deg"].'
    )
    msg: str = Field(description="What is wrong, in words.")
    type: str = Field(
        description=(
            "Machine-readable error tag: pydantic's (greater_than_equal, float_type, "
            "extra_forbidden...) for a field's own type and bounds, or the model's precondition "
            "that failed: not_increasing, negative_time, history_coverage, quaternion_norm, "
            "out_of_range, cubic_spacing, length_mismatch, duplicate_powers, rotation_too_large, "
            "too_many_points, horizon_too_long, work_limit (the inputs are valid but need more "
            "work than allowed: the message says what to change), model_precondition (other)."
        )
    )


class Problem(BaseModel):
    """An error, as problem details (RFC 9457)."""

    type: str = Field("about:blank", description="URI identifying the problem type.")
    title: str = Field(description="Short summary of the problem type.")
    status: int = Field(description="HTTP status code.")
    detail: str | None = Field(None, description="Explanation of this occurrence.")
    errors: list[ProblemFieldError] | None = Field(
        None, description="Field errors (422), the first few if there are many."
    )
    error_count: int | None = Field(
        None, description="How many field errors there were in all (422)."
    )
