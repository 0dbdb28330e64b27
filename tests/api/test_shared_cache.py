"""The Redis layer: the circuit breaker, the layer over a real Redis, two apps sharing it.

The Redis tests use the machine's server (``GYRODRIFT_TEST_REDIS_URL``, default database 15 of
127.0.0.1:6379), each under a key prefix of its own. They skip when it does not answer, except
in CI (``CI`` set), where a missing Redis fails them: ``scripts/ensure-redis.sh`` provides one.
"""

from __future__ import annotations

import contextlib
import os
import time
import uuid
from collections.abc import AsyncIterator
from typing import Any

import httpx
import pytest
import redis
import redis.asyncio as aioredis

from app.cache.redis import CircuitBreaker, RedisByteCache
from app.cache.tiered import is_framed_document
from app.metrics import CACHE_LOOKUPS
from tests import ci
from tests.api.conftest import make_api
from tests.e2e.conftest import free_port

pytestmark = pytest.mark.anyio

REDIS_URL = os.environ.get("GYRODRIFT_TEST_REDIS_URL", "redis://127.0.0.1:6379/15")


def _redis_answers() -> bool:
    try:
        return bool(redis.Redis.from_url(REDIS_URL, socket_timeout=0.5).ping())
    except redis.RedisError:
        return False


_REDIS_UP = _redis_answers()
if not _REDIS_UP and ci.IN_CI:
    _NO_REDIS = f"no Redis answers at {REDIS_URL} (in CI: run scripts/ensure-redis.sh)"

    def requires_redis(test: Any) -> Any:
        """In CI a missing Redis is a failure of every Redis test, not a skip."""

        def fail(*args: Any, **kwargs: Any) -> None:
            pytest.fail(_NO_REDIS)

        fail.__name__ = test.__name__
        fail.__doc__ = test.__doc__
        return fail

else:
    requires_redis = pytest.mark.skipif(not _REDIS_UP, reason=f"no Redis answers at {REDIS_URL}")


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_breaker_opens_on_failure_probes_once_and_backs_off() -> None:
    clock = FakeClock()
    breaker = CircuitBreaker(retry_s=1.0, max_retry_s=3.0, clock=clock)
    assert breaker.allow() == "call" and breaker.state == "closed"
    breaker.record("call", ok=False)
    assert breaker.state == "open" and breaker.allow() is None
    clock.now += 1.0
    assert breaker.allow() == "probe"
    assert breaker.allow() is None  # one probe at a time
    breaker.record("probe", ok=False)  # failed probe: twice the back-off
    clock.now += 1.5
    assert breaker.allow() is None
    clock.now += 0.5
    assert breaker.allow() == "probe"
    breaker.record("probe", ok=False)  # 4 s, capped at 3 s
    clock.now += 3.0
    ticket = breaker.allow()
    assert ticket == "probe"
    breaker.record(ticket, ok=True)
    assert breaker.state == "closed" and breaker.allow() == "call"
    breaker.record("call", ok=False)  # back to the first back-off
    clock.now += 1.0
    assert breaker.allow() == "probe"


def test_cancelled_probe_gives_no_verdict() -> None:
    clock = FakeClock()
    breaker = CircuitBreaker(retry_s=1.0, clock=clock)
    breaker.record("call", ok=False)
    clock.now += 1.0
    assert breaker.allow() == "probe"
    breaker.record("probe", ok=None)
    assert breaker.state == "open" and breaker.allow() == "probe"


@pytest.fixture
async def prefix() -> AsyncIterator[str]:
    """A key prefix of this test's own; its keys are deleted afterwards."""
    name = f"gyrodrift-test:{uuid.uuid4().hex}:"
    yield name
    if not _REDIS_UP:
        return  # nothing was written (tests that need Redis did not run)
    client = aioredis.Redis.from_url(REDIS_URL)
    try:
        keys = [k async for k in client.scan_iter(match=f"{name}*")]
        if keys:
            await client.delete(*keys)
    finally:
        await client.aclose()


def _any_value(key: str, value: bytes) -> bool:
    return True


