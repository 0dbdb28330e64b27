"""What one small request costs beyond its compute: the request path's overhead, on loopback.

Starts ``uvicorn app.main:app`` on a free 127.0.0.1 port and sends requests one at a time over one
keep-alive connection (no queuing: each figure is the path of a single request):

- ``healthz``: ``GET /healthz``, the server's floor (HTTP parsing, routing, middleware, client);
- ``cached``: the standard request (MODEL.md section 5, analytic, 1e3 s every 10 s, 101 points),
  posted once and then repeatedly (every answer a hit: parse, key, cache lookup);
- ``uncached``: the same at a new latitude each time (every answer a miss).

The compute time is the one the service reports (``gyrodrift_compute_duration_seconds`` on
``/metrics``, summed over the uncached phase: the numerics and encoding, as timed in the process
that ran them). The overhead of a request is its whole HTTP time minus that compute time. It prints
each phase's median and mean, the overheads, and their ratios to healthz from the same run.

    .venv/bin/python bench/request_path.py [--requests 400] [--uncached-requests 200]
        [--processes 2]
"""

from __future__ import annotations

import argparse
import copy
import os
import re
import statistics
import sys
import time
from pathlib import Path

import httpx
import orjson

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from api_schemas import SEED_SCENARIO_REQUEST  # noqa: E402
from bench._server import free_port, start, stop  # noqa: E402

HEADERS = {"content-type": "application/json"}


def _standard_request(latitude_deg: float | None = None) -> bytes:
    request = copy.deepcopy(SEED_SCENARIO_REQUEST)
    if latitude_deg is not None:
        request["site"]["latitude_deg"] = latitude_deg
    return orjson.dumps(request)


_COMPUTE = re.compile(r"^gyrodrift_compute_duration_seconds_(sum|count)\{[^}]*\} (\S+)$", re.M)


def _compute_totals(client: httpx.Client) -> tuple[float, float]:
    """Seconds and count of compute the service reports, over every method."""
    text = client.get("/metrics").text
    totals = {"sum": 0.0, "count": 0.0}
    for kind, value in _COMPUTE.findall(text):
        totals[kind] += float(value)
    return totals["sum"], totals["count"]


def _timed(send: object, n: int) -> list[float]:
    assert callable(send)
    latencies = []
    for i in range(n):
        t0 = time.perf_counter()
        response = send(i)
        latencies.append(time.perf_counter() - t0)
        assert response.status_code == 200, response.text[:300]
    return latencies


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").split("\n\n")[0])
    parser.add_argument("--requests", type=int, default=400, help="healthz and cached requests")
    parser.add_argument("--uncached-requests", type=int, default=200)
    parser.add_argument("--processes", type=int, default=2, help="GYRODRIFT_COMPUTE_PROCESSES")
    args = parser.parse_args()

    port = free_port()
    server = start(port, {"GYRODRIFT_COMPUTE_PROCESSES": str(args.processes)})
    cached_body = _standard_request()
    uncached_bodies = [_standard_request(20.0 + 1e-6 * k) for k in range(args.uncached_requests)]
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=60) as client:
            warm = [_standard_request(70.0 + 1e-6 * k) for k in range(20)]
            for body in [cached_body, *warm]:
                assert client.post("/v1/predictions", content=body, headers=HEADERS).is_success
            healthz = _timed(lambda _: client.get("/healthz"), args.requests)
            cached = _timed(
                lambda _: client.post("/v1/predictions", content=cached_body, headers=HEADERS),
                args.requests,
            )
            before = _compute_totals(client)
            uncached = _timed(
                lambda i: client.post(
                    "/v1/predictions", content=uncached_bodies[i], headers=HEADERS
                ),
                args.uncached_requests,
            )
            after = _compute_totals(client)
    finally:
        stop(server)

    computed = after[1] - before[1]
    assert computed == args.uncached_requests, (computed, args.uncached_requests)
    compute_ms = (after[0] - before[0]) / computed * 1e3
    floor_ms = statistics.median(healthz) * 1e3
    print(
        f"loopback, uvicorn (1 worker, {args.processes} compute processes), one request at a "
        f"time, {os.cpu_count()} CPUs; body {len(cached_body)} B, 101 output points"
    )
    print(f"{'request':<10} {'n':>5} {'median ms':>10} {'mean ms':>9} {'overhead ms':>12}")
    rows = [("healthz", healthz, 0.0), ("cached", cached, 0.0), ("uncached", uncached, compute_ms)]
    for name, latencies, compute in rows:
        median = statistics.median(latencies) * 1e3
        mean = statistics.fmean(latencies) * 1e3
        print(
            f"{name:<10} {len(latencies):>5} {median:>10.3f} {mean:>9.3f} {median - compute:>12.3f}"
        )
    uncached_overhead = statistics.median(uncached) * 1e3 - compute_ms
    cached_ms = statistics.median(cached) * 1e3
    print(f"compute the service reports (uncached, mean): {compute_ms:.3f} ms")
    print("ratios (same run):")
    print(f"  cached   / healthz: x{cached_ms / floor_ms:.2f}")
    print(f"  uncached overhead / healthz: x{uncached_overhead / floor_ms:.2f}")
    print(
        f"  uncached overhead beyond healthz: {uncached_overhead - floor_ms:.3f} ms; "
        f"whole overhead {uncached_overhead:.3f} ms (target <= 1.5 ms: "
        f"x{uncached_overhead / 1.5:.2f} of it)"
    )


if __name__ == "__main__":
    main()
