"""Caching by parameter hash: ids, hit/miss, ETag and If-None-Match, single-flight, the LRU."""

from __future__ import annotations

import asyncio
import copy
import hashlib
import json
import math
from typing import Any

import httpx
import pytest

from app.cache.tiered import LruByteCache, SingleFlight, TieredCache
from app.main import create_app
from app.metrics import COMPUTE_DURATION
from app.settings import Settings
from tests.api.conftest import serving

pytestmark = pytest.mark.anyio


@pytest.fixture
def api(own_api: httpx.AsyncClient) -> httpx.AsyncClient:
    """Each test here starts from an empty cache: an app of its own."""
    return own_api


def _fresh(seed_request: dict[str, Any], latitude_deg: float = 47.23) -> dict[str, Any]:
    """The seed request on a short grid (at another latitude where a test needs two requests,
    hence two cache entries, of the same size)."""
    request = copy.deepcopy(seed_request)
    request["site"]["latitude_deg"] = latitude_deg
    request["output"] = {"t_end_s": 100.0, "step_s": 10.0}
    return request


async def _post(api: httpx.AsyncClient, request: dict[str, Any]) -> httpx.Response:
    response = await api.post("/v1/predictions", json=request)
    assert response.status_code == 200, response.text
    return response


async def test_second_request_is_a_hit_with_identical_bytes(
    api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    request = _fresh(seed_request)
    first = await _post(api, request)
    second = await _post(api, request)
    assert first.headers["x-cache"] == "miss"
    assert second.headers["x-cache"] == "hit"
    assert first.content == second.content
    key = first.json()["id"]
    assert len(key) == 64 and int(key, 16) >= 0
    assert first.headers["etag"] == f'"{key}"'
    assert first.headers["content-location"] == f"/v1/predictions/{key}"


async def test_defaults_written_out_share_the_id(
    api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    minimal = _fresh(seed_request)
    del minimal["tolerance"], minimal["compare"], minimal["site"]["height_m"]
    explicit = copy.deepcopy(minimal) | {
        "tolerance": 0.01,
        "compare": False,
        "representation": "liouville",
        "earth_rate_rad_s": 7.292115e-5,
        "gravity_m_s2": None,
        "acceleration": None,
    }
    explicit["site"]["height_m"] = 0
    explicit["drift"] |= {"rate_unit": "rad/s", "acceleration_unit": "m/s^2"}
    a = await _post(api, minimal)
    b = await _post(api, explicit)
    assert a.json()["id"] == b.json()["id"]
    assert b.headers["x-cache"] == "hit"


async def test_reordered_terms_and_regular_vs_explicit_grid_share_the_id(
    api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    a = _fresh(seed_request)
    b = copy.deepcopy(a)
    b["drift"]["terms"].reverse()
    b["output"] = {"t_s": [10.0 * k for k in range(11)]}
    assert (await _post(api, a)).json()["id"] == (await _post(api, b)).json()["id"]


async def test_units_that_convert_equal_share_the_id(
    api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    si = _fresh(seed_request)
    si["drift"]["terms"] = [{"powers": [0, 0, 0], "coefficients": [1e-6, -8e-7, 5e-7]}]
    per_deg_h = math.pi / 180 / 3600

    def deg_h(k: float) -> float:
        # The deg/h value whose conversion at the edge gives back exactly k rad/s.
        guess = k / per_deg_h
        for _ in range(64):
            if guess * per_deg_h == k:
                return guess
            guess = math.nextafter(guess, math.inf if guess * per_deg_h < k else -math.inf)
        pytest.fail(f"no deg/h float converts exactly to {k!r}: pick other coefficients")

    dh = copy.deepcopy(si)
    dh["drift"]["rate_unit"] = "deg/h"
    dh["drift"]["terms"][0]["coefficients"] = [deg_h(k) for k in (1e-6, -8e-7, 5e-7)]
    assert (await _post(api, si)).json()["id"] == (await _post(api, dh)).json()["id"]


async def test_tolerance_does_not_split_numerical_results(
    api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    a = _fresh(seed_request) | {"method": "numerical", "tolerance": 0.01}
    b = copy.deepcopy(a) | {"tolerance": 0.003, "representation": "auto"}
    c = copy.deepcopy(a) | {"method": "analytic"}
    d = copy.deepcopy(c) | {"tolerance": 0.003}
    ids = [(await _post(api, r)).json()["id"] for r in (a, b, c, d)]
    assert ids[0] == ids[1]
    assert len({ids[0], ids[2], ids[3]}) == 3


async def test_id_is_sha256_hex_and_changes_with_any_input(
    api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    base = _fresh(seed_request)
    variants = [copy.deepcopy(base) for _ in range(4)]
    variants[1]["site"]["height_m"] = 1.0
    variants[2]["attitude"]["yaw_deg"] = 30.000001
    variants[3]["earth_rate_rad_s"] = 7.2921e-5
    ids = [(await _post(api, r)).json()["id"] for r in variants]
    assert len(set(ids)) == 4
    assert all(len(i) == len(hashlib.sha256().hexdigest()) for i in ids)


async def test_get_by_id_and_if_none_match(
    api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    posted = await _post(api, _fresh(seed_request))
    key = posted.json()["id"]
    got = await api.get(f"/v1/predictions/{key}")
    assert got.status_code == 200
    assert got.content == posted.content
    assert got.headers["etag"] == f'"{key}"'
    assert got.headers["x-cache"] == "hit"
    for header in (f'"{key}"', key, f'W/"{key}"', f'"other", "{key}"', "*"):
        not_modified = await api.get(f"/v1/predictions/{key}", headers={"If-None-Match": header})
        assert not_modified.status_code == 304, header
        assert not_modified.content == b""
        assert not_modified.headers["etag"] == f'"{key}"'
    other = await api.get(f"/v1/predictions/{key}", headers={"If-None-Match": '"abc"'})
    assert other.status_code == 200


async def test_unknown_id_is_404_problem(api: httpx.AsyncClient) -> None:
    for key in ("0" * 64, "not-a-hash", "x" * 5000):
        response = await api.get(f"/v1/predictions/{key}")
        assert response.status_code == 404
        assert response.headers["content-type"] == "application/problem+json"
        problem = response.json()
        assert problem["status"] == 404 and problem["title"]
        assert "x" * 100 not in response.text


def _computations() -> float:
    """Predictions computed by this process so far (the compute-time histogram's count)."""
    return sum(
        sample.value
        for metric in COMPUTE_DURATION.collect()
        for sample in metric.samples
        if sample.name.endswith("_count")
    )


async def test_identical_concurrent_requests_compute_once(
    api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    service = api.app.state.service  # type: ignore[attr-defined]
    request = _fresh(seed_request)
    request["output"] = {"t_end_s": 1000.0, "step_s": 1.0}
    before = _computations()
    responses = await asyncio.gather(*(api.post("/v1/predictions", json=request) for _ in range(8)))
    assert {r.status_code for r in responses} == {200}
    assert len({r.content for r in responses}) == 1
    assert _computations() - before == 1
    assert len(service.flights) == 0


async def test_lru_is_bounded_in_bytes_and_evicts_least_recent() -> None:
    cache = LruByteCache(max_bytes=10, max_entry_bytes=10)
    await cache.put("a", b"1234")
    await cache.put("b", b"5678")
    assert await cache.get("a") == b"1234"  # a is now the most recent
    await cache.put("c", b"90ab")  # 12 bytes > 10: evicts b
    assert await cache.get("b") is None
    assert await cache.get("a") == b"1234" and await cache.get("c") == b"90ab"
    assert cache.size_bytes == 8 and len(cache) == 2
    await cache.put("huge", b"x" * 11)  # larger than the bound: not stored, nothing evicted
    assert await cache.get("huge") is None and len(cache) == 2
    await cache.put("a", b"12")  # replacing a value re-counts its size
    assert cache.size_bytes == 6


async def test_no_single_entry_takes_more_than_an_eighth_of_the_lru() -> None:
    cache = LruByteCache(max_bytes=800)
    assert cache.max_entry_bytes == 100
    for k in range(8):
        assert await cache.put(f"k{k}", bytes(100))
    assert not await cache.put("big", bytes(101))  # would have evicted one at least: refused
    assert await cache.get("big") is None
    assert len(cache) == 8 and cache.size_bytes == 800
    assert all([await cache.get(f"k{k}") is not None for k in range(8)])
    assert LruByteCache(800, max_entry_bytes=500).max_entry_bytes == 500
    assert LruByteCache(800, max_entry_bytes=5000).max_entry_bytes == 800  # never above the bound


async def test_tiered_put_says_whether_any_layer_stored() -> None:
    tiered = TieredCache(LruByteCache(800))
    assert await tiered.put("a", bytes(100)) is True
    assert await tiered.put("b", bytes(101)) is False
    assert (await tiered.lookup("a")) is not None and (await tiered.lookup("b")) is None


async def test_a_result_too_large_to_cache_is_served_uncached_and_evicts_nothing(
    seed_request: dict[str, Any],
) -> None:
    small = [_fresh(seed_request), _fresh(seed_request, 32.5)]  # two entries of one size
    big = _fresh(seed_request)
    big["output"] = {"t_end_s": 1000.0, "step_s": 0.5}
    async with serving(create_app(Settings(compute_processes=0))) as scratch:
        sizes = [len((await _post(scratch, r)).content) for r in (*small, big)]
    assert sizes[2] > 8 * (sizes[0] + sizes[1]), sizes
    # Room for the big result (so that, unbounded per entry, storing it evicts the small ones),
    # and an entry bound, 1/8 of that, holding both small ones but not the big one.
    settings = Settings(compute_processes=0, cache_bytes=sizes[2] + sizes[0] // 2)
    async with serving(create_app(settings)) as api:
        for r in small:
            first = await _post(api, r)
            assert first.headers["x-cache"] == "miss" and first.headers["x-cache-stored"] == "yes"
        computed = await _post(api, big)
        assert computed.headers["x-cache"] == "miss"
        assert computed.headers["x-cache-stored"] == "no"
        assert len(computed.content) == sizes[2]
        for r in small:  # still there
            again = await _post(api, r)
            assert again.headers["x-cache-layer"] == "memory"
            assert "x-cache-stored" not in again.headers
        assert (await _post(api, big)).headers["x-cache"] == "miss"  # computed again
        by_id = await api.get(f"/v1/predictions/{computed.json()['id']}")
        assert by_id.status_code == 404


async def test_a_repeated_body_is_answered_without_parsing_and_recomputed_once_evicted(
    seed_request: dict[str, Any], monkeypatch: pytest.MonkeyPatch
) -> None:
    from app.compute import tasks

    prepared: list[int] = []
    real_prepare = tasks.prepare

    def counting_prepare(body: bytes, limits: Any) -> Any:
        prepared.append(len(body))
        return real_prepare(body, limits)

    monkeypatch.setattr(tasks, "prepare", counting_prepare)
    request = _fresh(seed_request)
    body = json.dumps(request).encode()
    headers = {"content-type": "application/json"}
    app = create_app(Settings(compute_processes=0))
    async with serving(app) as api:
        prepared.clear()  # the warm-up at start prepares a request of its own
        first = await api.post("/v1/predictions", content=body, headers=headers)
        second = await api.post("/v1/predictions", content=body, headers=headers)
        assert (first.headers["x-cache"], second.headers["x-cache"]) == ("miss", "hit")
        assert first.content == second.content and len(prepared) == 1  # not parsed again
        # The same request written otherwise is parsed, and shares the id.
        spaced = await api.post("/v1/predictions", content=json.dumps(request, indent=1))
        assert spaced.headers["x-cache"] == "hit" and len(prepared) == 2
        # Evicted: the remembered key misses, and the body is parsed and computed again.
        app.state.service.cache.memory._items.clear()
        third = await api.post("/v1/predictions", content=body, headers=headers)
        assert third.headers["x-cache"] == "miss" and third.content == first.content
        assert len(prepared) == 3


async def test_single_flight_shares_results_and_errors() -> None:
    flights = SingleFlight()
    started = 0
    gate = asyncio.Event()

    async def compute() -> bytes:
        nonlocal started
        started += 1
        await gate.wait()
        return b"result"

    waiters = [asyncio.ensure_future(flights.run("k", compute)) for _ in range(5)]
    await asyncio.sleep(0)
    waiters[0].cancel()  # one caller leaving does not cancel the computation for the others
    gate.set()
    results = await asyncio.gather(*waiters[1:])
    assert started == 1
    assert [r[0] for r in results] == [b"result"] * 4
    assert [r[1] for r in results] == [False] * 4  # the leader was the cancelled one
    assert len(flights) == 0

    async def fail() -> bytes:
        raise ValueError("boom")

    for _ in range(2):  # a failure is not remembered
        with pytest.raises(ValueError, match="boom"):
            await flights.run("k", fail)
