"""The paper's verification table on MODEL.md's scenario, and how the cost grows.

Run on demand (not part of the tests):  .venv/bin/python bench/verification.py [--quick]

Prints, from one run:
1. deviation of the analytic method from the reference (max projection deviation relative to
   max nu, as in MODEL.md section 5), interval counts, time and peak-memory ratios
   (reference / analytic) at tolerances 1e-2 and 3e-3 over 1e3 s and 1e4 s;
2. both methods' wall time and tracemalloc peak as the horizon grows (1e3 .. 1e5 s, 1001
   points) and as the output grid grows (1e3 .. 1e6 points over 1e3 s).

Times are medians of repeated runs (the machine is shared); peaks come from a separate traced
run, as in ``core.compare``. The paper reports 2.2x faster and 1.8x less memory.
"""

from __future__ import annotations

import argparse
import statistics
import time
import tracemalloc
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np

import core
from core.examples import seed_scenario


def timed(fn: Callable[[], Any], repeat: int) -> float:
    samples = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples)


def peak_bytes(fn: Callable[[], Any]) -> int:
    tracemalloc.start()
    tracemalloc.reset_peak()
    base, _ = tracemalloc.get_traced_memory()
    fn()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak - base


def result_bytes(sol: core.DriftSolution) -> int:
    arrays = (
        sol.t_s,
        sol.nu_rad_s,
        sol.omega_platform_rad_s,
        sol.omega_inertial_rad_s,
        sol.rotation_angle_rad,
        sol.drift_angle_rad,
    )
    return sum(a.nbytes for a in arrays if a is not sol.t_s)


def cost(
    model: core.PlatformModel, t: np.ndarray, method: str, repeat: int
) -> tuple[float, int, int]:
    """Median wall time, tracemalloc peak, and peak less the result's own arrays (working set)."""

    def run() -> core.DriftSolution:
        return core.predict(model, t, method=method)  # type: ignore[arg-type]

    sol = run()  # warm-up: imports, caches
    peak = peak_bytes(run)
    return timed(run, repeat), peak, max(peak - result_bytes(sol), 1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, smaller grids")
    args = parser.parse_args()
    repeat = 3 if args.quick else 7
    model = seed_scenario()

    print("1. Verification table (MODEL.md section 5; checks every 1 % of the horizon)")
    print(
        f"{'horizon':>9} {'tol':>6} {'intervals':>9} {'branches':<24} {'max dev':>8}"
        f" {'nu dev':>8} {'t_ref/t_an':>10} {'mem_ref/mem_an':>14}"
    )
    for horizon in (1e3, 1e4):
        t = np.linspace(0.0, horizon, 1001)
        for tol in (1e-2, 3e-3):
            cmp = core.compare(model, t, tolerance=tol)
            ratio_t = timed(partial(core.predict, model, t, "numerical"), repeat) / timed(
                partial(core.predict, model, t, tolerance=tol), repeat
            )
            branches: dict[str, int] = {}
            for iv in cmp.analytic.intervals:
                branches[iv.branch] = branches.get(iv.branch, 0) + 1
            label = ", ".join(f"{k} {v}" for k, v in sorted(branches.items()))
            print(
                f"{horizon:9.0e} {tol:6.0e} {len(cmp.analytic.intervals):9d} {label:<24}"
                f" {100 * cmp.max_projection_deviation:7.3f}% {100 * cmp.max_nu_deviation:7.4f}%"
                f" {ratio_t:10.2f} {cmp.memory_ratio:14.2f}"
            )

    header = (
        f"{'t_an ms':>9} {'t_ref ms':>9} {'ratio':>6} {'peak_an kB':>11} {'peak_ref kB':>11}"
        f" {'ratio':>6} {'work_an kB':>11} {'work_ref kB':>11} {'ratio':>6}"
    )

    def row(label: str, t: np.ndarray, r: int) -> None:
        ta, ma, wa = cost(model, t, "analytic", r)
        tr, mr, wr = cost(model, t, "numerical", r)
        print(
            f"{label:>9} {1e3 * ta:9.2f} {1e3 * tr:9.2f} {tr / ta:6.2f}"
            f" {ma / 1e3:11.1f} {mr / 1e3:11.1f} {mr / ma:6.2f}"
            f" {wa / 1e3:11.1f} {wr / 1e3:11.1f} {wr / wa:6.2f}"
        )

    print("\n2a. Cost against the horizon (1001 output points, tolerance 1e-2)")
    print("(peak: tracemalloc peak of the call; work: peak less the result's own arrays)")
    print(f"{'horizon':>9} " + header)
    for horizon in (1e3, 1e4, 1e5):
        row(f"{horizon:.0e}", np.linspace(0.0, horizon, 1001), repeat)

    print("\n2b. Cost against the number of output points (horizon 1e3 s, tolerance 1e-2)")
    print(f"{'points':>9} " + header)
    sizes = (10**3, 10**4, 10**5) if args.quick else (10**3, 10**4, 10**5, 10**6)
    for n in sizes:
        row(f"{n:d}", np.linspace(0.0, 1e3, n), repeat if n <= 10**4 else 3)


if __name__ == "__main__":
    main()
