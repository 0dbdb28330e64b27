"""The HTTP contract of gyrodrift (v1): pydantic request/response models, units at the edge.

Data flows one way: request JSON -> :func:`parse_prediction_request` (validated) ->
:func:`to_core_request` (SI core inputs, :func:`cache_key`, the work estimate) -> ``core`` ->
:func:`encode_prediction` (JSON bytes, from the models of ``api_schemas.response``).
This package imports ``core``, never ``app``.
"""

from api_schemas.cache_key import DOCUMENT_VERSION, cache_key
from api_schemas.encode import encode_prediction, is_prediction_document
from api_schemas.errors import FieldError, InvalidRequest, invalid_request_from_core
from api_schemas.examples import SEED_SCENARIO_REQUEST
from api_schemas.histories import ParsedHistory, StoredHistory, parse_history_csv
from api_schemas.jobs import Job, JobRequest, SweepRequest, SweepResult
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
from api_schemas.to_core import CoreRequest, output_grid, to_core_request

__all__ = [
    "ParsedHistory",
    "StoredHistory",
    "parse_history_csv",
    "Job",
    "JobRequest",
    "SweepRequest",
    "SweepResult",
    "DOCUMENT_VERSION",
    "cache_key",
    "CoreRequest",
    "encode_prediction",
    "is_prediction_document",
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
