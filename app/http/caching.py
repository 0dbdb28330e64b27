"""HTTP caching of served documents: the ``ETag`` of an id, ``If-None-Match``, result headers.

A document's id (the SHA-256 of its canonical request) is its strong validator, quoted.
"""

from __future__ import annotations

from app.cache.tiered import Layer

__all__ = ["etag", "etag_matches", "result_headers"]


def etag(key: str) -> str:
    """The ``ETag`` of the document with id ``key``."""
    return f'"{key}"'


def etag_matches(if_none_match: str, key: str) -> bool:
    """Whether an ``If-None-Match`` value names the document with id ``key``: ``*``, or a list
    of entity tags one of which (weak or strong: RFC 9110 section 13.1.2 compares weakly) is
    its ``ETag``."""
    for tag in if_none_match.split(","):
        tag = tag.strip()
        if tag == "*":
            return True
        if tag.removeprefix("W/").strip('"') == key:
            return True
    return False


def result_headers(
    key: str,
    location: str,
    layer: Layer | None,
    stored: bool | None = None,
    *,
    vary: str | None = None,
) -> dict[str, str]:
    """The headers of a served document: ``ETag``, ``X-Cache`` (hit when ``layer`` answered,
    miss when computed), ``Content-Location``, ``Vary`` when given, then ``X-Cache-Layer`` on a
    hit or, on a miss, ``X-Cache-Stored`` when ``stored`` says whether the cache kept it."""
    headers = {
        "ETag": etag(key),
        "X-Cache": "miss" if layer is None else "hit",
        "Content-Location": location,
    }
    if vary is not None:
        headers["Vary"] = vary
    if layer is not None:
        headers["X-Cache-Layer"] = layer
    elif stored is not None:
        headers["X-Cache-Stored"] = "yes" if stored else "no"
    return headers