def _layer(url: str, prefix: str, **overrides: Any) -> RedisByteCache:
    options: dict[str, Any] = {
        "ttl_s": 60,
        "max_value_bytes": 1000,
        "timeout_s": 0.25,
        "retry_s": 0.2,
        "prefix": prefix,
        "validate": _any_value,
    }
    return RedisByteCache(url, **(options | overrides))


@pytest.mark.redis
@requires_redis
async def test_layer_stores_with_ttl_and_bounds_values(prefix: str) -> None:
    layer = _layer(REDIS_URL, prefix)
    try:
        assert await layer.get("k1") is None
        assert await layer.put("k1", b"value one")
        assert await layer.get("k1") == b"value one"
        assert not await layer.put("big", b"x" * 1001)  # over max_value_bytes: not stored
        assert await layer.get("big") is None
        raw = aioredis.Redis.from_url(REDIS_URL)
        try:
            ttl = await raw.ttl(f"{prefix}prediction:k1")
            assert 50 < ttl <= 60
            assert await raw.exists(f"{prefix}prediction:big") == 0
        finally:
            await raw.aclose()
        assert await layer.ping() and layer.available
    finally:
        await layer.close()


async def test_dead_redis_costs_nothing_once_the_breaker_is_open(prefix: str) -> None:
    layer = _layer(f"redis://127.0.0.1:{free_port()}/0", prefix)  # nothing listens there
    try:
        assert await layer.get("k") is None
        assert not layer.available
        started = time.perf_counter()
        for _ in range(100):
            assert await layer.get("k") is None
            await layer.put("k", b"v")
        assert (time.perf_counter() - started) / 200 < 0.001  # no I/O while open
        assert not await layer.ping()
    finally:
        await layer.close()


def _app(url: str, prefix: str) -> contextlib.AbstractAsyncContextManager[httpx.AsyncClient]:
    """An app of its own over Redis at ``url``, under the test's key prefix: its memory cache
    and its part of Redis start empty, so the plain seed request is a miss at first."""
    return make_api(redis_url=url, redis_key_prefix=prefix, redis_retry_s=0.2)


@pytest.mark.redis
@requires_redis
async def test_a_result_computed_by_one_app_is_a_redis_hit_on_another(
    prefix: str, seed_request: dict[str, Any]
) -> None:
    async with (
        _app(REDIS_URL, prefix) as a,
        _app(REDIS_URL, prefix) as b,
        _app(REDIS_URL, prefix) as c,
    ):
        first = await a.post("/v1/predictions", json=seed_request)
        assert first.status_code == 200 and first.headers["x-cache"] == "miss"
        assert "x-cache-layer" not in first.headers
        on_b = await b.post("/v1/predictions", json=seed_request)
        assert on_b.headers["x-cache"] == "hit" and on_b.headers["x-cache-layer"] == "redis"
        assert on_b.content == first.content
        again_b = await b.post("/v1/predictions", json=seed_request)
        assert again_b.headers["x-cache-layer"] == "memory"  # copied into B's LRU
        key = first.json()["id"]
        got = await c.get(f"/v1/predictions/{key}")
        assert got.status_code == 200 and got.headers["x-cache-layer"] == "redis"
        assert got.content == first.content
        ready = await c.get("/readyz")
        assert ready.json() == {"status": "ok", "checks": {"workers": "ok", "redis": "ok"}}


async def test_unreachable_redis_is_degraded_but_serves(
    prefix: str, seed_request: dict[str, Any]
) -> None:
    url = f"redis://127.0.0.1:{free_port()}/0"
    async with _app(url, prefix) as api:
        first = await api.post("/v1/predictions", json=seed_request)
        assert first.status_code == 200 and first.headers["x-cache"] == "miss"
        second = await api.post("/v1/predictions", json=seed_request)
        assert second.headers["x-cache-layer"] == "memory"
        key = first.json()["id"]
        assert (await api.get(f"/v1/predictions/{key}")).status_code == 200
        ready = await api.get("/readyz")
        assert ready.status_code == 200
        assert ready.json() == {
            "status": "degraded",
            "checks": {"workers": "ok", "redis": "failing"},
        }


async def test_an_id_that_cannot_be_a_key_is_not_looked_up(api: httpx.AsyncClient) -> None:
    service = api.app.state.service  # type: ignore[attr-defined]
    assert await service.lookup("x" * 64) is None
    assert await service.lookup("A" * 64) is None


