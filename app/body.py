"""Reading a request body under a size limit, without ever holding more than the limit."""

from __future__ import annotations

from starlette.requests import Request

from app.errors import ProblemException

__all__ = ["read_limited_body"]


def _too_large(max_bytes: int) -> ProblemException:
    return ProblemException(
        413,
        "Request body too large",
        f"the request body exceeds the limit of {max_bytes} bytes",
        problem="body-too-large",
    )


async def read_limited_body(request: Request, max_bytes: int) -> bytes:
    """The whole body, or 413 as soon as it is known to exceed ``max_bytes``.

    A declared ``Content-Length`` above the limit is refused before any of the body is read; a
    chunked (or lying) body is refused as soon as the bytes received pass the limit.
    """
    declared = request.headers.get("content-length")
    if declared is not None:
        try:
            length = int(declared)
        except ValueError:
            raise ProblemException(400, "Bad Request", "Content-Length is not an integer") from None
        if length > max_bytes:
            raise _too_large(max_bytes)
    received = bytearray()
    async for chunk in request.stream():
        received += chunk
        if len(received) > max_bytes:
            raise _too_large(max_bytes)
    return bytes(received)
