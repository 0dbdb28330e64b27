"""The v1 request document: what a client sends to ``POST /v1/predictions``.

Units are the client's (degrees, deg/h, g...) as named in each field; ``api_schemas.to_core``
turns a validated request into SI core inputs, once. Checks that need only one field live here;
checks across fields (lengths that must match) live in ``to_core`` where every field is known,
and the model's own preconditions (time order, coverage, the quaternion's norm) in the core.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, get_args

from pydantic import (
    Discriminator,
    Field,
    GetJsonSchemaHandler,
    Tag,
    ValidationInfo,
    field_validator,
)
from pydantic.json_schema import JsonSchemaValue
from pydantic_core import CoreSchema, PydanticCustomError

from api_schemas.limits import Limits
from api_schemas.parse import (
    INLINE_TAG,
    STORED_TAG,
    Numbers,
    StrictModel,
    limits_of,
    parse_document,
    refuse_too_long,
)
from api_schemas.units import AccelerationUnit, RateUnit
from core import EARTH_RATE_RAD_S, QUATERNION_NORM_TOLERANCE
from core.types import Interpolation, Method, Representation

__all__ = [
    "AccelerationInput",
    "Site",
    "Attitude",
    "DriftTerm",
    "Drift",
    "AccelerationHistory",
    "StoredAccelerationHistory",
    "OUTPUT_SERIES",
    "OutputGrid",
    "PredictionRequest",
    "parse_prediction_request",
]


Samples = Annotated[Numbers, Field(min_length=2)]
Vector3 = Annotated[list[float], Field(min_length=3, max_length=3)]


class Site(StrictModel):
    """Where the platform stands on the Earth."""

    latitude_deg: float = Field(
        ge=-90.0, le=90.0, description="Geodetic (WGS-84) latitude, deg, north positive."
    )
    height_m: float = Field(
        0.0,
        ge=-1.0e4,
        le=1.0e5,
        description="Height above the WGS-84 ellipsoid, m. Only affects the default gravity.",
    )


class Attitude(StrictModel):
    """Initial platform attitude ``C_np(0)`` (platform X/Y/Z coordinates to NED).

    Give either yaw/pitch/roll (intrinsic z-y'-x'': ``C_np = Rz(yaw) Ry(pitch) Rx(roll)``,
    right-handed, positive counter-clockwise looking down each axis) or a unit quaternion, not
    both. All omitted: platform axes aligned with North, East, Down.
    """

    yaw_deg: float = Field(0.0, ge=-360.0, le=360.0, description="Yaw about Down, deg.")
    pitch_deg: float = Field(0.0, ge=-360.0, le=360.0, description="Pitch about the yawed y', deg.")
    roll_deg: float = Field(0.0, ge=-360.0, le=360.0, description="Roll about x'', deg.")
    quaternion: Annotated[list[float], Field(min_length=4, max_length=4)] | None = Field(
        None,
        description=(
            "Hamilton unit quaternion [w, x, y, z] (scalar first) rotating platform coordinates to "
            f"NED. Its norm must be 1 within {QUATERNION_NORM_TOLERANCE:g}; it is then normalized "
            "(the response's notes say so)."
        ),
    )

    @field_validator("quaternion", mode="before")
    @classmethod
    def _given_or_omitted(cls, q: Any) -> Any:
        # The document has two forms (angles, or a quaternion alone): a null quaternion is
        # neither; omit the field instead.
        if q is None:
            raise PydanticCustomError(
                "quaternion_null", "omit quaternion, or give it as four numbers [w, x, y, z]"
            )
        return q

    @classmethod
    def __get_pydantic_json_schema__(
        cls, core_schema: CoreSchema, handler: GetJsonSchemaHandler
    ) -> JsonSchemaValue:
        """The document says what the service accepts: one of two forms, angles or quaternion.

        Validation stays one model (it names the fields given together when both forms are
        mixed); the schema is a ``oneOf``, so that generated clients have one class per form and
        never send default angles beside a quaternion.
        """
        schema = handler.resolve_ref_schema(handler(core_schema))
        props = schema.pop("properties")
        schema.pop("additionalProperties", None)
        angles = {k: props[k] for k in ("yaw_deg", "pitch_deg", "roll_deg")}
        quaternion = {k: v for k, v in props["quaternion"].items() if k not in ("default",)}
        quaternion = next(
            (
                option
                for option in quaternion.get("anyOf", [quaternion])
                if option.get("type") == "array"
            ),
            quaternion,
        ) | {"description": props["quaternion"].get("description", "")}
        schema["oneOf"] = [
            {
                "title": "AttitudeAngles",
                "type": "object",
                "description": "Yaw, pitch and roll, deg (each 0 when omitted).",
                "properties": angles,
                "additionalProperties": False,
            },
            {
                "title": "AttitudeQuaternion",
                "type": "object",
                "description": "A Hamilton unit quaternion, and nothing else.",
                "properties": {"quaternion": quaternion},
                "required": ["quaternion"],
                "additionalProperties": False,
            },
        ]
        schema.pop("type", None)
        return schema


class DriftTerm(StrictModel):
    """One monomial of the drift polynomial: ``k * fX**a1 * fY**a2 * fZ**a3`` per platform axis."""

    powers: Annotated[list[Annotated[int, Field(ge=0)]], Field(min_length=3, max_length=3)] = Field(
        description="Exponents [a1, a2, a3] of the platform-axis specific force fX, fY, fZ.",
    )
    coefficients: Vector3 = Field(
        description=(
            "Coefficients [kX, kY, kZ] of the drift rate about platform X, Y, Z, in "
            "rate_unit per acceleration_unit**(a1 + a2 + a3)."
        ),
    )

    @field_validator("powers")
    @classmethod
    def _order_within_limit(cls, powers: list[int], info: ValidationInfo) -> list[int]:
        limit = limits_of(info).max_polynomial_order
        if sum(powers) > limit:
            raise PydanticCustomError(
                "order_too_high",
                "total order {order} is above the limit {limit}",
                {"order": sum(powers), "limit": limit},
            )
        return powers


class Drift(StrictModel):
    """Gyro drift rate as a polynomial of the specific force in platform axes.

    ``omega_j = sum_k coefficients[k][j] * fX**a1 * fY**a2 * fZ**a3`` (j = X, Y, Z); at rest
    ``f`` is gravity's reaction, ``|f| = g``, pointing up.
    """

    rate_unit: RateUnit = Field("rad/s", description="Unit of the drift rate: rad/s or deg/h.")
    acceleration_unit: AccelerationUnit = Field(
        "m/s^2",
        description="Acceleration unit of the coefficients: m/s^2 or g (g = 9.80665 m/s^2).",
    )
    terms: list[DriftTerm] = Field(
        min_length=1, description="Monomials, each power triple at most once."
    )

    @field_validator("terms", mode="before")
    @classmethod
    def _not_too_many(cls, value: Any, info: ValidationInfo) -> Any:
        refuse_too_long(value, limits_of(info).max_terms, "terms")
        return value


class AccelerationHistory(StrictModel):
    """Specific force at the site in NED (what an accelerometer fixed there reads).

    At rest it is ``(0, 0, -g)``: Down component negative. The samples must cover the output span
    starting at t = 0.
    """

    t_s: Samples = Field(description="Strictly increasing sample times, s.")
    a_n: Samples = Field(description="North component of the specific force, in unit.")
    a_e: Samples = Field(description="East component of the specific force, in unit.")
    a_d: Samples = Field(description="Down component of the specific force, in unit.")
    unit: AccelerationUnit = Field("m/s^2", description="Unit of a_n, a_e, a_d: m/s^2 or g.")
    interpolation: Interpolation = Field(
        "linear",
        description=(
            "Between samples: linear (piecewise linear), cubic (not-a-knot cubic spline; natural "
            "with fewer than 4 samples) or "
            "previous (each sample held until the next)."
        ),
    )

    @field_validator("t_s", "a_n", "a_e", "a_d", mode="before")
    @classmethod
    def _not_too_many(cls, value: Any, info: ValidationInfo) -> Any:
        refuse_too_long(value, limits_of(info).max_samples, "samples")
        return value


class StoredAccelerationHistory(StrictModel):
    """A specific-force history uploaded before (``POST /v1/histories``), by its id.

    The service replaces it by the stored samples before validation: the prediction is the one
    (same id) the same samples sent inline would give. An id the service does not hold (never
    uploaded, or evicted from the cache) is refused with 422 at ``acceleration.history_id``.
    """

    history_id: str = Field(
        pattern=r"^[0-9a-f]{64}$", description="The id answered by POST /v1/histories."
    )
    interpolation: Interpolation = Field(
        "linear", description="Between samples: linear, cubic or previous (as inline)."
    )


def _history_form(value: Any) -> str:
    """Which form of ``acceleration`` a value is: by id when it names ``history_id``."""
    if isinstance(value, dict):
        return STORED_TAG if "history_id" in value else INLINE_TAG
    return STORED_TAG if isinstance(value, StoredAccelerationHistory) else INLINE_TAG


OutputSeries = Literal[
    "nu_rad_s",
    "omega_platform_rad_s",
    "omega_inertial_rad_s",
    "rotation_angle_rad",
    "drift_angle_rad",
    "intervals",
]
OUTPUT_SERIES: tuple[str, ...] = get_args(OutputSeries)
"""What ``output.include`` may name: the document's series and its interval table."""


