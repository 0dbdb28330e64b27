"""Cached answers against the empty endpoint, under wrk: requests per second from one run.

Starts ``python -m app`` on a free 127.0.0.1 port (one uvicorn worker, the default), warms the
cache with the README's 101-point request, then runs ``wrk`` (Debian package ``wrk``) for
``--seconds`` on each of:

- ``GET /healthz`` (the floor: routing, middleware, logging);
- ``POST /v1/predictions`` with the same body (a hit: parse, validate, key, memory lookup);
- ``GET /v1/predictions/{id}`` (a hit by id: no parsing at all).

It prints each rate and its ratio to healthz. The issue-8 target: the cached POST at >= 50 % of
healthz's rate.

    .venv/bin/python bench/cached.py [--seconds 5] [--connections 16] [--threads 2]
"""

from __future__ import annotations

import argparse
import copy
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import httpx
import orjson

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from api_schemas import SEED_SCENARIO_REQUEST  # noqa: E402
from bench._server import free_port, start, stop  # noqa: E402


def _wrk(url: str, args: argparse.Namespace, script: str | None = None) -> float:
    command = ["wrk", f"-t{args.threads}", f"-c{args.connections}", f"-d{args.seconds}s", url]
    if script is not None:
        command[1:1] = ["-s", script]
    out = subprocess.run(command, capture_output=True, text=True, check=True).stdout
    match = re.search(r"Requests/sec:\s+([0-9.]+)", out)
    non_2xx = re.search(r"Non-2xx or 3xx responses:\s+(\d+)", out)
    if non_2xx:
        raise SystemExit(f"{url}: {non_2xx.group(1)} non-2xx answers\n{out}")
    assert match, out
    return float(match.group(1))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=int, default=5)
    parser.add_argument("--connections", type=int, default=16)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    if shutil.which("wrk") is None:
        raise SystemExit("wrk is not installed (apt-get install wrk)")
    port = free_port()
    server = start(port)
    base = f"http://127.0.0.1:{port}"
    try:
        request = copy.deepcopy(SEED_SCENARIO_REQUEST)
        request["output"] = {"t_end_s": 1000.0, "step_s": 10.0}  # 101 points
        body = orjson.dumps(request)
        first = httpx.post(f"{base}/v1/predictions", content=body, timeout=60)
        first.raise_for_status()
        key = first.json()["id"]
        with tempfile.NamedTemporaryFile("w", suffix=".lua", delete=False) as lua:
            escaped = body.decode().replace("\\", "\\\\").replace('"', '\\"')
            lua.write(
                'wrk.method = "POST"\n'
                f'wrk.body = "{escaped}"\n'
                'wrk.headers["Content-Type"] = "application/json"\n'
            )
        try:
            healthz = _wrk(f"{base}/healthz", args)
            cached_post = _wrk(f"{base}/v1/predictions", args, lua.name)
            cached_get = _wrk(f"{base}/v1/predictions/{key}", args)
        finally:
            os.unlink(lua.name)
        print(f"{'endpoint':34} {'req/s':>10} {'vs healthz':>10}")
        for name, rate in (
            ("GET /healthz", healthz),
            ("POST /v1/predictions (cached)", cached_post),
            ("GET /v1/predictions/{id}", cached_get),
        ):
            print(f"{name:34} {rate:10.0f} {rate / healthz:10.2f}")
        print(f"bytes per answer: {len(first.content)} (101 points)")
    finally:
        stop(server)


if __name__ == "__main__":
    main()
