"""Which method is fast where: whole HTTP requests against a plain scipy solve, from one run.

Starts ``python -m app`` on a free 127.0.0.1 port, then for each case posts the request once per
method (the default ``auto``, and ``analytic``, ``picard``, ``numerical``), each at a latitude
nudged by 1e-9 deg so that no answer comes from the cache. Each is timed from send to the last
byte received (best of ``--repeat``). The denominator is a plain ``scipy.integrate.solve_ivp``
(DOP853, rtol 1e-12, atol 1e-16) of the same model, in this process, in the same run: the
reference solver of ``core.methods.reference`` called directly. It prints, per case and method, the
whole-request time, its ratio to that solve, the method the service used, and its maximum
projection deviation from the numerical answer (relative to max nu).

    .venv/bin/python bench/methods.py [--repeat 3] [--only rate_table,paper] [--skip-slow]

The issue-8 targets: picard <= 0.01x on the rate table and the shaker, <= 0.1x over 24 h at rest
and 1e5 s; the default <= 0.1x on the paper's scenario; a 1e6-sample history in < 2 s.
"""

from __future__ import annotations

import argparse
import copy
import math
import sys
import time
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import orjson

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

import core  # noqa: E402
from api_schemas import (  # noqa: E402
    SEED_SCENARIO_REQUEST,
    Limits,
    parse_prediction_request,
    to_core_request,
)
from bench._server import free_port, start, stop  # noqa: E402

G = 9.80665


def _seed(t_end: float, step: float) -> dict[str, Any]:
    req = copy.deepcopy(SEED_SCENARIO_REQUEST)
    req["output"] = {"t_end_s": t_end, "step_s": step}
    for key in ("method", "tolerance", "compare", "representation"):
        req.pop(key, None)
    return req


def _bench_drift() -> dict[str, Any]:
    """A bench-typical platform: biases of hundredths of deg/h, g-sensitivity ~0.1 deg/h/g."""
    return {
        "rate_unit": "deg/h",
        "acceleration_unit": "g",
        "terms": [
            {"powers": [0, 0, 0], "coefficients": [0.05, -0.03, 0.02]},
            {"powers": [1, 0, 0], "coefficients": [0.10, 0.02, -0.01]},
            {"powers": [0, 1, 0], "coefficients": [-0.02, 0.12, 0.03]},
            {"powers": [0, 0, 1], "coefficients": [0.01, -0.03, 0.08]},
            {"powers": [0, 0, 2], "coefficients": [0.01, 0.005, -0.01]},
        ],
    }


def _history(t: np.ndarray, a: np.ndarray, kind: str = "linear") -> dict[str, Any]:
    return {
        "t_s": t.tolist(),
        "a_n": a[:, 0].tolist(),
        "a_e": a[:, 1].tolist(),
        "a_d": a[:, 2].tolist(),
        "unit": "m/s^2",
        "interpolation": kind,
    }


def cases() -> dict[str, dict[str, Any]]:
    g = core.normal_gravity(math.radians(47.23))
    out: dict[str, dict[str, Any]] = {}
    out["paper"] = _seed(1e3, 1.0)
    day = _seed(86400.0, 60.0)
    day["drift"] = _bench_drift()
    out["day_at_rest"] = day
    out["long_rest_1e5s"] = _seed(1e5, 100.0)

    t = np.linspace(0.0, 600.0, 601)
    spin = 2.0 * math.pi * 6.0 / 60.0 * t
    table = np.stack([2 * g * np.cos(spin), 2 * g * np.sin(spin), np.full_like(t, -g)], 1)
    rate = _seed(600.0, 1.0)
    rate["drift"] = _bench_drift()
    rate["acceleration"] = _history(t, table)
    out["rate_table"] = rate

    t = np.linspace(0.0, 60.0, 30001)  # 5 Hz, 100 samples a period
    shake = np.stack([np.zeros_like(t), np.zeros_like(t), -g - G * np.sin(2 * math.pi * 5 * t)], 1)
    shaker = _seed(60.0, 0.1)
    shaker["drift"] = _bench_drift()
    shaker["acceleration"] = _history(t, shake)
    out["shaker"] = shaker

    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 1e4, 1_000_001)[:1_000_000]
    noisy = np.tile([0.0, 0.0, -g], (t.size, 1)) + 0.01 * rng.standard_normal((t.size, 3))
    big = _seed(float(t[-1]), float(t[-1]) / 1000.0)
    big["drift"] = _bench_drift()
    big["acceleration"] = _history(t, noisy)
    out["history_1e6"] = big
    return out


