"""The Redis layer of the result cache, shared by every replica, behind a circuit breaker.

Redis is an optimisation, never a dependency: every failure makes a call return "not found" or
"not stored". A connection fault (refused, reset, timed out) also opens the breaker, so that for
a short, growing back-off no request waits on a dead Redis; then one call probes it and a success
closes the breaker again. redis-py reconnects on its own once the server is back. An error that
Redis itself answers (``WRONGTYPE`` on a key of another type, ``OOM``, a read-only replica) says
the server is up: that call fails alone and the breaker stays closed.

Nothing read from Redis is trusted: a value that is not the document of its key (see
``app.cache.is_framed_document``), or a key of another type, is a miss (metric result
``invalid``), deleted, and overwritten when the result is computed again.
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections.abc import Awaitable, Callable
from typing import Literal, TypeVar

import redis.asyncio as aioredis
from redis.asyncio.retry import Retry
from redis.backoff import NoBackoff
from redis.exceptions import ConnectionError as RedisConnectionError
from redis.exceptions import RedisError, ResponseError
from redis.exceptions import TimeoutError as RedisTimeoutError

from app.cache.tiered import is_framed_document
from app.metrics import CACHE_LOOKUPS, CACHE_WRITES, REDIS_AVAILABLE

__all__ = ["CircuitBreaker", "RedisByteCache"]

T = TypeVar("T")
Outcome = Literal["ok", "error", "skipped", "invalid"]
Validator = Callable[[str, bytes], bool]
# Faults of the connection (the server is away or too slow): these, and only these, open the
# breaker. OSError covers what the socket raises unwrapped; TimeoutError our own deadline.
CONNECTION_FAULTS: tuple[type[BaseException], ...] = (
    RedisConnectionError,
    RedisTimeoutError,
    OSError,
    TimeoutError,
)
Ticket = Literal["call", "probe"]
log = logging.getLogger("gyrodrift.app")


class CircuitBreaker:
    """Closed: calls go through. Open: calls are refused until ``retry_s`` has passed; then one
    call (the probe) goes through, and its outcome closes the breaker or reopens it for twice as
    long (at most ``max_retry_s``, by default 8 ``retry_s``).

    Hand-written (about 40 lines) rather than pybreaker or purgatory, for what they do not do:
    a ticket handed out before the call (``call`` or ``probe``: exactly one request probes an
    open breaker while the others skip Redis at once, with no await on that path), an open time
    that doubles on each failed probe (both libraries reopen for a fixed time), and ``/readyz``
    taking the probe ticket. pybreaker is synchronous; purgatory's asynchronous breaker is
    entered with ``async with await factory.get_breaker(name)``, an await on every cache call.
    """

    def __init__(
        self,
        retry_s: float,
        max_retry_s: float | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.retry_s = retry_s
        self.max_retry_s = 8.0 * retry_s if max_retry_s is None else max(max_retry_s, retry_s)
        self._clock = clock
        self._open_until: float | None = None
        self._backoff_s = retry_s
        self._probing = False

    @property
    def state(self) -> Literal["closed", "open"]:
        return "closed" if self._open_until is None else "open"

    def allow(self) -> Ticket | None:
        """``"call"`` or ``"probe"`` if a call may go through now (then ``record`` its outcome
        with the ticket), ``None`` if not."""
        if self._open_until is None:
            return "call"
        if self._probing or self._clock() < self._open_until:
            return None
        self._probing = True
        return "probe"

    def record(self, ticket: Ticket, ok: bool | None) -> None:
        """Outcome of an allowed call: success, failure, or ``None`` (cancelled: no verdict)."""
        if ticket == "probe":
            self._probing = False
        if ok is None:
            return
        if ok:
            self._open_until = None
            self._backoff_s = self.retry_s
        elif ticket == "probe":
            self._backoff_s = min(2.0 * self._backoff_s, self.max_retry_s)
            self._open_until = self._clock() + self._backoff_s
        elif self._open_until is None:
            self._open_until = self._clock() + self._backoff_s


class RedisByteCache:
    """``ByteCache`` over Redis: values expire after ``ttl_s``; larger than ``max_value_bytes``,
    they are not stored. Keys are ``{prefix}prediction:{key}`` for every kind of document (the
    name kept from when only predictions were stored). A value read back is answered only if
    ``validate(key, value)`` holds (by default: it is framed as the document of ``key``).
    """

    layer = "redis"

    def __init__(
        self,
        url: str,
        *,
        ttl_s: int,
        max_value_bytes: int,
        timeout_s: float,
        retry_s: float,
        prefix: str = "gyrodrift:",
        validate: Validator = is_framed_document,
    ) -> None:
        self.ttl_s = ttl_s
        self.validate = validate
        self.max_value_bytes = max_value_bytes
        self.prefix = f"{prefix}prediction:"
        self.breaker = CircuitBreaker(retry_s)
        # Two attempts at most (the second one on a fresh connection after a stale one failed),
        # and a hard bound on each call, name resolution included.
        self._deadline_s = 3.0 * timeout_s + 0.1
        self._client = aioredis.Redis.from_url(
            url,
            socket_timeout=timeout_s,
            socket_connect_timeout=timeout_s,
            retry=Retry(NoBackoff(), 1),
            health_check_interval=0,
        )
        REDIS_AVAILABLE.set(1)

    @property
    def available(self) -> bool:
        return self.breaker.state == "closed"

    def accepts(self, size: int) -> bool:
        return size <= self.max_value_bytes

    async def _call(
        self, what: str, operation: Callable[[], Awaitable[T]]
    ) -> tuple[Outcome, T | None]:
        """``("ok", result)``; ``("error", None)`` if it failed; ``("invalid", None)`` if Redis
        refused it for this key (``WRONGTYPE``); ``("skipped", None)`` if the breaker refused it.
        """
        ticket = self.breaker.allow()
        if ticket is None:
            return "skipped", None
        verdict: bool | None = None
        try:
            async with asyncio.timeout(self._deadline_s):
                result = await operation()
            verdict = True
            return "ok", result
        except CONNECTION_FAULTS as exc:
            verdict = False
            if self.breaker.state == "closed":
                log.warning("redis %s failed (%s); skipping Redis for a while", what, exc)
            return "error", None
        except RedisError as exc:
            # Redis answered, with an error for this call: the server is there.
            verdict = True
            if isinstance(exc, ResponseError) and str(exc).startswith("WRONGTYPE"):
                return "invalid", None
            log.warning("redis %s refused (%s)", what, exc)
            return "error", None
        finally:
            was_open = self.breaker.state == "open"
            self.breaker.record(ticket, verdict)
            if was_open and self.available:
                log.warning("redis answers again")
            REDIS_AVAILABLE.set(1 if self.available else 0)

    async def get(self, key: str) -> bytes | None:
        """The value of ``key`` if it is there and valid; a bad entry is deleted (a miss)."""
        outcome, value = await self._call("get", lambda: self._client.get(self.prefix + key))
        if outcome == "ok" and value is not None:
            if isinstance(value, bytes) and self.validate(key, value):
                CACHE_LOOKUPS.labels(self.layer, "hit").inc()
                return value
            outcome = "invalid"
        if outcome == "invalid":
            log.warning("redis holds an invalid entry for %s; ignored and deleted", key)
            # Another replica may have just overwritten it with a good one: then that is lost,
            # which costs a recomputation, not a wrong answer.
            await self._call("delete", lambda: self._client.delete(self.prefix + key))
        CACHE_LOOKUPS.labels(self.layer, "miss" if outcome == "ok" else outcome).inc()
        return None

    async def put(self, key: str, value: bytes) -> bool:
        """Store ``value`` under ``key`` (replacing whatever is there, of any type)."""
        if not self.accepts(len(value)):
            CACHE_WRITES.labels(self.layer, "too_large").inc()
            return False
        outcome, _ = await self._call(
            "set", lambda: self._client.set(self.prefix + key, value, ex=self.ttl_s)
        )
        CACHE_WRITES.labels(self.layer, "stored" if outcome == "ok" else outcome).inc()
        return outcome == "ok"

    async def ping(self) -> bool:
        """Whether Redis answers now (no call while the breaker is open)."""
        outcome, _ = await self._call("ping", self._client.ping)
        return outcome == "ok"

    async def close(self) -> None:
        await self._client.aclose()
