"""Reading a request body under a size limit; a large body goes to a file as it arrives.

Up to ``inline_bytes`` the body is held in memory (a ``SpooledTemporaryFile`` below its rollover
size); past that, every byte goes to a named file in the pool's scratch directory, so that the
server never holds more than ``inline_bytes`` of any body and a worker process can parse it from
its path. (A ``SpooledTemporaryFile`` that rolls over moves to an unnamed file, which another
process cannot open: hence the switch to a ``NamedTemporaryFile`` at the same size.)
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Literal

from starlette.requests import Request

from app.compute.pool import WorkPool
from app.http.errors import ProblemException

__all__ = [
    "ReceivedBody",
    "read_limited_body",
    "body_bytes",
    "check_body_headers",
    "BodyMediaType",
]

BodyMediaType = Literal["application/json", "text/csv"]
"""The media types a route reads its body as."""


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


async def body_bytes(body: ReceivedBody, pool: WorkPool) -> bytes:
    """The bytes of a body: in memory as they are; spooled to a file, read in a thread of
    ``pool`` and the file removed."""
    if body.path is None:
        assert body.data is not None
        return body.data
    try:
        return await pool.run_in_thread(body.path.read_bytes)
    finally:
        body.path.unlink(missing_ok=True)


_UTF8_CHARSETS = frozenset({"utf-8", "us-ascii"})


@dataclass(frozen=True)
class _BodyMedia:
    """What a route taking one media type accepts, and what its 415s say."""

    accepts: Callable[[str], bool]
    """Whether a (lower-case, stripped) media type is this one."""
    one_type: str
    wrong_type: str
    wrong_charset: Callable[[str], str]
    wrong_encoding: Callable[[str], str]


def _is_json(media: str) -> bool:
    return media == "application/json" or (
        media.startswith("application/") and media.endswith("+json")
    )


_MEDIA: dict[BodyMediaType, _BodyMedia] = {
    "application/json": _BodyMedia(
        accepts=_is_json,
        one_type="send one Content-Type, application/json",
        wrong_type="send the request as application/json",
        wrong_charset=lambda charset: (
            f"charset {charset[:40]!r} is not supported: send application/json in UTF-8"
        ),
        wrong_encoding=lambda coding: (
            f"Content-Encoding {coding[:40]!r} is not supported: "
            "send the body as plain (identity) application/json"
        ),
    ),
    "text/csv": _BodyMedia(
        # A bare "; charset=..." (no media type) is taken as CSV too.
        accepts=lambda media: media in ("text/csv", "text/plain", ""),
        one_type="send the history as text/csv",
        wrong_type="send the history as text/csv",
        wrong_charset=lambda _charset: "send the history as text/csv",
        wrong_encoding=lambda _coding: "send the CSV as plain (identity) text/csv",
    ),
}


def _unsupported(detail: str) -> ProblemException:
    return ProblemException(415, "Unsupported Media Type", detail, problem="unsupported-media-type")


def _check_encoding(content_encoding: str | None, media: _BodyMedia) -> None:
    if content_encoding is None:
        return
    codings = [c.strip().lower() for c in content_encoding.split(",") if c.strip()]
    if any(c != "identity" for c in codings):
        raise _unsupported(media.wrong_encoding(content_encoding.strip()))


def _check_content_type(content_type: str | None, media: _BodyMedia) -> None:
    if content_type is None or not content_type.strip():
        return
    name, *params = content_type.split(";")
    if not media.accepts(name.strip().lower()):
        raise _unsupported(media.wrong_type)
    for param in params:
        key, _, value = param.partition("=")
        if key.strip().lower() == "charset":
            charset = value.strip().strip('"').lower()
            if charset not in _UTF8_CHARSETS:
                raise _unsupported(media.wrong_charset(charset))


def _check(content_type: str | None, content_encoding: str | None, media: _BodyMedia) -> None:
    _check_encoding(content_encoding, media)
    _check_content_type(content_type, media)


def check_body_headers(request: Request, media_type: BodyMediaType) -> None:
    """415 unless the body is plain ``media_type``, checked in this order: one
    ``Content-Type`` at most; not content-encoded (no ``Content-Encoding`` but ``identity``: the
    service inflates nothing); the media type (JSON: ``application/json`` or
    ``application/*+json``; CSV: ``text/csv`` or ``text/plain``); UTF-8 (no charset, or utf-8 /
    us-ascii, its subset: RFC 8259 section 8.1).

    A missing or empty ``Content-Type`` is taken as ``media_type``: a JSON body that is not JSON
    then gets 422, which says more than a 415 would.
    """
    media = _MEDIA[media_type]
    content_types = request.headers.getlist("content-type")
    if len(content_types) > 1:
        raise _unsupported(media.one_type)
    encodings = request.headers.getlist("content-encoding")
    _check(
        content_types[0] if content_types else None,
        ",".join(encodings) if encodings else None,
        media,
    )
