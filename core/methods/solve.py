"""Public entry points: one call from a model and a time grid to a solution or a comparison."""

from __future__ import annotations

import time
import tracemalloc
from collections.abc import Callable
from typing import NamedTuple, cast

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from core.arrays import FloatArray
from core.errors import InputError
from core.methods.analytic.propagation import check_representation, solve_analytic
from core.methods.cost import choose_method
from core.methods.reference import solve_reference
from core.model.compiled import CompiledModel, compile_model
from core.model.inputs import check_inputs
from core.types import (
    DriftSolution,
    Method,
    MethodComparison,
    PlatformModel,
    Representation,
    SolverName,
)

__all__ = [
    "MODEL_VERSION",
    "METHODS",
    "MethodEntry",
    "resolve_method",
    "predict",
    "compare",
    "relative_rotation_angle",
]

MODEL_VERSION = "gyrodrift-core/2"
"""Changes whenever a result for the same inputs may change; part of the HTTP cache key."""


class _Options(NamedTuple):
    tolerance: float
    representation: Representation
    check_step_s: float | None
    max_interval_s: float | None
    rtol: float


def _analytic(problem: CompiledModel, t: FloatArray, o: _Options) -> DriftSolution:
    return solve_analytic(
        problem,
        t,
        tolerance=o.tolerance,
        representation=o.representation,
        check_step_s=o.check_step_s,
        max_interval_s=o.max_interval_s,
    )


def _numerical(problem: CompiledModel, t: FloatArray, o: _Options) -> DriftSolution:
    return solve_reference(problem, t, rtol=o.rtol)


def _picard(problem: CompiledModel, t: FloatArray, o: _Options) -> DriftSolution:
    from core.methods.picard import solve_picard

    return solve_picard(problem, t)


Solver = Callable[[CompiledModel, FloatArray, _Options], DriftSolution]
Chooser = Callable[[PlatformModel, FloatArray, float], SolverName]


class MethodEntry(NamedTuple):
    """One row of :data:`METHODS`: a solver, or a rule that picks one (``choose``)."""

    summary: str
    solve: Solver | None = None
    choose: Chooser | None = None


METHODS: dict[str, MethodEntry] = {
    "analytic": MethodEntry("the paper's closed-form interval propagation (eq. 7, 8)", _analytic),
    "numerical": MethodEntry("DOP853 integration of the true model (the reference)", _numerical),
    "picard": MethodEntry("Chebyshev-Picard iteration of the true model (exact, fast)", _picard),
    "auto": MethodEntry(
        "analytic where it is estimated to need few intervals and to be cheaper, else picard",
        choose=choose_method,
    ),
}
"""Every method by name, as scipy's ``solve_ivp`` keeps its ``METHODS``: the one list the HTTP
contract's ``method`` field and :data:`core.types.Method` are checked against (tests)."""


def resolve_method(
    model: PlatformModel, t: FloatArray, method: str, tolerance: float
) -> SolverName:
    """The solver ``method`` runs on these inputs (itself, or the one ``auto`` picks).

    Raises
    ------
    InputError
        ``method`` is not in :data:`METHODS`.
    """
    entry = METHODS.get(method)
    if entry is None:
        raise InputError(
            "method", f"unknown method {method!r}; one of {sorted(METHODS)}", kind="unknown_method"
        )
    if entry.choose is not None:
        return entry.choose(model, t, tolerance)
    return cast(SolverName, method)


def _run(solver: SolverName, problem: CompiledModel, t: FloatArray, o: _Options) -> DriftSolution:
    solve = METHODS[solver].solve
    assert solve is not None, f"{solver} is a solver"
    return solve(problem, t, o)


MAX_CHECKS = 10**6
"""At most this many interval-end checks (``horizon / check_step_s``) or intervals
(``horizon / max_interval_s``) may be asked for."""


def _validate_options(
    tolerance: float,
    rtol: float,
    t: FloatArray,
    check_step_s: float | None = None,
    max_interval_s: float | None = None,
    representation: str = "liouville",
) -> None:
    check_representation(representation)  # any method: an unknown one is an error everywhere
    if not (np.isfinite(tolerance) and 0.0 < tolerance < 1.0):
        raise InputError("tolerance", "must be in (0, 1)")
    if not (np.isfinite(rtol) and 1e-14 <= rtol <= 1e-3):
        raise InputError("rtol", "must be in [1e-14, 1e-3]")
    horizon = float(t[-1])
    for name, value in (("check_step_s", check_step_s), ("max_interval_s", max_interval_s)):
        if value is None:
            continue
        if not (np.isfinite(value) and value > 0.0):
            raise InputError(name, "must be a positive number of seconds")
        if horizon / value > MAX_CHECKS:
            raise InputError(name, f"asks for more than {MAX_CHECKS} steps over the horizon")


def _set_up(
    model: PlatformModel, t_s: ArrayLike, method: str, o: _Options
) -> tuple[SolverName, CompiledModel, FloatArray]:
    """Check everything, pick the solver and compile the model: what predict and compare share."""
    t = check_inputs(model, t_s)
    _validate_options(o.tolerance, o.rtol, t, o.check_step_s, o.max_interval_s, o.representation)
    return resolve_method(model, t, method, o.tolerance), compile_model(model), t


