"""From core results to the ``Prediction`` document's JSON bytes.

The document is built from the models of ``api_schemas.response`` with ``model_construct``
(no validation: the values come from the core, and validating a 1e6-point list float by float
would cost more than the numerics), and serialized by orjson, which writes numpy arrays
natively and each float as its shortest round-trip repr. A test validates encoded documents
against the same models, so the schema and the bytes cannot drift apart.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import orjson
from pydantic import BaseModel

import core
from api_schemas.errors import InvalidRequest
from api_schemas.request import OUTPUT_SERIES
from api_schemas.response import (
    AxisSeries,
    Comparison,
    EllipticCoefficients,
    Interval,
    Prediction,
)
from api_schemas.to_core import CoreRequest
from api_schemas.units import RESPONSE_UNITS
from core.arrays import FloatArray

__all__ = ["encode_prediction", "is_prediction_document"]


def is_prediction_document(key: str, value: bytes) -> bool:
    """Whether ``value`` is the ``Prediction`` document of ``key`` (its first two members, as
    ``encode_prediction`` writes them), not another kind stored under a key of the same form."""
    return value.startswith(b'{"id":"' + key.encode("ascii", "replace") + b'","method":')


def _array(v: FloatArray) -> FloatArray:
    return np.ascontiguousarray(v, dtype=np.float64)


def _series(v: FloatArray) -> AxisSeries:
    x, y, z = (_array(v[:, j]) for j in range(3))
    return AxisSeries.model_construct(x=x, y=y, z=z)  # type: ignore[arg-type]


def _optional(x: float | None) -> float | None:
    return None if x is None else float(x)


def _interval(iv: core.AnalyticInterval) -> Interval:
    elliptic = None
    if iv.elliptic is not None:
        r, h, p = iv.elliptic
        elliptic = EllipticCoefficients.model_construct(r=float(r), h=float(h), p=float(p))
    return Interval.model_construct(
        t_start_s=float(iv.t_start_s),
        t_end_s=float(iv.t_end_s),
        branch=iv.branch,
        c0=float(iv.c0),
        c1=_optional(iv.c1),
        c2=_optional(iv.c2),
        axis=[float(c) for c in iv.axis],
        rotation_angle_rad=float(iv.rotation_angle_rad),
        nu0_rad_s=float(iv.nu0_rad_s),
        end_reason=iv.end_reason,
        elliptic=elliptic,
    )


def _comparison(cmp: core.MethodComparison) -> Comparison:
    return Comparison.model_construct(
        method=cmp.method,
        max_projection_deviation=float(cmp.max_projection_deviation),
        max_inertial_projection_deviation=float(cmp.max_inertial_projection_deviation),
        max_nu_deviation=float(cmp.max_nu_deviation),
        max_drift_angle_deviation_rad=float(cmp.max_drift_angle_deviation_rad),
        method_wall_time_s=float(cmp.method_time_s),
        reference_wall_time_s=float(cmp.reference_time_s),
        method_peak_memory_bytes=int(cmp.method_peak_memory_bytes),
        reference_peak_memory_bytes=int(cmp.reference_peak_memory_bytes),
        time_ratio=float(cmp.time_ratio),
        memory_ratio=float(cmp.memory_ratio),
    )


def _fields(model: Any) -> Any:
    """orjson's hook for what it does not know: a constructed model is its fields."""
    if isinstance(model, BaseModel):
        return model.__dict__
    raise TypeError(type(model).__name__)


def _all_finite(solution: core.DriftSolution, comparison: core.MethodComparison | None) -> bool:
    arrays = (
        solution.nu_rad_s,
        solution.omega_platform_rad_s,
        solution.omega_inertial_rad_s,
        solution.rotation_angle_rad,
        solution.drift_angle_rad,
    )
    if not all(bool(np.isfinite(a).all()) for a in arrays):
        return False
    scalars = [v for iv in solution.intervals for v in (iv.c0, iv.c1, iv.c2) if v is not None]
    if comparison is not None:
        scalars += [comparison.max_projection_deviation, comparison.max_drift_angle_deviation_rad]
    return all(math.isfinite(v) for v in scalars)


def encode_prediction(
    request: CoreRequest,
    solution: core.DriftSolution,
    comparison: core.MethodComparison | None = None,
) -> bytes:
    """The ``Prediction`` document of ``request`` as JSON bytes.

    Raises
    ------
    InvalidRequest
        The model gave non-finite numbers (JSON cannot carry them): inputs beyond its range.
    """
    if not _all_finite(solution, comparison):
        raise InvalidRequest.at(
            ("body",),
            "the model produced non-finite values for these inputs (drift or horizon too large?)",
            "non_finite_result",
        )
    at_rest = request.model.history is None
    doc = Prediction.model_construct(
        id=request.key,
        method=solution.method,
        model_version=core.MODEL_VERSION,
        gravity_m_s2=float(solution.gravity_m_s2) if at_rest else None,
        t_s=_array(solution.t_s),  # type: ignore[arg-type]
        nu_rad_s=_array(solution.nu_rad_s),  # type: ignore[arg-type]
        omega_platform_rad_s=_series(solution.omega_platform_rad_s),
        omega_inertial_rad_s=_series(solution.omega_inertial_rad_s),
        rotation_angle_rad=_array(solution.rotation_angle_rad),  # type: ignore[arg-type]
        drift_angle_rad=_series(solution.drift_angle_rad),
        intervals=[_interval(iv) for iv in solution.intervals],
        notes=list(request.notes),
        units=RESPONSE_UNITS,
        comparison=None if comparison is None else _comparison(comparison),
    )
    fields: Any = doc
    if request.include is not None:  # output.include: the parts left out are absent
        left_out = set(OUTPUT_SERIES) - request.include
        fields = {k: v for k, v in doc.__dict__.items() if k not in left_out}
    return orjson.dumps(fields, default=_fields, option=orjson.OPT_SERIALIZE_NUMPY)
