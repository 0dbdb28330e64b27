"""Request size limits enforced while validating a request (the app fills them from settings)."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Limits"]


@dataclass(frozen=True)
class Limits:
    """Upper bounds on what one request may ask for.

    Attributes
    ----------
    max_samples : int
        Samples in the acceleration history.
    max_output_points : int
        Points of the output time grid.
    max_polynomial_order : int
        Total order ``a1 + a2 + a3`` of a drift term.
    max_terms : int
        Terms of the drift polynomial.
    max_horizon_s : float
        Latest output time, s.
    max_rotation_rad : float
        Bound on the platform's total drift rotation by the last output time, rad, as estimated
        from the drift polynomial before computing (both methods cost in proportion to it).
    """

    max_samples: int = 1_000_000
    max_output_points: int = 1_000_000
    max_polynomial_order: int = 6
    max_terms: int = 64
    max_horizon_s: float = 1.0e7
    max_rotation_rad: float = 1.0e4
