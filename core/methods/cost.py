"""Up-front work estimates: which method is cheapest for a request, and what it will cost.

Both are needed before any solver runs: ``method="auto"`` picks by them, and the service admits
or sheds a request by them. They are estimates (a factor of a few either way), computed in
milliseconds from the inputs alone, never a solve.

What sets each method's cost
----------------------------
analytic
    One interval per turn of the true drift axis by about the tolerance (the frozen-axis law
    holds while the axis stays within ``tolerance`` of ``c``), one more per jump of a step
    history. The axis turn is measured on the zeroth Picard iterate ``omega_0(t) = P(b(t))``
    (the drift angles are small, so the true axis is within ``|phi|`` of it).
picard
    Nodes (windows times nodes per window) times sweeps, plus the output points.
numerical
    DOP853 steps: a few per radian of the fastest turn (Earth, the load, the drift itself), and
    a restart at every break of the history.

The per-unit costs are measured on this code (``bench/methods.py`` prints them) and kept
deliberately round.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import get_args

import numpy as np

from core.arrays import FloatArray
from core.errors import InputError
from core.model.earth import earth_rate_ned, normal_gravity
from core.model.frames import cross
from core.model.history import History
from core.model.inputs import check_inputs
from core.model.polynomial import compile_polynomial
from core.types import Method, PlatformModel, SolverName

_METHOD_NAMES = frozenset(get_args(Method))

__all__ = ["WorkEstimate", "estimate_work", "choose_method", "AUTO_MAX_INTERVALS"]


# Seconds per unit of work, measured on a 2-core lab machine (bench/methods.py, bench/analytic.py,
# bench/picard.py print the figures they come from) and rounded up.
_FIXED_S = 1.0e-3  # compiling the model, the first jets or sweep: any method
_ANALYTIC_S_PER_INTERVAL = 3.5e-5  # jets, the predicted end and its confirming check
_ANALYTIC_S_PER_KNOT_CHECK = 5.0e-6  # every knot of a linear history inside an interval
_PICARD_S_PER_NODE_SWEEP = 1.0e-7  # vectorized over up to 16,384 nodes at a time
_PICARD_SWEEPS = 4
_PICARD_NODES_PER_SHORT_WINDOW = 3  # a short linear window between two knots (3 nodes resolve it)
_PICARD_NODES_PER_WINDOW = 12  # a window bounded by its turn
_PICARD_TURN_PER_WINDOW_RAD = 0.5  # gravity (Earth rate, the load) turn a window resolves
_S_PER_OUTPUT_POINT = 1.0e-6  # sampling and encoding one output time, any method
_NUMERICAL_S_PER_STEP = 5.0e-4  # one DOP853 step: 12 right-hand sides of python-level numpy
_NUMERICAL_MIN_STEPS = 8.0
_NUMERICAL_STEPS_PER_RAD = 6.0
_NUMERICAL_S_PER_SEGMENT = 1.0e-3  # a restart at a break: solver set-up and its first steps

_AXIS_SAMPLES = 20_000  # at most this many times to measure the axis turn on
_ANALYTIC_TURN_PER_TOLERANCE = 0.9  # measured: an interval lasts ~0.9 tolerance of axis turn

AUTO_MAX_INTERVALS = 64
"""``auto`` never takes the analytic method where it would need more intervals than this: past
that the interval count, not the closed form, sets its cost, and ``picard`` is exact anyway."""


@dataclass(frozen=True)
class WorkEstimate:
    """What a request will cost.

    Attributes
    ----------
    method : {"analytic", "numerical", "picard"}
        The method that will run (``auto`` resolved).
    seconds : float
        Estimated CPU seconds of the solve (not counting parsing).
    analytic_intervals : float
        Estimated interval count of the analytic method (whether or not it is the one used).
    axis_turn_rad : float
        Total turn of the zeroth-iterate drift axis over the horizon, rad.
    """

    method: SolverName
    seconds: float
    analytic_intervals: float
    axis_turn_rad: float


def _sample_times(model: PlatformModel, t_end: float) -> FloatArray:
    rate = abs(model.earth_rate_rad_s)
    n_earth = int(min(_AXIS_SAMPLES, max(64, math.ceil(rate * t_end / 0.02))))
    t = np.linspace(0.0, t_end, n_earth)
    if model.history is not None:
        knots = np.asarray(model.history.t_s, dtype=float)
        knots = knots[(knots >= 0.0) & (knots <= t_end)]
        if knots.size > _AXIS_SAMPLES:
            knots = knots[:: math.ceil(knots.size / _AXIS_SAMPLES)]
        t = np.union1d(t, knots)
    return t


def _specific_force_ned(model: PlatformModel, t: FloatArray, gravity: float) -> FloatArray:
    if model.history is None:
        return np.broadcast_to(np.array([0.0, 0.0, -gravity]), (t.size, 3))
    h = model.history
    # The history's own interpolation; a cubic one as linear, close enough for the estimate.
    kind = "linear" if h.interpolation == "cubic" else h.interpolation
    samples = History(
        kind, np.asarray(h.t_s, dtype=float), np.asarray(h.specific_force_ned_m_s2, dtype=float)
    )
    return samples(t)


def _axis_turn(model: PlatformModel, t: FloatArray) -> tuple[float, float]:
    """(total turn of ``P(b(t))``'s direction over ``t``, rad; max ``|P(b)|``, rad/s)."""
    lat = float(model.site.latitude_rad)
    g = model.gravity_m_s2
    gravity = float(normal_gravity(lat, model.site.height_m) if g is None else g)
    w = earth_rate_ned(lat, model.earth_rate_rad_s)
    speed = float(np.linalg.norm(w))
    axis = w / speed if speed > 0.0 else np.array([0.0, 0.0, 1.0])
    a = _specific_force_ned(model, t, gravity)
    angle = (speed * t)[:, None]
    along = (a @ axis)[:, None] * axis
    c_in_a = along + np.cos(angle) * (a - along) + np.sin(angle) * cross(axis[None, :], a)
    b = c_in_a @ np.asarray(model.attitude_np, dtype=float)  # C_np0^T C_in A, row-wise
    with np.errstate(all="ignore"):
        omega = compile_polynomial(model.drift)(b)
        nu = np.linalg.norm(omega, axis=1)
        unit = omega / np.where(nu > 0.0, nu, 1.0)[:, None]
        dots = np.clip(np.einsum("ij,ij->i", unit[1:], unit[:-1]), -1.0, 1.0)
        turn = float(np.sum(np.arccos(dots)))
    nu_max = float(np.max(nu)) if nu.size else 0.0
    return (turn if math.isfinite(turn) else math.inf), nu_max


def _breaks(model: PlatformModel, t_end: float) -> tuple[int, int]:
    """(jumps, kinks) of the history inside ``(0, t_end]``."""
    h = model.history
    if h is None:
        return 0, 0
    ht = np.asarray(h.t_s, dtype=float)
    inside = int(np.count_nonzero((ht > 0.0) & (ht < t_end)))
    if h.interpolation == "previous":
        return inside, 0
    if h.interpolation == "linear":
        return 0, inside
    return 0, 0


def _costs(
    model: PlatformModel, t_s: FloatArray, tolerance: float
) -> tuple[dict[str, float], float, float]:
    t_end = float(t_s[-1]) if t_s.size else 0.0
    n_out = float(t_s.size)
    turn, nu_max = _axis_turn(model, _sample_times(model, t_end))
    jumps, kinks = _breaks(model, t_end)
    intervals = max(1.0, turn / (_ANALYTIC_TURN_PER_TOLERANCE * max(tolerance, 1e-6))) + jumps
    analytic = (
        _FIXED_S
        + intervals * _ANALYTIC_S_PER_INTERVAL
        + kinks * _ANALYTIC_S_PER_KNOT_CHECK
        + n_out * _S_PER_OUTPUT_POINT
    )
    # Gravity turn in platform axes: the Earth's, and the load's (measured on the samples).
    gravity_turn = abs(model.earth_rate_rad_s) * t_end + turn
    drift_turn = nu_max * t_end
    nodes = (1.0 + jumps + kinks) * _PICARD_NODES_PER_SHORT_WINDOW + (
        gravity_turn + 10.0 * drift_turn
    ) / _PICARD_TURN_PER_WINDOW_RAD * _PICARD_NODES_PER_WINDOW
    picard = (
        _FIXED_S + nodes * _PICARD_SWEEPS * _PICARD_S_PER_NODE_SWEEP + n_out * _S_PER_OUTPUT_POINT
    )
    steps = _NUMERICAL_MIN_STEPS + _NUMERICAL_STEPS_PER_RAD * (gravity_turn + drift_turn)
    numerical = (
        _FIXED_S
        + steps * _NUMERICAL_S_PER_STEP
        + (jumps + kinks) * _NUMERICAL_S_PER_SEGMENT
        + n_out * _S_PER_OUTPUT_POINT
    )
    costs = {"analytic": analytic, "picard": picard, "numerical": numerical}
    return {k: (v if math.isfinite(v) else math.inf) for k, v in costs.items()}, intervals, turn


def choose_method(model: PlatformModel, t_s: FloatArray, tolerance: float) -> SolverName:
    """The method ``auto`` runs: the analytic method where it is cheap (few intervals) and
    cheaper than ``picard``; otherwise ``picard``, which is exact."""
    return estimate_work(model, t_s, "auto", tolerance).method


def estimate_work(
    model: PlatformModel,
    t_s: FloatArray,
    method: Method,
    tolerance: float,
    compare: bool = False,
    *,
    inputs_checked: bool = False,
) -> WorkEstimate:
    """Estimated cost of solving ``model`` on ``t_s`` by ``method`` (``auto`` resolved).

    With ``compare`` the numerical reference is added (each method runs twice: timed, then
    under tracemalloc). ``inputs_checked``: the caller has just run :func:`core.check_inputs`'
    checks on these inputs (the HTTP layer does, before it asks for the estimate), so an O(n)
    pass over a long history is not made again.

    Raises
    ------
    InputError
        The grid or the history breaks a precondition (:func:`core.check_inputs`), or
        ``method`` is unknown.
    """
    t = np.asarray(t_s, dtype=float) if inputs_checked else check_inputs(model, t_s)
    if method not in _METHOD_NAMES:
        raise InputError(
            "method",
            f"unknown method {method!r}; one of {sorted(_METHOD_NAMES)}",
            kind="unknown_method",
        )
    costs, intervals, turn = _costs(model, t, tolerance)
    used: SolverName
    if method == "auto":
        cheap = intervals <= AUTO_MAX_INTERVALS and costs["analytic"] <= costs["picard"]
        used = "analytic" if cheap else "picard"
    else:
        used = method
    seconds = costs[used]
    if compare:
        seconds = 2.0 * (seconds + (costs["numerical"] if used != "numerical" else 0.0))
    return WorkEstimate(
        method=used, seconds=seconds, analytic_intervals=intervals, axis_turn_rad=turn
    )