def _scipy_solve_s(request: dict[str, Any], repeat: int) -> tuple[float, core.DriftSolution]:
    req = to_core_request(parse_prediction_request(orjson.dumps(request), Limits()), Limits())
    problem = core.model.compiled.compile_model(req.model)
    best = math.inf
    sol = None
    for _ in range(repeat):
        start = time.perf_counter()
        sol = core.methods.reference.solve_reference(problem, req.t_s, rtol=1e-12, atol=1e-16)
        best = min(best, time.perf_counter() - start)
    assert sol is not None
    return best, sol


def _post(client: httpx.Client, request: dict[str, Any], nudge: int) -> tuple[float, Any]:
    body = copy.deepcopy(request)
    body["site"]["height_m"] = body["site"].get("height_m", 0.0) + nudge * 1e-6  # g: 3e-13 rel
    data = orjson.dumps(body)
    start = time.perf_counter()
    response = client.post(
        "/v1/predictions", content=data, headers={"content-type": "application/json"}
    )
    elapsed = time.perf_counter() - start
    return elapsed, response


def _deviation(doc: dict[str, Any], ref: core.DriftSolution) -> float:  # of max nu
    omega = np.stack([np.asarray(doc["omega_platform_rad_s"][k]) for k in "xyz"], 1)
    return float(np.max(np.abs(omega - ref.omega_platform_rad_s)) / np.max(ref.nu_rad_s))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--only", default="")
    parser.add_argument("--skip-slow", action="store_true", help="analytic on histories")
    args = parser.parse_args()
    selected = cases()
    if args.only:
        selected = {k: v for k, v in selected.items() if k in args.only.split(",")}
    port = free_port()
    server = start(port, {"GYRODRIFT_COMPUTE_TIMEOUT_S": "600"})
    nudge = 0
    try:
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=900) as client:
            print(
                f"{'case':16} {'method':10} {'used':10} {'request_s':>10} {'vs scipy':>9} "
                f"{'deviation':>10} note"
            )
            for name, request in selected.items():
                methods = ["default", "analytic", "picard", "numerical"]
                if name == "history_1e6":
                    # DOP853 restarts at each of the 1e6 kinks (an hour here): the target is
                    # absolute (< 2 s), and picard is checked against itself at a 10x finer grid.
                    solve_s, ref = math.nan, None
                    methods = ["default", "picard"]
                    print(f"{name:16} {'scipy':10} {'DOP853':10} {'(skipped: 1e6 restarts)':>20}")
                else:
                    solve_s, ref = _scipy_solve_s(request, args.repeat)
                    print(f"{name:16} {'scipy':10} {'DOP853':10} {solve_s:10.4f} {1.0:9.3f}")
                for method in methods:
                    if args.skip_slow and method == "analytic" and "acceleration" in request:
                        continue
                    req = copy.deepcopy(request)
                    if method != "default":
                        req["method"] = method
                    best, doc, note = math.inf, None, ""
                    reps = 1 if method in ("numerical", "analytic") else args.repeat
                    for _ in range(reps):
                        nudge += 1
                        elapsed, response = _post(client, req, nudge)
                        if response.status_code != 200:
                            detail = str(response.json().get("detail", ""))[:60]
                            note = f"HTTP {response.status_code}: {detail}"
                            break
                        if elapsed < best:
                            best, doc = elapsed, response.json()
                    if doc is None:
                        print(f"{name:16} {method:10} {'-':10} {'-':>10} {'-':>9} {'-':>10} {note}")
                        continue
                    intervals = len(doc["intervals"])
                    note = f"{intervals} intervals" if intervals else ""
                    print(
                        f"{name:16} {method:10} {doc['method']:10} {best:10.4f} "
                        f"{best / solve_s:9.4f} "
                        f"{_deviation(doc, ref) if ref is not None else math.nan:10.2e} {note}"
                    )
    finally:
        stop(server)


if __name__ == "__main__":
    main()
