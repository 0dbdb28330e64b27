"""No input makes a 500: random JSON, and the seed request with one value replaced at random."""

from __future__ import annotations

import copy
import json
from typing import Any

import httpx
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from api_schemas import CoreRequest, InvalidRequest, Limits
from app.compute import tasks
from tests.api.conftest import load_vectors

SEED: dict[str, Any] = load_vectors()["horizon_1000s"]["request"]
LIMITS = Limits(max_output_points=2_000, max_samples=2_000, max_horizon_s=1.0e5)

json_scalars = (
    st.none()
    | st.booleans()
    | st.integers(min_value=-(2**70), max_value=2**70)
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=8)
)
json_values = st.recursive(
    json_scalars,
    lambda inner: (
        st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=12,
)


def _paths(node: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [prefix]
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node[:3]):
            out += _paths(v, (*prefix, i))
    return out


SEED_PATHS = _paths(SEED)[1:]


@st.composite
def mutated_seed(draw: st.DrawFn) -> dict[str, Any]:
    request = copy.deepcopy(SEED)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(SEED_PATHS))
        node: Any = request
        try:
            for part in path[:-1]:
                node = node[part]
            node[path[-1]] = draw(json_values)
        except (KeyError, IndexError, TypeError):
            pass
    return request


def _prepare(body: bytes) -> None:
    try:
        result = tasks.prepare(body, LIMITS)
    except InvalidRequest as exc:
        assert exc.errors, "an InvalidRequest names at least one field"
        for e in exc.errors:
            assert e.loc[0] == "body" and e.msg and e.type
        json.dumps([e.as_dict() for e in exc.errors])  # reportable as JSON
        return
    assert isinstance(result, CoreRequest)
    assert len(result.key) == 64


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(mutated_seed())
def test_mutated_seed_requests_validate_or_name_a_field(request: dict[str, Any]) -> None:
    _prepare(json.dumps(request).encode())


@settings(max_examples=200, deadline=None)
@given(json_values)
def test_arbitrary_json_is_rejected_cleanly(value: Any) -> None:
    _prepare(json.dumps(value).encode())


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=64))
def test_arbitrary_bytes_are_rejected_cleanly(body: bytes) -> None:
    _prepare(body)


@pytest.mark.anyio
async def test_mutated_requests_over_http_are_200_or_422(small_api: httpx.AsyncClient) -> None:
    """A fixed sample of mutations run end to end (validation and numerics) in-process."""
    examples: list[dict[str, Any]] = []

    @settings(max_examples=40, deadline=None, database=None, derandomize=True)
    @given(mutated_seed())
    def collect(request: dict[str, Any]) -> None:
        examples.append(request)

    collect()
    for request in examples:
        request.setdefault("output", {"t_end_s": 100.0, "step_s": 10.0})
        response = await small_api.post("/v1/predictions", content=json.dumps(request).encode())
        assert response.status_code in (200, 413, 422), response.text
