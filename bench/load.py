"""HTTP load on loopback: the empty endpoint beside a cached and an uncached standard request.

Starts ``uvicorn app.main:app`` on a free 127.0.0.1 port, then, with ``--concurrency`` clients:

- ``healthz``: ``GET /healthz`` (the empty endpoint: the server's floor);
- ``cached``: the standard request (MODEL.md section 5, analytic, 1e3 s every 10 s), posted once
  to warm the cache and then repeatedly (every answer a hit);
- ``uncached``: the standard request at a new latitude each time (every answer a miss: parsing,
  validation, the numerics and serialization).

It prints requests/s and p50/p99 latency for each, and the cached and uncached figures as ratios to
healthz from the same run. Each phase is bounded by its request count and ``--max-seconds``.

    .venv/bin/python bench/load.py [--requests 2000] [--uncached-requests 200] [--concurrency 8]
"""

from __future__ import annotations

import argparse
import asyncio
import copy
import os
import sys
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np
import orjson

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from api_schemas import SEED_SCENARIO_REQUEST  # noqa: E402
from bench._server import free_port, start, stop  # noqa: E402

Send = Callable[[int], Awaitable[httpx.Response]]


@dataclass
class Phase:
    name: str
    count: int
    seconds: float
    latencies_s: list[float]
    statuses: dict[int, int]

    @property
    def rps(self) -> float:
        return self.count / self.seconds

    def percentile_ms(self, q: float) -> float:
        return float(np.percentile(self.latencies_s, q) * 1e3)


async def _phase(name: str, send: Send, requests: int, concurrency: int, cap_s: float) -> Phase:
    latencies: list[float] = []
    statuses: dict[int, int] = {}
    next_index = 0
    started = time.perf_counter()
    deadline = started + cap_s

    async def client() -> None:
        nonlocal next_index
        while next_index < requests and time.perf_counter() < deadline:
            index = next_index
            next_index += 1
            t0 = time.perf_counter()
            response = await send(index)
            latencies.append(time.perf_counter() - t0)
            statuses[response.status_code] = statuses.get(response.status_code, 0) + 1

    await asyncio.gather(*(client() for _ in range(concurrency)))
    return Phase(name, len(latencies), time.perf_counter() - started, latencies, statuses)


def _standard_request(latitude_deg: float | None = None) -> bytes:
    request = copy.deepcopy(SEED_SCENARIO_REQUEST)
    if latitude_deg is not None:
        request["site"]["latitude_deg"] = latitude_deg
    return orjson.dumps(request)


async def _run(args: argparse.Namespace, base_url: str) -> list[Phase]:
    n = args.concurrency
    limits = httpx.Limits(max_connections=n, max_keepalive_connections=n)
    headers = {"content-type": "application/json"}
    cached_body = _standard_request()
    # Distinct latitudes: each body has its own key, so every one is computed.
    uncached_bodies = [_standard_request(10.0 + 1e-6 * k) for k in range(args.uncached_requests)]
    async with httpx.AsyncClient(base_url=base_url, limits=limits, timeout=60) as client:
        warm = await client.post("/v1/predictions", content=cached_body, headers=headers)
        assert warm.status_code == 200, warm.text
        for _ in range(50):
            await client.get("/healthz")

        async def healthz(_: int) -> httpx.Response:
            return await client.get("/healthz")

        async def cached(_: int) -> httpx.Response:
            return await client.post("/v1/predictions", content=cached_body, headers=headers)

        async def uncached(i: int) -> httpx.Response:
            return await client.post("/v1/predictions", content=uncached_bodies[i], headers=headers)

        cap = args.max_seconds
        return [
            await _phase("healthz", healthz, args.requests, n, cap),
            await _phase("cached", cached, args.requests, n, cap),
            await _phase("uncached", uncached, args.uncached_requests, n, cap),
        ]


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    parser.add_argument("--requests", type=int, default=2000, help="per phase (healthz, cached)")
    parser.add_argument("--uncached-requests", type=int, default=200)
    parser.add_argument("--concurrency", type=int, default=8)
    parser.add_argument("--max-seconds", type=float, default=30.0, help="cap per phase")
    parser.add_argument("--processes", type=int, default=2, help="GYRODRIFT_COMPUTE_PROCESSES")
    args = parser.parse_args()

    port = free_port()
    server = start(port, {"GYRODRIFT_COMPUTE_PROCESSES": str(args.processes)})
    try:
        phases = asyncio.run(_run(args, f"http://127.0.0.1:{port}"))
    finally:
        stop(server)

    floor = phases[0]
    print(
        f"loopback, uvicorn (1 worker, {args.processes} compute processes), "
        f"{args.concurrency} concurrent clients, {os.cpu_count()} CPUs"
    )
    print(f"{'endpoint':<10} {'n':>6} {'req/s':>9} {'p50 ms':>8} {'p99 ms':>8}  statuses")
    for p in phases:
        print(
            f"{p.name:<10} {p.count:>6} {p.rps:>9.1f} {p.percentile_ms(50):>8.2f} "
            f"{p.percentile_ms(99):>8.2f}  {dict(sorted(p.statuses.items()))}"
        )
    print("ratios to healthz (same run):")
    for p in phases[1:]:
        print(
            f"  {p.name:<9} throughput x{p.rps / floor.rps:.3f}, "
            f"p50 x{p.percentile_ms(50) / floor.percentile_ms(50):.2f}, "
            f"p99 x{p.percentile_ms(99) / floor.percentile_ms(99):.2f}"
        )


if __name__ == "__main__":
    main()
