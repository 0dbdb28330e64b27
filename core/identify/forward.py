"""One experiment: the forward model of the read drift angles and its Jacobian in the
coefficients (variational equations on the quadrature grid)."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from core.arrays import BoolArray, FloatArray
from core.errors import InputError, WorkLimitError
from core.identify.problem import BenchExperiment, IdentificationProblem, IdentificationTerm
from core.identify.quadrature import (
    MAX_NODES,
    _at_nodes,
    _cumulative,
    _degree,
    _Grid,
    _grid,
    _jr_inverse,
    _monomials,
    _rodrigues,
)
from core.methods.picard import solve_picard
from core.model.compiled import compile_model
from core.model.frames import skew
from core.model.history import check_history
from core.model.inputs import check_output_times
from core.model.polynomial import compile_polynomial
from core.types import DriftPolynomial, PlatformModel

MAX_VARIATIONAL_SWEEPS = 60


@dataclass
class _Experiment:
    spec: BenchExperiment
    grid: _Grid
    mask: BoolArray  # (n_read, 3)
    sigma: FloatArray  # (n_read, 3)
    measured: FloatArray | None  # (n_read, 3) with zeros where missing


def _coefficients(terms: tuple[IdentificationTerm, ...]) -> FloatArray:
    return np.array([np.asarray(t.coefficients, dtype=float) for t in terms])


def _parameters(terms: tuple[IdentificationTerm, ...]) -> tuple[tuple[int, int], ...]:
    return tuple((k, j) for k, t in enumerate(terms) for j in range(3) if t.estimate[j])


def _with(coefs: FloatArray, params: tuple[tuple[int, int], ...], x: FloatArray) -> FloatArray:
    out = coefs.copy()
    for (k, j), v in zip(params, x, strict=True):
        out[k, j] = v
    return out


def _evaluate(
    exp: _Experiment,
    powers: NDArray[np.int64],
    coefs: FloatArray,
    params: tuple[tuple[int, int], ...],
    *,
    linear: bool,
) -> tuple[FloatArray, FloatArray]:
    """Model drift angles at the readings (n_read, 3) and their Jacobian (n_read, 3, P).

    ``linear``: the first-order model along the drift-free platform (no forward solve): the
    angles ``sum_a K_a integral m_a(b)`` and the design matrix.
    """
    grid = exp.grid
    w, n = grid.b.shape[:2]
    p_count = len(params)
    if linear:
        f = grid.b
        phi_read = None
    else:
        poly = compile_polynomial(DriftPolynomial(powers=powers, coefficients=coefs))
        sol = solve_picard(replace(grid.problem, polynomial=poly), grid.t_all)
        phi_nodes = sol.drift_angle_rad
        idx = (np.arange(w) * (n - 1))[:, None] + np.arange(n)[None, :]
        e = _rodrigues(phi_nodes)[idx]  # (w, n, 3, 3)
        f = np.einsum("wnji,wnj->wni", e, grid.b)  # E^T b
        phi_read = phi_nodes[grid.reading_nodes]
    mono, grad = _monomials(powers, f.reshape(-1, 3))
    # M (w n, 3, P): d omega / dK
    m_mat = np.zeros((w * n, 3, p_count))
    for p, (k, j) in enumerate(params):
        m_mat[:, j, p] = mono[:, k]
    y = _cumulative(grid, m_mat.reshape(w, n, 3, p_count))
    if linear:
        omega = mono @ coefs
        phi_lin = _cumulative(grid, omega.reshape(w, n, 3))
        phi_read = _at_nodes(grid, phi_lin)[grid.reading_nodes]
        jac = _at_nodes(grid, y)[grid.reading_nodes]
        return phi_read, jac
    omega = mono @ coefs  # (N, 3)
    g_mat = np.einsum("ki,nkl->nil", coefs, grad)  # dP/df
    a_mat = g_mat @ skew(f.reshape(-1, 3)) - skew(omega)  # (N, 3, 3)
    a_mat = a_mat.reshape(w, n, 3, 3)
    m4 = m_mat.reshape(w, n, 3, p_count)
    scale = float(np.abs(y).max()) if y.size else 0.0
    settled = p_count == 0
    for _ in range(MAX_VARIATIONAL_SWEEPS if p_count else 0):
        new = _cumulative(grid, np.einsum("wnij,wnjp->wnip", a_mat, y) + m4)
        change = float(np.abs(new - y).max())
        y = new
        if change <= 1e-14 * max(scale, 1e-300):
            settled = True
            break
    if not settled:
        raise WorkLimitError(
            "terms",
            "the variational equations did not contract: the drift turns the platform too far"
            " over an experiment for the identification (shorten the experiments)",
        )
    theta = _at_nodes(grid, y)[grid.reading_nodes]  # (n_read, 3, P)
    assert phi_read is not None
    jac = np.einsum("rij,rjp->rip", _jr_inverse(phi_read), theta)
    return phi_read, jac


def check_reading_times(t_s: ArrayLike) -> FloatArray:
    """An experiment's reading times as float64, checked as output times are
    (:func:`core.methods.solve.check_output_times`: from 0 on, strictly increasing), the last
    after ``t = 0`` (a reading at 0 alone carries no information).

    Raises
    ------
    InputError
        Naming ``t_s``, with the index of the first time at fault.
    """
    t = check_output_times(t_s, "reading times")
    if t[-1] <= 0.0:
        raise InputError("t_s", "the last reading must be after t = 0", kind="no_information")
    return t


def _at(exc: InputError, parameter: str) -> InputError:
    """``exc`` renamed to ``parameter`` (its place in the problem), index and kind kept."""
    return type(exc)(parameter, exc.message, index=exc.index, kind=exc.kind)


def _prepare(problem: IdentificationProblem) -> tuple[list[_Experiment], NDArray[np.int64]]:
    if not problem.terms:
        raise InputError("terms", "at least one term is needed")
    powers = np.array([t.powers for t in problem.terms], dtype=np.int64)
    if powers.ndim != 2 or np.any(powers < 0):
        raise InputError("terms", "powers must be non-negative integers")
    seen: dict[tuple[int, ...], int] = {}
    for k, term in enumerate(problem.terms):
        key = tuple(term.powers)
        if key in seen:
            raise InputError(f"terms.{k}.powers", f"already given in term {seen[key]}")
        seen[key] = k
        c = np.asarray(term.coefficients, dtype=float)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise InputError(f"terms.{k}.coefficients", "expected three finite numbers")
    if not problem.experiments:
        raise InputError("experiments", "at least one experiment is needed")
    coefs = _coefficients(problem.terms)
    degree = _degree(powers)
    out: list[_Experiment] = []
    nodes = 0
    for i, spec in enumerate(problem.experiments):
        loc = f"experiments.{i}"
        try:
            t = check_reading_times(spec.t_s)
        except InputError as exc:
            raise _at(exc, f"{loc}.measurements.t_s") from None
        sigma = np.broadcast_to(np.asarray(spec.sigma_rad, dtype=float), (t.size, 3))
        mask = spec.mask()
        if mask.shape != (t.size, 3):
            raise InputError(f"{loc}.measurements", "readings and times differ in length")
        if not np.any(mask):
            raise InputError(f"{loc}.measurements", "no readings in this experiment")
        if not np.all(np.isfinite(sigma[mask])) or np.any(sigma[mask] <= 0.0):
            raise InputError(f"{loc}.measurements.sigma_rad", "sigma must be finite and > 0")
        measured = None
        if spec.drift_angle_rad is not None:
            measured = np.where(mask, np.asarray(spec.drift_angle_rad, dtype=float), 0.0)
            if not np.all(np.isfinite(measured)):
                raise InputError(f"{loc}.measurements.drift_angle_rad", "must be finite")
        model = PlatformModel(
            site=problem.site,
            attitude_np=spec.attitude_np,
            drift=DriftPolynomial(powers=powers, coefficients=coefs),
            history=spec.history,
            gravity_m_s2=problem.gravity_m_s2,
            earth_rate_rad_s=problem.earth_rate_rad_s,
        )
        try:
            if spec.history is not None:
                check_history(spec.history, float(t[-1]))  # covering [0, last reading]
            compiled = compile_model(model)
        except InputError as exc:
            name = exc.parameter.replace("history", "acceleration").replace(
                "attitude_np", "attitude"
            )
            raise _at(exc, f"{loc}.{name}") from None
        nu = np.linalg.norm(
            compiled.polynomial(compiled.specific_force_p0(np.linspace(0.0, t[-1], 65))), axis=1
        )
        grid = _grid(compiled, t, degree, float(nu.max()))
        nodes += grid.t_all.size
        if nodes > MAX_NODES:
            raise WorkLimitError("experiments", f"needs more than {MAX_NODES} quadrature nodes")
        out.append(_Experiment(spec, grid, mask, np.array(sigma), measured))
    return out, powers
