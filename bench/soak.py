"""Soak on loopback: two replicas sharing a Redis, mixed traffic, Redis restarted in the middle.

Starts its own ``redis-server`` (free port, ``maxmemory`` + ``allkeys-lru``, no persistence) and
two ``uvicorn app.main:app`` replicas on free 127.0.0.1 ports, both using that Redis, each with a
small in-process cache so that the bounds are reached early. ``--concurrency`` clients then send,
round-robin over the replicas as a load balancer would, for ``--seconds`` (or ``--max-requests``):

- ``cached``: one of 20 fixed standard requests (MODEL.md section 5 at 20 latitudes) or a
  ``GET /v1/predictions/{id}`` of one of them: hits, in memory or in Redis;
- ``uncached``: the standard request at a latitude never sent before: parsing, the numerics,
  serialization, and a write to both cache layers;
- ``recent``: one of the last 64 uncached requests again, to whichever replica is next: a hit in
  memory if it computed it, in Redis if the other one did;
- ``bad``: invalid fields, truncated JSON, a wrong media type, an unknown id (4xx expected).

Halfway through, Redis is stopped for ``--redis-down-s`` and started again (empty). ``/readyz``
of both replicas is polled once a second throughout. Before the clients start, a warm-up fills
both in-process caches to their bound, so the memory figures at "start" and "end" compare
replicas whose every cache is full. The script prints throughput, p50/p99 per kind, the status
counts, the number of 5xx (must be 0), the readiness states seen, and each replica's resident
memory (its process and its worker processes) at boot, at start and at the end. It exits 1 if
any answer was a 5xx or a transport error.

    .venv/bin/python bench/soak.py [--seconds 180] [--concurrency 16]
"""

from __future__ import annotations

import argparse
import asyncio
import copy
import itertools
import os
import random
import sys
import time
from collections import Counter, deque
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import numpy as np
import orjson

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from api_schemas import SEED_SCENARIO_REQUEST  # noqa: E402
from tests.e2e.conftest import Server, start_server, stop_server  # noqa: E402
from tests.e2e.redis_server import RedisServer  # noqa: E402

MiB = 1024 * 1024
JSON = {"content-type": "application/json"}


def _request(latitude_deg: float) -> bytes:
    request = copy.deepcopy(SEED_SCENARIO_REQUEST)
    request["site"]["latitude_deg"] = latitude_deg
    return orjson.dumps(request)


