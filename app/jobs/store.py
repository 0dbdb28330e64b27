"""Where job state and results live: Redis (shared by web replicas and workers) or memory.

A job is a hash of strings (``status``, ``progress``, timestamps, ``run``...), its spec (what to
compute), its rows (sweep case index -> row JSON: a row can only land at its own index), the set
of chunks done, and its result; every key has the job TTL. ``run`` is a token drawn when the job
is (re)started: work of an earlier run (a cancelled one, resubmitted) finds another token and
writes nothing. State changes are conditional on the current status (Lua scripts in Redis, a lock
in memory), so a late worker never turns a cancelled job into a succeeded one.

The interface is synchronous: workers call it directly, the web process from a thread.
"""

from __future__ import annotations

import threading
import time
from typing import Protocol

import redis

from api_schemas.jobs import JobStatus

__all__ = ["JobStore", "RedisJobStore", "MemoryJobStore", "STATUSES"]

STATUSES: tuple[JobStatus, ...] = ("queued", "running", "succeeded", "failed", "cancelled")
RESTARTABLE = ("failed", "cancelled")


class JobStore(Protocol):
    def create(self, job_id: str, fields: dict[str, str], spec: bytes) -> bool:
        """Store a new job (or restart a failed/cancelled one); ``False``: it exists already."""

    def get(self, job_id: str) -> dict[str, str] | None: ...

    def spec(self, job_id: str) -> bytes | None: ...

    def transition(
        self, job_id: str, allowed: tuple[str, ...], fields: dict[str, str], run: str | None = None
    ) -> bool:
        """Set ``fields`` if the status is one of ``allowed`` (and the run is ``run``)."""

    def add_rows(self, job_id: str, run: str, rows: dict[int, bytes]) -> int:
        """Store rows of a running job; the number of rows held, or -1 (not running, or another
        run: the rows are dropped)."""

    def rows(self, job_id: str, n: int) -> list[bytes | None]: ...

    def chunk_done(self, job_id: str, run: str, chunk: int) -> int:
        """Mark a chunk done; how many chunks are done (-1: another run)."""

    def put_result(self, job_id: str, run: str, data: bytes) -> bool: ...

    def result(self, job_id: str) -> bytes | None: ...

    def counts(self) -> dict[str, int]: ...

    def record_duration(self, kind: str, seconds: float) -> None: ...

    def drain_durations(self) -> list[tuple[str, float]]: ...

    def close(self) -> None:
        """Release the store's connections (the service's shutdown)."""

    def queue_depth(self) -> int | None: ...


_CREATE = """
local st = redis.call('HGET', KEYS[1], 'status')
if st and st ~= 'failed' and st ~= 'cancelled' then return 0 end
redis.call('DEL', KEYS[1], KEYS[2], KEYS[3], KEYS[4], KEYS[5])
redis.call('HSET', KEYS[1], unpack(ARGV, 3))
redis.call('SET', KEYS[2], ARGV[2], 'EX', ARGV[1])
redis.call('EXPIRE', KEYS[1], ARGV[1])
return 1
"""

_TRANSITION = """
local st = redis.call('HGET', KEYS[1], 'status')
if not st then return 0 end
if ARGV[2] ~= '' and redis.call('HGET', KEYS[1], 'run') ~= ARGV[2] then return 0 end
local ok = false
for s in string.gmatch(ARGV[1], '[^,]+') do if s == st then ok = true end end
if not ok then return 0 end
redis.call('HSET', KEYS[1], unpack(ARGV, 3))
return 1
"""

_ADD_ROWS = """
if redis.call('HGET', KEYS[1], 'status') ~= 'running' then return -1 end
if redis.call('HGET', KEYS[1], 'run') ~= ARGV[1] then return -1 end
redis.call('HSET', KEYS[2], unpack(ARGV, 3))
redis.call('EXPIRE', KEYS[2], ARGV[2])
local n = redis.call('HLEN', KEYS[2])
local cases = tonumber(redis.call('HGET', KEYS[1], 'cases') or '0')
if cases > 0 then
  local p = n / cases
  if p > tonumber(redis.call('HGET', KEYS[1], 'progress') or '0') then
    redis.call('HSET', KEYS[1], 'progress', tostring(p))
  end
end
return n
"""

_CHUNK_DONE = """
if redis.call('HGET', KEYS[1], 'run') ~= ARGV[1] then return -1 end
redis.call('SADD', KEYS[2], ARGV[3])
redis.call('EXPIRE', KEYS[2], ARGV[2])
return redis.call('SCARD', KEYS[2])
"""