class OutputGrid(StrictModel):
    """Times at which to report the drift: either ``t_end_s`` with ``step_s``, or ``t_s``.

    ``t_end_s``/``step_s``: the grid 0, step, 2 step, ... below ``t_end_s``, then ``t_end_s``
    itself, always (a multiple of the step within 1e-9 relative replaces the last multiple;
    otherwise the last step is shorter).
    """

    t_end_s: float | None = Field(None, gt=0.0, description="Last time of the regular grid, s.")
    step_s: float | None = Field(None, gt=0.0, description="Step of the regular grid, s.")
    t_s: Annotated[Numbers, Field(min_length=1)] | None = Field(
        None, description="Explicit strictly increasing times, s, from 0 on."
    )

    @field_validator("t_s", mode="before")
    @classmethod
    def _not_too_many(cls, value: Any, info: ValidationInfo) -> Any:
        refuse_too_long(value, limits_of(info).max_output_points, "output points")
        return value

    include: list[OutputSeries] | None = Field(
        None,
        description=(
            "The parts of the document to send (t_s always comes); omitted: all of them. The "
            "parts left out are absent from the document (and from its CSV and plots)."
        ),
    )


AccelerationInput = Annotated[
    Annotated[AccelerationHistory, Tag(INLINE_TAG)]
    | Annotated[StoredAccelerationHistory, Tag(STORED_TAG)],
    Discriminator(_history_form),
]
"""An acceleration history inline, or by the id of an uploaded one (``history_id``)."""


