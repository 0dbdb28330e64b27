"""The identification problem (bench experiments, the terms to estimate) and its results."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from core.arrays import BoolArray, FloatArray
from core.types import GeodeticSite, SpecificForceHistory

Robust = Literal["huber", "3sigma"]


RANK_RTOL = 1e-8
"""Singular values of the column-scaled Jacobian below this fraction of the largest count as
zero. Exact degeneracies of the model sit at round-off (~1e-15); the weakest genuinely excited
combinations of the tests are above 1e-4; the forward model is good to ~1e-12."""


@dataclass(frozen=True)
class IdentificationTerm:
    """One monomial of the drift polynomial.

    ``estimate[j]``: whether the coefficient about axis ``j`` is unknown; ``coefficients`` (SI)
    are the starting values of the unknown ones and the known values of the others.
    """

    powers: tuple[int, int, int]
    estimate: tuple[bool, bool, bool]
    coefficients: FloatArray


@dataclass(frozen=True)
class BenchExperiment:
    """One bench run: attitude, acceleration history, and its readings.

    ``drift_angle_rad`` (n, 3) holds NaN where an axis was not read (``None`` for a test plan:
    only the sampling matters). ``sigma_rad`` (n, 3): the standard deviation of each reading.
    """

    name: str
    attitude_np: FloatArray
    t_s: FloatArray
    sigma_rad: FloatArray
    drift_angle_rad: FloatArray | None = None
    history: SpecificForceHistory | None = None
    read: BoolArray | None = None
    """(n, 3) which readings exist (default: the finite ``drift_angle_rad``, or all)."""

    def mask(self) -> BoolArray:
        if self.read is not None:
            return self.read
        if self.drift_angle_rad is not None:
            return np.isfinite(self.drift_angle_rad)
        return np.ones(self.sigma_rad.shape, dtype=bool)


@dataclass(frozen=True)
class IdentificationProblem:
    site: GeodeticSite
    terms: tuple[IdentificationTerm, ...]
    experiments: tuple[BenchExperiment, ...]
    gravity_m_s2: float | None = None
    earth_rate_rad_s: float = 7.292115e-5
    scale_covariance: bool = False
    robust: Robust | None = None
    max_iterations: int = 20


@dataclass(frozen=True)
class ObservabilityResult:
    """``singular_values`` of the whitened column-scaled Jacobian, descending; ``null_space``
    (q, P): readable combinations (weights on the parameters, in the units given to
    :func:`readable_null_space`) that the data cannot see; ``estimable`` (P,): parameters with no
    weight in any of them."""

    rank: int
    singular_values: FloatArray
    condition_number: float
    null_space: FloatArray
    estimable: BoolArray
    threshold: float = RANK_RTOL


@dataclass(frozen=True)
class RejectedPoint:
    index: int
    t_s: float
    axis: int
    normalized_residual: float
    weight: float


@dataclass(frozen=True)
class ExperimentResiduals:
    name: str
    rms_rad: float
    max_rad: float
    readings: int
    rejected: tuple[RejectedPoint, ...] = ()


@dataclass(frozen=True)
class IdentificationResult:
    """The fit. Arrays over the parameters follow ``parameters`` ((term index, axis) pairs).

    ``coefficients`` (m, 3) SI: every term, known ones included. ``covariance`` and
    ``standard_errors`` are NaN for parameters that are not estimable individually.
    """

    parameters: tuple[tuple[int, int], ...]
    coefficients: FloatArray
    estimate: FloatArray
    standard_errors: FloatArray
    covariance: FloatArray
    correlation: FloatArray
    chi2: float
    dof: int
    reduced_chi2: float
    covariance_scaled: bool
    iterations: int
    converged: bool
    residuals: tuple[ExperimentResiduals, ...]
    observability: ObservabilityResult
    forward_solves: int = 0
    stats: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class TestPlanResult:
    parameters: tuple[tuple[int, int], ...]
    standard_errors: FloatArray
    covariance: FloatArray
    correlation: FloatArray
    readings: int
    observability: ObservabilityResult