_PUT_RESULT = """
if redis.call('HGET', KEYS[1], 'run') ~= ARGV[1] then return 0 end
redis.call('SET', KEYS[2], ARGV[3], 'EX', ARGV[2])
return 1
"""


def _text(value: object) -> str:
    return value.decode() if isinstance(value, bytes) else str(value)


class RedisJobStore:
    """Job state in Redis under ``{prefix}job:{id}...``; every key expires after ``ttl_s``."""

    def __init__(
        self, url: str, prefix: str, ttl_s: int, queue: str, timeout_s: float = 5.0
    ) -> None:
        self.client = redis.Redis.from_url(
            url, socket_timeout=timeout_s, socket_connect_timeout=timeout_s
        )
        self.prefix = prefix
        self.ttl_s = ttl_s
        self.queue = queue
        self._create = self.client.register_script(_CREATE)
        self._transition = self.client.register_script(_TRANSITION)
        self._add_rows = self.client.register_script(_ADD_ROWS)
        self._chunk_done = self.client.register_script(_CHUNK_DONE)
        self._put_result = self.client.register_script(_PUT_RESULT)

    def _k(self, job_id: str, part: str = "") -> str:
        return f"{self.prefix}job:{job_id}{':' + part if part else ''}"

    def _keys(self, job_id: str) -> list[str]:
        return [self._k(job_id, p) for p in ("", "spec", "rows", "done", "result")]

    def _index(self, job_id: str, status: str) -> None:
        pipe = self.client.pipeline(transaction=False)
        for s in STATUSES:
            if s != status:
                pipe.zrem(f"{self.prefix}jobs:{s}", job_id)
        pipe.zadd(f"{self.prefix}jobs:{status}", {job_id: time.time() + self.ttl_s})
        pipe.execute()

    @staticmethod
    def _flat(fields: dict[str, str]) -> list[str]:
        return [x for kv in fields.items() for x in kv]

    def create(self, job_id: str, fields: dict[str, str], spec: bytes) -> bool:
        args: list[bytes | str | int] = [self.ttl_s, spec, *self._flat(fields)]
        created = bool(self._create(keys=self._keys(job_id), args=args))
        if created:
            self._index(job_id, fields["status"])
        return created

    def get(self, job_id: str) -> dict[str, str] | None:
        raw = self.client.hgetall(self._k(job_id))
        if not raw:
            return None
        return {_text(k): _text(v) for k, v in raw.items()}

    def spec(self, job_id: str) -> bytes | None:
        value = self.client.get(self._k(job_id, "spec"))
        return value if isinstance(value, bytes) else None

    def transition(
        self, job_id: str, allowed: tuple[str, ...], fields: dict[str, str], run: str | None = None
    ) -> bool:
        args = [",".join(allowed), run or "", *self._flat(fields)]
        done = bool(self._transition(keys=[self._k(job_id)], args=args))
        if done and "status" in fields:
            self._index(job_id, fields["status"])
        return done

    def add_rows(self, job_id: str, run: str, rows: dict[int, bytes]) -> int:
        if not rows:
            return 0
        flat: list[bytes | str | int] = [x for i, row in rows.items() for x in (str(i), row)]
        keys = [self._k(job_id), self._k(job_id, "rows")]
        return int(self._add_rows(keys=keys, args=[run, self.ttl_s, *flat]))

    def rows(self, job_id: str, n: int) -> list[bytes | None]:
        key = self._k(job_id, "rows")
        out: list[bytes | None] = []
        for start in range(0, n, 5000):
            fields = [str(i) for i in range(start, min(n, start + 5000))]
            out.extend(v if isinstance(v, bytes) else None for v in self.client.hmget(key, fields))
        return out

    def chunk_done(self, job_id: str, run: str, chunk: int) -> int:
        keys = [self._k(job_id), self._k(job_id, "done")]
        return int(self._chunk_done(keys=keys, args=[run, self.ttl_s, chunk]))

    def put_result(self, job_id: str, run: str, data: bytes) -> bool:
        keys = [self._k(job_id), self._k(job_id, "result")]
        return bool(self._put_result(keys=keys, args=[run, self.ttl_s, data]))

    def result(self, job_id: str) -> bytes | None:
        value = self.client.get(self._k(job_id, "result"))
        return value if isinstance(value, bytes) else None

    def counts(self) -> dict[str, int]:
        now = time.time()
        pipe = self.client.pipeline(transaction=False)
        for s in STATUSES:
            pipe.zremrangebyscore(f"{self.prefix}jobs:{s}", "-inf", now)
            pipe.zcard(f"{self.prefix}jobs:{s}")
        replies = pipe.execute()
        return {s: int(replies[2 * n + 1]) for n, s in enumerate(STATUSES)}

    def record_duration(self, kind: str, seconds: float) -> None:
        key = f"{self.prefix}jobs:durations"
        pipe = self.client.pipeline(transaction=False)
        pipe.rpush(key, f"{kind} {seconds:.6f}")
        pipe.ltrim(key, -10_000, -1)
        pipe.expire(key, self.ttl_s)
        pipe.execute()

    def drain_durations(self) -> list[tuple[str, float]]:
        items = self.client.lpop(f"{self.prefix}jobs:durations", 1000) or []
        out = []
        for item in items if isinstance(items, list) else []:
            kind, _, seconds = _text(item).partition(" ")
            out.append((kind, float(seconds)))
        return out

    def queue_depth(self) -> int | None:
        return int(self.client.llen(self.queue))

    def close(self) -> None:
        self.client.close()


