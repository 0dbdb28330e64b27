"""Acceleration history: interpolants, right-sided derivatives, breaks, validation."""

from __future__ import annotations

import numpy as np
import pytest

from core.errors import InputError
from core.model.history import compile_history
from core.types import SpecificForceHistory

T = np.array([0.0, 10.0, 20.0, 30.0])
A = np.array([[0.0, 0.0, -9.8], [1.0, 0.0, -9.8], [1.0, 2.0, -9.0], [0.0, 0.0, -9.8]])


def test_linear_values_slopes_and_kinks() -> None:
    h = compile_history(SpecificForceHistory(T, A, "linear"))
    np.testing.assert_allclose(h(np.array([5.0, 15.0])), [[0.5, 0, -9.8], [1.0, 1.0, -9.4]])
    # At a knot the derivative is the one of the segment that starts there.
    np.testing.assert_allclose(h.taylor(10.0, 1), [[1.0, 0, -9.8], [0.0, 0.2, 0.08]])
    np.testing.assert_allclose(h.kinks_s, [10.0, 20.0])
    assert h.jumps_s.size == 0


def test_previous_holds_and_jumps() -> None:
    h = compile_history(SpecificForceHistory(T, A, "previous"))
    np.testing.assert_allclose(h(np.array([9.999, 10.0, 25.0])), A[[0, 1, 2]])
    np.testing.assert_allclose(h.taylor(10.0, 2), [A[1], [0, 0, 0], [0, 0, 0]])
    # The last sample differs from the one before: a jump at the end of the span too.
    np.testing.assert_allclose(h.jumps_s, [10.0, 20.0, 30.0])


def test_cubic_taylor_is_the_spline() -> None:
    t = np.linspace(0.0, 50.0, 11)
    a = np.stack([np.sin(t / 7), np.cos(t / 5), -9.8 + 0.01 * t], axis=1)
    h = compile_history(SpecificForceHistory(t, a, "cubic"))
    assert h.spline is not None
    t0 = 12.5
    coef = h.taylor(t0, 3)
    for k in range(4):
        deriv = h.spline(t0, nu=k)
        np.testing.assert_allclose(coef[k] * np.prod(np.arange(1, k + 1)), deriv, atol=1e-12)
    np.testing.assert_allclose(h(t), a, atol=1e-12)


@pytest.mark.parametrize(
    ("t", "a", "parameter"),
    [
        (np.array([0.0, 1.0, 1.0]), np.zeros((3, 3)), "history.t_s"),
        (np.array([0.0, 2.0, 1.0]), np.zeros((3, 3)), "history.t_s"),
        (np.array([0.0]), np.zeros((1, 3)), "history.t_s"),
        (np.array([0.0, 1.0]), np.zeros((3, 3)), "history.specific_force_ned_m_s2"),
        (np.array([0.0, np.nan]), np.zeros((2, 3)), "history"),
        (np.array([0.0, 1.0]), np.array([[0, 0, np.inf], [0, 0, 0]]), "history"),
    ],
)
def test_bad_histories_name_the_parameter(t: np.ndarray, a: np.ndarray, parameter: str) -> None:
    with pytest.raises(InputError) as err:
        compile_history(SpecificForceHistory(t, a, "linear"))
    assert err.value.parameter == parameter
