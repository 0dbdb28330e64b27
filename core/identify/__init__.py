"""Identification of the drift coefficients from bench experiments (MODEL.md section 6): the
problem and its results, the forward model, and the estimate (:mod:`.estimate`).
"""

from core.identify.estimate import (
    HUBER_C,
    MAX_FORWARD_SOLVES,
    design_matrix,
    forward_drift_angles,
    identify,
    jacobian,
    plan_test,
    readable_null_space,
)
from core.identify.forward import check_reading_times
from core.identify.positions import position_set
from core.identify.problem import (
    RANK_RTOL,
    BenchExperiment,
    ExperimentResiduals,
    IdentificationProblem,
    IdentificationResult,
    IdentificationTerm,
    ObservabilityResult,
    RejectedPoint,
    TestPlanResult,
)
from core.identify.quadrature import MAX_NODES

__all__ = [
    "IdentificationTerm",
    "BenchExperiment",
    "IdentificationProblem",
    "ObservabilityResult",
    "ExperimentResiduals",
    "RejectedPoint",
    "IdentificationResult",
    "TestPlanResult",
    "identify",
    "plan_test",
    "forward_drift_angles",
    "design_matrix",
    "jacobian",
    "readable_null_space",
    "RANK_RTOL",
    "MAX_NODES",
    "MAX_FORWARD_SOLVES",
    "HUBER_C",
    "position_set",
    "check_reading_times",
]
