"""Identification: drift coefficients from bench measurements of drift angles (MODEL.md section 7).

Weighted least squares through the exact forward model.

Unknowns
--------
Chosen coefficients ``K[k, j]`` (term ``k``, platform axis ``j``) of the drift polynomial; the
other coefficients are held at known values. Measurements are drift angles ``phi_m(t_i)`` (the
rotation vector of ``E = C_ip(0)^T C_ip(t)``, per axis, missing where not read) with their sigma.

Method
------
1. **Linear first step.** To first order in ``phi``, ``phi(t) = sum_a K_a integral_0^t m_a(b) dt``
   along the drift-free platform (``b`` the specific force in initial platform axes): one
   spectral quadrature per monomial on Chebyshev-Lobatto nodes, in windows cut at the readings
   and at the history's jumps and kinks. The weighted linear fit is the first estimate.
2. **Gauss-Newton on the exact model**, guarded by step halving (a step that raises chi-square
   is halved, Levenberg-Marquardt's safeguard without its damping parameter, which this mildly
   nonlinear problem never needed in the tests). The forward model is
   :func:`core.methods.picard.solve_picard` (exact to ~1e-12) sampled at every quadrature node.
3. **Jacobian from the variational equations** along the current drift attitude ``E(t)``:
   with ``E -> E (I + [d theta x])``, ``d theta' = M dK + (G [f x] - [omega x]) d theta``,
   ``M = d omega / dK`` (monomials at ``f = E^T b``), ``G = dP/df``, and the output
   ``d phi = Jr^-1(phi) d theta`` (the inverse right Jacobian of SO(3), the Bortz matrix). It is
   integrated by Picard sweeps on the same nodes (the system contracts by about ``|phi|`` per
   sweep). Why not finite differences of the forward model: they need one forward solve per
   parameter, and their noise (forward tolerance over step) blurs exactly degenerate directions
   up to ~1e-8 of the largest singular value, too close to the rank threshold; the variational
   Jacobian is exact to the quadrature (a test compares both) and keeps an exact degeneracy of
   the model (``|f| = g`` at rest) at round-off.
4. **Observability.** SVD of the whitened, column-scaled Jacobian ``W^1/2 J D`` (``D`` makes each
   column unit norm). Rank: singular values above :data:`RANK_RTOL` times the largest. Steps and
   covariance use the truncated pseudo-inverse: the estimate's component in the null space stays
   at the starting values' (zero by default: the minimum-norm solution in the scaled space).
   The null space is reported as readable combinations (reduced row echelon form, largest weight
   1); a parameter with a weight in any of them has no standard error: only combinations
   orthogonal to every null combination are estimable.
5. **Covariance** ``(J^T W J)^+`` at the solution (unscaled: the sigmas are taken as known), or
   scaled by the reduced chi-square where asked. ``dof = readings - rank``.
6. **Robust** (optional): ``huber`` (weights ``min(1, c / |z|)``, ``c = 1.345``, ``z`` the
   normalized residual) or ``3sigma`` (points with ``|z| > 3`` get weight 0), re-fitted until the
   weights settle; the points down-weighted or rejected are listed.

Work is bounded: iterations (``max_iterations``), quadrature nodes (:data:`MAX_NODES`), forward
solves (:data:`MAX_FORWARD_SOLVES`); past a bound :class:`WorkLimitError`.
"""

from __future__ import annotations

import math

import numpy as np

from core.arrays import BoolArray, FloatArray
from core.errors import InputError, WorkLimitError
from core.identify.forward import (
    _coefficients,
    _evaluate,
    _Experiment,
    _parameters,
    _prepare,
    _with,
)
from core.identify.problem import (
    RANK_RTOL,
    ExperimentResiduals,
    IdentificationProblem,
    IdentificationResult,
    ObservabilityResult,
    RejectedPoint,
    Robust,
    TestPlanResult,
)

__all__ = [
    "identify",
    "plan_test",
    "forward_drift_angles",
    "design_matrix",
    "jacobian",
    "readable_null_space",
    "MAX_FORWARD_SOLVES",
    "HUBER_C",
]


MAX_FORWARD_SOLVES = 2_000
"""Exact forward solves (one per experiment per evaluation) in one identification."""


HUBER_C = 1.345
"""Huber threshold in normalized residuals (95 % efficiency at Gaussian noise)."""


CLIP_SIGMA = 3.0


MAX_ROBUST_ROUNDS = 10


