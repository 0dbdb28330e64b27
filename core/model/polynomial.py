"""The drift-rate polynomial in the platform-axis specific force, and its Taylor jets.

Jets are written by hand: a polynomial's own multivariate Taylor expansion is exact and needs
a few dozen lines of numpy, while an automatic-differentiation dependency would cost more
(in speed and in the numpy/scipy-only rule of the core) than it saves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from core.arrays import FloatArray
from core.errors import InputError
from core.types import DriftPolynomial

__all__ = [
    "CompiledPolynomial",
    "compile_polynomial",
    "compose_jet",
    "MULTI_INDICES",
    "PlainPolynomial",
    "PlainSeries",
]


@dataclass(frozen=True)
class CompiledPolynomial:
    """A validated drift polynomial ready for repeated evaluation.

    Attributes
    ----------
    powers : ndarray of int, shape (m, 3)
    coefficients : ndarray, shape (m, 3), SI
    max_power : int
        Largest single exponent.
    """

    powers: NDArray[np.int64]
    coefficients: FloatArray
    max_power: int
    _derivative_tables: list[tuple[NDArray[np.int64], FloatArray]] = field(
        default_factory=list, repr=False, compare=False
    )
    _plain: list[PlainPolynomial] = field(default_factory=list, repr=False, compare=False)

    def _tables(self) -> list[tuple[NDArray[np.int64], FloatArray]]:
        # For each |beta| = 0..3: exponents a - beta of every term (clipped at 0) and the
        # binomial weights prod C(a_i, beta_i), zero where beta > a; computed on first use.
        if not self._derivative_tables:
            for beta in MULTI_INDICES:
                expo = self.powers[None, :, :] - beta[:, None, :]  # (r, m, 3)
                ok = np.all(expo >= 0, axis=2)
                binom = _BINOM[self.powers[None, :, :], beta[:, None, :]].prod(axis=2)
                self._derivative_tables.append((np.where(ok[..., None], expo, 0), binom * ok))
        return self._derivative_tables

    def plain(self) -> PlainPolynomial:
        """The same polynomial for plain-float evaluation (built once, cached)."""
        if not self._plain:
            self._plain.append(PlainPolynomial(self.powers, self.coefficients))
        return self._plain[0]

    def __call__(self, f: ArrayLike) -> FloatArray:
        """Drift rate ``omega`` (..., 3), rad/s, at specific forces ``f`` (..., 3), m/s^2."""
        f = np.asarray(f, dtype=float)
        flat = f.reshape(-1, 3)
        # Powers of each component once, then one gather per term: cheaper than
        # f ** powers for long grids and exact for integer exponents.
        table = np.empty((3, self.max_power + 1, flat.shape[0]))
        table[:, 0] = 1.0
        for k in range(1, self.max_power + 1):
            table[:, k] = table[:, k - 1] * flat.T
        mono = (
            table[0, self.powers[:, 0]] * table[1, self.powers[:, 1]] * table[2, self.powers[:, 2]]
        )
        out = mono.T @ self.coefficients
        return np.asarray(out.reshape(f.shape))

    def expansion(self, f0: FloatArray, order: int) -> list[FloatArray]:
        """``D_beta = d^beta P(f0) / beta!`` for ``|beta| = 0..order``, grouped by ``|beta|``.

        Group k has one row per multi-index of :data:`MULTI_INDICES` ``[k]``; shape (rows, 3).
        """
        table = np.empty((3, self.max_power + 1))
        table[:, 0] = 1.0
        for k in range(1, self.max_power + 1):
            table[:, k] = table[:, k - 1] * f0
        out = []
        for expo, weight in self._tables()[: order + 1]:
            vals = table[0, expo[..., 0]] * table[1, expo[..., 1]] * table[2, expo[..., 2]]
            out.append(np.asarray((weight * vals) @ self.coefficients))
        return out


class PlainPolynomial:
    """A drift polynomial evaluated in plain Python floats, for the analytic method's 3-vectors.

    For one point a numpy call costs more than the arithmetic (a few microseconds each). The
    constant and linear terms (bias and g-sensitivity, most of a drift model) are kept as a
    vector and a 3x3 matrix; only the terms of total order >= 2 go through the power tables.
    """

    __slots__ = ("terms", "bias", "linear", "max_x", "max_y", "max_z", "_spare")

    def __init__(self, powers: NDArray[np.int64], coefficients: FloatArray) -> None:
        bias = [0.0, 0.0, 0.0]
        linear = [0.0] * 9  # row-major: omega_i += linear[3 i + j] f_j
        self.terms: list[tuple[int, int, int, float, float, float]] = []
        for (a, b, c), (kx, ky, kz) in zip(powers.tolist(), coefficients.tolist(), strict=True):
            order = a + b + c
            if order == 0:
                bias = [bias[0] + kx, bias[1] + ky, bias[2] + kz]
            elif order == 1:
                j = 0 if a else (1 if b else 2)
                linear[j] += kx
                linear[3 + j] += ky
                linear[6 + j] += kz
            else:
                self.terms.append((int(a), int(b), int(c), float(kx), float(ky), float(kz)))
        self.bias = (bias[0], bias[1], bias[2])
        self.linear = tuple(linear)
        self._spare: list[PlainSeries] = []  # order-3 workspaces, reused across runs
        self.max_x = max((t[0] for t in self.terms), default=0)
        self.max_y = max((t[1] for t in self.terms), default=0)
        self.max_z = max((t[2] for t in self.terms), default=0)

    def value(self, fx: float, fy: float, fz: float) -> tuple[float, float, float]:
        """``P(f)`` for one specific force (3 floats)."""
        k = self.linear
        wx = self.bias[0] + k[0] * fx + k[1] * fy + k[2] * fz
        wy = self.bias[1] + k[3] * fx + k[4] * fy + k[5] * fz
        wz = self.bias[2] + k[6] * fx + k[7] * fy + k[8] * fz
        if not self.terms:
            return wx, wy, wz
        px = [1.0, fx]
        for _ in range(1, self.max_x):
            px.append(px[-1] * fx)
        py = [1.0, fy]
        for _ in range(1, self.max_y):
            py.append(py[-1] * fy)
        pz = [1.0, fz]
        for _ in range(1, self.max_z):
            pz.append(pz[-1] * fz)
        for a, b, c, kx, ky, kz in self.terms:
            m = px[a] * py[b] * pz[c]
            wx += kx * m
            wy += ky * m
            wz += kz * m
        return wx, wy, wz

    def series(self, fx: list[float], fy: list[float], fz: list[float]) -> list[list[float]]:
        """Taylor coefficients of ``P(f(s))`` from those of ``f`` (each a list of K + 1 floats).

        Truncated power-series arithmetic, exact to order K; returns K + 1 lists ``[wx, wy, wz]``.
        """
        state = self.series_state(len(fx) - 1)
        return [list(state.push(x, y, z)) for x, y, z in zip(fx, fy, fz, strict=True)]

    def acquire_series(self) -> PlainSeries:
        """An order-3 workspace, reused if one was released (``list.pop`` and ``append`` are
        atomic, so two threads never get the same one); give it back with
        :meth:`release_series`."""
        try:
            return self._spare.pop()
        except IndexError:
            return PlainSeries(self, 3)

    def release_series(self, series: PlainSeries) -> None:
        if len(self._spare) < 4:
            self._spare.append(series)

    def series_state(self, order: int = 3) -> PlainSeries:
        """An empty Taylor-mode evaluation to ``order``, fed one coefficient of ``f`` at a
        time."""
        return PlainSeries(self, order)


class PlainSeries:
    """Taylor-mode evaluation of a :class:`PlainPolynomial` along ``f(s) = sum f_n s^n``.

    :meth:`push` takes ``f_n`` and returns ``omega_n``, the n-th Taylor coefficient of
    ``P(f(s))`` (which depends on ``f_0 .. f_n`` only): a recursion whose later coefficients of
    ``f`` depend on earlier ones of ``omega`` needs exactly this. Each push extends the power
    tables of the three components and each term's running products by one coefficient.
    The tables are preallocated for ``order``: :meth:`start` begins a new series at no cost,
    so one instance serves every interval of a run (it is not shared between threads).
    """

    __slots__ = ("n", "bases", "one", "plan", "bias", "linear")

    def __init__(self, poly: PlainPolynomial, order: int = 3) -> None:
        self.n = 0
        self.bias = poly.bias
        self.linear = poly.linear
        size = order + 1
        tops = (poly.max_x, poly.max_y, poly.max_z)
        self.one = [1.0] + [0.0] * order  # s^0
        tables = [[self.one] + [[0.0] * size for _ in range(top)] for top in tops]
        # (component, its series, its powers 2..top) for the components that appear.
        self.bases = [(j, t[1], t[2:]) for j, t in enumerate(tables) if len(t) > 1]
        # Per term: (factors, running products, kx, ky, kz); a term with one factor reads
        # its power table directly, with two or three it keeps the running products.
        plan = []
        for a, b, c, kx, ky, kz in poly.terms:
            factors = [tables[j][e] for j, e in ((0, a), (1, b), (2, c)) if e] or [self.one]
            prods = [[0.0] * size for _ in range(len(factors) - 1)]
            plan.append((factors[0], list(zip(factors[1:], prods, strict=True)), kx, ky, kz))
        self.plan = plan

    def start(self) -> PlainSeries:
        """Begin a new series (the next push is ``f_0``)."""
        self.n = 0
        return self

    def push(self, fx: float, fy: float, fz: float) -> tuple[float, float, float]:
        n = self.n
        k = self.linear
        wx = k[0] * fx + k[1] * fy + k[2] * fz
        wy = k[3] * fx + k[4] * fy + k[5] * fz
        wz = k[6] * fx + k[7] * fy + k[8] * fz
        if n == 0:
            wx += self.bias[0]
            wy += self.bias[1]
            wz += self.bias[2]
        if not self.plan:
            self.n = n + 1
            return wx, wy, wz
        f = (fx, fy, fz)
        for j, base, tables in self.bases:
            base[n] = f[j]
            prev = base
            for table in tables:
                table[n] = _conv(prev, base, n)
                prev = table
        for first, chain, kx, ky, kz in self.plan:
            prev = first
            for factor, prod in chain:
                prod[n] = _conv(prev, factor, n)
                prev = prod
            m = prev[n]
            if m != 0.0:
                wx += kx * m
                wy += ky * m
                wz += kz * m
        self.n = n + 1
        return wx, wy, wz


def _conv(p: list[float], q: list[float], n: int) -> float:
    """Coefficient ``n`` of the product of two series."""
    if n == 0:
        return p[0] * q[0]
    if n == 1:
        return p[0] * q[1] + p[1] * q[0]
    acc = 0.0
    for i in range(n + 1):
        acc += p[i] * q[n - i]
    return acc


def compose_jet(d: list[FloatArray], f_jet: FloatArray) -> FloatArray:
    """Taylor coefficients of ``P(f(t))`` from ``P``'s expansion ``d`` at ``f_jet[0]``.

    ``d`` comes from :meth:`CompiledPolynomial.expansion` with at least ``len(f_jet) - 1``
    orders; ``f_jet`` has shape (K + 1, 3), K <= 3. Returns shape (K + 1, 3).
    """
    order = f_jet.shape[0] - 1
    out = np.zeros((order + 1, 3))
    out[0] = d[0][0]
    if order >= 1:
        jac = d[1]  # rows: d/df_X, d/df_Y, d/df_Z
        f1 = f_jet[1]
        out[1] = f1 @ jac
    if order >= 2:
        quad = d[2]
        out[2] = f_jet[2] @ jac + _monomials(f1, 2) @ quad
    if order >= 3:
        f2 = f_jet[2]
        mixed = np.array(
            [
                2 * f1[0] * f2[0], 2 * f1[1] * f2[1], 2 * f1[2] * f2[2],
                f1[0] * f2[1] + f2[0] * f1[1],
                f1[0] * f2[2] + f2[0] * f1[2],
                f1[1] * f2[2] + f2[1] * f1[2],
            ]
        )  # fmt: skip
        out[3] = f_jet[3] @ jac + mixed @ quad + _monomials(f1, 3) @ d[3]
    return out


MULTI_INDICES = [
    np.array([[0, 0, 0]]),
    np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1]]),
    np.array([[2, 0, 0], [0, 2, 0], [0, 0, 2], [1, 1, 0], [1, 0, 1], [0, 1, 1]]),
    np.array(
        [
            [3, 0, 0],
            [0, 3, 0],
            [0, 0, 3],
            [2, 1, 0],
            [2, 0, 1],
            [1, 2, 0],
            [0, 2, 1],
            [1, 0, 2],
            [0, 1, 2],
            [1, 1, 1],
        ]
    ),  # fmt: skip
]
"""Multi-indices beta of total order 0..3, in the row order of :meth:`expansion`."""

_MAX_ORDER_SUPPORTED = 64
_BINOM = np.array(
    [[math.comb(n, k) for k in range(4)] for n in range(_MAX_ORDER_SUPPORTED + 1)], dtype=float
)


def _monomials(v: FloatArray, k: int) -> FloatArray:
    """``v^beta`` for the multi-indices of order ``k``."""
    beta = MULTI_INDICES[k]
    return np.asarray(v[0] ** beta[:, 0] * v[1] ** beta[:, 1] * v[2] ** beta[:, 2])


def compile_polynomial(drift: DriftPolynomial) -> CompiledPolynomial:
    """Validate a :class:`DriftPolynomial` and merge repeated exponents."""
    powers = np.asarray(drift.powers)
    coefficients = np.asarray(drift.coefficients, dtype=float)
    if powers.ndim != 2 or powers.shape[1] != 3 or powers.shape[0] == 0:
        raise InputError("drift.powers", "expected a non-empty (m, 3) array of exponents")
    if coefficients.shape != powers.shape:
        raise InputError("drift.coefficients", f"expected shape {powers.shape}")
    if not np.all(np.isfinite(coefficients)):
        raise InputError("drift.coefficients", "must be finite")
    if not np.all(np.equal(np.mod(powers, 1), 0)) or np.any(powers < 0):
        raise InputError("drift.powers", "exponents must be non-negative integers")
    powers = powers.astype(np.int64)
    if powers.max() > _MAX_ORDER_SUPPORTED:
        raise InputError(
            "drift.powers", f"exponents above {_MAX_ORDER_SUPPORTED} are not supported"
        )
    # Merge repeated exponents (sorted, as np.unique(axis=0) would), in plain Python: cheaper
    # than np.unique for the few dozen terms a drift model has.
    merged: dict[tuple[int, ...], list[float]] = {}
    for key, coef in zip(map(tuple, powers.tolist()), coefficients.tolist(), strict=True):
        row = merged.setdefault(key, [0.0, 0.0, 0.0])
        row[0] += coef[0]
        row[1] += coef[1]
        row[2] += coef[2]
    keys = sorted(merged)
    unique = np.array(keys, dtype=np.int64).reshape(-1, 3)
    return CompiledPolynomial(
        unique, np.array([merged[k] for k in keys]).reshape(-1, 3), int(unique.max())
    )