def _lookups(result: str) -> float:
    return CACHE_LOOKUPS.labels("redis", result)._value.get()  # type: ignore[no-any-return]


KEY = "ab" * 32


def test_a_prediction_document_is_recognised_by_its_id_and_framing() -> None:
    good = b'{"id":"' + KEY.encode() + b'","method":"analytic","t_s":[0.0]}'
    assert is_framed_document(KEY, good)
    for bad in (
        b"garbage",
        b"",
        good[:-1],  # cut short
        good.replace(KEY.encode(), b"cd" * 32),  # another key's document
        b'{"id":"' + KEY.encode() + b'"}',  # no members after the id
        b' {"id":"' + KEY.encode() + b'","m":1}',
        b'{"id":"' + KEY.encode() + b'x","m":1}',
    ):
        assert not is_framed_document(KEY, bad), bad
    assert not is_framed_document("é" * 64, good)


@pytest.mark.redis
@requires_redis
async def test_garbage_and_wrong_types_in_redis_are_misses_and_leave_the_breaker_closed(
    prefix: str,
) -> None:
    layer = _layer(REDIS_URL, prefix, validate=is_framed_document)
    raw = aioredis.Redis.from_url(REDIS_URL)
    try:
        good = b'{"id":"' + KEY.encode() + b'","t_s":[0.0]}'
        assert await layer.put(KEY, good) and await layer.get(KEY) == good
        invalid_before = _lookups("invalid")
        await raw.set(f"{prefix}prediction:{KEY}", b"not a document")
        assert await layer.get(KEY) is None
        assert await raw.exists(f"{prefix}prediction:{KEY}") == 0  # a bad entry is deleted
        other = "cd" * 32
        await raw.set(f"{prefix}prediction:{other}", good)  # KEY's document under another key
        assert await layer.get(other) is None
        wrong = "ef" * 32
        for _ in range(3):
            await raw.hset(f"{prefix}prediction:{wrong}", "field", "value")  # GET: WRONGTYPE
            assert await layer.get(wrong) is None
            assert layer.available  # Redis answered: no reason to skip it for other keys
        assert _lookups("invalid") - invalid_before == 1 + 1 + 3  # garbage, foreign, wrong types
        await raw.hset(f"{prefix}prediction:{wrong}", "field", "value")
        assert await layer.put(wrong, good.replace(KEY.encode(), wrong.encode()))  # overwrites
        assert await layer.get(wrong) is not None
        assert await layer.get(KEY) is None and layer.available
    finally:
        await raw.aclose()
        await layer.close()


@pytest.mark.redis
@requires_redis
async def test_a_bad_redis_entry_is_not_served_and_is_overwritten_by_the_computed_result(
    prefix: str, seed_request: dict[str, Any]
) -> None:
    raw = aioredis.Redis.from_url(REDIS_URL)
    try:
        async with _app(REDIS_URL, prefix) as a:
            first = await a.post("/v1/predictions", json=seed_request)
        assert first.status_code == 200
        key = first.json()["id"]
        redis_key = f"{prefix}prediction:{key}"
        for bad in ("garbage", "hash"):
            await raw.delete(redis_key)
            if bad == "garbage":
                await raw.set(redis_key, b"garbage, not JSON")
            else:
                await raw.hset(redis_key, "id", key)
            async with _app(REDIS_URL, prefix) as b:
                by_id = await b.get(f"/v1/predictions/{key}")
                assert by_id.status_code == 404, bad
                await raw.delete(redis_key)
                if bad == "garbage":
                    await raw.set(redis_key, b"garbage, not JSON")
                else:
                    await raw.hset(redis_key, "id", key)
                again = await b.post("/v1/predictions", json=seed_request)
                assert again.status_code == 200, bad
                assert again.headers["x-cache"] == "miss"  # computed, not served from Redis
                assert again.content == first.content
                assert await raw.get(redis_key) == first.content  # overwritten
                from_memory = await b.post("/v1/predictions", json=seed_request)
                assert from_memory.headers["x-cache-layer"] == "memory"
                assert from_memory.content == first.content
                ready = await b.get("/readyz")
                assert ready.json()["checks"]["redis"] == "ok"
    finally:
        await raw.aclose()
