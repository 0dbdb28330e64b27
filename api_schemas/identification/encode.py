"""The bytes of the ``Identification`` and ``TestPlan`` documents (request units), and the check
that cached bytes are the identification they are stored under.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import orjson
from numpy.typing import NDArray

import core
from api_schemas.identification.request import _AXES
from api_schemas.identification.to_core import CoreIdentification
from core import identify as ci
from core.arrays import FloatArray

__all__ = [
    "METHOD_TEXT",
    "encode_identification",
    "encode_test_plan",
    "is_identification_document",
]


def _matrix(m: FloatArray) -> list[list[float | None]]:
    return [[None if not math.isfinite(v) else float(v) for v in row] for row in m.tolist()]


def _ref(powers: tuple[int, int, int], axis: int) -> dict[str, Any]:
    return {"powers": list(powers), "axis": _AXES[axis]}


def _observability(
    req: CoreIdentification, obs: ci.ObservabilityResult, params: tuple[tuple[int, int], ...]
) -> dict[str, Any]:
    terms = req.problem.terms
    combos = []
    for row in obs.null_space:
        members = [
            {**_ref(terms[k].powers, j), "weight": float(w)}
            for (k, j), w in zip(params, row, strict=True)
            if w != 0.0
        ]
        text = " ".join(
            f"{'+' if m['weight'] >= 0 else '-'} {abs(m['weight']):.6g} K{m['powers']}.{m['axis']}"
            for m in members
        ).removeprefix("+ ")
        combos.append(
            {
                "parameters": members,
                "description": (
                    f"adding t * ({text}) (request units) to the estimate, for any t, changes no "
                    "predicted reading: these coefficients are not separable by this test"
                ),
            }
        )
    return {
        "rank": obs.rank,
        "parameters": [_ref(terms[k].powers, j) for k, j in params],
        "condition_number": float(obs.condition_number)
        if math.isfinite(obs.condition_number)
        else None,
        "singular_values": [float(s) for s in obs.singular_values],
        "rank_threshold": obs.threshold,
        "unidentifiable": combos,
    }


def _terms_out(
    req: CoreIdentification,
    coefficients: FloatArray,
    params: tuple[tuple[int, int], ...],
    se: FloatArray,
    estimable: NDArray[np.bool_],
) -> list[dict[str, Any]]:
    out = []
    for k, term in enumerate(req.problem.terms):
        unit = req.term_units[k]
        ses: list[float | None] = [None, None, None]
        est: list[bool | None] = [None, None, None]
        for p, (kk, j) in enumerate(params):
            if kk == k:
                est[j] = bool(estimable[p])
                ses[j] = float(se[p] / unit) if estimable[p] else None
        note = None
        if any(e is False for e in est):
            note = (
                "some coefficients of this term are not estimable on their own (see "
                "observability.unidentifiable): their values are the minimum-norm split of what "
                "the test determines, not a measurement; their standard errors are null"
            )
        out.append(
            {
                "powers": list(term.powers),
                "coefficients": [float(c / unit) for c in coefficients[k]],
                "standard_errors": ses,
                "fixed": req.fixed[k],
                "estimated_axes": [a for a, e in zip(_AXES, term.estimate, strict=True) if e],
                "estimable": est,
                "note": note,
            }
        )
    return out


def _cov_out(cov: FloatArray, corr: FloatArray, units: FloatArray) -> tuple[Any, Any]:
    return _matrix(cov / units[:, None] / units[None, :]), _matrix(corr)


METHOD_TEXT = (
    "weighted least squares: linear first step (first-order design matrix), then Gauss-Newton "
    "with step halving on the exact model (Chebyshev-Picard forward solves), Jacobian from the "
    "variational equations along the current drift attitude"
)


def encode_identification(req: CoreIdentification, fit: ci.IdentificationResult) -> bytes:
    """The ``Identification`` document (``id`` first, then ``kind``: what the cache checks)."""
    cov, corr = _cov_out(fit.covariance, fit.correlation, req.units)
    doc = {
        "id": req.key,
        "kind": "identification",
        "model_version": core.MODEL_VERSION,
        "rate_unit": req.rate_unit,
        "acceleration_unit": req.acceleration_unit,
        "terms": _terms_out(
            req, fit.coefficients, fit.parameters, fit.standard_errors, fit.observability.estimable
        ),
        "parameters": [_ref(req.problem.terms[k].powers, j) for k, j in fit.parameters],
        "covariance": cov,
        "correlation": corr,
        "covariance_scaling": "reduced_chi2" if fit.covariance_scaled else "none",
        "chi2": fit.chi2,
        "dof": fit.dof,
        "reduced_chi2": fit.reduced_chi2 if math.isfinite(fit.reduced_chi2) else None,
        "iterations": fit.iterations,
        "converged": fit.converged,
        "forward_solves": fit.forward_solves,
        "residuals": [
            {
                "name": r.name,
                "rms_rad": r.rms_rad,
                "max_rad": r.max_rad,
                "readings": r.readings,
                "rejected": [
                    {
                        "index": p.index,
                        "t_s": p.t_s,
                        "axis": _AXES[p.axis],
                        "normalized_residual": p.normalized_residual,
                        "weight": p.weight,
                    }
                    for p in r.rejected
                ],
            }
            for r in fit.residuals
        ],
        "observability": _observability(req, fit.observability, fit.parameters),
        "method": METHOD_TEXT,
        "notes": list(req.notes),
    }
    return orjson.dumps(doc)


def ypr_deg(c: FloatArray) -> tuple[float, float, float]:
    """Yaw, pitch, roll of ``C_np`` in degrees as the documents give them
    (:func:`core.ypr_from_dcm`, rounded to 1e-12 deg so that a position's 90 reads 90)."""
    y, p, r = (round(math.degrees(a), 12) + 0.0 for a in core.ypr_from_dcm(c))
    return y, p, r


def encode_test_plan(req: CoreIdentification, plan: ci.TestPlanResult) -> bytes:
    """The ``TestPlan`` document."""
    cov, corr = _cov_out(plan.covariance, plan.correlation, req.units)
    coefs = np.array([t.coefficients for t in req.problem.terms])
    positions = []
    for name, c in req.positions:
        yaw, pitch, roll = ypr_deg(c)
        positions.append({"name": name, "yaw_deg": yaw, "pitch_deg": pitch, "roll_deg": roll})
    doc = {
        "kind": "test_plan",
        "model_version": core.MODEL_VERSION,
        "rate_unit": req.rate_unit,
        "acceleration_unit": req.acceleration_unit,
        "experiments": positions,
        "readings": plan.readings,
        "terms": _terms_out(
            req, coefs, plan.parameters, plan.standard_errors, plan.observability.estimable
        ),
        "parameters": [_ref(req.problem.terms[k].powers, j) for k, j in plan.parameters],
        "covariance": cov,
        "correlation": corr,
        "observability": _observability(req, plan.observability, plan.parameters),
        "notes": list(req.notes)
        + [
            "standard errors from the exact-model Jacobian at the starting coefficients, "
            "sigmas as given"
        ],
    }
    return orjson.dumps(doc)


def is_identification_document(key: str, value: bytes) -> bool:
    """Whether ``value`` is the ``Identification`` document of ``key`` (its first two members)."""
    return value.startswith(
        b'{"id":"' + key.encode("ascii", "replace") + b'","kind":"identification"'
    )
