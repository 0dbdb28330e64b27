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
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Literal

import numpy as np
from numpy.polynomial import chebyshev as cheb
from numpy.typing import NDArray

from core.arrays import BoolArray, FloatArray
from core.errors import InputError, WorkLimitError
from core.methods.picard import solve_picard
from core.model.compiled import CompiledModel, compile_model
from core.model.frames import skew
from core.model.polynomial import compile_polynomial
from core.types import AccelerationHistory, DriftPolynomial, PlatformModel, Site

__all__ = [
    "IdentificationTerm",
    "BenchExperiment",
    "IdentificationProblem",
    "Observability",
    "ExperimentResiduals",
    "RejectedPoint",
    "Identification",
    "TestPlan",
    "identify",
    "plan_test",
    "forward_drift_angles",
    "design_matrix",
    "jacobian",
    "readable_null_space",
    "RANK_RTOL",
    "MAX_NODES",
    "MAX_FORWARD_SOLVES",
    "HUBER_C",
    "position_set",
]

Robust = Literal["huber", "3sigma"]

RANK_RTOL = 1e-8
"""Singular values of the column-scaled Jacobian below this fraction of the largest count as
zero. Exact degeneracies of the model sit at round-off (~1e-15); the weakest genuinely excited
combinations of the tests are above 1e-4; the forward model is good to ~1e-12."""

MAX_NODES = 2_000_000
"""Quadrature nodes over all experiments (each node holds a 3 x P Jacobian block)."""

MAX_FORWARD_SOLVES = 2_000
"""Exact forward solves (one per experiment per evaluation) in one identification."""

HUBER_C = 1.345
"""Huber threshold in normalized residuals (95 % efficiency at Gaussian noise)."""
CLIP_SIGMA = 3.0
MAX_ROBUST_ROUNDS = 10
STEP_TOL = 1e-6
"""Convergence: the Gauss-Newton step moves the fit by less than this many standard deviations
(norm of the whitened residual's projection on the Jacobian's range)."""
MIN_NODES = 5
MAX_NODES_PER_WINDOW = 40
PHASE_PER_WINDOW = 1.0
MAX_VARIATIONAL_SWEEPS = 60


@dataclass(frozen=True)
class IdentificationTerm:
    """One monomial of the drift polynomial.

    ``estimate[j]``: whether the coefficient about axis ``j`` is unknown; ``coefficients`` (SI)
    are the starting values of the unknown ones and the known values of the others.
    """

    powers: tuple[int, int, int]
    estimate: tuple[bool, bool, bool]
    coefficients: FloatArray


@dataclass(frozen=True)
class BenchExperiment:
    """One bench run: attitude, acceleration history, and its readings.

    ``drift_angle_rad`` (n, 3) holds NaN where an axis was not read (``None`` for a test plan:
    only the sampling matters). ``sigma_rad`` (n, 3): the standard deviation of each reading.
    """

    name: str
    attitude_np: FloatArray
    t_s: FloatArray
    sigma_rad: FloatArray
    drift_angle_rad: FloatArray | None = None
    history: AccelerationHistory | None = None
    read: BoolArray | None = None
    """(n, 3) which readings exist (default: the finite ``drift_angle_rad``, or all)."""

    def mask(self) -> BoolArray:
        if self.read is not None:
            return self.read
        if self.drift_angle_rad is not None:
            return np.isfinite(self.drift_angle_rad)
        return np.ones(self.sigma_rad.shape, dtype=bool)


@dataclass(frozen=True)
class IdentificationProblem:
    site: Site
    terms: tuple[IdentificationTerm, ...]
    experiments: tuple[BenchExperiment, ...]
    gravity_m_s2: float | None = None
    earth_rate_rad_s: float = 7.292115e-5
    scale_covariance: bool = False
    robust: Robust | None = None
    max_iterations: int = 20


@dataclass(frozen=True)
class Observability:
    """``singular_values`` of the whitened column-scaled Jacobian, descending; ``null_space``
    (q, P): readable combinations (weights on the parameters, in the units given to
    :func:`readable_null_space`) that the data cannot see; ``estimable`` (P,): parameters with no
    weight in any of them."""

    rank: int
    singular_values: FloatArray
    condition_number: float
    null_space: FloatArray
    estimable: BoolArray
    threshold: float = RANK_RTOL


@dataclass(frozen=True)
class RejectedPoint:
    index: int
    t_s: float
    axis: int
    normalized_residual: float
    weight: float


@dataclass(frozen=True)
class ExperimentResiduals:
    name: str
    rms_rad: float
    max_rad: float
    readings: int
    rejected: tuple[RejectedPoint, ...] = ()


