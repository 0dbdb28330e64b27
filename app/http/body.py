"""Reading a request body under a size limit; a large body goes to a file as it arrives.

Up to ``inline_bytes`` the body is held in memory (a ``SpooledTemporaryFile`` below its rollover
size); past that, every byte goes to a named file in the pool's scratch directory, so that the
server never holds more than ``inline_bytes`` of any body and a worker process can parse it from
its path. (A ``SpooledTemporaryFile`` that rolls over moves to an unnamed file, which another
process cannot open: hence the switch to a ``NamedTemporaryFile`` at the same size.)
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from starlette.requests import Request

from app.http.errors import ProblemException

__all__ = ["ReceivedBody", "read_limited_body"]


@dataclass(frozen=True)
class ReceivedBody:
    """A body in memory (``data``) or, when larger than the inline size, in a file (``path``)."""

    size: int
    data: bytes | None = None
    path: Path | None = None


def _too_large(max_bytes: int) -> ProblemException:
    return ProblemException(
        413,
        "Request body too large",
        f"the request body exceeds the limit of {max_bytes} bytes",
        problem="body-too-large",
    )


async def read_limited_body(
    request: Request, max_bytes: int, spool: Path | str, inline_bytes: int
) -> ReceivedBody:
    """The whole body, or 413 as soon as it is known to exceed ``max_bytes``.

    A declared ``Content-Length`` above the limit is refused before any of the body is read; a
    chunked (or lying) body is refused as soon as the bytes received pass the limit. ``spool``
    is the directory of large bodies; the caller removes the file of the one returned.
    """
    declared = request.headers.get("content-length")
    if declared is not None:
        try:
            length = int(declared)
        except ValueError:
            raise ProblemException(400, "Bad Request", "Content-Length is not an integer") from None
        if length > max_bytes:
            raise _too_large(max_bytes)
    size = 0
    on_disk: IO[bytes] | None = None
    try:
        with tempfile.SpooledTemporaryFile(max_size=inline_bytes) as memory:
            async for chunk in request.stream():
                size += len(chunk)
                if size > max_bytes:
                    raise _too_large(max_bytes)
                if on_disk is None and size > inline_bytes:
                    # Outlives this function: the caller hands its path on, then removes it.
                    on_disk = tempfile.NamedTemporaryFile(  # noqa: SIM115
                        suffix=".body", dir=spool, delete=False
                    )
                    memory.seek(0)
                    on_disk.write(memory.read())
                (memory if on_disk is None else on_disk).write(chunk)
            if on_disk is None:
                memory.seek(0)
                return ReceivedBody(size, data=memory.read())
        on_disk.close()
        return ReceivedBody(size, path=Path(on_disk.name))
    except BaseException:
        if on_disk is not None:
            on_disk.close()
            Path(on_disk.name).unlink(missing_ok=True)
        raise