STEP_TOL = 1e-6
"""Convergence: the Gauss-Newton step moves the fit by less than this many standard deviations
(norm of the whitened residual's projection on the Jacobian's range)."""


def readable_null_space(null: FloatArray, units: FloatArray | None = None) -> FloatArray:
    """A readable basis of the null space: rows (q, P) in reduced row echelon form over the
    parameters expressed in ``units`` (SI per unit of each parameter), each row scaled so that its
    largest weight is 1 (weights below 1e-9 of it set to 0).

    ``null`` (q, P): any basis of the null space in SI.
    """
    if null.shape[0] == 0:
        return null.copy()
    scale = np.ones(null.shape[1]) if units is None else np.asarray(units, dtype=float)
    a = np.array(null / scale[None, :])  # SI -> weights per unit of each parameter
    a /= np.abs(a).max(axis=1, keepdims=True)
    rows, cols = a.shape
    r = 0
    for c in range(cols):
        if r == rows:
            break
        piv = r + int(np.argmax(np.abs(a[r:, c])))
        if abs(a[piv, c]) < 1e-9:
            continue
        a[[r, piv]] = a[[piv, r]]
        a[r] /= a[r, c]
        for q in range(rows):
            if q != r:
                a[q] -= a[q, c] * a[r]
        r += 1
    a = a[:r]
    a /= np.abs(a).max(axis=1, keepdims=True)
    a[np.abs(a) < 1e-9] = 0.0
    return np.asarray(a, dtype=np.float64)


def _observability(
    js: FloatArray, d: FloatArray, units: FloatArray | None
) -> tuple[ObservabilityResult, FloatArray, FloatArray, int]:
    """SVD of the scaled whitened Jacobian ``js``: the observability, ``s``, ``vt``, rank."""
    s, vt = _svd(js)
    p = js.shape[1]
    smax = float(s[0]) if s.size else 0.0
    rank = int(np.sum(s > RANK_RTOL * smax)) if smax > 0.0 else 0
    null_x = vt[rank:]  # scaled space
    null_k = null_x * d[None, :]  # SI
    readable = readable_null_space(null_k, units)
    estimable = ~np.any(readable != 0.0, axis=0) if readable.size else np.ones(p, dtype=bool)
    cond = smax / float(s[rank - 1]) if rank > 0 else math.inf
    full = np.zeros(p)
    full[: s.size] = s
    obs = ObservabilityResult(rank, full, cond, readable, estimable)
    return obs, s, vt, rank