def predict(
    model: PlatformModel,
    t_s: ArrayLike,
    method: Method = "analytic",
    *,
    tolerance: float = 1e-2,
    representation: Representation = "liouville",
    check_step_s: float | None = None,
    max_interval_s: float | None = None,
    rtol: float = 1e-12,
) -> DriftSolution:
    """Drift of the platform on the output grid ``t_s``.

    Parameters
    ----------
    model : PlatformModel
        SI inputs; see :mod:`core.types` for frames.
    t_s : array_like, shape (n,), s
        Strictly increasing output times, ``>= 0``.
    method : {"analytic", "numerical", "picard", "auto"}
        ``analytic``: the paper's closed-form interval propagation; ``numerical``: the reference
        integration of the true model (DOP853); ``picard``: Chebyshev-Picard iteration of the
        true model over the whole horizon (exact, fast); ``auto``: the cheapest of ``analytic``
        and ``picard`` that meets ``tolerance`` (:func:`core.methods.cost.choose_method`). The
        solution's ``method`` names the solver that ran.
    tolerance : float
        Analytic: an interval ends where ``|omega_true - c nu| > tolerance |omega_true|``.
    representation : {"liouville", "elliptic", "auto"}
        Analytic: eq. (8) everywhere, eq. (7) everywhere it can be identified, or eq. (7) only
        where its ``e^-y`` coefficient is not negligible.
    check_step_s : float, optional
        Analytic: spacing of the interval-end checks (default 1 % of the horizon).
    max_interval_s : float, optional
        Analytic: longest interval (default: the horizon).
    rtol : float
        Numerical: DOP853 relative tolerance.

    Returns
    -------
    DriftSolution

    Raises
    ------
    InputError
        Bad inputs, naming the parameter.
    """
    options = _Options(tolerance, representation, check_step_s, max_interval_s, rtol)
    solver, problem, t = _set_up(model, t_s, method, options)
    return _run(solver, problem, t, options)


def _measure(fn: Callable[[], DriftSolution]) -> tuple[DriftSolution, float, int]:
    """Wall time of one plain run, and tracemalloc peak of a second, traced run."""
    start = time.perf_counter()
    sol = fn()
    elapsed = time.perf_counter() - start
    was_tracing = tracemalloc.is_tracing()
    if not was_tracing:
        tracemalloc.start()
    tracemalloc.reset_peak()
    base, _ = tracemalloc.get_traced_memory()
    fn()
    _, peak = tracemalloc.get_traced_memory()
    if not was_tracing:
        tracemalloc.stop()
    return sol, elapsed, max(int(peak - base), 1)


def relative_rotation_angle(phi_a: FloatArray, phi_b: FloatArray) -> FloatArray:
    """Angle of ``R(phi_a)^T R(phi_b)`` for rotation vectors (n, 3), rad, in ``[0, pi]``.

    The difference of rotation vectors is not a distance between attitudes: it jumps by
    ``2 pi`` where a rotation passes ``pi`` and the vector flips to its antipode.
    """
    rel = Rotation.from_rotvec(phi_a).inv() * Rotation.from_rotvec(phi_b)
    return np.asarray(rel.magnitude(), dtype=np.float64)


def compare(
    model: PlatformModel,
    t_s: ArrayLike,
    method: Method = "analytic",
    *,
    tolerance: float = 1e-2,
    representation: Representation = "liouville",
    check_step_s: float | None = None,
    max_interval_s: float | None = None,
    rtol: float = 1e-12,
) -> MethodComparison:
    """Run ``method`` (``auto`` resolved) and the numerical reference on one grid; compare them.

    Each runs twice: once timed (``time.perf_counter``), once under ``tracemalloc`` for its
    peak memory (tracing slows the code, so the two are not measured in the same run).
    Deviations are defined in :class:`core.types.MethodComparison`.
    """
    options = _Options(tolerance, representation, check_step_s, max_interval_s, rtol)
    solver, problem, t = _set_up(model, t_s, method, options)
    solution, ta, ma = _measure(lambda: _run(solver, problem, t, options))
    reference, tr, mr = _measure(lambda: _run("numerical", problem, t, options))
    scale = float(np.max(reference.nu_rad_s))
    scale = scale if scale > 0.0 else 1.0

    def dev(a: FloatArray, b: FloatArray) -> float:
        return float(np.max(np.abs(a - b)) / scale)

    return MethodComparison(
        method=solver,
        solution=solution,
        reference=reference,
        max_projection_deviation=dev(solution.omega_platform_rad_s, reference.omega_platform_rad_s),
        max_inertial_projection_deviation=dev(
            solution.omega_inertial_rad_s, reference.omega_inertial_rad_s
        ),
        max_nu_deviation=dev(solution.nu_rad_s, reference.nu_rad_s),
        max_drift_angle_deviation_rad=float(
            np.max(relative_rotation_angle(solution.drift_angle_rad, reference.drift_angle_rad))
        ),
        method_time_s=ta,
        reference_time_s=tr,
        method_peak_memory_bytes=ma,
        reference_peak_memory_bytes=mr,
        time_ratio=tr / ta if ta > 0 else float("inf"),
        memory_ratio=mr / ma,
    )
