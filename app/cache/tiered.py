"""Result cache: the served documents (predictions, identifications, uploaded histories) by their
id, and single-flight.

``ByteCache`` is the interface every layer implements: the in-process LRU here, Redis in
``app.cache.redis``. ``TieredCache`` puts the LRU in front of the shared layer and says which
layer answered. Values are the exact response bytes, so a hit costs no re-serialization.

No single entry may take more than a fraction of the LRU (``max_entry_bytes``, by default 1/8 of
it): one huge result would otherwise evict everything else. Larger results are served but not
kept; ``TieredCache.put`` says whether a result was stored anywhere.
"""

from __future__ import annotations

import asyncio
import re
from collections import OrderedDict
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import Generic, Literal, NamedTuple, Protocol, TypeVar

from app.metrics import CACHE_LOOKUPS, CACHE_MEMORY_BYTES, CACHE_WRITES

__all__ = [
    "ByteCache",
    "SharedByteCache",
    "LruByteCache",
    "TieredCache",
    "CacheHit",
    "Layer",
    "ServedDocument",
    "SingleFlight",
    "is_key",
    "is_framed_document",
]

Layer = Literal["memory", "redis"]
T = TypeVar("T")

_KEY = re.compile(r"[0-9a-f]{64}")


def is_key(key: str) -> bool:
    """Whether ``key`` can be a document's id: a SHA-256 in lower-case hex (what the ids of
    predictions, identifications and histories are; other strings are looked up nowhere)."""
    return _KEY.fullmatch(key) is not None


def is_framed_document(key: str, value: bytes) -> bool:
    """Whether ``value`` looks like the document stored under ``key``, checked cheaply.

    Every document the cache holds (a prediction, an identification, a stored history) is written
    by orjson, no whitespace, with ``id`` as its first member, so it starts with
    ``{"id":"<key>",`` and ends with ``}``. That
    refuses anything else stored under the key (garbage, another program's value, a value cut
    short) in microseconds whatever its size; parsing it (orjson, about 110 MB/s on a float-array
    document: 150 ms on the event loop for a 16 MiB one) would cost far more on every hit and
    would catch only a document both well-framed and corrupted inside, which nothing writes.
    """
    return (
        len(value) > len(key) + 10
        and value.startswith(b'{"id":"')
        and value[7 : 7 + len(key)] == key.encode("ascii", "replace")
        and value[7 + len(key) : 9 + len(key)] == b'",'
        and value.endswith(b"}")
    )


class ByteCache(Protocol):
    """Bytes by string key."""

    async def get(self, key: str) -> bytes | None: ...

    async def put(self, key: str, value: bytes) -> bool:
        """Store ``value``; whether it was stored."""
        ...


class SharedByteCache(ByteCache, Protocol):
    """A layer that other replicas see too, and that may be away."""

    @property
    def available(self) -> bool: ...

    async def ping(self) -> bool: ...

    async def close(self) -> None: ...


class CacheHit(NamedTuple):
    value: bytes
    layer: Layer


@dataclass(frozen=True)
class ServedDocument:
    """A document as served (a prediction, an identification): its id, its bytes, and where it
    came from."""

    key: str
    document: bytes
    layer: Layer | None
    """Where it came from: a cache layer, or ``None`` when computed for this request."""
    stored: bool | None = None
    """When computed, whether the cache kept it (``None`` on a hit)."""


class LruByteCache:
    """In-process least-recently-used cache bounded by the total size of its values in bytes.

    A value larger than ``max_entry_bytes`` (by default 1/8 of ``max_bytes``) is not stored, so
    that no single value can evict most of the others. Used from the event loop only (no locking).
    """

    def __init__(self, max_bytes: int, max_entry_bytes: int | None = None) -> None:
        self.max_bytes = max_bytes
        default_entry = max_bytes // 8
        self.max_entry_bytes = min(
            max_bytes, default_entry if max_entry_bytes is None else max_entry_bytes
        )
        self.size_bytes = 0
        self._items: OrderedDict[str, bytes] = OrderedDict()

    def __len__(self) -> int:
        return len(self._items)

    async def get(self, key: str) -> bytes | None:
        value = self._items.get(key)
        if value is not None:
            self._items.move_to_end(key)
        return value

    def accepts(self, size: int) -> bool:
        """Whether a value of ``size`` bytes would be stored."""
        return size <= self.max_entry_bytes

    async def put(self, key: str, value: bytes) -> bool:
        if not self.accepts(len(value)):
            return False
        old = self._items.pop(key, None)
        if old is not None:
            self.size_bytes -= len(old)
        self._items[key] = value
        self.size_bytes += len(value)
        while self.size_bytes > self.max_bytes:
            _, evicted = self._items.popitem(last=False)
            self.size_bytes -= len(evicted)
        return True


class TieredCache:
    """The in-process LRU in front of an optional shared layer (Redis).

    A hit in the shared layer is copied into the LRU; a ``put`` goes to both. The shared layer
    answers only documents that pass ``is_framed_document`` for their key (it checks them).
    """

    def __init__(self, memory: LruByteCache, shared: SharedByteCache | None = None) -> None:
        self.memory = memory
        self.shared = shared

    async def lookup(self, key: str) -> CacheHit | None:
        value = await self.memory.get(key)
        CACHE_LOOKUPS.labels("memory", "miss" if value is None else "hit").inc()
        if value is not None:
            return CacheHit(value, "memory")
        if self.shared is None:
            return None
        value = await self.shared.get(key)
        if value is None:
            return None
        await self._put_memory(key, value)
        return CacheHit(value, "redis")

    async def put(self, key: str, value: bytes) -> bool:
        """Store in every layer that takes it; whether any did (a later lookup can hit)."""
        stored = await self._put_memory(key, value)
        if self.shared is not None:
            stored = await self.shared.put(key, value) or stored
        return stored

    async def _put_memory(self, key: str, value: bytes) -> bool:
        stored = await self.memory.put(key, value)
        CACHE_WRITES.labels("memory", "stored" if stored else "too_large").inc()
        CACHE_MEMORY_BYTES.set(self.memory.size_bytes)
        return stored

    async def close(self) -> None:
        if self.shared is not None:
            await self.shared.close()


class SingleFlight(Generic[T]):
    """Runs one computation per key at a time; concurrent callers of a key share its result.

    The computation runs in its own task, so a caller that goes away (client disconnect) does not
    cancel it for the others, and its result still reaches the cache.
    """

    def __init__(self) -> None:
        self._running: dict[str, asyncio.Task[T]] = {}

    def __len__(self) -> int:
        return len(self._running)

    def running(self, key: str) -> bool:
        return key in self._running

    async def run(self, key: str, compute: Callable[[], Awaitable[T]]) -> tuple[T, bool]:
        """Result of ``compute`` for ``key``, and whether this call started it."""
        task = self._running.get(key)
        leader = task is None
        if task is None:
            task = asyncio.ensure_future(compute())
            self._running[key] = task
            task.add_done_callback(self._finished(key))
        return await asyncio.shield(task), leader

    def _finished(self, key: str) -> Callable[[asyncio.Task[T]], None]:
        def done(task: asyncio.Task[T]) -> None:
            if self._running.get(key) is task:
                del self._running[key]
            if not task.cancelled():
                task.exception()  # retrieved here: every waiter may have gone away

        return done
