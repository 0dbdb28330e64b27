"""From a validated request to SI core inputs: the output grid, units, attitude, the drift and the
history, and the work the request will take.

This is the one place where units are converted (``api_schemas.units``) and where the cross-field
rules of the contract are checked. The model's own preconditions (time order and sign, history
coverage and range, the quaternion's norm) are the core's: they are run here, before a request
is queued, and their errors reported at the request's fields.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

import core
from api_schemas.cache_key import DOCUMENT_VERSION, cache_key
from api_schemas.errors import InvalidRequest, core_errors_at, history_locs
from api_schemas.limits import Limits
from api_schemas.request import (
    OUTPUT_SERIES,
    AccelerationHistory,
    Attitude,
    PredictionRequest,
    Site,
    StoredAccelerationHistory,
)
from api_schemas.units import M_S2_PER_ACCELERATION_UNIT, RAD_S_PER_RATE_UNIT
from core.arrays import FloatArray
from core.types import Method, Representation, SolverName

__all__ = [
    "CoreRequest",
    "to_core_request",
    "output_grid",
    "GRID_END_RTOL",
    "history_to_core",
    "attitude_to_core",
    "refuse_duplicate_powers",
    "coefficient_unit",
    "site_to_core",
    "gravity_or_normal",
]

MAX_HISTORY_TIME_S = 1.0e9
"""History sample times beyond +-this, s, are refused (the contract's bound: 30 years)."""
GRID_END_RTOL = 1e-9


@dataclass(frozen=True)
class CoreRequest:
    """A validated request in core terms, with its cache key and its up-front work estimate.

    ``method`` is as requested; ``solver`` is the one that will run (``auto`` resolved by the
    work estimate). ``estimated_cost_s`` is the estimated CPU time of the solve (``compare``
    included), what admission control sorts and bounds requests by. Both are computed on first
    use (a cache hit never needs them) and then travel with the request when it is pickled to
    a worker. ``notes`` are what was done to the request as written.
    """

    key: str
    model: core.PlatformModel
    t_s: FloatArray
    method: Method
    tolerance: float
    representation: Representation
    compare: bool
    notes: tuple[str, ...] = ()
    include: frozenset[str] | None = None
    """The parts of the document to send (``output.include``); ``None``: all of them."""

    @functools.cached_property
    def estimate(self) -> core.WorkEstimate:
        # to_core_request ran the core's checks on these inputs (check_output_times and
        # check_history with coverage): not again here.
        return core.estimate_work(
            self.model,
            self.t_s,
            self.method,
            self.tolerance,
            self.compare,
            inputs_checked=True,
        )

    @property
    def solver(self) -> SolverName:
        return self.estimate.method

    @property
    def estimated_cost_s(self) -> float:
        return self.estimate.seconds


def output_grid(t_end_s: float, step_s: float, max_points: int) -> FloatArray:
    """The grid 0, step, 2 step, ... < t_end_s, then t_end_s itself, always.

    When ``t_end_s`` is a multiple of the step within ``GRID_END_RTOL`` it replaces the last
    multiple; otherwise it is added after it (the last step is then shorter).

    Raises
    ------
    InvalidRequest
        The grid would have more than ``max_points`` points.
    """
    ratio = t_end_s / step_s

    def too_many() -> InvalidRequest:
        return InvalidRequest.at(
            ("body", "output", "step_s"),
            f"the grid 0..t_end_s by step_s has about {ratio + 1:.6g} points; "
            f"at most {max_points} allowed",
            "too_many_points",
        )

    if not math.isfinite(ratio) or ratio > 2.0 * max_points:
        raise too_many()
    steps = round(ratio)
    # A horizon shorter than one step (by more than round-off of 0) still starts at t = 0.
    ends_on_grid = (steps > 0 or t_end_s == 0.0) and abs(ratio - steps) <= GRID_END_RTOL * max(
        1.0, ratio
    )
    if not ends_on_grid:
        steps = math.floor(ratio)
    points = steps + 1 if ends_on_grid else steps + 2
    if points > max_points:
        raise too_many()
    t = np.arange(points, dtype=np.float64) * step_s
    t[-1] = t_end_s
    return t


def _output_times(req: PredictionRequest, limits: Limits) -> FloatArray:
    out = req.output
    loc = ("body", "output")
    regular = out.t_end_s is not None or out.step_s is not None
    if regular and out.t_s is not None:
        raise InvalidRequest.at(
            loc, "give either t_end_s with step_s, or t_s, not both", "output_form"
        )
    if out.t_s is not None:
        with core_errors_at():  # the core owns the grid's preconditions (sign, order)
            t = core.check_output_times(out.t_s)
    elif out.t_end_s is not None and out.step_s is not None:
        if out.t_end_s > limits.max_horizon_s:
            raise InvalidRequest.at(
                (*loc, "t_end_s"), f"at most {limits.max_horizon_s:g} s allowed", "horizon_too_long"
            )
        t = output_grid(out.t_end_s, out.step_s, limits.max_output_points)
    else:
        missing = (
            "step_s" if out.t_end_s is not None else "t_end_s" if out.step_s is not None else "t_s"
        )
        raise InvalidRequest.at((*loc, missing), "give t_end_s with step_s, or t_s", "missing")
    if t[-1] > limits.max_horizon_s:
        raise InvalidRequest.at(
            (*loc, "t_s", len(t) - 1),
            f"at most {limits.max_horizon_s:g} s allowed",
            "horizon_too_long",
        )
    return t


def attitude_to_core(att: Attitude, loc: tuple[str | int, ...], notes: list[str]) -> FloatArray:
    """The platform-to-NED DCM of an attitude at ``loc`` (yaw/pitch/roll, or a quaternion whose
    norm the core checks and normalizes; the normalization is said in ``notes``)."""
    if att.quaternion is not None:
        angles_given = {"yaw_deg", "pitch_deg", "roll_deg"} & att.model_fields_set
        if angles_given:
            raise InvalidRequest.at(
                loc,
                "give either yaw/pitch/roll or quaternion, not both "
                f"({', '.join(sorted(angles_given))} given with quaternion)",
                "attitude_form",
            )
        with core_errors_at({"quaternion": (*loc, "quaternion")}):
            dcm = core.dcm_from_quaternion(att.quaternion)
        norm = float(np.linalg.norm(att.quaternion))
        if abs(norm - 1.0) > 1e-12:
            path = ".".join(map(str, loc[1:]))
            notes.append(f"{path}.quaternion had norm {norm:.9g}; it was normalized")
        return np.asarray(dcm, dtype=np.float64)
    yaw, pitch, roll = np.radians([att.yaw_deg, att.pitch_deg, att.roll_deg])
    return np.asarray(core.dcm_from_ypr(float(yaw), float(pitch), float(roll)), dtype=np.float64)


def refuse_duplicate_powers(powers: list[list[int]], loc: tuple[str | int, ...]) -> None:
    """A monomial given twice among the terms at ``loc`` is refused at the second one."""
    seen: dict[tuple[int, ...], int] = {}
    for k, term_powers in enumerate(powers):
        key = tuple(term_powers)
        if key in seen:
            raise InvalidRequest.at(
                (*loc, k, "powers"),
                f"powers {list(key)} already given in term {seen[key]}",
                "duplicate_powers",
            )
        seen[key] = k


def coefficient_unit(rate_unit: str, acceleration_unit: str, order: int) -> float:
    """SI value of one unit of a term's coefficient: (rad/s per rate unit) / (m/s^2 per
    acceleration unit) ** the term's total order."""
    accel = M_S2_PER_ACCELERATION_UNIT[acceleration_unit]
    return RAD_S_PER_RATE_UNIT[rate_unit] / accel**order


def site_to_core(site: Site) -> core.GeodeticSite:
    return core.GeodeticSite(latitude_rad=math.radians(site.latitude_deg), height_m=site.height_m)


def gravity_or_normal(gravity_m_s2: float | None, site: core.GeodeticSite) -> float:
    """The gravity given, or WGS-84 normal gravity at the site."""
    if gravity_m_s2 is not None:
        return gravity_m_s2
    return float(core.normal_gravity(site.latitude_rad, site.height_m))


def _drift(req: PredictionRequest) -> core.DriftPolynomial:
    drift = req.drift
    refuse_duplicate_powers([t.powers for t in drift.terms], ("body", "drift", "terms"))
    powers_arr = np.array([t.powers for t in drift.terms], dtype=np.int64)
    units = [
        coefficient_unit(drift.rate_unit, drift.acceleration_unit, int(n))
        for n in powers_arr.sum(axis=1)
    ]
    coefficients = np.array([t.coefficients for t in drift.terms], dtype=np.float64)
    coefficients *= np.asarray(units)[:, None]
    # A canonical term order, so that the same polynomial written in another order shares a key.
    idx = np.lexsort(powers_arr.T[::-1])
    return core.DriftPolynomial(powers=powers_arr[idx], coefficients=coefficients[idx])


def _history(req: PredictionRequest, t_out: FloatArray) -> core.SpecificForceHistory | None:
    return history_to_core(req.acceleration, float(t_out[-1]), ("body", "acceleration"))


def history_to_core(
    acc: AccelerationHistory | StoredAccelerationHistory | None,
    t_end_s: float,
    loc: tuple[str | int, ...],
) -> core.SpecificForceHistory | None:
    """An acceleration history in SI, checked: three components as long as the times, times
    within the contract's range, then the core's preconditions (:func:`core.check_history`:
    strictly increasing, covering ``[0, t_end_s]``, specific force within bounds), reported at
    ``loc``, the history's path in the request."""
    if acc is None:
        return None
    if isinstance(acc, StoredAccelerationHistory):
        # The web layer replaces a history id it holds by its samples before parsing.
        raise InvalidRequest.at(
            (*loc, "history_id"),
            "no history with this id is held (never uploaded, or evicted): upload it again "
            "with POST /v1/histories",
            "unknown_history",
        )
    n = len(acc.t_s)
    for name in ("a_n", "a_e", "a_d"):
        if len(getattr(acc, name)) != n:
            raise InvalidRequest.at(
                (*loc, name),
                f"has {len(getattr(acc, name))} samples but t_s has {n}",
                "length_mismatch",
            )
    t = np.asarray(acc.t_s, dtype=np.float64)
    if np.abs(t).max() > MAX_HISTORY_TIME_S:
        raise InvalidRequest.at(
            (*loc, "t_s"), f"times beyond +-{MAX_HISTORY_TIME_S:g} s", "out_of_range"
        )
    f = np.column_stack([acc.a_n, acc.a_e, acc.a_d]).astype(np.float64, copy=False)
    f *= M_S2_PER_ACCELERATION_UNIT[acc.unit]
    history = core.SpecificForceHistory(
        t_s=t, specific_force_ned_m_s2=f, interpolation=acc.interpolation
    )
    with core_errors_at(history_locs(loc)):
        core.check_history(history, t_end_s)
    return history


def _check_rotation(
    drift: core.DriftPolynomial,
    history: core.SpecificForceHistory | None,
    gravity_m_s2: float | None,
    t_end_s: float,
    limit_rad: float,
) -> None:
    """Refuse a drift that turns the platform absurdly far: the cost of both methods grows with
    the rotation (a coefficient in the wrong unit can ask for 1e17 rad, which never finishes).

    ``|omega| <= sum_k |K_k| |f|^order_k``, with ``|f|`` at most the largest specific force.
    """
    if history is None:
        f_max = float(gravity_m_s2 or 0.0)
    else:
        f_max = float(np.linalg.norm(history.specific_force_ned_m_s2, axis=1).max())
    norms = np.linalg.norm(drift.coefficients, axis=1)
    with np.errstate(over="ignore", invalid="ignore"):
        terms = np.where(norms > 0.0, norms * f_max ** drift.powers.sum(axis=1), 0.0)
        rate_rad_s = float(terms.sum())
        rotation_rad = rate_rad_s * t_end_s
    if not math.isfinite(rotation_rad) or rotation_rad > limit_rad:
        raise InvalidRequest.at(
            ("body", "drift"),
            f"the drift rate can reach {rate_rad_s:.3g} rad/s, up to {rotation_rad:.3g} rad of "
            f"rotation by t = {t_end_s:.6g} s; at most {limit_rad:g} rad allowed "
            "(is a coefficient in the wrong unit?)",
            "rotation_too_large",
        )


def _include(req: PredictionRequest) -> frozenset[str] | None:
    """``output.include`` as a set, or ``None`` when it names every part (or is omitted)."""
    if req.output.include is None:
        return None
    include = frozenset(req.output.include)
    return None if include >= frozenset(OUTPUT_SERIES) else include


def to_core_request(req: PredictionRequest, limits: Limits) -> CoreRequest:
    """Convert a validated request to SI core inputs, checking the cross-field rules.

    Raises
    ------
    InvalidRequest
        A rule across fields is broken (output form, lengths, coverage, duplicate powers...).
    """
    notes: list[str] = []
    # In the order of the document: the attitude's error is reported before the output's.
    attitude_np = attitude_to_core(req.attitude, ("body", "attitude"), notes)
    t_out = _output_times(req, limits)
    drift = _drift(req)
    history = _history(req, t_out)
    site = site_to_core(req.site)
    gravity = gravity_or_normal(req.gravity_m_s2, site) if history is None else None
    _check_rotation(drift, history, gravity, float(t_out[-1]), limits.max_rotation_rad)
    model = core.PlatformModel(
        site=site,
        attitude_np=attitude_np,
        drift=drift,
        history=history,
        gravity_m_s2=gravity,
        earth_rate_rad_s=req.earth_rate_rad_s,
    )
    # Tolerance and representation change the answer only where the analytic method may run.
    analytic_used = req.method in ("analytic", "auto") or req.compare
    canonical: dict[str, object] = {
        "document": DOCUMENT_VERSION,
        "model_version": core.MODEL_VERSION,
        "site": {"latitude_rad": site.latitude_rad, "height_m": site.height_m},
        "attitude_np": attitude_np,
        "drift": {"powers": drift.powers, "coefficients": drift.coefficients},
        "history": None
        if history is None
        else {
            "t_s": history.t_s,
            "specific_force_ned_m_s2": history.specific_force_ned_m_s2,
            "interpolation": history.interpolation,
        },
        "gravity_m_s2": gravity,
        "earth_rate_rad_s": req.earth_rate_rad_s,
        "t_s": t_out,
        "method": req.method,
        "compare": req.compare,
        # What was done to the request as written is in the document, so it is in the key: a
        # normalized quaternion and the exact attitude it normalizes to are two documents.
        "notes": notes,
        # Options that cannot change the answer are left out, so they do not split the cache.
        "tolerance": req.tolerance if analytic_used else None,
        "representation": req.representation if analytic_used else None,
    }
    include = _include(req)
    if include is not None:  # absent by default: the keys of full documents do not change
        canonical["include"] = sorted(include)
    return CoreRequest(
        key=cache_key(canonical),
        model=model,
        t_s=t_out,
        method=req.method,
        tolerance=req.tolerance,
        representation=req.representation,
        compare=req.compare,
        notes=tuple(notes),
        include=include,
    )
