"""The Chebyshev-Picard method against the DOP853 reference, case by case, from one run.

Run on demand (not part of the tests):  .venv/bin/python bench/picard.py [--quick]

For each case: in-process wall time of ``solve_picard`` (median of ``--repeat`` runs) and of a
plain ``solve_reference`` of the same compiled problem and grid (one run, or the median of
``--repeat`` when it is fast), their ratio, and the deviations: rates (``omega`` in platform
and inertial axes, ``nu``) relative to ``max nu`` of the reference, drift angles relative to
``max |phi|``, rotation angle relative to its largest value. The 1e6-sample history has no
reference run (a million DOP853 restarts); its line gives the time against the 2 s goal.
``--quick`` skips the references that take more than a few seconds here.

Targets (issue 8): rate table and shaker <= 0.01x, 24 h at rest and 1e5 s <= 0.1x, all within
1e-9; 1e6 samples < 2 s.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

import core
from core.examples import seed_scenario
from core.methods.picard import solve_picard
from core.methods.reference import solve_reference
from core.model.compiled import CompiledModel, compile_model

DEG_H = np.pi / 180.0 / 3600.0  # rad/s per deg/h
G0 = core.STANDARD_GRAVITY_M_S2


def timed(fn: Callable[[], Any], repeat: int) -> tuple[Any, float]:
    samples = []
    result = None
    for _ in range(repeat):
        start = time.perf_counter()
        result = fn()
        samples.append(time.perf_counter() - start)
    return result, statistics.median(samples)


def bench_model(**kw: Any) -> core.PlatformModel:
    """Bench-typical drift: biases of 0.02-0.1 deg/h, g-sensitive terms of 0.05 deg/h/g,
    a small g^2 term (deg/h/g^2), yaw/pitch/roll 30/10/-5 deg at 47.23 deg latitude."""
    k1 = 0.05 * DEG_H / G0
    powers = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 2]])
    coefficients = np.array(
        [
            [0.1 * DEG_H, -0.05 * DEG_H, 0.02 * DEG_H],
            [k1, 0.2 * k1, -0.3 * k1],
            [-0.4 * k1, k1, 0.1 * k1],
            [0.3 * k1, -0.2 * k1, k1],
            [0.01 * DEG_H / G0**2, -0.01 * DEG_H / G0**2, 0.02 * DEG_H / G0**2],
        ]
    )
    return core.PlatformModel(
        site=core.GeodeticSite(latitude_rad=float(np.radians(47.23))),
        attitude_np=core.dcm_from_ypr(*np.radians([30.0, 10.0, -5.0])),
        drift=core.DriftPolynomial(powers, coefficients),
        **kw,
    )


def with_history(model: core.PlatformModel, t_h: np.ndarray, a: np.ndarray, kind: str) -> Any:
    history = core.SpecificForceHistory(t_h, a, kind)  # type: ignore[arg-type]
    return core.PlatformModel(model.site, model.attitude_np, model.drift, history)


def rate_table() -> tuple[core.PlatformModel, np.ndarray]:
    g = core.normal_gravity(np.radians(47.23))
    t_h = np.arange(0.0, 601.0)
    w = 2.0 * np.pi * 0.1  # 6 rpm
    a = np.stack([2 * g * np.cos(w * t_h), 2 * g * np.sin(w * t_h), -g + 0 * t_h], axis=1)
    return with_history(seed_scenario(), t_h, a, "linear"), np.arange(0.0, 601.0)


def shaker(kind: str) -> tuple[core.PlatformModel, np.ndarray]:
    g = core.normal_gravity(np.radians(47.23))
    t_h = np.arange(0, 30001) / 500.0  # 5 Hz, 100 samples per period, 60 s
    a = np.stack([0 * t_h, 0 * t_h, -g + g * np.sin(2 * np.pi * 5.0 * t_h)], axis=1)
    return with_history(seed_scenario(), t_h, a, kind), np.linspace(0.0, 60.0, 601)


def million_samples() -> tuple[core.PlatformModel, np.ndarray]:
    g = core.normal_gravity(np.radians(47.23))
    t_h = np.linspace(0.0, 1e4, 1_000_000)  # 100 Hz for 1e4 s
    a = np.stack(
        [
            0.3 * g * np.sin(1.3 * t_h),
            0.2 * g * np.cos(0.7 * t_h),
            -g + 0.5 * g * np.sin(2 * np.pi * 2.0 * t_h),
        ],
        axis=1,
    )
    return with_history(seed_scenario(), t_h, a, "linear"), np.linspace(0.0, 1e4, 10001)


def deviations(sol: core.DriftSolution, ref: core.DriftSolution) -> dict[str, float]:
    nu = float(np.max(ref.nu_rad_s)) or 1.0
    phi = float(np.max(np.abs(ref.drift_angle_rad))) or 1.0
    ang = float(np.max(ref.rotation_angle_rad)) or 1.0
    rates = max(
        float(np.max(np.abs(sol.omega_platform_rad_s - ref.omega_platform_rad_s))),
        float(np.max(np.abs(sol.omega_inertial_rad_s - ref.omega_inertial_rad_s))),
        float(np.max(np.abs(sol.nu_rad_s - ref.nu_rad_s))),
    )
    return {
        "rates": rates / nu,
        "phi": float(np.max(np.abs(sol.drift_angle_rad - ref.drift_angle_rad))) / phi,
        "angle": float(np.max(np.abs(sol.rotation_angle_rad - ref.rotation_angle_rad))) / ang,
        "max_phi": phi,
    }


def run_case(
    name: str,
    model: core.PlatformModel,
    t: np.ndarray,
    target: str,
    repeat: int,
    reference: bool = True,
) -> None:
    problem: CompiledModel = compile_model(model)
    sol, tp = timed(lambda: solve_picard(problem, t), repeat)
    st = sol.stats
    info = (
        f"windows {st['windows']:.0f} x {st['nodes_per_window']:.0f} nodes,"
        f" {st['groups']:.0f} groups, {st['sweeps']:.0f} sweeps, restarts {st['restarts']:.0f},"
        f" fallback {st['fallback']:.0f}"
    )
    if not reference:
        print(f"{name:28s} picard {tp * 1e3:9.1f} ms  (no reference run)  target {target}")
        print(f"{'':28s} {info}")
        return
    ref, tr = timed(lambda: solve_reference(problem, t), 1)
    if tr < 0.5:
        ref, tr = timed(lambda: solve_reference(problem, t), repeat)
    dev = deviations(sol, ref)
    print(
        f"{name:28s} picard {tp * 1e3:9.1f} ms  reference {tr * 1e3:9.1f} ms"
        f"  ratio {tp / tr:8.4f}x  target {target}"
    )
    print(
        f"{'':28s} deviation: rates {dev['rates']:.1e} of max nu, drift angles"
        f" {dev['phi']:.1e} of max |phi| ({dev['max_phi']:.2e} rad), rotation angle"
        f" {dev['angle']:.1e}"
    )
    print(f"{'':28s} {info}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="skip the slow references")
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    r = args.repeat
    print("picard vs DOP853 reference (rtol 1e-12), in-process, same run\n")
    run_case("rate table 600 s", *rate_table(), "<= 0.01x", r)
    run_case("24 h at rest, 1/min", bench_model(), np.arange(0.0, 86400.0 + 1, 60.0), "<= 0.1x", r)
    run_case("1e5 s at rest, 1001 pts", bench_model(), np.linspace(0.0, 1e5, 1001), "<= 0.1x", r)
    run_case("seed scenario 1e3 s", seed_scenario(), np.linspace(0.0, 1e3, 1001), "-", r)
    run_case("seed scenario 1e4 s", seed_scenario(), np.linspace(0.0, 1e4, 1001), "-", r)
    run_case("seed scenario 1e5 s", seed_scenario(), np.linspace(0.0, 1e5, 1001), "<= 0.1x", r)
    run_case("shaker 5 Hz, cubic", *shaker("cubic"), "<= 0.01x", r)
    run_case("shaker 5 Hz, linear", *shaker("linear"), "<= 0.01x", r, reference=not args.quick)
    run_case("1e6 linear samples, 1e4 s", *million_samples(), "< 2 s", 1, reference=False)


if __name__ == "__main__":
    main()
