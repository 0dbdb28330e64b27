"""Two uvicorn replicas sharing a private Redis over real connections; Redis lost and restored.

The Redis server is this module's own (``tests.e2e.redis_server``), on a free port, so stopping
and restarting it disturbs nothing else.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from api_schemas import SEED_SCENARIO_REQUEST
from tests import ci
from tests.e2e.conftest import Server, start_server, stop_server
from tests.e2e.redis_server import REDIS_SERVER, RedisServer

pytestmark = [
    pytest.mark.redis,
    # In CI a missing redis-server is a failure (scripts/ensure-redis.sh installs it), not a skip.
    pytest.mark.skipif(REDIS_SERVER is None and not ci.IN_CI, reason="redis-server is not on PATH"),
]


@pytest.fixture(scope="module")
def redis_server() -> Iterator[RedisServer]:
    server = RedisServer()
    server.start()
    yield server
    server.close()


@pytest.fixture(scope="module")
def replicas(redis_server: RedisServer) -> Iterator[tuple[Server, Server]]:
    env = {
        "GYRODRIFT_COMPUTE_PROCESSES": "1",
        "GYRODRIFT_REDIS_URL": redis_server.url,
        "GYRODRIFT_REDIS_RETRY_S": "0.2",
    }
    a = start_server(env)
    try:
        b = start_server(env)
    except BaseException:
        stop_server(a)
        raise
    yield a, b
    stop_server(a)
    stop_server(b)


def _request(latitude_deg: float) -> dict[str, Any]:
    request = copy.deepcopy(SEED_SCENARIO_REQUEST)
    request["site"]["latitude_deg"] = latitude_deg
    return request


def _post(server: Server, request: dict[str, Any]) -> httpx.Response:
    response = httpx.post(f"{server.base_url}/v1/predictions", json=request, timeout=60)
    assert response.status_code == 200, response.text[:500]
    return response


def _ready(server: Server) -> dict[str, Any]:
    response = httpx.get(f"{server.base_url}/readyz", timeout=5)
    assert response.status_code == 200, response.text
    body: dict[str, Any] = response.json()
    return body


def test_a_result_computed_on_a_is_a_redis_hit_on_b(replicas: tuple[Server, Server]) -> None:
    a, b = replicas
    request = _request(31.5)
    computed = _post(a, request)
    assert computed.headers["x-cache"] == "miss"
    shared = _post(b, request)
    assert (shared.headers["x-cache"], shared.headers["x-cache-layer"]) == ("hit", "redis")
    assert shared.content == computed.content
    local = _post(b, request)
    assert local.headers["x-cache-layer"] == "memory"
    key = computed.json()["id"]
    fetched = httpx.get(f"{b.base_url}/v1/predictions/{key}", timeout=10)
    assert fetched.status_code == 200 and fetched.content == computed.content
    assert _ready(a) == {"status": "ok", "checks": {"workers": "ok", "redis": "ok"}}


def test_redis_stopped_then_restarted(
    replicas: tuple[Server, Server], redis_server: RedisServer
) -> None:
    a, b = replicas
    before = _request(32.5)
    cached = _post(a, before)
    key = cached.json()["id"]

    redis_server.stop()
    try:
        statuses = []
        for k in range(6):  # new work, and work A has in memory, on both replicas
            for server in (a, b):
                r = httpx.post(
                    f"{server.base_url}/v1/predictions", json=_request(33.5 + k), timeout=60
                )
                statuses.append(r.status_code)
        assert statuses == [200] * 12
        from_memory = _post(a, before)
        assert from_memory.headers["x-cache-layer"] == "memory"
        assert httpx.get(f"{a.base_url}/v1/predictions/{key}", timeout=10).status_code == 200
        missing_on_b = httpx.get(f"{b.base_url}/v1/predictions/{key}", timeout=10)
        assert missing_on_b.status_code == 404  # only Redis had it for B: a 404, not a 5xx
        for server in (a, b):
            assert _ready(server) == {
                "status": "degraded",
                "checks": {"workers": "ok", "redis": "failing"},
            }
    finally:
        redis_server.start()

    deadline = time.monotonic() + 15.0
    while time.monotonic() < deadline:
        if all(_ready(s)["status"] == "ok" for s in (a, b)):
            break
        time.sleep(0.2)
    assert [_ready(s)["status"] for s in (a, b)] == ["ok", "ok"]
    # Redis came back empty; the replicas write to it and read from it again.
    after = _request(39.5)
    assert _post(a, after).headers["x-cache"] == "miss"
    again = _post(b, after)
    assert (again.headers["x-cache"], again.headers["x-cache-layer"]) == ("hit", "redis")
