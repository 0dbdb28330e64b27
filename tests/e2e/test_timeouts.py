"""Connection bounds of ``python -m app`` over raw loopback sockets: head, body and keep-alive
timeouts, head size, transfer codings, the connection cap. Every exchange is bounded in time;
the server must answer with a complete problem+json response and close with a FIN (not a
reset), or close an idle connection, never leave it open.
"""

from __future__ import annotations

import json
import select
import socket
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest

from tests.e2e.conftest import Server, start_server, stop_server

HEADER_TIMEOUT_S = 1.0
BODY_TIMEOUT_S = 1.0
KEEPALIVE_TIMEOUT_S = 1.0
MAX_CONNECTIONS = 6
SLACK_S = 1.5  # scheduling on a loaded 2-core machine; the bounds tested are seconds apart


@pytest.fixture(scope="module")
def guarded() -> Iterator[Server]:
    s = start_server(
        {
            "GYRODRIFT_COMPUTE_PROCESSES": "0",
            "GYRODRIFT_HEADER_TIMEOUT_S": str(HEADER_TIMEOUT_S),
            "GYRODRIFT_BODY_TIMEOUT_S": str(BODY_TIMEOUT_S),
            "GYRODRIFT_BODY_MIN_RATE_BYTES_S": "1000",
            "GYRODRIFT_KEEPALIVE_TIMEOUT_S": str(KEEPALIVE_TIMEOUT_S),
            "GYRODRIFT_MAX_CONNECTIONS": str(MAX_CONNECTIONS),
            "GYRODRIFT_MAX_HEADER_BYTES": "4096",
        },
        argv=[sys.executable, "-m", "app"],
    )
    yield s
    stop_server(s)


@dataclass
class Exchange:
    data: bytes = b""
    ended: str = "open"  # eof, reset, or open (still open at the deadline)
    elapsed_s: float = 0.0
    sent: int = 0
    responses: list[tuple[int, dict[str, str], bytes]] = field(default_factory=list)


def _parse(data: bytes) -> list[tuple[int, dict[str, str], bytes]]:
    """Complete responses (Content-Length framed) in ``data``."""
    out = []
    while b"\r\n\r\n" in data:
        head, rest = data.split(b"\r\n\r\n", 1)
        lines = head.decode("latin-1").split("\r\n")
        status = int(lines[0].split()[1])
        headers = {k.strip().lower(): v.strip() for k, v in (x.split(":", 1) for x in lines[1:])}
        length = int(headers.get("content-length", "0"))
        if len(rest) < length:
            break
        out.append((status, headers, rest[:length]))
        data = rest[length:]
    return out


def talk(
    port: int,
    first: bytes = b"",
    trickle: bytes = b"",
    every_s: float = 0.1,
    deadline_s: float = 8.0,
    until_responses: int = 1,
) -> Exchange:
    """Send ``first``, then ``trickle`` one byte per ``every_s`` until a response is complete;
    then half-close and read to the end. Gives up at ``deadline_s``."""
    result = Exchange()
    started = time.monotonic()
    with socket.create_connection(("127.0.0.1", port), timeout=deadline_s) as sock:
        sock.setblocking(False)
        if first:
            sock.sendall(first)
        pending = trickle
        half_closed = False
        next_send = started
        while (now := time.monotonic()) < started + deadline_s:
            done = len(_parse(result.data)) >= until_responses
            if done and not half_closed:
                sock.shutdown(socket.SHUT_WR)
                half_closed = True
            if pending and not done and now >= next_send:
                try:
                    sock.send(pending[:1])
                except (BrokenPipeError, ConnectionResetError):
                    result.ended = "reset"
                    break
                pending = pending[1:]
                result.sent += 1
                next_send = now + every_s
            readable, _, _ = select.select([sock], [], [], 0.02)
            if readable:
                try:
                    chunk = sock.recv(65536)
                except ConnectionResetError:
                    result.ended = "reset"
                    break
                if not chunk:
                    result.ended = "eof"
                    break
                result.data += chunk
        result.elapsed_s = time.monotonic() - started
    result.responses = _parse(result.data)
    return result


def _problem(exchange: Exchange, status: int) -> dict[str, Any]:
    assert exchange.responses, (exchange.ended, exchange.data[:300])
    got, headers, body = exchange.responses[0]
    assert got == status, (got, body[:300])
    assert headers["content-type"] == "application/problem+json"
    assert headers["connection"] == "close"
    problem: dict[str, Any] = json.loads(body)
    assert problem["status"] == status and problem["detail"]
    assert exchange.ended == "eof", exchange.ended  # closed with a FIN, after the response
    return problem


