"""Roots of ``f`` (the first integral of eq. 7) in the dimensionless ``x = nu / nu0``.

Each root is kept with its distance to ``x = 1``, so that root differences are taken from the
form in which they are exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class Root:
    """A root of ``f`` as ``x`` and ``xi = x - 1``; the smaller in magnitude is the exact one."""

    x: float
    xi: float

    @staticmethod
    def at_x(x: float) -> Root:
        return Root(x, x - 1.0)

    @staticmethod
    def at_xi(xi: float) -> Root:
        return Root(1.0 + xi, xi)

    @property
    def near_one(self) -> bool:
        return abs(self.xi) < abs(self.x)


def root_diff(u: Root, v: Root) -> float:
    """``u - v`` from the representation in which both are exact."""
    if u.near_one and v.near_one:
        return u.xi - v.xi
    return u.x - v.x


def root_cmp(u: Root, v: Root) -> int:
    d = root_diff(u, v)
    return (d > 0) - (d < 0)


ZERO_ROOT = Root(0.0, -1.0)


def quadratic_roots(r: float, h: float, p: float, b: float, c: float, disc: float) -> list[Root]:
    """Real roots of ``r x^2 + h x + p`` (``= r xi^2 + b xi + c``), ``r != 0``, ``disc >= 0``."""
    sq = math.sqrt(disc)
    qx = -0.5 * (h + math.copysign(sq, h))
    xs = sorted([p / qx, qx / r]) if qx != 0.0 else [0.0, 0.0]
    qxi = -0.5 * (b + math.copysign(sq, b))
    xis = sorted([c / qxi, qxi / r]) if qxi != 0.0 else [0.0, 0.0]
    out = []
    for x, xi in zip(xs, xis, strict=True):
        out.append(Root.at_xi(xi) if abs(xi) < abs(x) else Root.at_x(x))
    return out
