"""Jacobi elliptic functions ``sn, cn, dn`` with parameter ``m`` and complementary parameter
``m1 = 1 - m`` (full relative precision for ``m`` within 1e-300 of 1), and ``K(m)``."""

from __future__ import annotations

import math

import numpy as np
from scipy.special import ellipk, ellipkm1

from core.arrays import FloatArray

_AGM_MAX = 60


def complete_k(m: float, m1: float) -> float:
    """``K(m)``, accurate for ``m`` near 1 through ``m1``; ``inf`` at ``m1 = 0``."""
    if m1 == 0.0:
        return math.inf
    return float(ellipk(m)) if m <= 0.5 else float(ellipkm1(m1))


def _gauss_chain(m: float, m1: float) -> tuple[list[float], list[float]]:
    """``a_n`` and ``c_n / a_n`` of the arithmetic-geometric mean of ``1`` and ``sqrt(m1)``."""
    a_list, ratio = [1.0], [math.sqrt(m)]
    a, b, c = 1.0, math.sqrt(m1), math.sqrt(m)
    for _ in range(_AGM_MAX):
        if c <= 1e-17 * a:
            break
        a_next = 0.5 * (a + b)
        c = c * c / (4.0 * a_next)  # = (a - b) / 2 without cancellation
        b = math.sqrt(a * b)
        a = a_next
        a_list.append(a)
        ratio.append(c / a)
    return a_list, ratio


def _jacobi_core(y: FloatArray, m: float, m1: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``sn, cn, dn`` for ``0 <= y <= K/2`` with full relative precision.

    For ``m <= 1/2`` the descending Gauss transformation (A&S 16.4) gives the amplitude
    ``phi <= am(K/2) < 1.2``. For ``m > 1/2`` the same recursion runs on ``m1`` at the imaginary
    argument ``i y`` (Jacobi's imaginary transformation, ``cn(y|m) = 1 / cn(i y|m1)``); with
    ``am(i y|m1) = i psi`` it is real, ``psi_{n-1} = (psi_n + asinh(c_n / a_n sinh psi_n)) / 2``,
    and ``sn = tanh psi``, ``cn = sech psi``, ``dn^2 = cn^2 + m1 sn^2``: no ``cos`` of an angle
    near ``pi/2``, and ``m1 -> 0`` is the exact limit ``psi = y``.
    """
    if m == 0.0:
        return np.sin(y), np.cos(y), np.ones_like(y)
    if m <= 0.5:
        a_list, ratio = _gauss_chain(m, m1)
        n = len(a_list) - 1
        phi = (2.0**n) * a_list[n] * y
        for j in range(n, 0, -1):
            phi = 0.5 * (phi + np.arcsin(ratio[j] * np.sin(phi)))
        sn, cn = np.sin(phi), np.cos(phi)
        return sn, cn, np.sqrt(m1 + m * cn * cn)
    a_list, ratio = _gauss_chain(m1, m)
    n = len(a_list) - 1
    psi = (2.0**n) * a_list[n] * y
    for j in range(n, 0, -1):
        psi = 0.5 * (psi + np.arcsinh(ratio[j] * np.sinh(psi)))
    sn = np.tanh(psi)
    cn = 1.0 / np.cosh(psi)
    return sn, cn, np.sqrt(cn * cn + m1 * sn * sn)


def jacobi_at(y: FloatArray, m: float, m1: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``sn, cn, dn`` at an offset ``0 <= y <= K/2`` from an anchor (any ``y`` when ``m1 = 0``)."""
    if m1 == 0.0:  # tanh, sech without overflow
        e = np.exp(-y)
        e2 = e * e
        sech = 2.0 * e / (1.0 + e2)
        return -np.expm1(-2.0 * y) / (1.0 + e2), sech, sech
    return _jacobi_core(y, m, m1)
