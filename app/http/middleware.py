"""Per-request middleware (pure ASGI, no buffering of bodies).

``RequestObservation``: the request id, metrics by route template, one access-log line; it wraps
``send`` to learn the status and the cache layer from the response head, and adds
``X-Request-ID`` to it.

``RequestFraming``: 501 for a transfer coding other than chunked, and a deadline on the request
body (408). Reading the head in time is the server protocol's part (``app.http.protocol``).
"""

from __future__ import annotations

import asyncio
import logging
import re
import time
import uuid

from starlette.datastructures import Headers, MutableHeaders
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.http.errors import ProblemException, problem_response
from app.logs import REQUEST_ID
from app.metrics import HTTP_DURATION, HTTP_IN_FLIGHT, HTTP_REQUESTS

__all__ = ["RequestObservation", "RequestFraming", "request_id_from"]

access_log = logging.getLogger("gyrodrift.access")

REQUEST_ID_HEADER = "X-Request-ID"
MAX_REQUEST_ID_CHARS = 128
_SAFE_REQUEST_ID = re.compile(r"[A-Za-z0-9._:/+=@~-]+")
_METHODS = {"GET", "HEAD", "POST", "PUT", "PATCH", "DELETE", "OPTIONS"}
UNMATCHED_ROUTE = "<unmatched>"


def request_id_from(sent: str | None) -> str:
    """The client's id, trimmed to 128 characters, if it is made of safe characters; else new."""
    if sent is not None:
        candidate = sent.strip()[:MAX_REQUEST_ID_CHARS]
        if _SAFE_REQUEST_ID.fullmatch(candidate):
            return candidate
    return uuid.uuid4().hex


def _route_template(scope: Scope) -> str:
    # Set by the router on the matched route: a template, so the label set stays bounded.
    path = getattr(scope.get("route"), "path", None)
    return path if isinstance(path, str) else UNMATCHED_ROUTE


class RequestObservation:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        started = time.perf_counter()
        request_id = request_id_from(Headers(scope=scope).get(REQUEST_ID_HEADER))
        token = REQUEST_ID.set(request_id)
        status = 500
        cache_layer: str | None = None

        async def send_with_id(message: Message) -> None:
            nonlocal status, cache_layer
            if message["type"] == "http.response.start":
                status = message["status"]
                headers = MutableHeaders(scope=message)
                headers[REQUEST_ID_HEADER] = request_id
                cache_layer = headers.get("x-cache-layer")
            await send(message)

        HTTP_IN_FLIGHT.inc()
        try:
            await self.app(scope, receive, send_with_id)
        finally:
            HTTP_IN_FLIGHT.dec()
            duration_s = time.perf_counter() - started
            method = scope["method"] if scope["method"] in _METHODS else "OTHER"
            route = _route_template(scope)
            HTTP_REQUESTS.labels(method, route, str(status)).inc()
            HTTP_DURATION.labels(method, route).observe(duration_s)
            access_log.log(
                logging.ERROR if status >= 500 else logging.INFO,
                "request",
                extra={
                    "fields": {
                        "method": method,
                        "route": route,
                        "status": status,
                        "duration_ms": round(duration_s * 1e3, 3),
                        "cache_layer": cache_layer,
                    }
                },
            )
            REQUEST_ID.reset(token)


def _transfer_codings(scope: Scope) -> list[str]:
    codings: list[str] = []
    for name, value in scope["headers"]:
        if name.lower() == b"transfer-encoding":
            codings += [c.strip().lower() for c in value.decode("latin-1").split(",") if c.strip()]
    return codings


class RequestFraming:
    """Refuses what the service cannot frame, and bounds the time a request body may take.

    - ``Transfer-Encoding`` other than ``chunked`` alone (``gzip, chunked``...): 501, connection
      closed (RFC 9112 section 6.1: a server that does not understand a coding answers 501; the
      body's end is then unknown, so the connection cannot be reused). The HTTP parser may
      refuse such a request itself first (uvicorn's protocol, ``app.http.protocol``, answers
      that 501 too, as problem+json).
    - The body must have arrived by ``body_timeout_s + received / min_rate_bytes_s`` after the
      request started: a grace period, then a minimum average rate, so a large upload at any
      reasonable speed passes while a body trickling at 1 byte per 100 ms is cut at about
      ``body_timeout_s``. Past it: 408 problem+json, connection closed. uvicorn has no body
      timeout of its own, nor does Starlette; hence this wrapper of ``receive``.
    """

    def __init__(self, app: ASGIApp, *, body_timeout_s: float, min_rate_bytes_s: float) -> None:
        self.app = app
        self.body_timeout_s = body_timeout_s
        self.min_rate_bytes_s = min_rate_bytes_s

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        codings = _transfer_codings(scope)
        if codings and codings != ["chunked"]:
            response = problem_response(
                501,
                "the only transfer coding supported is chunked (alone); send the body with "
                "Content-Length or Transfer-Encoding: chunked",
                title="Not Implemented",
                problem="transfer-coding-not-implemented",
                headers={"Connection": "close"},
            )
            await response(scope, receive, send)
            return
        loop = asyncio.get_running_loop()
        started = loop.time()
        received = 0
        complete = False

        async def receive_in_time() -> Message:
            nonlocal received, complete
            if complete:  # after the body: disconnect listening, not bounded here
                return await receive()
            budget = started + self.body_timeout_s + received / self.min_rate_bytes_s
            try:
                async with asyncio.timeout(max(budget - loop.time(), 0.0)):
                    message = await receive()
            except TimeoutError:
                raise ProblemException(
                    408,
                    "Request Timeout",
                    f"the request body did not arrive in time ({received} bytes received; at "
                    f"least {self.min_rate_bytes_s:g} bytes/s are needed after the first "
                    f"{self.body_timeout_s:g} s)",
                    problem="request-timeout",
                    headers={"Connection": "close"},
                ) from None
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                complete = not message.get("more_body", False)
            else:
                complete = True
            return message

        await self.app(scope, receive_in_time, send)
