"""Result cache: serialized ``Prediction`` documents by cache key, and single-flight.

``ByteCache`` is the interface every layer implements: the in-process LRU here, Redis in
``app.shared_cache``. ``TieredCache`` puts the LRU in front of the shared layer and says which
layer answered. Values are the exact response bytes, so a hit costs no re-serialization.
"""

from __future__ import annotations

import asyncio
from collections import OrderedDict
from collections.abc import Awaitable, Callable
from typing import Generic, Literal, NamedTuple, Protocol, TypeVar

from app.metrics import CACHE_LOOKUPS, CACHE_MEMORY_BYTES, CACHE_WRITES

__all__ = [
    "ByteCache",
    "SharedByteCache",
    "LruByteCache",
    "TieredCache",
    "CacheHit",
    "Layer",
    "SingleFlight",
]

Layer = Literal["memory", "redis"]
T = TypeVar("T")


class ByteCache(Protocol):
    """Bytes by string key."""

    async def get(self, key: str) -> bytes | None: ...

    async def put(self, key: str, value: bytes) -> None: ...


class SharedByteCache(ByteCache, Protocol):
    """A layer that other replicas see too, and that may be away."""

    @property
    def available(self) -> bool: ...

    async def ping(self) -> bool: ...

    async def close(self) -> None: ...


class CacheHit(NamedTuple):
    value: bytes
    layer: Layer


class LruByteCache:
    """In-process least-recently-used cache bounded by the total size of its values in bytes.

    A value larger than the bound is not stored. Used from the event loop only (no locking).
    """

    def __init__(self, max_bytes: int) -> None:
        self.max_bytes = max_bytes
        self.size_bytes = 0
        self._items: OrderedDict[str, bytes] = OrderedDict()

    def __len__(self) -> int:
        return len(self._items)

    async def get(self, key: str) -> bytes | None:
        value = self._items.get(key)
        if value is not None:
            self._items.move_to_end(key)
        return value

    async def put(self, key: str, value: bytes) -> None:
        if len(value) > self.max_bytes:
            return
        old = self._items.pop(key, None)
        if old is not None:
            self.size_bytes -= len(old)
        self._items[key] = value
        self.size_bytes += len(value)
        while self.size_bytes > self.max_bytes:
            _, evicted = self._items.popitem(last=False)
            self.size_bytes -= len(evicted)


class TieredCache:
    """The in-process LRU in front of an optional shared layer (Redis).

    A hit in the shared layer is copied into the LRU; a ``put`` goes to both.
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

    async def get(self, key: str) -> bytes | None:
        hit = await self.lookup(key)
        return None if hit is None else hit.value

    async def put(self, key: str, value: bytes) -> None:
        await self._put_memory(key, value)
        if self.shared is not None:
            await self.shared.put(key, value)

    async def _put_memory(self, key: str, value: bytes) -> None:
        stored = len(value) <= self.memory.max_bytes
        await self.memory.put(key, value)
        CACHE_WRITES.labels("memory", "stored" if stored else "too_large").inc()
        CACHE_MEMORY_BYTES.set(self.memory.size_bytes)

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
