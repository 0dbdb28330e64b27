"""Drift polynomial: evaluation, validation, and its Taylor jets against exact polynomial fits."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.polynomial import polynomial as npoly

from core.errors import InputError
from core.model.polynomial import compile_polynomial, compose_jet
from core.types import DriftPolynomial

POWERS = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [0, 0, 2], [2, 1, 3]])
RNG = np.random.default_rng(7)
COEFS = RNG.normal(size=(POWERS.shape[0], 3))


def _explicit(f: np.ndarray) -> np.ndarray:
    out = np.zeros(3)
    for (a, b, c), k in zip(POWERS, COEFS, strict=True):
        out += k * f[0] ** a * f[1] ** b * f[2] ** c
    return out


def test_evaluation_matches_the_definition() -> None:
    poly = compile_polynomial(DriftPolynomial(POWERS, COEFS))
    f = RNG.normal(size=(50, 3))
    expected = np.array([_explicit(v) for v in f])
    np.testing.assert_allclose(poly(f), expected, rtol=1e-13, atol=1e-13)
    assert poly(f[0]).shape == (3,)


def test_repeated_powers_are_merged() -> None:
    poly = compile_polynomial(
        DriftPolynomial(np.array([[1, 0, 0], [1, 0, 0]]), np.array([[1.0, 2, 3], [4, 5, 6]]))
    )
    np.testing.assert_array_equal(poly.coefficients, [[5.0, 7, 9]])


@pytest.mark.parametrize(
    ("powers", "coefs", "parameter"),
    [
        (np.array([[-1, 0, 0]]), np.ones((1, 3)), "drift.powers"),
        (np.array([[0.5, 0, 0]]), np.ones((1, 3)), "drift.powers"),
        (np.zeros((0, 3)), np.zeros((0, 3)), "drift.powers"),
        (np.array([[0, 0, 0]]), np.ones((2, 3)), "drift.coefficients"),
        (np.array([[0, 0, 0]]), np.array([[np.nan, 0, 0]]), "drift.coefficients"),
    ],
)
def test_bad_polynomials_name_the_parameter(
    powers: np.ndarray, coefs: np.ndarray, parameter: str
) -> None:
    with pytest.raises(InputError) as err:
        compile_polynomial(DriftPolynomial(powers, coefs))
    assert err.value.parameter == parameter


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), order=st.integers(0, 3))
def test_jet_is_the_taylor_series_of_the_composition(seed: int, order: int) -> None:
    """P(f(s)) with a polynomial path f(s) is itself a polynomial in s: fit it exactly."""
    rng = np.random.default_rng(seed)
    poly = compile_polynomial(DriftPolynomial(POWERS, rng.normal(size=COEFS.shape)))
    f_jet = rng.normal(size=(order + 1, 3))
    degree = int(POWERS.sum(axis=1).max()) * order
    s = np.cos(np.pi * (np.arange(degree + 1) + 0.5) / (degree + 1)) * 0.5  # Chebyshev nodes
    path = np.stack([npoly.polyval(s, f_jet[:, j]) for j in range(3)], axis=1)
    values = poly(path)
    jet = compose_jet(poly.expansion(f_jet[0], order), f_jet)  # as CompiledModel.omega_jet
    for j in range(3):
        exact = npoly.polyfit(s, values[:, j], degree)[: order + 1]
        # Fitting a degree <= 18 polynomial on 19 Chebyshev nodes of [-0.5, 0.5] is well
        # conditioned; 1e-8 relative to the coefficients' size covers its round-off.
        scale = 1.0 + np.max(np.abs(exact))
        np.testing.assert_allclose(jet[:, j], exact, atol=1e-8 * scale)
