"""Quadrature of one experiment: windows of Chebyshev-Lobatto nodes and cumulative integration,
monomials of the specific force with their gradients, and the rotation-vector helpers."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from core.arrays import FloatArray, split_evenly
from core.errors import WorkLimitError
from core.methods.picard.basis import LobattoBasis, lobatto_basis
from core.model.compiled import CompiledModel
from core.model.frames import skew

MAX_NODES = 2_000_000
"""Quadrature nodes over all experiments (each node holds a 3 x P Jacobian block)."""


MIN_NODES = 5


MAX_NODES_PER_WINDOW = 40


PHASE_PER_WINDOW = 1.0


@dataclass(frozen=True)
class _Grid:
    """Quadrature of one experiment: ``w`` windows of ``n`` nodes; node ``(i, k)`` is
    ``t_all[i * (n - 1) + k]``; reading ``r`` is at the end of window ``ends[r] - 1`` (or 0)."""

    problem: CompiledModel
    edges: FloatArray
    basis: LobattoBasis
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
    coarse = np.union1d(hist.pieces_until(t_end), t_read)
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
    edges = split_evenly(coarse, count)
    if edges is not coarse:
        edges[np.searchsorted(edges, t_read)] = t_read  # readings exactly on edges
    x = 0.5 * omega_s * float(np.max(np.diff(edges)))
    m = 2
    while m < MAX_NODES_PER_WINDOW and (0.5 * x) ** m / math.factorial(m) > 1e-15:
        m += 1
    n = int(min(max(degree * hist.piece_degree + m, MIN_NODES), MAX_NODES_PER_WINDOW))
    basis = lobatto_basis(n)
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
