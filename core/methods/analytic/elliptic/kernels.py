"""The kernels ``G(psi) >= 0`` of the orbits of eq. (7) (squares of Jacobi functions) and their
antiderivatives on ``[0, K]`` as sums of non-negative Carlson ``RD`` terms."""

from __future__ import annotations

from collections.abc import Callable
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.special import elliprd

from core.arrays import FloatArray
from core.methods.analytic.elliptic.jacobi import jacobi_at

Kind = Literal[
    "bounded-sn2",
    "bounded-cn2",
    "unbounded-cs2",
    "unbounded-cs2nd2",
    "unbounded-sinh2",
    "exponential",
    "parabolic",
    "rational",
    "constant",
]

"""The kernel of an orbit, or its elementary degenerate form (table in the package docstring)."""


def _rd(x: FloatArray, y: FloatArray | float, z: FloatArray | float) -> FloatArray:
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        return np.asarray(elliprd(x, y, z), dtype=float)


def kernel(
    kind: Kind, y: FloatArray, at_k: NDArray[np.bool_], m: float, m1: float, integral: bool
) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    """``G`` and its integral over the offset ``y`` from the nearer anchor of the phase.

    ``psi`` lies at distance ``y <= K/2`` from the anchor ``0`` (``at_k`` false) or ``K``.
    Returned: ``G(psi)``; ``A(y) = integral_0^y G`` from anchor 0 (for the pole kernels
    ``-integral_y^K G``) or ``B(y) = integral_(K-y)^K G`` from anchor ``K``; and, for ``cn2``,
    ``integral_y^K G`` too (meaningful on the anchor-0 side): centred at the top, ``cn2`` may
    spend its time where ``G ~ e^(-2y)`` long before ``y = K/2`` when ``K`` is large. With
    ``s, c, d`` the Jacobi functions at ``y`` and ``sn, cn, dn (K - y) = cd, k' sd, k' nd (y)``,
    every term is non-negative: nothing cancels however small ``G`` is. The integrals (Carlson
    ``RD``, the costly part) are formed only when ``integral`` is set, each where it is used.
    """
    s, c, d = jacobi_at(y, m, m1)
    s2, c2, d2 = s * s, c * c, d * d
    near_0 = ~at_k
    big = np.zeros_like(y)
    tail = None

    def part(mask: NDArray[np.bool_], term: Callable[..., FloatArray]) -> FloatArray:
        """``term(s, c, d, s2, c2, d2)`` where ``mask`` holds, 0 elsewhere."""
        out = np.zeros_like(y)
        if np.any(mask):
            out[mask] = term(s[mask], c[mask], d[mask], s2[mask], c2[mask], d2[mask])
        return out

    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if kind == "bounded-sn2":
            g = np.where(at_k, c2 / d2, s2)
            if integral:  # anchor 0: integral_0^y sn^2; anchor K: integral_0^y cd^2
                big = part(near_0, lambda s, c, d, s2, c2, d2: s2 * s * _rd(c2, d2, 1.0) / 3.0)
                big += part(at_k, lambda s, c, d, s2, c2, d2: -m1 * s2 * s * _rd(c2, 1.0, d2) / 3.0)
                big += np.where(at_k, y, 0.0)  # cd^2 = 1 - m1 sd^2
        elif kind == "bounded-cn2":
            g = np.where(at_k, m1 * s2 / d2, c2)
            if integral:  # m1 integral_0^y sd^2 (+ sn cd on the top side)
                big = m1 * s2 * s * _rd(c2, 1.0, d2) / 3.0 + np.where(at_k, 0.0, s * c / d)
                # integral_y^K cn^2 = m1 integral_0^(K-y) sd^2 (1 - tanh y = integral_y^inf sech^2)
                if m1 == 0.0:
                    tail = c2 / (1.0 + s)
                else:
                    tail = part(
                        near_0,
                        lambda s, c, d, s2, c2, d2: (
                            m1 * (c / d) ** 3 * _rd(m1 * s2 / d2, 1.0, m1 / d2) / 3.0
                        ),
                    )
        elif kind == "unbounded-sinh2":  # sc^2 at m = 1, K = inf
            g = s2 / c2
            if integral:
                big = s2 * s * _rd(d2, 1.0, c2) / 3.0
        elif kind in ("unbounded-cs2", "unbounded-cs2nd2"):
            cd_weight = 0.0 if kind == "unbounded-cs2" else m  # G = cs^2 + m cd^2 about the pole

            def to_k(
                s: FloatArray,
                c: FloatArray,
                d: FloatArray,
                s2: FloatArray,
                c2: FloatArray,
                d2: FloatArray,
            ) -> FloatArray:
                # -integral_y^K G: coth y - 1 at m = 1, else m1 integral_0^(K-y) sc^2, and
                # m integral_y^K cd^2 = m integral_0^(K-y) sn^2
                if m1 == 0.0:
                    cs_part = c2 / (s * (1.0 + s))
                else:
                    cs_part = m1 * c2 * c * _rd(d2, m1, m1 * s2) / 3.0
                if cd_weight == 0.0:
                    return -cs_part
                cd_part = (c / d) ** 3 * _rd(m1 * s2 / d2, m1 / d2, 1.0) / 3.0
                return -cs_part - cd_weight * cd_part

            def from_k(
                s: FloatArray,
                c: FloatArray,
                d: FloatArray,
                s2: FloatArray,
                c2: FloatArray,
                d2: FloatArray,
            ) -> FloatArray:
                # m1 integral_0^y sc^2 (+ m integral_0^y sn^2)
                out = m1 * s2 * s * _rd(d2, 1.0, c2) / 3.0
                if cd_weight == 0.0:
                    return out
                return out + cd_weight * s2 * s * _rd(c2, d2, 1.0) / 3.0

            g = np.where(at_k, m1 * s2 / c2 + cd_weight * s2, c2 / s2 + cd_weight * c2 / d2)
            if integral:
                big = part(near_0, to_k) + part(at_k, from_k)
        else:  # pragma: no cover - guarded by the callers
            raise AssertionError(kind)
    return np.asarray(g), np.asarray(big), None if tail is None else np.asarray(tail)


def complete_i0(kind: Kind, m: float, m1: float) -> float:
    """``I0 = integral_0^K G`` of the regular kernels (0 for the pole kernels, by convention)."""
    if kind == "bounded-sn2":
        return float(elliprd(0.0, m1, 1.0)) / 3.0 if m1 > 0.0 else 0.0  # K = inf: unused
    if kind == "bounded-cn2":
        return m1 * float(elliprd(0.0, 1.0, m1)) / 3.0 if m1 > 0.0 else 1.0
    return 0.0
