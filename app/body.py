"""Reading a request body under a size limit; large bodies go to a spool file as they arrive."""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from starlette.requests import Request

from app.errors import ProblemException
from app.spool import Spool

__all__ = ["ReceivedBody", "read_limited_body"]


@dataclass(frozen=True)
class ReceivedBody:
    """A body in memory (``data``) or, when larger than the inline size, in a file (``path``)."""

    size: int
    data: bytes | None = None
    path: Path | None = None


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view) :]


def _too_large(max_bytes: int) -> ProblemException:
    return ProblemException(
        413,
        "Request body too large",
        f"the request body exceeds the limit of {max_bytes} bytes",
        problem="body-too-large",
    )


async def read_limited_body(
    request: Request, max_bytes: int, spool: Spool, inline_bytes: int
) -> ReceivedBody:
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
    chunks: list[bytes] = []
    size = 0
    path: Path | None = None
    fd = -1
    try:
        async for chunk in request.stream():
            size += len(chunk)
            if size > max_bytes:
                raise _too_large(max_bytes)
            if fd < 0:
                chunks.append(chunk)
                if size > inline_bytes:
                    path = spool.new_path(".body")
                    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
                    for held in chunks:
                        _write_all(fd, held)
                    chunks = []
            else:
                _write_all(fd, chunk)
    except BaseException:
        if fd >= 0:
            os.close(fd)
            fd = -1
        Spool.remove(path)
        raise
    finally:
        if fd >= 0:
            os.close(fd)
    if path is not None:
        return ReceivedBody(size, path=path)
    return ReceivedBody(size, data=b"".join(chunks))
