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

from core.errors import InputError
from core.types import DriftPolynomial

__all__ = ["CompiledPolynomial", "compile_polynomial", "compose_jet", "MULTI_INDICES"]

FloatArray = NDArray[np.float64]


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

    def __post_init__(self) -> None:
        # For each |beta| = 0..3: exponents a - beta of every term (clipped at 0) and the
        # binomial weights prod C(a_i, beta_i), zero where beta > a; computed once here.
        for beta in MULTI_INDICES:
            expo = self.powers[None, :, :] - beta[:, None, :]  # (r, m, 3)
            ok = np.all(expo >= 0, axis=2)
            binom = _BINOM[self.powers[None, :, :], beta[:, None, :]].prod(axis=2)
            self._derivative_tables.append((np.where(ok[..., None], expo, 0), binom * ok))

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

    def jet(self, f_jet: FloatArray) -> FloatArray:
        """Taylor coefficients of ``omega(t)`` from those of ``f(t)`` (orders up to 3).

        ``P(f0 + d) = sum_beta D_beta d^beta`` exactly (multivariate Taylor expansion), so with
        ``d(s) = f1 s + f2 s^2 + f3 s^3``: ``omega_1 = J f1``, ``omega_2 = J f2 + Q2(f1)``,
        ``omega_3 = J f3 + H[f1, f2] + Q3(f1)``, where ``Q_k(v) = sum_{|beta|=k} D_beta v^beta``.

        Parameters
        ----------
        f_jet : ndarray, shape (K + 1, 3), K <= 3
            ``f(t0 + s) = sum_k f_jet[k] s**k``.

        Returns
        -------
        ndarray, shape (K + 1, 3)
            ``omega(t0 + s) = sum_k out[k] s**k``.
        """
        order = f_jet.shape[0] - 1
        if order > 3:
            raise ValueError("jet: orders above 3 are not implemented")
        return compose_jet(self.expansion(f_jet[0], order), f_jet)

    def expansion(self, f0: FloatArray, order: int) -> list[FloatArray]:
        """``D_beta = d^beta P(f0) / beta!`` for ``|beta| = 0..order``, grouped by ``|beta|``.

        Group k has one row per multi-index of :data:`MULTI_INDICES` ``[k]``; shape (rows, 3).
        """
        table = np.empty((3, self.max_power + 1))
        table[:, 0] = 1.0
        for k in range(1, self.max_power + 1):
            table[:, k] = table[:, k - 1] * f0
        out = []
        for expo, weight in self._derivative_tables[: order + 1]:
            vals = table[0, expo[..., 0]] * table[1, expo[..., 1]] * table[2, expo[..., 2]]
            out.append(np.asarray((weight * vals) @ self.coefficients))
        return out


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
    unique, inverse = np.unique(powers, axis=0, return_inverse=True)
    merged = np.zeros((unique.shape[0], 3))
    np.add.at(merged, inverse.ravel(), coefficients)
    return CompiledPolynomial(unique, merged, int(unique.max()))
