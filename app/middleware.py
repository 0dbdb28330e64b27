"""Per-request observation: the request id, metrics by route template, one access-log line.

A pure ASGI middleware (no buffering of bodies): it wraps ``send`` to learn the status and the
cache layer from the response head, and adds ``X-Request-ID`` to it.
"""

from __future__ import annotations

import logging
import re
import time
import uuid

from starlette.datastructures import Headers, MutableHeaders
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from app.logs import REQUEST_ID
from app.metrics import HTTP_DURATION, HTTP_IN_FLIGHT, HTTP_REQUESTS

__all__ = ["RequestObservation", "request_id_from"]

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
