"""Property-based conformance: schemathesis generates requests from the OpenAPI document.

Whatever it sends (valid and invalid data), the server answers with a declared status, never a 5xx,
and its responses conform to the document. The same runs against a server configured with API
keys, from the document that server publishes (where a key is required): with the key, the
answers are the same; schemathesis' ``ignored_auth`` check also sends each case without it and
expects the 401.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import pytest
import schemathesis
from hypothesis import HealthCheck, settings

from app.main import create_app
from app.settings import Settings
from tests.e2e.conftest import LIMITED_SETTINGS, Server, start_server, stop_server

schema = schemathesis.openapi.from_dict(create_app().openapi())

API_KEY = "schemathesis-key-0123456789"
keyed_schema = schemathesis.openapi.from_dict(create_app(Settings(api_keys=API_KEY)).openapi())


@pytest.fixture(scope="module")
def keyed_server() -> Iterator[Server]:
    s = start_server(LIMITED_SETTINGS | {"GYRODRIFT_API_KEYS": API_KEY})
    yield s
    stop_server(s)


def _excluded(status: int) -> list[Any]:
    """The contract has rules across fields (increasing times, coverage) that a JSON schema cannot
    state, so schema-valid data may rightly be refused with 422; and a body over the size limit
    is refused with 413 whatever it holds (a rejection schemathesis does not count as one)."""
    excluded = [schemathesis.checks.positive_data_acceptance]
    if status == 413:
        excluded.append(schemathesis.checks.negative_data_rejection)
    return excluded


@schema.parametrize()
@settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
def test_no_input_makes_a_server_error(
    case: schemathesis.Case[Any], limited_server: Server
) -> None:
    response = case.call(base_url=limited_server.base_url, timeout=60)
    assert response.status_code < 500, (response.status_code, response.text[:500])
    case.validate_response(response, excluded_checks=_excluded(response.status_code))


@keyed_schema.parametrize()
@settings(max_examples=15, deadline=None, suppress_health_check=list(HealthCheck))
def test_with_api_keys_no_input_makes_a_server_error(
    case: schemathesis.Case[Any], keyed_server: Server
) -> None:
    response = case.call(base_url=keyed_server.base_url, timeout=60, headers={"X-API-Key": API_KEY})
    assert response.status_code < 500, (response.status_code, response.text[:500])
    assert response.status_code != 401, response.text[:300]
    case.validate_response(response, excluded_checks=_excluded(response.status_code))
