"""Result cache: serialized ``Prediction`` documents by cache key, and single-flight.

``ByteCache`` is the interface every layer implements (the in-process LRU now, Redis behind it
later); values are the exact response bytes, so a hit costs no re-serialization.
"""

from __future__ import annotations

import asyncio
from collections import OrderedDict
from collections.abc import Awaitable, Callable
from typing import Protocol

__all__ = ["ByteCache", "LruByteCache", "SingleFlight"]


class ByteCache(Protocol):
    """Bytes by string key."""

    async def get(self, key: str) -> bytes | None: ...

    async def put(self, key: str, value: bytes) -> None: ...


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


class SingleFlight:
    """Runs one computation per key at a time; concurrent callers of a key share its result.

    The computation runs in its own task, so a caller that goes away (client disconnect) does not
    cancel it for the others, and its result still reaches the cache.
    """

    def __init__(self) -> None:
        self._running: dict[str, asyncio.Task[bytes]] = {}

    def __len__(self) -> int:
        return len(self._running)

    def running(self, key: str) -> bool:
        return key in self._running

    async def run(self, key: str, compute: Callable[[], Awaitable[bytes]]) -> tuple[bytes, bool]:
        """Result of ``compute`` for ``key``, and whether this call started it."""
        task = self._running.get(key)
        leader = task is None
        if task is None:
            task = asyncio.ensure_future(compute())
            self._running[key] = task
            task.add_done_callback(self._finished(key))
        return await asyncio.shield(task), leader

    def _finished(self, key: str) -> Callable[[asyncio.Task[bytes]], None]:
        def done(task: asyncio.Task[bytes]) -> None:
            if self._running.get(key) is task:
                del self._running[key]
            if not task.cancelled():
                task.exception()  # retrieved here: every waiter may have gone away

        return done
