"""gyrodrift numeric core: drift of a three-axis gyrostabilized platform standing on the Earth.

Pure numpy/scipy, SI units (rad, rad/s, m/s^2, s). Frames: ``n`` NED at the site, ``i``
inertial (= ``n`` at ``t = 0``), ``p`` platform. See ``core.types`` for the data and
``MODEL.md`` for the mathematics.

Layout: ``core.types`` (the plain inputs and results), ``core.model`` (the Earth, rotations, the
drift polynomial, the acceleration history and the compiled model every method shares),
``core.methods`` (the numerical reference, the paper's analytic method with its two laws, the
Chebyshev-Picard iteration, the cost model behind ``auto``, and the one method table in
``core.methods.solve``), ``core.identify`` (estimating the drift coefficients from bench runs).

Typical use from a bench script::

    import numpy as np, core
    model = core.PlatformModel(
        site=core.GeodeticSite(latitude_rad=np.radians(47.23)),
        attitude_np=core.dcm_from_ypr(np.radians(30), np.radians(10), np.radians(-5)),
        drift=core.DriftPolynomial(powers=np.array([[0, 0, 0]]),
                                   coefficients=np.array([[1e-6, -8e-7, 5e-7]])),
    )
    t = np.linspace(0, 1e3, 1001)
    sol = core.predict(model, t)                 # analytic interval propagation
    fast = core.predict(model, t, method="picard")  # exact Chebyshev-Picard iteration
    ref = core.predict(model, t, method="numerical")
    cmp = core.compare(model, t)                 # both, with deviations and cost ratios
"""

from core.errors import GyrodriftError, InputError, WorkLimitError
from core.methods.cost import WorkEstimate, choose_method, estimate_work
from core.methods.solve import (
    METHODS,
    MODEL_VERSION,
    MethodEntry,
    compare,
    predict,
    relative_rotation_angle,
    resolve_method,
)
from core.model.earth import EARTH_RATE_RAD_S, STANDARD_GRAVITY_M_S2, normal_gravity
from core.model.frames import (
    QUATERNION_NORM_TOLERANCE,
    dcm_from_quaternion,
    dcm_from_ypr,
    quaternion_from_dcm,
    rotvec_from_dcm,
    ypr_from_dcm,
)
from core.model.history import MAX_SPECIFIC_FORCE_M_S2, check_history
from core.model.inputs import check_inputs, check_output_times
from core.types import (
    AnalyticInterval,
    DriftPolynomial,
    DriftSolution,
    GeodeticSite,
    MethodComparison,
    PlatformModel,
    SpecificForceHistory,
)

__all__ = [
    "MODEL_VERSION",
    "METHODS",
    "MethodEntry",
    "resolve_method",
    "check_inputs",
    "check_history",
    "MAX_SPECIFIC_FORCE_M_S2",
    "check_output_times",
    "WorkEstimate",
    "choose_method",
    "estimate_work",
    "relative_rotation_angle",
    "EARTH_RATE_RAD_S",
    "STANDARD_GRAVITY_M_S2",
    "normal_gravity",
    "GyrodriftError",
    "InputError",
    "WorkLimitError",
    "dcm_from_quaternion",
    "QUATERNION_NORM_TOLERANCE",
    "dcm_from_ypr",
    "ypr_from_dcm",
    "quaternion_from_dcm",
    "rotvec_from_dcm",
    "predict",
    "compare",
    "SpecificForceHistory",
    "MethodComparison",
    "DriftPolynomial",
    "DriftSolution",
    "AnalyticInterval",
    "PlatformModel",
    "GeodeticSite",
]
