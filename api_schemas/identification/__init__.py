"""The v1 identification contract: ``POST /v1/identifications`` and ``POST /v1/test-plans``.

The names the service, the tests and the benches import, from the package's modules.
"""

from api_schemas.identification.request import (
    IDENTIFICATION_VERSION,
    MAX_EXPERIMENTS,
    CoreIdentification,
    Identification,
    IdentificationRequest,
    TestPlan,
    TestPlanRequest,
    _ypr_deg,
    encode_identification,
    encode_test_plan,
    identification_invalid_request,
    is_identification_document,
    parse_identification_request,
    parse_test_plan_request,
    to_core_identification,
)

__all__ = [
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
    "_ypr_deg",
]
