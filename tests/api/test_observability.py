"""/metrics in the Prometheus format, the request id, one JSON access-log line per request."""

from __future__ import annotations

import copy
import json
import logging
from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from prometheus_client.parser import text_string_to_metric_families

from app.logs import JsonFormatter

pytestmark = pytest.mark.anyio


def _samples(text: str) -> dict[tuple[str, frozenset[tuple[str, str]]], float]:
    return {
        (s.name, frozenset(s.labels.items())): s.value
        for family in text_string_to_metric_families(text)
        for s in family.samples
    }


async def _metrics(api: httpx.AsyncClient) -> dict[tuple[str, frozenset[tuple[str, str]]], float]:
    response = await api.get("/metrics")
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/plain; version=")
    return _samples(response.text)


def _value(samples: dict[Any, float], name: str, **labels: str) -> float:
    return samples.get((name, frozenset(labels.items())), 0.0)


async def test_metrics_count_requests_cache_and_compute(
    own_api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    api = own_api  # an empty cache: the first request is a miss
    request = copy.deepcopy(seed_request)
    request["method"] = "analytic"
    request["output"] = {"t_end_s": 1000.0, "step_s": 10.0}
    before = await _metrics(api)
    first = await api.post("/v1/predictions", json=request)
    second = await api.post("/v1/predictions", json=request)
    bad = await api.post("/v1/predictions", json={"site": 1})
    key = first.json()["id"]
    assert (await api.get(f"/v1/predictions/{key}")).status_code == 200
    assert (await api.get("/nowhere/at/all")).status_code == 404
    after = await _metrics(api)
    assert (first.status_code, second.status_code, bad.status_code) == (200, 200, 422)

    def delta(name: str, **labels: str) -> float:
        return _value(after, name, **labels) - _value(before, name, **labels)

    post = {"method": "POST", "route": "/v1/predictions"}
    assert delta("gyrodrift_http_requests_total", status="200", **post) == 2
    assert delta("gyrodrift_http_requests_total", status="422", **post) == 1
    by_id = {"method": "GET", "route": "/v1/predictions/{id}", "status": "200"}
    assert delta("gyrodrift_http_requests_total", **by_id) == 1  # the template, not the id
    assert delta("gyrodrift_http_requests_total", method="GET", route="<unmatched>", status="404")
    assert delta("gyrodrift_http_request_duration_seconds_count", **post) == 3
    assert delta("gyrodrift_cache_lookups_total", layer="memory", result="hit") == 2
    assert delta("gyrodrift_cache_lookups_total", layer="memory", result="miss") >= 1
    assert delta("gyrodrift_compute_duration_seconds_count", method="analytic") == 1
    assert delta("gyrodrift_compute_duration_seconds_sum", method="analytic") > 0
    assert delta("gyrodrift_analytic_intervals_count") == 1
    intervals = len(first.json()["intervals"])
    assert delta("gyrodrift_analytic_intervals_sum") == intervals
    assert _value(after, "gyrodrift_http_requests_in_flight") == 1  # this /metrics call
    assert _value(after, "gyrodrift_cache_memory_bytes") > 0


@pytest.fixture
def access_lines() -> Iterator[list[dict[str, Any]]]:
    """Access-log lines as the JSON formatter writes them."""
    lines: list[dict[str, Any]] = []
    formatter = JsonFormatter()

    class Collect(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            lines.append(json.loads(formatter.format(record)))

    handler = Collect()
    logger = logging.getLogger("gyrodrift.access")
    logger.addHandler(handler)
    try:
        yield lines
    finally:
        logger.removeHandler(handler)


async def test_one_json_line_per_request_with_the_request_id(
    own_api: httpx.AsyncClient, seed_request: dict[str, Any], access_lines: list[dict[str, Any]]
) -> None:
    api = own_api  # an empty cache: the first request is a miss
    request = copy.deepcopy(seed_request)
    request["output"] = {"t_end_s": 100.0, "step_s": 10.0}
    sent = "bench-7:run/42"
    miss = await api.post("/v1/predictions", json=request, headers={"X-Request-ID": sent})
    hit = await api.post("/v1/predictions", json=request)
    assert miss.headers["x-request-id"] == sent
    generated = hit.headers["x-request-id"]
    assert len(generated) == 32 and int(generated, 16) >= 0
    assert len(access_lines) == 2
    first, second = access_lines
    assert set(first) >= {"time", "level", "request_id", "method", "route", "status", "duration_ms"}
    assert (first["request_id"], first["status"], first["cache_layer"]) == (sent, 200, None)
    assert (first["method"], first["route"], first["level"]) == ("POST", "/v1/predictions", "info")
    assert first["duration_ms"] > 0 and first["time"].endswith("+00:00")
    assert (second["request_id"], second["cache_layer"]) == (generated, "memory")


@pytest.mark.parametrize(
    ("sent", "expected"),
    [
        ("  abc-123  ", "abc-123"),
        ("x" * 300, "x" * 128),
        ("has space", None),
        ('quote"d', None),
        ("", None),
        ("\u00e9t\u00e9", None),
    ],
)
async def test_client_request_ids_are_validated_and_trimmed(
    api: httpx.AsyncClient, sent: str, expected: str | None
) -> None:
    response = await api.get("/healthz", headers={"X-Request-ID": sent.encode()})
    echoed = response.headers["x-request-id"]
    if expected is None:
        assert echoed != sent.strip() and len(echoed) == 32
    else:
        assert echoed == expected


async def test_problems_carry_the_request_id_too(api: httpx.AsyncClient) -> None:
    response = await api.post("/v1/predictions", json=[], headers={"X-Request-ID": "r-1"})
    assert response.status_code == 422 and response.headers["x-request-id"] == "r-1"
