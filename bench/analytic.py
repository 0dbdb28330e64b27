"""The lean analytic method against the reference (issue 8 item 3), all ratios from one run.

For each case: intervals, checks, microseconds per interval (the whole solve, and the interval
loop alone, i.e. without sampling the output grid), the time ratio reference / analytic (the
solvers alone, as ``core.compare`` measures them, and whole ``core.predict`` calls), the
projection deviation ``max |omega - omega_ref| / max nu_ref``, and the tracemalloc peaks with
the share the output arrays (11 floats per point, shared by both methods) take of each.

Times are the minimum over interleaved repeats (the machine is shared); run with
``.venv/bin/python bench/analytic.py``.
"""

from __future__ import annotations

import math
import sys
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import core  # noqa: E402
import core.methods.analytic.propagation as analytic  # noqa: E402
from core.examples import seed_scenario  # noqa: E402
from core.methods.reference import solve_reference  # noqa: E402
from core.model.compiled import compile_model  # noqa: E402

DEG_H = math.pi / 180.0 / 3600.0  # rad/s per deg/h
G = 9.80665


def bench_drift() -> core.DriftPolynomial:
    """bench/methods.py's bench-typical platform: biases of hundredths of deg/h,
    g-sensitivity ~0.1 deg/h/g, a g^2 term (SI here)."""
    rows = [
        ((0, 0, 0), (0.05, -0.03, 0.02)),
        ((1, 0, 0), (0.10, 0.02, -0.01)),
        ((0, 1, 0), (-0.02, 0.12, 0.03)),
        ((0, 0, 1), (0.01, -0.03, 0.08)),
        ((0, 0, 2), (0.01, 0.005, -0.01)),
    ]
    powers = np.array([r[0] for r in rows])
    coefficients = np.array([np.array(r[1]) * DEG_H / G ** sum(r[0]) for r in rows])
    return core.DriftPolynomial(powers, coefficients)


def cases() -> dict[str, tuple[core.PlatformModel, np.ndarray, float]]:
    seed = seed_scenario()
    return {
        "seed 1e3 s, 1001 pts, tol 1e-2": (seed, np.linspace(0.0, 1e3, 1001), 1e-2),
        "seed 1e4 s, 1001 pts, tol 1e-2": (seed, np.linspace(0.0, 1e4, 1001), 1e-2),
        "24 h at rest, deg/h terms, 1/min": (
            replace(seed, drift=bench_drift()),
            np.arange(0.0, 86400.0 + 1.0, 60.0),
            1e-2,
        ),
    }


def best(fn: Callable[[], Any], repeats: int, number: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(number):
            fn()
        times.append((time.perf_counter() - start) / number)
    return min(times)


def peak(fn: Callable[[], Any]) -> int:
    fn()
    tracemalloc.start()
    tracemalloc.reset_peak()
    base, _ = tracemalloc.get_traced_memory()
    fn()
    _, top = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return int(top - base)


def main() -> None:
    print(f"{'case':34s} {'ivs':>4s} {'chk':>4s} {'us/iv':>7s} {'loop':>6s} {'solver x':>9s}"
          f" {'predict x':>9s} {'dev %':>6s} {'mem x':>6s} {'out/peak a, r':>14s}")  # fmt: skip
    for name, (model, t, tol) in cases().items():
        run_case(name, model, t, tol)


def run_case(name: str, model: core.PlatformModel, t: np.ndarray, tol: float) -> None:
    problem = compile_model(model)
    sol = analytic.solve_analytic(problem, t, tolerance=tol)
    ref = solve_reference(problem, t)
    dev = float(
        np.max(np.abs(sol.omega_platform_rad_s - ref.omega_platform_rad_s)) / np.max(ref.nu_rad_s)
    )
    held: dict[str, tuple[Any, ...]] = {}
    real_sample = analytic._sample

    def keep(*args: Any) -> Any:
        held["args"] = args
        return real_sample(*args)

    setattr(analytic, "_sample", keep)  # noqa: B010
    analytic.solve_analytic(problem, t, tolerance=tol)
    setattr(analytic, "_sample", real_sample)  # noqa: B010

    ta, ts, tr, pa, pr = [], [], [], [], []
    for _ in range(5):  # interleaved, so that both see the same machine load
        ta.append(best(lambda: analytic.solve_analytic(problem, t, tolerance=tol), 3, 5))
        ts.append(best(lambda: real_sample(*held["args"]), 3, 5))
        tr.append(best(lambda: solve_reference(problem, t), 1, 1))
        pa.append(best(lambda: core.predict(model, t, "analytic", tolerance=tol), 3, 5))
        pr.append(best(lambda: core.predict(model, t, "numerical"), 1, 1))
    t_a, t_s, t_r = min(ta), min(ts), min(tr)
    n = len(sol.intervals)
    mem_a = peak(lambda: analytic.solve_analytic(problem, t, tolerance=tol))
    mem_r = peak(lambda: solve_reference(problem, t))
    outputs = 11 * 8 * t.size
    print(
        f"{name:34s} {n:4d} {int(sol.stats['checks']):4d} {t_a / n * 1e6:7.1f}"
        f" {(t_a - t_s) / n * 1e6:6.1f} {t_r / t_a:9.1f} {min(pr) / min(pa):9.1f}"
        f" {dev * 100:6.3f} {mem_r / mem_a:6.2f}"
        f" {outputs / mem_a * 100:5.0f}%, {outputs / mem_r * 100:3.0f}%"
    )
    print(
        f"{'':34s} analytic {t_a * 1e6:.0f} us (sampling {t_s * 1e6:.0f} us),"
        f" reference {t_r * 1e6:.0f} us; peaks {mem_a / 1e3:.0f} kB / {mem_r / 1e3:.0f} kB,"
        f" outputs {outputs / 1e3:.0f} kB"
    )


if __name__ == "__main__":
    main()
