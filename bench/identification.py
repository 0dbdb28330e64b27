"""Time one 12-position identification over HTTP: the whole request, on loopback.

The test: the ``twelve`` position set (each platform axis up and down, at two azimuths), 30 min
per position with one reading a minute on each axis (30 x 3 readings), 5 terms on 3 axes (bias,
fX, fY, fZ, fZ^2: 15 unknowns), in deg/h and g, 1 arcsec noise. Starts ``uvicorn app.main:app``
on a free port (workers as configured by ``--processes``), posts the request once to warm up,
then ``--requests`` times with fresh noise (every answer a cache miss: parse, key, the fit in a
worker, encode), one at a time over one keep-alive connection. Prints the median, min and max
whole-request time, and the server-side figures of the last answer (iterations, forward solves).
Target: < 1 s per request.

    .venv/bin/python bench/identification.py [--requests 10] [--processes 1]
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import core  # noqa: E402
from api_schemas.identification import ypr_deg  # noqa: E402
from core import identify as ci  # noqa: E402

DEG_H = math.pi / 180.0 / 3600.0
G0 = core.STANDARD_GRAVITY_M_S2
POWERS = ((0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1), (0, 0, 2))
TRUE = np.array(
    [[0.5, -0.3, 0.2], [0.5, 0.2, -0.4], [0.1, 0.6, 0.3], [-0.3, 0.2, 0.7], [0.05, -0.03, 0.08]]
)
SIGMA = 4.85e-6  # 1 arcsec
T = np.arange(1.0, 31.0) * 60.0
SITE = core.GeodeticSite(latitude_rad=math.radians(47.23))


def truth() -> list[tuple[str, np.ndarray, np.ndarray]]:
    coefs = TRUE * np.array([DEG_H / G0 ** sum(p) for p in POWERS])[:, None]
    exps = tuple(
        ci.BenchExperiment(name, c, T, np.full((T.size, 3), SIGMA))
        for name, c in ci.position_set("twelve")
    )
    terms = tuple(ci.IdentificationTerm(p, (False,) * 3, coefs[k]) for k, p in enumerate(POWERS))
    angles = ci.forward_drift_angles(ci.IdentificationProblem(SITE, terms, exps), coefs)
    return [(e.name, e.attitude_np, a) for e, a in zip(exps, angles, strict=True)]


def request(runs: list[tuple[str, np.ndarray, np.ndarray]], seed: int) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    experiments = []
    for name, c, phi in runs:
        y, p, r = ypr_deg(c)
        noisy = phi + rng.normal(0.0, SIGMA, phi.shape)
        experiments.append(
            {
                "name": name,
                "attitude": {"yaw_deg": y, "pitch_deg": p, "roll_deg": r},
                "measurements": {
                    "t_s": T.tolist(),
                    "drift_angle_rad": {a: noisy[:, j].tolist() for j, a in enumerate("xyz")},
                    "sigma_rad": SIGMA,
                },
            }
        )
    return {
        "site": {"latitude_deg": 47.23},
        "model": {
            "rate_unit": "deg/h",
            "acceleration_unit": "g",
            "terms": [{"powers": list(p)} for p in POWERS],
        },
        "experiments": experiments,
    }


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--requests", type=int, default=10)
    parser.add_argument("--processes", type=int, default=1)
    args = parser.parse_args()
    port = _free_port()
    env = dict(os.environ, GYRODRIFT_COMPUTE_PROCESSES=str(args.processes))
    server = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "uvicorn",
            "app.main:app",
            "--port",
            str(port),
            "--log-level",
            "warning",
        ],
        cwd=REPO,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        runs = truth()
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=60.0) as client:
            for _ in range(300):
                try:
                    if client.get("/readyz").status_code == 200:
                        break
                except httpx.TransportError:
                    pass
                time.sleep(0.1)
            else:
                raise SystemExit("the server did not become ready")
            warm = client.post("/v1/identifications", json=request(runs, 0))
            warm.raise_for_status()
            times = []
            doc: dict[str, Any] = {}
            for i in range(args.requests):
                body = request(runs, i + 1)
                start = time.perf_counter()
                response = client.post("/v1/identifications", json=body)
                times.append(time.perf_counter() - start)
                response.raise_for_status()
                assert response.headers["x-cache"] == "miss"
                doc = response.json()
        print(
            f"12 positions x 30 readings x 3 axes, 15 unknowns, {args.requests} requests "
            f"({args.processes} worker process(es))"
        )
        print(
            f"whole request: median {statistics.median(times) * 1e3:.1f} ms, "
            f"min {min(times) * 1e3:.1f} ms, max {max(times) * 1e3:.1f} ms (target < 1000 ms)"
        )
        print(
            f"last answer: iterations {doc['iterations']}, forward solves {doc['forward_solves']}, "
            f"reduced chi2 {doc['reduced_chi2']:.3f}, rank {doc['observability']['rank']}"
        )
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=20)
        except subprocess.TimeoutExpired:
            server.kill()


if __name__ == "__main__":
    main()
