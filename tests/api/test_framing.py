"""Request framing in process: media type, charset and content coding (415), transfer coding
(501), the body deadline (408). The same over a real socket: tests/e2e/test_timeouts.py.
"""

from __future__ import annotations

import asyncio
import gzip
import json
import time
from collections.abc import AsyncIterator
from typing import Any

import httpx
import pytest

from app.main import create_app
from app.settings import Settings
from tests.api.conftest import serving

pytestmark = pytest.mark.anyio


def _body(seed_request: dict[str, Any]) -> bytes:
    request = dict(seed_request) | {"output": {"t_end_s": 100.0, "step_s": 10.0}}
    return json.dumps(request).encode()


def _is_problem(response: httpx.Response, status: int) -> dict[str, Any]:
    assert response.status_code == status, response.text
    assert response.headers["content-type"] == "application/problem+json"
    problem: dict[str, Any] = response.json()
    assert problem["status"] == status and problem["title"] and problem["detail"]
    return problem


@pytest.mark.parametrize("coding", ["gzip", "GZIP", "deflate", "br", "gzip, identity", "x-y"])
async def test_a_content_encoded_body_is_415(
    api: httpx.AsyncClient, seed_request: dict[str, Any], coding: str
) -> None:
    content = gzip.compress(_body(seed_request))
    response = await api.post(
        "/v1/predictions",
        content=content,
        headers={"content-type": "application/json", "content-encoding": coding},
    )
    problem = _is_problem(response, 415)
    assert problem["type"] == "urn:gyrodrift:problem:unsupported-media-type"
    assert "Content-Encoding" in problem["detail"]


async def test_identity_content_encoding_is_plain_json(
    api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    response = await api.post(
        "/v1/predictions",
        content=_body(seed_request),
        headers={"content-type": "application/json", "content-encoding": "identity"},
    )
    assert response.status_code == 200, response.text


@pytest.mark.parametrize(
    ("charset", "encoding"),
    [("utf-16", "utf-16"), ("UTF-16LE", "utf-16-le"), ("latin-1", "latin-1"), ('"utf-32"', None)],
)
async def test_a_charset_other_than_utf8_is_415(
    api: httpx.AsyncClient, seed_request: dict[str, Any], charset: str, encoding: str | None
) -> None:
    text = _body(seed_request).decode()
    content = text.encode(encoding) if encoding else text.encode("utf-32")
    response = await api.post(
        "/v1/predictions",
        content=content,
        headers={"content-type": f"application/json; charset={charset}"},
    )
    problem = _is_problem(response, 415)
    assert problem["type"] == "urn:gyrodrift:problem:unsupported-media-type"
    assert "UTF-8" in problem["detail"]


@pytest.mark.parametrize(
    "content_type",
    [
        "application/json; charset=UTF-8",
        'application/json; charset="utf-8"',
        "application/json;charset=us-ascii",
        "application/json; version=1",
        "",  # empty: as if missing, taken as JSON
        "   ",
    ],
)
async def test_utf8_and_unspecified_bodies_are_accepted(
    api: httpx.AsyncClient, seed_request: dict[str, Any], content_type: str
) -> None:
    response = await api.post(
        "/v1/predictions", content=_body(seed_request), headers={"content-type": content_type}
    )
    assert response.status_code == 200, response.text


async def test_an_empty_content_type_with_a_body_that_is_not_json_is_422(
    api: httpx.AsyncClient,
) -> None:
    response = await api.post("/v1/predictions", content=b"a=1&b=2", headers={"content-type": ""})
    _is_problem(response, 422)


async def test_two_content_types_are_415(
    api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    response = await api.post(
        "/v1/predictions",
        content=_body(seed_request),
        headers=[("content-type", "application/json"), ("content-type", "text/plain")],
    )
    _is_problem(response, 415)


@pytest.mark.parametrize(
    "coding", ["gzip, chunked", "chunked, gzip", "gzip", "identity", "chunked, chunked"]
)
async def test_a_transfer_coding_other_than_chunked_is_501(
    api: httpx.AsyncClient, seed_request: dict[str, Any], coding: str
) -> None:
    response = await api.post(
        "/v1/predictions",
        content=_body(seed_request),
        headers={"content-type": "application/json", "transfer-encoding": coding},
    )
    _is_problem(response, 501)
    assert response.headers["connection"] == "close"
    health = await api.get("/healthz", headers={"transfer-encoding": coding})
    _is_problem(health, 501)  # whatever the route: the body cannot be framed


@pytest.fixture(scope="module")
async def strict_api(anyio_backend: str) -> AsyncIterator[httpx.AsyncClient]:
    settings = Settings(compute_processes=0, body_timeout_s=0.5, body_min_rate_bytes_s=1000.0)
    async with serving(create_app(settings)) as client:
        yield client


async def test_a_body_trickling_in_gets_408_at_the_deadline(
    strict_api: httpx.AsyncClient,
) -> None:
    async def trickle() -> AsyncIterator[bytes]:
        for _ in range(1000):  # 1 byte per 50 ms: 20 B/s, far below 1000 B/s
            yield b" "
            await asyncio.sleep(0.05)

    started = time.perf_counter()
    response = await strict_api.post(
        "/v1/predictions", content=trickle(), headers={"content-type": "application/json"}
    )
    elapsed = time.perf_counter() - started
    problem = _is_problem(response, 408)
    assert response.headers["connection"] == "close"
    assert "did not arrive in time" in problem["detail"]
    # 0.5 s of grace plus about 10 bytes' worth of the rate (0.01 s): well under 2 s.
    assert 0.45 < elapsed < 2.0, elapsed


async def test_a_body_at_the_minimum_rate_is_accepted(
    strict_api: httpx.AsyncClient, seed_request: dict[str, Any]
) -> None:
    body = _body(seed_request)
    step = 400

    async def steady() -> AsyncIterator[bytes]:
        for k in range(0, len(body), step):  # 400 bytes per 0.2 s: 2000 B/s, twice the minimum
            yield body[k : k + step]
            await asyncio.sleep(0.2)

    response = await strict_api.post(
        "/v1/predictions", content=steady(), headers={"content-type": "application/json"}
    )
    assert response.status_code == 200, response.text
