"""Attitude conversions. Direction cosine matrices ``C_ab`` map ``b`` coordinates to ``a``.

Quaternions are Hamilton, scalar first ``[w, x, y, z]``; the quaternion of ``C_ab`` rotates
``b`` vectors into ``a`` (the same convention as ``scipy.spatial.transform.Rotation``, which is
used for the numerically delicate matrix <-> rotation-vector conversions).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from core.errors import InputError

__all__ = [
    "dcm_from_ypr",
    "dcm_from_quaternion",
    "quaternion_from_dcm",
    "rotvec_from_dcm",
]

FloatArray = NDArray[np.float64]


def dcm_from_ypr(yaw_rad: float, pitch_rad: float, roll_rad: float) -> FloatArray:
    """``C_np = Rz(yaw) Ry(pitch) Rx(roll)`` (intrinsic z-y'-x''), shape (3, 3).

    Yaw about Down, positive from North towards East; pitch about the new East axis, nose up;
    roll about the new X axis, right side down.
    """
    cy, sy = np.cos(yaw_rad), np.sin(yaw_rad)
    cp, sp = np.cos(pitch_rad), np.sin(pitch_rad)
    cr, sr = np.cos(roll_rad), np.sin(roll_rad)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return np.asarray(rz @ ry @ rx)


def dcm_from_quaternion(q_wxyz: ArrayLike, *, norm_tolerance: float = 1e-6) -> FloatArray:
    """DCM of a unit quaternion ``[w, x, y, z]``, shape (3, 3).

    Raises
    ------
    InputError
        If the norm differs from 1 by more than ``norm_tolerance`` (the quaternion is then
        normalized, not trusted blindly).
    """
    q = np.asarray(q_wxyz, dtype=float)
    if q.shape != (4,) or not np.all(np.isfinite(q)):
        raise InputError("quaternion", "expected 4 finite numbers [w, x, y, z]")
    n = float(np.linalg.norm(q))
    if abs(n - 1.0) > norm_tolerance:
        raise InputError("quaternion", f"norm is {n:.9g}, expected 1 within {norm_tolerance:g}")
    w, x, y, z = q / n
    return np.array(Rotation.from_quat([x, y, z, w]).as_matrix())


def quaternion_from_dcm(dcm: ArrayLike) -> FloatArray:
    """Unit quaternion ``[w, x, y, z]`` (w >= 0) of a rotation matrix, shape (4,)."""
    x, y, z, w = Rotation.from_matrix(np.asarray(dcm, dtype=float)).as_quat(canonical=True)
    return np.array([w, x, y, z])


def rotvec_from_dcm(dcm: ArrayLike) -> FloatArray:
    """Rotation vector (axis times angle, rad) of rotation matrices, shape (..., 3)."""
    m = np.asarray(dcm, dtype=float)
    out = Rotation.from_matrix(m.reshape(-1, 3, 3)).as_rotvec()
    return np.asarray(out).reshape(m.shape[:-2] + (3,))
