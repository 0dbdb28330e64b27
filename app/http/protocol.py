"""The HTTP/1.1 server protocol ``python -m app`` serves with: uvicorn's httptools protocol plus
the bounds a server facing clients directly (no nginx in front) needs.

uvicorn bounds only the idle time between requests (``timeout_keep_alive``). It has no timeout
on reading a request head, no bound on its size with httptools (``h11_max_incomplete_event_size``
applies to h11 only), and answers parser errors and its concurrency limit in text/plain. No
library adds these to uvicorn, so this subclass does, hooking the parser callbacks it already has:

- head deadline: a connection must deliver a request's whole head within ``header_timeout_s`` of
  opening (first request) or of the head's first byte (later ones; the idle time before is the
  keep-alive timeout's). Past it: 408 if part of a head came, else the idle connection is closed.
- head size: at most ``max_header_bytes`` of request line and headers, else 431.
- connection cap: with more than ``max_connections`` connections (or requests in progress) in
  this process, a request gets 503 with ``Retry-After`` and its connection is closed.
- errors the parser finds are answered as problem+json: 501 for a transfer coding other than
  chunked, 400 otherwise.
- lingering close: when the server closes a connection whose request is not all read (an early
  error, a 408), it sends its response, half-closes, and discards what the client still sends
  for up to ``linger_s`` (or until the client closes), so that unread input does not turn the
  close into a reset that could destroy the response before the client reads it (RFC 9112
  section 9.6).

The body deadline is ``app.http.middleware.RequestFraming``'s (it can answer through the app).
"""

from __future__ import annotations

import asyncio
from asyncio import TimerHandle
from dataclasses import dataclass
from http import HTTPStatus
from typing import Any

import httptools
import orjson
from uvicorn.config import Config
from uvicorn.protocols.http.httptools_impl import STATUS_LINE, HttpToolsProtocol
from uvicorn.server import ServerState

__all__ = ["ConnectionLimits", "GuardedHttpToolsProtocol"]


@dataclass(frozen=True)
class ConnectionLimits:
    header_timeout_s: float
    max_header_bytes: int
    max_connections: int
    linger_s: float = 2.0


# This module is imported by ``python -m app`` before the workers start: it must not import
# prometheus_client (see app.__main__), so it builds its few problem documents itself.


# The problem types of api_schemas.PROBLEM_TYPES that this layer sends, by status.
_PROBLEM_BY_STATUS = {
    400: "bad-request",
    408: "request-timeout",
    431: "header-too-large",
    501: "transfer-coding-not-implemented",
    503: "too-many-connections",
}


def _problem_body(status: int, detail: str) -> bytes:
    title = HTTPStatus(status).phrase
    name = _PROBLEM_BY_STATUS.get(status)
    kind = f"urn:gyrodrift:problem:{name}" if name else "about:blank"
    return orjson.dumps({"type": kind, "title": title, "status": status, "detail": detail})


def _problem_bytes(status: int, detail: str, extra: tuple[tuple[bytes, bytes], ...] = ()) -> bytes:
    body = _problem_body(status, detail)
    head = [
        STATUS_LINE[status],
        b"content-type: application/problem+json\r\n",
        b"content-length: %d\r\n" % len(body),
        b"connection: close\r\n",
    ]
    head += [name + b": " + value + b"\r\n" for name, value in extra]
    return b"".join([*head, b"\r\n", body])


_BUSY = _problem_body(503, "the server has too many connections open; retry shortly")


async def _too_busy(scope: Any, receive: Any, send: Any) -> None:
    headers = [
        (b"content-type", b"application/problem+json"),
        (b"content-length", b"%d" % len(_BUSY)),
        (b"connection", b"close"),
        (b"retry-after", b"1"),
    ]
    await send({"type": "http.response.start", "status": 503, "headers": headers})
    await send({"type": "http.response.body", "body": _BUSY})


class _HeadTooLarge(Exception):
    pass


class _CloseGently:
    """The transport as a request's cycle sees it: its ``close`` is a lingering close."""

    def __init__(self, transport: asyncio.Transport, protocol: GuardedHttpToolsProtocol) -> None:
        self._transport = transport
        self._protocol = protocol

    def close(self) -> None:
        self._protocol.close_gently()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._transport, name)