def _svd(js: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Singular values and right vectors of a tall matrix, through its R factor (the left
    vectors are never needed: ``U^T r = S^-1 V^T J^T r``)."""
    if js.shape[0] > 2 * js.shape[1]:
        js = np.asarray(np.linalg.qr(js, mode="r"))
    _, s, vt = np.linalg.svd(js, full_matrices=False)
    return np.asarray(s), np.asarray(vt)


def _scaling(jw: FloatArray) -> FloatArray:
    norms = np.linalg.norm(jw, axis=0)
    return np.where(norms > 0.0, 1.0 / np.where(norms > 0.0, norms, 1.0), 1.0)


def _stack(
    exps: list[_Experiment],
    evals: list[tuple[FloatArray, FloatArray]],
    weights: list[FloatArray],
) -> tuple[FloatArray, FloatArray]:
    """Whitened residual (N,) and Jacobian (N, P) over every reading."""
    rs, js = [], []
    for exp, (phi, jac), wt in zip(exps, evals, weights, strict=True):
        m = exp.mask
        sw = np.sqrt(wt[m]) / exp.sigma[m]
        if exp.measured is not None:
            rs.append((exp.measured[m] - phi[m]) * sw)
        else:
            rs.append(np.zeros(int(m.sum())))
        js.append(jac[m] * sw[:, None])
    return np.concatenate(rs), np.concatenate(js)


def forward_drift_angles(
    problem: IdentificationProblem, coefficients: FloatArray
) -> list[FloatArray]:
    """The exact model's drift angles (n, 3) at every experiment's reading times."""
    exps, powers = _prepare(problem)
    params = _parameters(problem.terms)
    return [_evaluate(e, powers, coefficients, params, linear=False)[0] for e in exps]


def design_matrix(problem: IdentificationProblem) -> list[FloatArray]:
    """First-order design matrices (n, 3, P) along the drift-free platform, per experiment."""
    exps, powers = _prepare(problem)
    params = _parameters(problem.terms)
    coefs = _coefficients(problem.terms)
    return [_evaluate(e, powers, coefs, params, linear=True)[1] for e in exps]


def jacobian(problem: IdentificationProblem, coefficients: FloatArray) -> list[FloatArray]:
    """Exact-model Jacobians (n, 3, P) at ``coefficients`` (variational equations)."""
    exps, powers = _prepare(problem)
    params = _parameters(problem.terms)
    return [_evaluate(e, powers, coefficients, params, linear=False)[1] for e in exps]


def _covariance(
    vt: FloatArray, s: FloatArray, rank: int, d: FloatArray, estimable: BoolArray, factor: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    vr = vt[:rank]
    cov_x = (vr.T / s[:rank] ** 2) @ vr
    cov = cov_x * d[:, None] * d[None, :] * factor
    cov[~estimable, :] = np.nan
    cov[:, ~estimable] = np.nan
    se = np.sqrt(np.diag(cov))
    with np.errstate(invalid="ignore", divide="ignore"):
        corr = cov / se[:, None] / se[None, :]
    return cov, se, corr


def plan_test(problem: IdentificationProblem, units: FloatArray | None = None) -> TestPlanResult:
    """Predicted standard errors and observability of a test before any bench time, from the
    exact-model Jacobian at the starting coefficients (the readings' values are not used)."""
    exps, powers = _prepare(problem)
    params = _parameters(problem.terms)
    if not params:
        raise InputError("terms", "no coefficient to estimate: every term is fixed")
    coefs = _coefficients(problem.terms)
    linear = not np.any(coefs)
    evals = [_evaluate(e, powers, coefs, params, linear=linear) for e in exps]
    weights = [np.ones(e.mask.shape) for e in exps]
    _, jw = _stack(exps, evals, weights)
    d = _scaling(jw)
    obs, s, vt, rank = _observability(jw * d[None, :], d, units)
    cov, se, corr = _covariance(vt, s, rank, d, obs.estimable, 1.0)
    return TestPlanResult(params, se, cov, corr, int(jw.shape[0]), obs)


def identify(
    problem: IdentificationProblem, units: FloatArray | None = None
) -> IdentificationResult:
    """Estimate the unknown coefficients (see the module docstring for the method).

    Parameters
    ----------
    problem : IdentificationProblem
    units : ndarray (P,), optional
        SI value of one unit of each parameter, used only to write the null-space combinations
        readably (weights per unit, largest 1).

    Raises
    ------
    InputError
        Bad input, naming its place (``experiments.2.measurements.t_s``...).
    WorkLimitError
        More nodes or forward solves than allowed.
    """
    exps, powers = _prepare(problem)
    params = _parameters(problem.terms)
    if not params:
        raise InputError("terms", "no coefficient to estimate: every term is fixed")
    if any(e.measured is None for e in exps):
        raise InputError("experiments", "every experiment needs its drift angle readings")
    readings = int(sum(int(e.mask.sum()) for e in exps))
    if len(params) > readings:
        raise InputError(
            "terms", f"{len(params)} coefficients to estimate from only {readings} readings"
        )
    if not 1 <= problem.max_iterations <= 200:
        raise InputError("max_iterations", "must be in [1, 200]")
    coefs0 = _coefficients(problem.terms)
    x = np.array([coefs0[k, j] for k, j in params])
    weights = [np.ones(e.mask.shape) for e in exps]
    solves = [0]
    iterations = 0
    converged = False

    def evaluate(x_now: FloatArray) -> tuple[list[tuple[FloatArray, FloatArray]], FloatArray]:
        solves[0] += len(exps)
        if solves[0] > MAX_FORWARD_SOLVES:
            raise WorkLimitError(
                "max_iterations", f"the fit needs more than {MAX_FORWARD_SOLVES} forward solves"
            )
        c = _with(coefs0, params, x_now)
        return [_evaluate(e, powers, c, params, linear=False) for e in exps], c

    def gn_step(rw: FloatArray, jw: FloatArray) -> tuple[FloatArray, float]:
        d = _scaling(jw)
        js = jw * d[None, :]
        s, vt = _svd(js)
        smax = float(s[0]) if s.size else 0.0
        rank = int(np.sum(s > RANK_RTOL * smax)) if smax > 0.0 else 0
        proj = (vt[:rank] @ (js.T @ rw)) / s[:rank]  # U_r^T rw
        step = d * (vt[:rank].T @ (proj / s[:rank]))
        return step, float(np.linalg.norm(proj))

    # 1. The linear first step from the starting values.
    lin = [_evaluate(e, powers, coefs0, params, linear=True) for e in exps]
    rw, jw = _stack(exps, lin, weights)
    step, _ = gn_step(rw, jw)
    x = x + step
    rounds = 0
    while True:
        rounds += 1
        evals, _ = evaluate(x)
        rw, jw = _stack(exps, evals, weights)
        chi2 = float(rw @ rw)
        converged = False
        for _ in range(problem.max_iterations):
            step, size = gn_step(rw, jw)
            if size <= STEP_TOL:
                converged = True
                break
            iterations += 1
            alpha = 1.0
            while True:
                trial_x = x + alpha * step
                trial, _ = evaluate(trial_x)
                trw, tjw = _stack(exps, trial, weights)
                tchi2 = float(trw @ trw)
                if tchi2 <= chi2 * (1.0 + 1e-12) or alpha < 1e-3:
                    break
                alpha *= 0.5
            x, evals, rw, jw = trial_x, trial, trw, tjw
            if tchi2 > chi2 * (1.0 + 1e-12):
                chi2 = tchi2
                break  # no descent even at a thousandth of the step: not converged
            chi2 = tchi2
        if problem.robust is None or rounds >= MAX_ROBUST_ROUNDS:
            break
        new_weights = _robust_weights(exps, evals, problem.robust)
        if all(np.array_equal(a, b) for a, b in zip(new_weights, weights, strict=True)):
            break
        weights = new_weights
    coefs = _with(coefs0, params, x)
    d = _scaling(jw)
    obs, s, vt, rank = _observability(jw * d[None, :], d, units)
    used = int(sum(int(np.sum(w[e.mask] > 0.0)) for e, w in zip(exps, weights, strict=True)))
    dof = used - rank
    reduced = chi2 / dof if dof > 0 else math.nan
    factor = reduced if problem.scale_covariance and dof > 0 else 1.0
    cov, se, corr = _covariance(vt, s, rank, d, obs.estimable, factor)
    residuals = tuple(
        _residuals(e, ev[0], w, problem.robust)
        for e, ev, w in zip(exps, evals, weights, strict=True)
    )
    return IdentificationResult(
        parameters=params,
        coefficients=coefs,
        estimate=x,
        standard_errors=se,
        covariance=cov,
        correlation=corr,
        chi2=chi2,
        dof=dof,
        reduced_chi2=reduced,
        covariance_scaled=bool(problem.scale_covariance and dof > 0),
        iterations=iterations,
        converged=converged,
        residuals=residuals,
        observability=obs,
        forward_solves=solves[0],
        stats={"robust_rounds": float(rounds)},
    )


def _normalized(exp: _Experiment, phi: FloatArray) -> FloatArray:
    assert exp.measured is not None
    return np.where(exp.mask, (exp.measured - phi) / exp.sigma, 0.0)


def _robust_weights(
    exps: list[_Experiment], evals: list[tuple[FloatArray, FloatArray]], kind: Robust
) -> list[FloatArray]:
    out = []
    for exp, (phi, _) in zip(exps, evals, strict=True):
        z = np.abs(_normalized(exp, phi))
        if kind == "huber":
            w = np.where(z > HUBER_C, HUBER_C / np.maximum(z, 1e-300), 1.0)
        else:
            w = np.where(z > CLIP_SIGMA, 0.0, 1.0)
        out.append(np.where(exp.mask, w, 0.0))
    return out


def _residuals(
    exp: _Experiment, phi: FloatArray, weights: FloatArray, robust: Robust | None
) -> ExperimentResiduals:
    assert exp.measured is not None
    r = (exp.measured - phi)[exp.mask]
    rejected: list[RejectedPoint] = []
    if robust is not None:
        z = _normalized(exp, phi)
        for i, j in zip(*np.nonzero(exp.mask & (weights < 1.0)), strict=True):
            rejected.append(
                RejectedPoint(
                    int(i), float(exp.spec.t_s[i]), int(j), float(z[i, j]), float(weights[i, j])
                )
            )
    return ExperimentResiduals(
        name=exp.spec.name,
        rms_rad=float(np.sqrt(np.mean(r * r))),
        max_rad=float(np.abs(r).max()),
        readings=int(r.size),
        rejected=tuple(rejected),
    )
