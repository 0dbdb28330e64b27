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

from api_schemas.identification.encode import (
    encode_identification,
    encode_test_plan,
    is_identification_document,
    ypr_deg,
)
from api_schemas.identification.request import (
    IDENTIFICATION_VERSION,
    MAX_EXPERIMENTS,
    IdentificationRequest,
    TestPlanRequest,
    parse_identification_request,
    parse_test_plan_request,
)
from api_schemas.identification.response import Identification, TestPlan
from api_schemas.identification.to_core import (
    CoreIdentification,
    IdentificationKind,
    identification_invalid_request,
    to_core_identification,
)

__all__ = [
    "IdentificationKind",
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
    # Private, but imported by tests/api/test_identifications.py and bench/identification.py.
    "ypr_deg",
]