class MemoryJobStore:
    """The same in this process (embedded mode), with the same TTL."""

    def __init__(self, ttl_s: int) -> None:
        self.ttl_s = ttl_s
        self._lock = threading.Lock()
        self._jobs: dict[str, dict[str, str]] = {}
        self._specs: dict[str, bytes] = {}
        self._rows: dict[str, dict[int, bytes]] = {}
        self._done: dict[str, set[int]] = {}
        self._results: dict[str, bytes] = {}
        self._expires: dict[str, float] = {}
        self._durations: list[tuple[str, float]] = []

    def _purge(self) -> None:
        now = time.monotonic()
        for job_id in [j for j, t in self._expires.items() if t < now]:
            self._drop(job_id)
            del self._expires[job_id]

    def _drop(self, job_id: str) -> None:
        for table in (self._jobs, self._specs, self._rows, self._done, self._results):
            table.pop(job_id, None)

    def create(self, job_id: str, fields: dict[str, str], spec: bytes) -> bool:
        with self._lock:
            self._purge()
            current = self._jobs.get(job_id)
            if current is not None and current["status"] not in RESTARTABLE:
                return False
            self._drop(job_id)
            self._jobs[job_id] = dict(fields)
            self._specs[job_id] = spec
            self._expires[job_id] = time.monotonic() + self.ttl_s
            return True

    def get(self, job_id: str) -> dict[str, str] | None:
        with self._lock:
            self._purge()
            job = self._jobs.get(job_id)
            return dict(job) if job is not None else None

    def spec(self, job_id: str) -> bytes | None:
        with self._lock:
            return self._specs.get(job_id)

    def transition(
        self, job_id: str, allowed: tuple[str, ...], fields: dict[str, str], run: str | None = None
    ) -> bool:
        with self._lock:
            job = self._jobs.get(job_id)
            if job is None or job["status"] not in allowed:
                return False
            if run is not None and job.get("run") != run:
                return False
            job.update(fields)
            return True

    def add_rows(self, job_id: str, run: str, rows: dict[int, bytes]) -> int:
        with self._lock:
            job = self._jobs.get(job_id)
            if job is None or job["status"] != "running" or job.get("run") != run:
                return -1
            held = self._rows.setdefault(job_id, {})
            held.update(rows)
            cases = int(job.get("cases") or 0)
            if cases:
                job["progress"] = repr(max(float(job.get("progress", "0")), len(held) / cases))
            return len(held)

    def rows(self, job_id: str, n: int) -> list[bytes | None]:
        with self._lock:
            held = self._rows.get(job_id, {})
            return [held.get(i) for i in range(n)]

    def chunk_done(self, job_id: str, run: str, chunk: int) -> int:
        with self._lock:
            job = self._jobs.get(job_id)
            if job is None or job.get("run") != run:
                return -1
            done = self._done.setdefault(job_id, set())
            done.add(chunk)
            return len(done)

    def put_result(self, job_id: str, run: str, data: bytes) -> bool:
        with self._lock:
            job = self._jobs.get(job_id)
            if job is None or job.get("run") != run:
                return False
            self._results[job_id] = data
            return True

    def result(self, job_id: str) -> bytes | None:
        with self._lock:
            return self._results.get(job_id)

    def counts(self) -> dict[str, int]:
        with self._lock:
            self._purge()
            out: dict[str, int] = dict.fromkeys(STATUSES, 0)
            for job in self._jobs.values():
                out[job["status"]] += 1
            return out

    def record_duration(self, kind: str, seconds: float) -> None:
        with self._lock:
            self._durations.append((kind, seconds))

    def drain_durations(self) -> list[tuple[str, float]]:
        with self._lock:
            out, self._durations = self._durations, []
            return out

    def queue_depth(self) -> int | None:
        return None  # set by the embedded runner

    def close(self) -> None:
        pass
