"""The HTTP contract of gyrodrift (v1): pydantic request/response models, units at the edge.

Data flows one way: request JSON -> :func:`parse_prediction_request` (validated) ->
:func:`to_core_request` (SI core inputs and the cache key) -> ``core`` -> :func:`encode_prediction`
(JSON bytes). This package imports ``core``, never ``app``.
"""

from api_schemas.to_core import (
    DOCUMENT_VERSION,
    CoreRequest,
    encode_prediction,
    invalid_request_from_core,
    output_grid,
    to_core_request,
)
from api_schemas.errors import FieldError, InvalidRequest
from api_schemas.examples import SEED_SCENARIO_REQUEST
from api_schemas.limits import Limits
from api_schemas.problem import PROBLEM_MEDIA_TYPE, PROBLEM_TYPES, Problem, ProblemFieldError
from api_schemas.request import (
    AccelerationHistory,
    Attitude,
    Drift,
    DriftTerm,
    OutputGrid,
    PredictionRequest,
    Site,
    parse_prediction_request,
)
from api_schemas.response import AxisSeries, Comparison, Health, Interval, Prediction

__all__ = [
    "DOCUMENT_VERSION",
    "CoreRequest",
    "encode_prediction",
    "invalid_request_from_core",
    "output_grid",
    "to_core_request",
    "FieldError",
    "InvalidRequest",
    "SEED_SCENARIO_REQUEST",
    "Limits",
    "PROBLEM_MEDIA_TYPE",
    "PROBLEM_TYPES",
    "Problem",
    "ProblemFieldError",
    "AccelerationHistory",
    "Attitude",
    "Drift",
    "DriftTerm",
    "OutputGrid",
    "PredictionRequest",
    "Site",
    "parse_prediction_request",
    "AxisSeries",
    "Comparison",
    "Health",
    "Interval",
    "Prediction",
]
