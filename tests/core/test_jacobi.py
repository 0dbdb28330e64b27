"""The Jacobi functions of core.methods.analytic.elliptic.jacobi against ``scipy.special.ellipj``
(Cephes), where Cephes is accurate.

Cephes runs the descending Landen/AGM recursion on ``m`` and returns ``sn = sin(phi)``,
``cn = cos(phi)``, ``dn = cos(phi) / cos(phi_1 - phi)`` of the amplitude ``phi``. On our range
``0 <= y <= K/2`` the amplitude stays below ``am(K/2)``, which tends to ``pi/2`` as ``m -> 1``
(``cn(K/2)^2 = k' / (1 + k')``), so:

- for ``m <= 0.99`` all three functions are accurate to a few ulp relative, and we ask for
  ``4e-15`` relative (measured <= 9e-16 on this grid);
- for ``m`` closer to 1, ``sn`` stays accurate to a few ulp relative, but ``cn`` and ``dn`` (the
  cosine of an angle near ``pi/2``) keep only absolute accuracy (measured relative loss 5e-15 at
  ``1 - m = 1e-4``, 2e-11 at ``1e-14``; absolute <= 6e-15): there we compare ``sn`` relatively
  and ``cn``, ``dn`` absolutely within ``2e-14``. The relative accuracy of our ``cn``, ``dn`` in
  that regime (Jacobi's imaginary transformation) is checked against the 60-digit integration
  figures of :mod:`tests.core.test_elliptic`, not here.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.special import ellipj, ellipk, ellipkm1

from core.methods.analytic.elliptic.jacobi import complete_k, jacobi_at

ACCURATE_M = [0.0, 1e-300, 1e-12, 1e-3, 0.1, 0.3, 0.5, 0.5 + 1e-9, 0.7, 0.9, 0.99]
NEAR_ONE_M1 = [1e-3, 1e-4, 1e-6, 1e-8, 1e-10, 1e-12, 1e-14]


def _grid(k: float) -> np.ndarray:
    """Offsets over ``[0, K/2]``, with tiny ones where ``sn`` is tiny."""
    return np.concatenate([np.geomspace(1e-300, 1e-3, 40), np.linspace(1e-3, 0.5 * k, 400)])


@pytest.mark.parametrize("m", ACCURATE_M)
def test_jacobi_matches_scipy_relatively(m: float) -> None:
    m1 = 1.0 - m
    k = complete_k(m, m1)
    assert k == pytest.approx(float(ellipk(m)), rel=1e-15)
    y = _grid(k)
    ours = jacobi_at(y, m, m1)
    ref = ellipj(y, m)[:3]
    for name, a, b in zip(("sn", "cn", "dn"), ours, ref, strict=True):
        np.testing.assert_allclose(a, b, rtol=4e-15, atol=0.0, err_msg=name)


@pytest.mark.parametrize("m1", NEAR_ONE_M1)
def test_jacobi_near_m_one_matches_scipy_where_scipy_holds(m1: float) -> None:
    m = 1.0 - m1
    k = complete_k(m, m1)
    assert k == pytest.approx(float(ellipkm1(m1)), rel=1e-15)
    y = _grid(k)
    sn, cn, dn = jacobi_at(y, m, m1)
    sn_ref, cn_ref, dn_ref, _ = ellipj(y, m)
    np.testing.assert_allclose(sn, sn_ref, rtol=4e-15, atol=0.0)
    np.testing.assert_allclose(cn, cn_ref, rtol=0.0, atol=2e-14)
    np.testing.assert_allclose(dn, dn_ref, rtol=0.0, atol=2e-14)
    # The identities hold for ours to round-off whatever m.
    np.testing.assert_allclose(sn * sn + cn * cn, 1.0, rtol=0.0, atol=1e-15)  # a few ulp of 1
    np.testing.assert_allclose(dn * dn + m * sn * sn, 1.0, rtol=0.0, atol=1e-15)  # a few ulp of 1


def test_m_equal_one_is_the_hyperbolic_limit() -> None:
    y = np.linspace(0.0, 40.0, 81)
    sn, cn, dn = jacobi_at(y, 1.0, 0.0)
    np.testing.assert_allclose(sn, np.tanh(y), rtol=2e-16, atol=0.0)
    np.testing.assert_allclose(cn, 1.0 / np.cosh(y), rtol=4e-16, atol=0.0)
    np.testing.assert_allclose(dn, cn, rtol=0.0, atol=0.0)
    assert complete_k(1.0, 0.0) == np.inf