@dataclass(frozen=True)
class Identification:
    """The fit. Arrays over the parameters follow ``parameters`` ((term index, axis) pairs).

    ``coefficients`` (m, 3) SI: every term, known ones included. ``covariance`` and
    ``standard_errors`` are NaN for parameters that are not estimable individually.
    """

    parameters: tuple[tuple[int, int], ...]
    coefficients: FloatArray
    estimate: FloatArray
    standard_errors: FloatArray
    covariance: FloatArray
    correlation: FloatArray
    chi2: float
    dof: int
    reduced_chi2: float
    covariance_scaled: bool
    iterations: int
    converged: bool
    residuals: tuple[ExperimentResiduals, ...]
    observability: Observability
    forward_solves: int = 0
    stats: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class TestPlan:
    parameters: tuple[tuple[int, int], ...]
    standard_errors: FloatArray
    covariance: FloatArray
    correlation: FloatArray
    readings: int
    observability: Observability


# --------------------------------------------------------------------------------------------
# Quadrature: windows and Chebyshev-Lobatto cumulative integration.


@dataclass(frozen=True)
class _Basis:
    n: int
    x: FloatArray
    integrate: FloatArray  # (n, n): node values of the integral from -1 of the interpolant


@lru_cache(maxsize=64)
def _basis(n: int) -> _Basis:
    j = np.arange(n)
    x = -np.cos(np.pi * j / (n - 1))
    x[0], x[-1] = -1.0, 1.0
    if n % 2 == 1:
        x[n // 2] = 0.0
    v = cheb.chebvander(x, n - 1)
    w = np.ones(n)
    w[0] = w[-1] = 0.5
    gamma = np.full(n, 0.5 * (n - 1))
    gamma[0] = gamma[-1] = n - 1.0
    vinv = (v * w[:, None]).T / gamma[:, None]
    int_c = np.zeros((n + 1, n))
    eye = np.eye(n)
    for k in range(n):
        int_c[:, k] = cheb.chebint(eye[k], lbnd=-1.0)
    integrate = cheb.chebvander(x, n) @ (int_c @ vinv)
    integrate[0] = 0.0
    return _Basis(n, x, integrate)


@dataclass(frozen=True)
class _Grid:
    """Quadrature of one experiment: ``w`` windows of ``n`` nodes; node ``(i, k)`` is
    ``t_all[i * (n - 1) + k]``; reading ``r`` is at the end of window ``ends[r] - 1`` (or 0)."""

    problem: CompiledModel
    edges: FloatArray
    basis: _Basis
    t_all: FloatArray
    b: FloatArray  # (w, n, 3) specific force in initial platform axes at the nodes
    reading_nodes: NDArray[np.int64]  # index in t_all of each reading time

    @property
    def windows(self) -> int:
        return int(self.edges.size - 1)


def _degree(powers: NDArray[np.int64]) -> int:
    return int(powers.sum(axis=1).max()) if powers.size else 0


def _grid(problem: CompiledModel, t_read: FloatArray, degree: int, nu_max: float) -> _Grid:
    hist = problem.history
    t_end = float(t_read[-1])
    cuts = [np.array([0.0, t_end]), t_read]
    breaks = hist.breaks_s
    cuts.append(breaks[(breaks > 0.0) & (breaks < t_end)])
    if hist.kind == "cubic":
        cuts.append(hist.t_s[(hist.t_s > 0.0) & (hist.t_s < t_end)])
    coarse = np.unique(np.concatenate(cuts))
    omega_s = max(degree, 1) * (problem.rate_rad_s + 2.0 * nu_max)
    if hist.kind != "static":
        # The specific force itself may turn fast (a rate table): bound its phase rate by the
        # largest change between samples over the sample spacing, relative to its size.
        v = hist.values
        dt = np.diff(hist.t_s)
        if dt.size:
            mags = np.maximum(np.linalg.norm(v, axis=1), 1e-300)
            turn = np.linalg.norm(np.diff(v, axis=0), axis=1) / np.minimum(mags[1:], mags[:-1])
            omega_s += max(degree, 1) * float(np.max(np.minimum(turn, 2.0) / dt))
    lengths = np.diff(coarse)
    pieces = np.maximum(np.ceil(lengths * omega_s / PHASE_PER_WINDOW), 1.0)
    if float(pieces.sum()) * MIN_NODES > MAX_NODES:
        raise WorkLimitError("experiments", f"needs more than {MAX_NODES} quadrature nodes")
    count = pieces.astype(np.int64)
    if np.all(count == 1):
        edges = coarse
    else:
        seg = np.repeat(np.arange(lengths.size), count)
        first = np.cumsum(count) - count
        k = np.arange(seg.size) - first[seg]
        edges = np.unique(np.append(coarse[seg] + lengths[seg] * (k / count[seg]), t_end))
        edges[np.searchsorted(edges, t_read)] = t_read  # readings exactly on edges
    k_hist = {"static": 0, "previous": 0, "linear": 1, "cubic": 3}[hist.kind]
    x = 0.5 * omega_s * float(np.max(np.diff(edges)))
    m = 2
    while m < MAX_NODES_PER_WINDOW and (0.5 * x) ** m / math.factorial(m) > 1e-15:
        m += 1
    n = int(min(max(degree * k_hist + m, MIN_NODES), MAX_NODES_PER_WINDOW))
    basis = _basis(n)
    a, bnd = edges[:-1], edges[1:]
    half = 0.5 * (bnd - a)
    t = a[:, None] + (basis.x[None, :] + 1.0) * half[:, None]
    t[:, 0], t[:, -1] = a, bnd
    w = a.size
    t_all = np.concatenate([t[:, :-1].ravel(), [t_end]])
    if hist.kind == "previous":
        # Held from each window's start: the node at a window's end sees the left limit.
        mid = 0.5 * (a + bnd)
        t_eval = mid[:, None] + (t - mid[:, None]) * (1.0 - 1e-9)
        b = problem.specific_force_p0(t_eval.ravel()).reshape(w, n, 3)
    else:
        flat = problem.specific_force_p0(t_all)
        idx = (np.arange(w) * (n - 1))[:, None] + np.arange(n)[None, :]
        b = flat[idx]
    reading_nodes = np.searchsorted(edges, t_read) * (n - 1)
    return _Grid(problem, edges, basis, t_all, b, reading_nodes.astype(np.int64))


def _cumulative(grid: _Grid, values: FloatArray) -> FloatArray:
    """Running integral from 0 at every node: ``values`` (w, n, ...) -> (w, n, ...)."""
    w, n = values.shape[:2]
    half = 0.5 * np.diff(grid.edges)
    flat = values.reshape(w, n, -1)
    loc = np.einsum("ij,wjc->wic", grid.basis.integrate, flat) * half[:, None, None]
    ends = loc[:, -1, :]
    start = np.cumsum(ends, axis=0) - ends
    loc += start[:, None, :]
    return np.asarray(loc.reshape(values.shape))


def _at_nodes(grid: _Grid, values: FloatArray) -> FloatArray:
    """(w, n, ...) node values -> (len(t_all), ...) in the shared-endpoint layout."""
    w, n = values.shape[:2]
    body = values[:, :-1].reshape(w * (n - 1), *values.shape[2:])
    return np.concatenate([body, values[w - 1, -1:]])


# --------------------------------------------------------------------------------------------
# Monomials, their gradients, rotations.


def _monomials(powers: NDArray[np.int64], f: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Monomials (N, m) and their gradients (N, m, 3) at specific forces ``f`` (N, 3)."""
    top = int(powers.max()) if powers.size else 0
    table = np.empty((top + 2, f.shape[0], 3))
    table[0] = 1.0
    for k in range(1, top + 1):
        table[k] = table[k - 1] * f
    mono = np.ones((f.shape[0], powers.shape[0]))
    grad = np.zeros((f.shape[0], powers.shape[0], 3))
    for i, pw in enumerate(powers):
        factors = [table[pw[j], :, j] for j in range(3)]
        mono[:, i] = factors[0] * factors[1] * factors[2]
        for j in range(3):
            if pw[j] > 0:
                d = pw[j] * table[pw[j] - 1, :, j]
                others = [factors[q] for q in range(3) if q != j]
                grad[:, i, j] = d * others[0] * others[1]
    return mono, grad


def _rodrigues(phi: FloatArray) -> FloatArray:
    """Rotation matrices (N, 3, 3) of rotation vectors (N, 3)."""
    th2 = np.einsum("ij,ij->i", phi, phi)
    th = np.sqrt(th2)
    small = th < 1e-4
    safe = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    k = skew(phi)
    return np.asarray(np.eye(3) + a[:, None, None] * k + b[:, None, None] * (k @ k))


def _jr_inverse(phi: FloatArray) -> FloatArray:
    """Inverse right Jacobian of SO(3) (N, 3, 3): ``d phi = Jr^-1(phi) d theta``."""
    th2 = np.einsum("ij,ij->i", phi, phi)
    th = np.sqrt(th2)
    small = th < 1e-3
    safe = np.where(small, 1.0, th)
    c = np.where(
        small,
        1.0 / 12.0 + th2 / 720.0,
        1.0 / safe**2 - (1.0 + np.cos(safe)) / (2.0 * safe * np.sin(safe)),
    )
    k = skew(phi)
    return np.asarray(np.eye(3) + 0.5 * k + c[:, None, None] * (k @ k))


# --------------------------------------------------------------------------------------------
# One experiment: forward model and Jacobian.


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
        t = np.asarray(spec.t_s, dtype=float)
        if t.ndim != 1 or t.size == 0:
            raise InputError(f"{loc}.measurements.t_s", "no measurement times")
        if not np.all(np.isfinite(t)) or t[0] < 0.0:
            raise InputError(f"{loc}.measurements.t_s", "times must be finite and >= 0")
        if t.size > 1 and np.any(np.diff(t) <= 0.0):
            raise InputError(f"{loc}.measurements.t_s", "times must be strictly increasing")
        if t[-1] <= 0.0:
            raise InputError(f"{loc}.measurements.t_s", "the last reading must be after t = 0")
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
            compiled = compile_model(model)
        except InputError as exc:
            name = exc.parameter.replace("history", "acceleration").replace(
                "attitude_np", "attitude"
            )
            raise InputError(f"{loc}.{name}", exc.message) from None
        if not compiled.history.covers(0.0, float(t[-1])):
            raise InputError(f"{loc}.acceleration.t_s", "the history must cover [0, last reading]")
        nu = np.linalg.norm(
            compiled.polynomial(compiled.specific_force_p0(np.linspace(0.0, t[-1], 65))), axis=1
        )
        grid = _grid(compiled, t, degree, float(nu.max()))
        nodes += grid.t_all.size
        if nodes > MAX_NODES:
            raise WorkLimitError("experiments", f"needs more than {MAX_NODES} quadrature nodes")
        out.append(_Experiment(spec, grid, mask, np.array(sigma), measured))
    return out, powers


# --------------------------------------------------------------------------------------------
# Linear algebra: whitened system, SVD, readable null space.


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
) -> tuple[Observability, FloatArray, FloatArray, int]:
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
    obs = Observability(rank, full, cond, readable, estimable)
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


# --------------------------------------------------------------------------------------------
# Public entry points.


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


def plan_test(problem: IdentificationProblem, units: FloatArray | None = None) -> TestPlan:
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
    return TestPlan(params, se, cov, corr, int(jw.shape[0]), obs)


def identify(problem: IdentificationProblem, units: FloatArray | None = None) -> Identification:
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
    return Identification(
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


# --------------------------------------------------------------------------------------------
# Ready-made position sets of a three-axis platform at rest.

_AXES = "xyz"


def _c_np(up: FloatArray, north: FloatArray, heading_rad: float = 0.0) -> FloatArray:
    """``C_np`` with the platform vector ``up`` (platform coordinates) pointing up and ``north``
    pointing North, then the whole platform turned by ``heading_rad`` about Down."""
    down = -np.asarray(up, dtype=float)
    n = np.asarray(north, dtype=float)
    east = np.cross(down, n)
    c_pn = np.column_stack([n, east, down])
    c, s = math.cos(heading_rad), math.sin(heading_rad)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return np.asarray(rz @ c_pn.T)


def _signed(axis: int, sign: float) -> FloatArray:
    v = np.zeros(3)
    v[axis] = sign
    return v


def position_set(kind: str, *, axis: str = "x", steps: int = 8) -> list[tuple[str, FloatArray]]:
    """Named attitudes ``C_np`` of a ready-made test.

    ``six``: each platform axis up, then down (the next axis cyclically pointing North);
    ``twelve``: the six, and each turned 90 deg about the vertical; ``twentyfour``: every one
    of the 24 axis-aligned attitudes (6 axes up x 4 headings, 90 deg apart); ``tumble``: the
    platform turned about its ``axis`` (held horizontal, pointing North) in ``steps`` equal
    steps of 360 / steps deg, starting with the next axis cyclically up.
    """
    out: list[tuple[str, FloatArray]] = []
    if kind == "tumble":
        if axis not in _AXES:
            raise InputError("positions.tumble.axis", "must be x, y or z")
        if not 2 <= steps <= 360:
            raise InputError("positions.tumble.steps", "must be in [2, 360]")
        a = _AXES.index(axis)
        b, c = (a + 1) % 3, (a + 2) % 3
        for k in range(steps):
            ang = 2.0 * math.pi * k / steps
            up = math.cos(ang) * _signed(b, 1.0) + math.sin(ang) * _signed(c, 1.0)
            deg = 360.0 * k / steps
            out.append((f"tumble-{axis}-{deg:g}deg", _c_np(up, _signed(a, 1.0))))
        return out
    headings = {"six": [0.0], "twelve": [0.0, 90.0], "twentyfour": [0.0, 90.0, 180.0, 270.0]}
    if kind not in headings:
        raise InputError("positions", "must be six, twelve, twentyfour or a tumble")
    for heading in headings[kind]:
        for a in range(3):
            for sign, word in ((1.0, "up"), (-1.0, "down")):
                north = _signed((a + 1) % 3, 1.0)
                name = f"{_AXES[a]}-{word}"
                if kind != "six":
                    name += f"-{heading:g}deg"
                out.append((name, _c_np(_signed(a, sign), north, math.radians(heading))))
    return out