class PredictionRequest(StrictModel):
    """A drift prediction problem: site, initial attitude, drift model, acceleration, output grid.

    Frames: NED at the site (fixed on the Earth); inertial = NED at t = 0; platform axes X, Y, Z.
    """

    site: Site
    attitude: Attitude = Field(default_factory=Attitude)
    drift: Drift
    acceleration: AccelerationInput | None = Field(
        None,
        description=(
            "Specific-force history, inline or by the id of an uploaded one (history_id); "
            "omitted: at rest, (0, 0, -gravity_m_s2)."
        ),
    )
    gravity_m_s2: float | None = Field(
        None,
        ge=0.0,
        le=100.0,
        description=(
            "Local gravity magnitude for the at-rest history, m/s^2; omitted: WGS-84 normal "
            "gravity (Somigliana, with height correction) at the site."
        ),
    )
    earth_rate_rad_s: float = Field(
        EARTH_RATE_RAD_S,
        ge=-1.0e-3,
        le=1.0e-3,
        description="Earth rotation rate, rad/s (WGS-84). W = rate (cos lat, 0, -sin lat) in NED.",
    )
    output: OutputGrid
    method: Method = Field(
        "auto",
        description=(
            "auto (default): the cheapest method that meets the tolerance, analytic where it "
            "needs few intervals, else picard; the response's method says which ran. "
            "analytic: the paper's interval propagation (closed form per interval, within "
            "tolerance); picard: Chebyshev-Picard iteration of the full model over the whole "
            "horizon (exact to about 1e-12, fast); numerical: adaptive DOP853 integration of the "
            "full model (the reference, slowest)."
        ),
    )
    tolerance: float = Field(
        1e-2,
        ge=1e-6,
        le=0.5,
        description=(
            "Analytic method (and auto's choice): relative rate error |dw| / |w| that ends an "
            "interval. picard and numerical are exact whatever it is."
        ),
    )
    representation: Representation = Field(
        "liouville",
        description=(
            "Analytic method: per-interval law, liouville (eq. 8, elementary), elliptic (eq. 7) "
            "or auto (chosen per interval)."
        ),
    )
    compare: bool = Field(
        False,
        description=(
            "Also run the numerical reference (DOP853) on the same grid and report the comparison: "
            "deviations, wall times and peak memory of both."
        ),
    )


def parse_prediction_request(body: bytes, limits: Limits) -> PredictionRequest:
    """Decode and validate a prediction request body (see :func:`parse_document`)."""
    return parse_document(body, PredictionRequest, limits)