def _bad_requests() -> list[tuple[str, str, bytes, dict[str, str]]]:
    """(method, path, body, headers) of requests that must be refused with a 4xx."""
    seed = _request(47.23)
    bad_latitude = copy.deepcopy(SEED_SCENARIO_REQUEST)
    bad_latitude["site"]["latitude_deg"] = 123.0
    bad_order = copy.deepcopy(SEED_SCENARIO_REQUEST)
    bad_order["drift"]["terms"][1]["powers"] = [9, 0, 0]
    bad_step = copy.deepcopy(SEED_SCENARIO_REQUEST)
    bad_step["output"]["step_s"] = -1.0
    return [
        ("POST", "/v1/predictions", orjson.dumps(bad_latitude), JSON),
        ("POST", "/v1/predictions", orjson.dumps(bad_order), JSON),
        ("POST", "/v1/predictions", orjson.dumps(bad_step), JSON),
        ("POST", "/v1/predictions", seed[: len(seed) // 2], JSON),
        ("POST", "/v1/predictions", seed, {"content-type": "text/plain"}),
        ("GET", f"/v1/predictions/{'0' * 64}", b"", {}),
    ]


def _tree_rss_bytes(pid: int) -> int:
    """Resident memory of ``pid`` and all its descendants, from /proc."""
    total = 0
    pending = [pid]
    while pending:
        current = pending.pop()
        try:
            status = Path(f"/proc/{current}/status").read_text()
            children = Path(f"/proc/{current}/task/{current}/children").read_text().split()
        except OSError:
            continue
        for line in status.splitlines():
            if line.startswith("VmRSS:"):
                total += int(line.split()[1]) * 1024
        pending.extend(int(c) for c in children)
    return total


def _metric(text: str, name: str) -> float:
    for line in text.splitlines():
        if line.startswith(name + " ") or line.startswith(name + "{"):
            return float(line.rsplit(" ", 1)[1])
    return 0.0


@dataclass
class Tally:
    latencies_s: dict[str, list[float]] = field(default_factory=lambda: {})
    statuses: Counter[tuple[str, int]] = field(default_factory=Counter)
    layers: dict[str, Counter[str]] = field(default_factory=lambda: {})
    period = "before the outage"
    transport_errors: Counter[str] = field(default_factory=Counter)
    readiness: Counter[str] = field(default_factory=Counter)
    rss_trend: list[list[int]] = field(default_factory=list)

    def add(self, kind: str, seconds: float, response: httpx.Response) -> None:
        self.latencies_s.setdefault(kind, []).append(seconds)
        self.statuses[kind, response.status_code] += 1
        if response.status_code == 200 and kind != "readyz":
            layer = response.headers.get("x-cache-layer", "computed")
            self.layers.setdefault(self.period, Counter())[layer] += 1

    @property
    def count(self) -> int:
        return sum(len(v) for v in self.latencies_s.values())

    @property
    def server_errors(self) -> int:
        return sum(n for (_, status), n in self.statuses.items() if status >= 500)


async def _fill_caches(
    clients: list[httpx.AsyncClient], cache_bytes: int, fresh: itertools.count[int], cap_s: float
) -> float:
    """Send new requests to every replica until each in-process cache is at ~its bound."""
    started = time.perf_counter()

    async def fill(client: httpx.AsyncClient) -> None:
        while time.perf_counter() - started < cap_s:
            for _ in range(8):
                body = _request(-60.0 + 1e-7 * next(fresh))
                await client.post("/v1/predictions", content=body, headers=JSON)
            held = _metric((await client.get("/metrics")).text, "gyrodrift_cache_memory_bytes")
            if held >= 0.9 * cache_bytes:
                return

    await asyncio.gather(*(fill(c) for c in clients for _ in range(2)))
    return time.perf_counter() - started


async def _soak(args: argparse.Namespace, replicas: list[Server], redis: RedisServer) -> bool:
    """Run the soak and print its figures; whether no answer was a 5xx or a transport error."""
    n = args.concurrency
    limits = httpx.Limits(max_connections=n, max_keepalive_connections=n)
    clients = [httpx.AsyncClient(base_url=r.base_url, limits=limits, timeout=120) for r in replicas]
    tally = Tally()
    rng = random.Random(1)
    fresh = itertools.count()
    cached_bodies = [_request(10.0 + 2.0 * k) for k in range(20)]
    bad = _bad_requests()
    turn = itertools.count()
    recent: deque[bytes] = deque(maxlen=64)
    try:
        ids = []
        for body in cached_bodies:  # computed once, on replica A; B finds them in Redis
            response = await clients[0].post("/v1/predictions", content=body, headers=JSON)
            response.raise_for_status()
            ids.append(response.json()["id"])
        rss_boot = [_tree_rss_bytes(r.process.pid) for r in replicas]
        fill_s = await _fill_caches(clients, args.cache_bytes, fresh, cap_s=120.0)
        rss_start = [_tree_rss_bytes(r.process.pid) for r in replicas]

        started = time.perf_counter()
        deadline = started + args.seconds
        redis_stop_at = started + args.seconds / 2
        events: list[str] = []

        async def one(client: httpx.AsyncClient) -> None:
            draw = rng.random()
            if draw < args.uncached_share:
                kind, method = "uncached", "POST"
                path, body, headers = "/v1/predictions", _request(-70.0 + 1e-7 * next(fresh)), JSON
                recent.append(body)
            elif draw < args.uncached_share + args.recent_share and recent:
                kind, method = "recent", "POST"
                path, body, headers = "/v1/predictions", rng.choice(recent), JSON
            elif draw < args.uncached_share + args.recent_share + args.bad_share:
                kind = "bad"
                method, path, body, headers = rng.choice(bad)
            else:
                kind = "cached"
                k = rng.randrange(len(cached_bodies))
                if rng.random() < 0.25:
                    method, path, body, headers = "GET", f"/v1/predictions/{ids[k]}", b"", {}
                else:
                    method, path, body, headers = "POST", "/v1/predictions", cached_bodies[k], JSON
            t0 = time.perf_counter()
            try:
                response = await client.request(method, path, content=body, headers=headers)
            except httpx.TransportError as exc:
                tally.transport_errors[type(exc).__name__] += 1
                return
            tally.add(kind, time.perf_counter() - t0, response)

        async def worker() -> None:
            while time.perf_counter() < deadline and tally.count < args.max_requests:
                await one(clients[next(turn) % len(clients)])

        async def chaos() -> None:
            await asyncio.sleep(max(0.0, redis_stop_at - time.perf_counter()))
            redis.stop()
            tally.period = "Redis down"
            events.append(f"redis stopped at {time.perf_counter() - started:.1f} s")
            await asyncio.sleep(args.redis_down_s)
            redis.start()
            tally.period = "after the restart"
            events.append(f"redis started again (empty) at {time.perf_counter() - started:.1f} s")

        async def sample_memory() -> None:
            for k in range(1, 10):
                await asyncio.sleep(max(0.0, started + k * args.seconds / 10 - time.perf_counter()))
                tally.rss_trend.append([_tree_rss_bytes(r.process.pid) for r in replicas])

        async def probe() -> None:
            while time.perf_counter() < deadline:
                for name, client in zip("AB", clients, strict=True):
                    t0 = time.perf_counter()
                    try:
                        response = await client.get("/readyz")
                    except httpx.TransportError as exc:
                        tally.transport_errors[type(exc).__name__] += 1
                        continue
                    tally.add("readyz", time.perf_counter() - t0, response)
                    state = response.json()["status"]
                    tally.readiness[state] += 1
                    if state != "ok" and not any(e.startswith(f"{name} {state}") for e in events):
                        events.append(f"{name} {state} at {time.perf_counter() - started:.1f} s")
                await asyncio.sleep(1.0)

        await asyncio.gather(chaos(), probe(), sample_memory(), *(worker() for _ in range(n)))
        elapsed = time.perf_counter() - started
        rss_end = [_tree_rss_bytes(r.process.pid) for r in replicas]
        held = [
            _metric((await c.get("/metrics")).text, "gyrodrift_cache_memory_bytes") for c in clients
        ]
    finally:
        for client in clients:
            await client.aclose()
    _report(args, tally, elapsed, fill_s, events, rss_boot, rss_start, rss_end, held)
    return tally.server_errors == 0 and not tally.transport_errors


def _report(
    args: argparse.Namespace,
    tally: Tally,
    elapsed: float,
    fill_s: float,
    events: list[str],
    rss_boot: list[int],
    rss_start: list[int],
    rss_end: list[int],
    held: list[float],
) -> None:
    work = {k: v for k, v in tally.latencies_s.items() if k != "readyz"}
    count = sum(len(v) for v in work.values())
    every = np.concatenate([np.asarray(v) for v in work.values()])
    print(
        f"soak: {elapsed:.1f} s on loopback, 2 replicas (uvicorn, 1 compute process each, "
        f"in-process cache {args.cache_bytes // MiB} MiB) + Redis, {args.concurrency} clients, "
        f"{os.cpu_count()} CPUs; warm-up filled the caches in {fill_s:.1f} s"
    )
    for event in events:
        print(f"  {event}")
    print(f"requests: {count}, throughput {count / elapsed:.1f} req/s")
    print(f"{'kind':<9} {'n':>7} {'p50 ms':>8} {'p99 ms':>8}  statuses")
    rows = [(k, np.asarray(v)) for k, v in sorted(tally.latencies_s.items())]
    rows.append(("all", every))
    for kind, lat in rows:
        statuses: Counter[int] = Counter()
        for (k, status), c in tally.statuses.items():
            if k == kind or (kind == "all" and k != "readyz"):
                statuses[status] += c
        print(
            f"{kind:<9} {len(lat):>7} {np.percentile(lat, 50) * 1e3:>8.2f} "
            f"{np.percentile(lat, 99) * 1e3:>8.2f}  {dict(sorted(statuses.items()))}"
        )
    print("200s by where they came from (computed, or the cache layer that had them):")
    for period, layers in tally.layers.items():
        print(f"  {period:<18} {dict(sorted(layers.items()))}")
    print(f"readyz states seen: {dict(sorted(tally.readiness.items()))}")
    print(f"5xx: {tally.server_errors}; transport errors: {dict(tally.transport_errors) or 0}")
    for k, (name, boot, start, end, cache) in enumerate(
        zip("AB", rss_boot, rss_start, rss_end, held, strict=True)
    ):
        print(
            f"replica {name} RSS (process + workers): boot {boot / MiB:.1f} MiB, "
            f"start {start / MiB:.1f} MiB, end {end / MiB:.1f} MiB "
            f"(end - start {(end - start) / MiB:+.1f} MiB); cache holds {cache / MiB:.1f} MiB"
        )
        trend = [start, *(sample[k] for sample in tally.rss_trend), end]
        print(f"  every tenth of the run, MiB: {' '.join(f'{v / MiB:.1f}' for v in trend)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=180.0)
    parser.add_argument("--concurrency", type=int, default=16)
    parser.add_argument("--max-requests", type=int, default=2_000_000)
    parser.add_argument("--uncached-share", type=float, default=0.2)
    parser.add_argument("--recent-share", type=float, default=0.15)
    parser.add_argument("--bad-share", type=float, default=0.15)
    parser.add_argument("--redis-down-s", type=float, default=5.0)
    parser.add_argument("--cache-bytes", type=int, default=16 * MiB, help="per replica")
    args = parser.parse_args()

    redis = RedisServer(maxmemory="64mb")
    redis.start()
    env = {
        "GYRODRIFT_COMPUTE_PROCESSES": "1",
        "GYRODRIFT_REDIS_URL": redis.url,
        "GYRODRIFT_REDIS_RETRY_S": "0.5",
        "GYRODRIFT_CACHE_BYTES": str(args.cache_bytes),
    }
    replicas: list[Server] = []
    try:
        replicas = [start_server(env), start_server(env)]
        clean = asyncio.run(_soak(args, replicas, redis))
    finally:
        for replica in replicas:
            stop_server(replica)
        redis.close()
    sys.exit(0 if clean else 1)


if __name__ == "__main__":
    main()
