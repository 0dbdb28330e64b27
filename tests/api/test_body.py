"""Request bodies: in memory up to the inline size, in a file past it, refused past the limit;
large bodies and results pass between the processes through files that are all removed."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import orjson
import pytest
from starlette.requests import Request
from starlette.types import Message

from app.http.body import read_limited_body
from app.http.errors import ProblemException
from app.main import create_app
from app.settings import Settings
from tests.api.conftest import serving

pytestmark = pytest.mark.anyio


def _request(chunks: Iterable[bytes], content_length: int | None = None) -> Request:
    headers = [] if content_length is None else [(b"content-length", str(content_length).encode())]
    scope = {"type": "http", "method": "POST", "path": "/", "headers": headers}
    pending = list(chunks)

    async def receive() -> Message:
        if not pending:
            return {"type": "http.request", "body": b"", "more_body": False}
        chunk = pending.pop(0)
        if isinstance(chunk, BaseException):
            raise chunk
        return {"type": "http.request", "body": chunk, "more_body": bool(pending)}

    return Request(scope, receive)


async def test_a_small_body_stays_in_memory(tmp_path: Path) -> None:
    body = await read_limited_body(_request([b"ab", b"cd"]), 100, tmp_path, 4)
    assert (body.size, body.data, body.path) == (4, b"abcd", None)
    assert not list(tmp_path.iterdir())


async def test_a_body_past_the_inline_size_goes_to_a_file(tmp_path: Path) -> None:
    chunks = [b"x" * 3, b"y" * 3, b"z" * 3]
    body = await read_limited_body(_request(chunks), 100, tmp_path, 4)
    assert body.data is None and body.path is not None and body.size == 9
    assert body.path.parent == tmp_path
    assert body.path.read_bytes() == b"xxxyyyzzz"


@pytest.mark.parametrize("inline", [4, 1000])
async def test_a_body_past_the_limit_is_413_and_leaves_no_file(tmp_path: Path, inline: int) -> None:
    with pytest.raises(ProblemException) as caught:
        await read_limited_body(_request([b"x" * 6] * 5), 20, tmp_path, inline)
    assert caught.value.status == 413 and caught.value.problem == "body-too-large"
    assert not list(tmp_path.iterdir())


async def test_a_declared_length_past_the_limit_is_413_before_reading(tmp_path: Path) -> None:
    class Unread(Exception):
        pass

    request = _request([Unread()], content_length=10**9)  # type: ignore[list-item]
    with pytest.raises(ProblemException) as caught:
        await read_limited_body(request, 1000, tmp_path, 10)
    assert caught.value.status == 413


async def test_a_body_cut_short_leaves_no_file(tmp_path: Path) -> None:
    request = _request([b"x" * 8, OSError("client went away")])  # type: ignore[list-item]
    with pytest.raises(OSError):
        await read_limited_body(request, 1000, tmp_path, 4)
    assert not list(tmp_path.iterdir())


async def test_large_bodies_and_results_pass_through_files_that_are_removed(
    seed_request: dict[str, Any],
) -> None:
    padded = orjson.dumps(seed_request) + b" " * 4096  # JSON allows trailing whitespace
    reference_app = create_app(Settings(compute_processes=0))
    async with serving(reference_app) as api:
        expected = await api.post(
            "/v1/predictions", content=padded, headers={"content-type": "application/json"}
        )
    assert expected.status_code == 200, expected.text
    assert len(expected.content) > 8192

    # 1 KiB inline: the body is parsed by a worker from its file, the core request waits in a
    # file, and the result comes back through one.
    app = create_app(Settings(compute_processes=1, inline_parse_bytes=1024))
    async with serving(app) as api:
        scratch: Path = app.state.service.pool.scratch
        responses = [
            await api.post(
                "/v1/predictions", content=padded, headers={"content-type": "application/json"}
            )
            for _ in range(2)
        ]
        assert [r.status_code for r in responses] == [200, 200]
        assert [r.headers["x-cache"] for r in responses] == ["miss", "hit"]
        assert all(r.content == expected.content for r in responses)
        assert not list(scratch.iterdir())  # nothing left behind
    assert not scratch.exists()