class GuardedHttpToolsProtocol(HttpToolsProtocol):
    """``HttpToolsProtocol`` with ``ConnectionLimits`` (see the module docstring)."""

    def __init__(
        self,
        config: Config,
        server_state: ServerState,
        app_state: dict[str, Any],
        _loop: asyncio.AbstractEventLoop | None = None,
        *,
        limits: ConnectionLimits,
    ) -> None:
        super().__init__(config, server_state, app_state, _loop)
        self.limits = limits
        self._head_timer: TimerHandle | None = None
        self._linger_timer: TimerHandle | None = None
        self._head_bytes = 0
        self._head_started = False
        self._in_message = False
        self._lingering = False

    # Connection

    def connection_made(self, transport: asyncio.Transport) -> None:  # type: ignore[override]
        super().connection_made(transport)
        self._arm_head_timer()

    def connection_lost(self, exc: Exception | None) -> None:
        self._cancel_head_timer()
        if self._linger_timer is not None:
            self._linger_timer.cancel()
            self._linger_timer = None
        super().connection_lost(exc)

    def data_received(self, data: bytes) -> None:
        if self._lingering:
            return  # discarded: the response is sent, the connection is closing
        self._unset_keepalive_if_required()
        try:
            self.parser.feed_data(data)
        except httptools.HttpParserUpgrade:
            if self._should_upgrade():
                self.handle_websocket_upgrade()
            else:
                self._unsupported_upgrade_warning()
        except httptools.HttpParserError as exc:
            if isinstance(exc.__context__, _HeadTooLarge):
                status, detail = (
                    431,
                    (f"the request line and headers exceed {self.limits.max_header_bytes} bytes"),
                )
            elif "Transfer-Encoding" in str(exc):
                status, detail = 501, "the only transfer coding supported is chunked (alone)"
            else:
                status, detail = 400, f"invalid HTTP request: {str(exc)[:100]}"
            self.logger.warning("refused a request: %s %s", status, detail)
            self._refuse(status, detail)

    # Parser callbacks

    def on_message_begin(self) -> None:
        super().on_message_begin()
        self._in_message = True
        self._head_started = True
        self._head_bytes = 0
        self._arm_head_timer()

    def on_url(self, url: bytes) -> None:
        self._count_head(len(url))
        super().on_url(url)

    def on_header(self, name: bytes, value: bytes) -> None:
        self._count_head(len(name) + len(value) + 4)
        super().on_header(name, value)

    def on_headers_complete(self) -> None:
        self._cancel_head_timer()
        self._head_started = False
        previous = self.cycle
        busy = (
            len(self.connections) > self.limits.max_connections
            or len(self.tasks) >= self.limits.max_connections
        )
        app = self.app
        if busy:
            self.logger.warning("connection cap reached (%d)", self.limits.max_connections)
            self.app = _too_busy
        try:
            super().on_headers_complete()
        finally:
            self.app = app
        if self.cycle is not previous and self.cycle is not None:
            self.cycle.transport = _CloseGently(self.transport, self)  # type: ignore[assignment]

    def on_message_complete(self) -> None:
        self._in_message = False
        super().on_message_complete()

    def on_response_complete(self) -> None:
        if self._lingering:  # closing: no keep-alive timer, no pipelined request started
            self.server_state.total_requests += 1
            return
        super().on_response_complete()
        if self._in_message and not self.transport.is_closing():
            # Answered before its body was all read (an early error): do not wait for the rest
            # of a body nobody reads; the keep-alive timer would restart at every byte of it.
            self.close_gently()

    # Bounds

    def _count_head(self, size: int) -> None:
        self._head_bytes += size
        if self._head_bytes > self.limits.max_header_bytes:
            raise _HeadTooLarge

    def _arm_head_timer(self) -> None:
        if self._head_timer is None:
            self._head_timer = self.loop.call_later(
                self.limits.header_timeout_s, self._head_timed_out
            )

    def _cancel_head_timer(self) -> None:
        if self._head_timer is not None:
            self._head_timer.cancel()
            self._head_timer = None

    def _head_timed_out(self) -> None:
        self._head_timer = None
        if self.transport.is_closing() or self._lingering:
            return
        if self._head_started:
            self._refuse(
                408,
                f"the request line and headers did not arrive within "
                f"{self.limits.header_timeout_s:g} s",
            )
        else:
            self.transport.close()  # idle, nothing sent: nothing to answer

    def _refuse(self, status: int, detail: str) -> None:
        """Answer ``status`` as problem+json in place of the current request, then close."""
        self._cancel_head_timer()
        cycle = self.cycle
        if cycle is not None and not cycle.response_complete:
            if cycle.response_started:
                self.transport.close()  # a response is half sent: nothing clean can follow
                return
            # The head was read and the app started: it will never see the rest.
            cycle.disconnected = True
            cycle.message_event.set()
        extra = ((b"retry-after", b"1"),) if status == 503 else ()
        self.transport.write(_problem_bytes(status, detail, extra))
        self.close_gently()

    def close_gently(self) -> None:
        """Close after the response is out, draining (for ``linger_s`` at most) what the client
        still sends, so that the close is a FIN, not a reset."""
        if self._lingering or self.transport.is_closing():
            return
        self._cancel_head_timer()
        self._unset_keepalive_if_required()
        if not self._in_message and not self._head_started:
            self.transport.close()  # nothing unread is expected: a plain close
            return
        self._lingering = True
        self.flow.resume_reading()
        if self.transport.can_write_eof():
            self.transport.write_eof()  # FIN after the buffered response
        # Until the client closes its side (uvicorn's eof_received then closes), or this.
        self._linger_timer = self.loop.call_later(self.limits.linger_s, self.transport.close)
