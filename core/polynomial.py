"""The drift-rate polynomial in the platform-axis specific force, and its Taylor jets.

Jets (truncated Taylor series) are written by hand here: the only operations needed are the
Cauchy product and integer powers of three scalar series, a dozen lines with numpy, while an
automatic-differentiation dependency would cost more than it saves in a numpy/scipy-only core.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from core.errors import InputError
from core.types import DriftPolynomial

__all__ = ["CompiledPolynomial", "compile_polynomial", "jet_mul"]

FloatArray = NDArray[np.float64]


def jet_mul(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cauchy product of two truncated Taylor series of equal length (coefficients first axis)."""
    n = a.shape[0]
    out = np.zeros_like(a)
    for i in range(n):
        out[i:] += a[i] * b[: n - i]
    return out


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
        """Taylor coefficients of ``omega(t)`` from those of ``f(t)``.

        Parameters
        ----------
        f_jet : ndarray, shape (K + 1, 3)
            ``f(t0 + s) = sum_k f_jet[k] s**k``.

        Returns
        -------
        ndarray, shape (K + 1, 3)
            ``omega(t0 + s) = sum_k out[k] s**k`` up to order K.
        """
        n = f_jet.shape[0]
        pw = np.zeros((3, self.max_power + 1, n))
        pw[:, 0, 0] = 1.0
        for axis in range(3):
            for k in range(1, self.max_power + 1):
                pw[axis, k] = jet_mul(pw[axis, k - 1], f_jet[:, axis])
        out = np.zeros((n, 3))
        for (a1, a2, a3), coef in zip(self.powers, self.coefficients, strict=True):
            mono = jet_mul(jet_mul(pw[0, a1], pw[1, a2]), pw[2, a3])
            out += mono[:, None] * coef[None, :]
        return out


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
    unique, inverse = np.unique(powers, axis=0, return_inverse=True)
    merged = np.zeros((unique.shape[0], 3))
    np.add.at(merged, inverse.ravel(), coefficients)
    return CompiledPolynomial(unique, merged, int(unique.max()))