HEAD = b"POST /v1/predictions HTTP/1.1\r\nHost: test\r\nContent-Type: application/json\r\n"


def test_a_connection_that_sends_nothing_is_closed_at_the_header_timeout(
    guarded: Server,
) -> None:
    exchange = talk(guarded.port)
    assert exchange.ended == "eof" and exchange.data == b""
    assert HEADER_TIMEOUT_S * 0.9 < exchange.elapsed_s < HEADER_TIMEOUT_S + SLACK_S


def test_headers_trickling_in_get_408_at_the_header_timeout(guarded: Server) -> None:
    exchange = talk(guarded.port, HEAD, trickle=b"X-Slow: " + b"a" * 200)
    problem = _problem(exchange, 408)
    assert "headers" in problem["detail"]
    assert exchange.elapsed_s < HEADER_TIMEOUT_S + SLACK_S
    assert exchange.sent < 30  # stopped after about 10 bytes, not after the 208


def test_an_idle_keep_alive_connection_is_closed_at_the_keep_alive_timeout(
    guarded: Server,
) -> None:
    exchange = talk(guarded.port, b"GET /healthz HTTP/1.1\r\nHost: test\r\n\r\n", until_responses=2)
    assert exchange.ended == "eof"
    assert [r[0] for r in exchange.responses] == [200]
    assert exchange.elapsed_s < KEEPALIVE_TIMEOUT_S + SLACK_S


def test_a_keep_alive_connection_serves_several_requests(guarded: Server) -> None:
    get = b"GET /healthz HTTP/1.1\r\nHost: test\r\n\r\n"
    exchange = talk(guarded.port, get + get + get, until_responses=3)
    assert [r[0] for r in exchange.responses] == [200, 200, 200]


def test_a_body_at_one_byte_per_100_ms_gets_408_at_the_body_deadline(guarded: Server) -> None:
    head = HEAD + b"Content-Length: 1000\r\n\r\n"
    exchange = talk(guarded.port, head, trickle=b" " * 1000)
    problem = _problem(exchange, 408)
    assert "body" in problem["detail"]
    # 1 s of grace plus 10 bytes at 1000 B/s: about 1 s.
    assert BODY_TIMEOUT_S * 0.9 < exchange.elapsed_s < BODY_TIMEOUT_S + SLACK_S
    assert exchange.sent < 30


def test_a_body_never_read_by_its_route_does_not_hold_the_connection(guarded: Server) -> None:
    head = b"GET /healthz HTTP/1.1\r\nHost: test\r\nContent-Length: 1000\r\n\r\n"
    exchange = talk(guarded.port, head, trickle=b" " * 1000, until_responses=2)
    assert [r[0] for r in exchange.responses] == [200]
    assert exchange.ended == "eof"
    assert exchange.elapsed_s < 2.0 + SLACK_S  # lingering close: 2 s at most


@pytest.mark.parametrize("coding", [b"gzip, chunked", b"chunked, gzip", b"gzip"])
def test_a_transfer_coding_other_than_chunked_is_501_whoever_refuses_it(
    guarded: Server, coding: bytes
) -> None:
    request = HEAD + b"Transfer-Encoding: " + coding + b"\r\n\r\n5\r\nhello\r\n0\r\n\r\n"
    problem = _problem(talk(guarded.port, request, deadline_s=5.0), 501)
    assert "chunked" in problem["detail"]


def test_a_head_over_the_size_bound_is_431(guarded: Server) -> None:
    request = HEAD + b"X-Big: " + b"a" * 5000 + b"\r\n\r\n"
    _problem(talk(guarded.port, request, deadline_s=5.0), 431)


def test_garbage_is_400_problem(guarded: Server) -> None:
    _problem(talk(guarded.port, b"\x16\x03\x01 not http at all\r\n\r\n", deadline_s=5.0), 400)


def test_past_the_connection_cap_a_request_gets_503(guarded: Server) -> None:
    held = [socket.create_connection(("127.0.0.1", guarded.port)) for _ in range(MAX_CONNECTIONS)]
    try:
        time.sleep(0.1)
        exchange = talk(
            guarded.port, b"GET /healthz HTTP/1.1\r\nHost: test\r\n\r\n", deadline_s=5.0
        )
        problem = _problem(exchange, 503)
        assert exchange.responses[0][1]["retry-after"] == "1"
        assert "connections" in problem["detail"]
    finally:
        for sock in held:
            sock.close()
    time.sleep(0.2)
    after = talk(guarded.port, b"GET /healthz HTTP/1.1\r\nHost: test\r\n\r\n", deadline_s=5.0)
    assert [r[0] for r in after.responses] == [200]
