"""What the analytic method asks of a law of the drift rate on one interval (eq. 7 or eq. 8)."""

from __future__ import annotations

from typing import Protocol

from core.arrays import FloatArray

__all__ = ["RateLaw"]


class RateLaw(Protocol):
    """``nu(tau)`` and ``theta(tau) = integral_0^tau nu`` on one interval, ``tau = t - t_k``.

    Implemented by :class:`core.methods.analytic.liouville.LiouvilleLaw` (eq. 8) and
    :class:`core.methods.analytic.elliptic.EllipticSolution` (eq. 7).
    """

    def nu_theta(self, tau: FloatArray) -> tuple[FloatArray, FloatArray]:
        """``nu`` (rad/s) and ``theta`` (rad) at the offsets ``tau`` (s), elementwise."""
        ...

    @property
    def tau_singular(self) -> float:
        """The first ``tau > 0`` where ``nu`` blows up or reaches 0 (``inf`` if none), s."""
        ...
