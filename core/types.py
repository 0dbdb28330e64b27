"""Plain, frozen inputs and results of the numeric core (SI units throughout).

Frames
------
``n``  local geographic North-East-Down frame at the site, fixed on the Earth.
``i``  inertial frame, equal to ``n`` at ``t = 0``.
``p``  platform (gyroscopic) frame, axes X, Y, Z.

Attitudes are direction cosine matrices ``C_ab`` mapping coordinates in ``b`` to ``a``
(``v_a = C_ab @ v_b``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from core.arrays import FloatArray
from core.model.earth import EARTH_RATE_RAD_S

__all__ = [
    "Interpolation",
    "Representation",
    "Method",
    "SolverName",
    "Branch",
    "EndReason",
    "GeodeticSite",
    "DriftPolynomial",
    "SpecificForceHistory",
    "PlatformModel",
    "AnalyticInterval",
    "DriftSolution",
    "MethodComparison",
]

Interpolation = Literal["linear", "cubic", "previous"]
Representation = Literal["liouville", "elliptic", "auto"]
Method = Literal["auto", "analytic", "numerical", "picard"]
"""The rows of :data:`core.METHODS`; ``auto`` is resolved first (:func:`core.resolve_method`)."""
SolverName = Literal["analytic", "numerical", "picard"]
Branch = Literal["ch", "sh", "sin", "rational", "exponential", "zero", "elliptic"]
"""Closed form of ``nu`` on one analytic interval (see :class:`AnalyticInterval`)."""
EndReason = Literal["tolerance", "max_length", "discontinuity", "singularity", "end", "min_length"]
"""Why an analytic interval ended (see :class:`AnalyticInterval`)."""


@dataclass(frozen=True)
class GeodeticSite:
    """Where the platform stands: geodetic latitude and ellipsoidal height (SI; the HTTP
    contract's ``site``, in degrees, is ``api_schemas.request.Site``).

    Attributes
    ----------
    latitude_rad : float
        Geodetic latitude, rad, in [-pi/2, pi/2].
    height_m : float
        Height above the WGS-84 ellipsoid, m.
    """

    latitude_rad: float
    height_m: float = 0.0


@dataclass(frozen=True)
class DriftPolynomial:
    """Drift rate as a polynomial of the specific force in platform axes.

    ``omega_j = sum_k coefficients[k, j] * fX**powers[k, 0] * fY**powers[k, 1] * fZ**powers[k, 2]``

    Attributes
    ----------
    powers : ndarray of int, shape (m, 3)
        Non-negative exponents of fX, fY, fZ of each term.
    coefficients : ndarray, shape (m, 3), rad/s per (m/s^2)**order
        Coefficient vector (X, Y, Z) of each term, SI.
    """

    powers: NDArray[np.int64]
    coefficients: FloatArray


@dataclass(frozen=True)
class SpecificForceHistory:
    """Specific force at the site (what an accelerometer fixed there reads), in NED.

    SI; the HTTP contract's ``acceleration`` (units of the request, CSV or arrays) is
    ``api_schemas.request.AccelerationHistory``, converted to this one by ``api_schemas``.

    Attributes
    ----------
    t_s : ndarray, shape (n,), s
        Strictly increasing sample times.
    specific_force_ned_m_s2 : ndarray, shape (n, 3), m/s^2
        ``(A_N, A_E, A_D)`` at each sample; at rest ``(0, 0, -g)``.
    interpolation : {"linear", "cubic", "previous"}
        ``linear``: piecewise linear (kinks at the knots); ``cubic``: C2 not-a-knot
        cubic spline (natural with fewer than four samples); ``previous``: step, held from each
        sample to the next (jumps at the knots; at a jump the value after it).
    """

    t_s: FloatArray
    specific_force_ned_m_s2: FloatArray
    interpolation: Interpolation = "linear"


@dataclass(frozen=True)
class PlatformModel:
    """Everything that defines the drift problem.

    Attributes
    ----------
    site : GeodeticSite
    attitude_np : ndarray, shape (3, 3)
        Initial attitude ``C_np(0)``: platform coordinates to NED.
    drift : DriftPolynomial
    history : SpecificForceHistory or None
        ``None``: at rest, specific force ``(0, 0, -gravity)`` at all times.
    gravity_m_s2 : float or None
        Local gravity magnitude used for the static history; ``None``: WGS-84 normal gravity
        (Somigliana with the height correction) at the site.
    earth_rate_rad_s : float
        Earth rotation rate, rad/s (WGS-84 7.292115e-5).
    """

    site: GeodeticSite
    attitude_np: FloatArray
    drift: DriftPolynomial
    history: SpecificForceHistory | None = None
    gravity_m_s2: float | None = None
    earth_rate_rad_s: float = EARTH_RATE_RAD_S


@dataclass(frozen=True)
class AnalyticInterval:
    """One interval of the analytic approximation (frozen rotation axis).

    The core's, SI; its rendering in a response is ``api_schemas.response.Interval``.

    ``branch`` is one of ``ch`` (``c0 < 0``: ``nu = c1 ch^-2(W/2)``), ``sh`` (``c0 > 0, c1 > 0``),
    ``sin`` (``c0 > 0, c1 < 0``), ``rational`` (``c1 = 0``: ``nu = 2 / (c0 (t - c2)^2)``),
    ``exponential`` (``c0 = 0``: ``nu = nu0 exp(y0' (t - t_start))``), ``zero`` (``nu0 = 0``) or
    ``elliptic`` (eq. 7). ``c1``, ``c2`` are ``None`` where the branch has no such constant.
    ``end_reason``: ``tolerance``, ``max_length``, ``discontinuity``, ``singularity``, ``end`` or
    ``min_length`` (a short step where the miss exceeded the tolerance at once).
    """

    t_start_s: float
    t_end_s: float
    branch: Branch
    c0: float
    c1: float | None
    c2: float | None
    axis: FloatArray
    rotation_angle_rad: float
    nu0_rad_s: float
    end_reason: EndReason
    elliptic: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class DriftSolution:
    """Time series of the platform drift on the requested grid.

    Attributes
    ----------
    method : {"analytic", "numerical", "picard"}
        The method that produced the numbers.
    t_s : ndarray, shape (n,), s
    nu_rad_s : ndarray, shape (n,), rad/s
        Drift-rate magnitude ``|omega|``.
    omega_platform_rad_s : ndarray, shape (n, 3), rad/s
        Drift rate projected on the platform axes X, Y, Z.
    omega_inertial_rad_s : ndarray, shape (n, 3), rad/s
        Drift rate projected on the inertial axes (NED at ``t = 0``).
    rotation_angle_rad : ndarray, shape (n,), rad
        Cumulative finite rotation angle ``integral_0^t nu dt``.
    drift_angle_rad : ndarray, shape (n, 3), rad
        Rotation vector of ``E(t) = C_ip(0)^T C_ip(t)``, in initial platform axes (which, for the
        rotation vector, are also its axes at ``t``).
    intervals : tuple of AnalyticInterval
        The analytic method's intervals; empty for the other methods.
    gravity_m_s2 : float
        Gravity magnitude actually used for the static history.
    """

    method: SolverName
    t_s: FloatArray
    nu_rad_s: FloatArray
    omega_platform_rad_s: FloatArray
    omega_inertial_rad_s: FloatArray
    rotation_angle_rad: FloatArray
    drift_angle_rad: FloatArray
    intervals: tuple[AnalyticInterval, ...] = ()
    gravity_m_s2: float = float("nan")
    stats: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class MethodComparison:
    """One method against the numerical reference on one grid.

    The core's, with both solutions; its rendering in a response is
    ``api_schemas.response.Comparison``.

    ``max_projection_deviation = max_t max_j |omega_j - omega_j_ref| / max_t nu_ref`` (platform
    axes); ``max_nu_deviation = max_t |nu - nu_ref| / max_t nu_ref``;
    ``max_drift_angle_deviation_rad = max_t angle(E^T E_ref)``, the angle of the rotation between
    the two drift attitudes (not the difference of rotation vectors, which jumps by 2 pi where
    the drift passes pi). Ratios are reference over ``method``: how many times cheaper it was.
    """

    method: SolverName
    solution: DriftSolution
    reference: DriftSolution
    max_projection_deviation: float
    max_inertial_projection_deviation: float
    max_nu_deviation: float
    max_drift_angle_deviation_rad: float
    method_time_s: float
    reference_time_s: float
    method_peak_memory_bytes: int
    reference_peak_memory_bytes: int
    time_ratio: float
    memory_ratio: float
