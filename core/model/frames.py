"""Rotations: direction cosine matrices, quaternions, rotation vectors and skew matrices.

The one home of the core's attitude algebra. Direction cosine matrices ``C_ab`` map ``b``
coordinates to ``a``. Quaternions are Hamilton, scalar first ``[w, x, y, z]``; the quaternion of
``C_ab`` rotates ``b`` vectors into ``a`` (the same convention as
``scipy.spatial.transform.Rotation``, which is used for the numerically delicate matrix <->
rotation-vector conversions). The vectorized quaternion helpers (``quat_*``) work on arrays of
quaternions, for the drift rotation ``E``; the ``*_plain`` helpers work on plain Python floats,
for the per-interval loop of the analytic method where a numpy call costs more than its
arithmetic.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from core.arrays import FloatArray
from core.errors import InputError

__all__ = [
    "dcm_from_ypr",
    "ypr_from_dcm",
    "dcm_from_quaternion",
    "QUATERNION_NORM_TOLERANCE",
    "quaternion_from_dcm",
    "rotvec_from_dcm",
    "skew",
    "cross",
    "quat_apply",
    "quat_apply_conj",
    "quat_mul",
    "quat_rotvec",
    "quat_rotvec_in_place",
    "quat_from_axis_angle",
    "quat_from_rotvec",
    "quat_dcm",
    "quat_dcm_plain",
]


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


def ypr_from_dcm(c: ArrayLike) -> tuple[float, float, float]:
    """Yaw, pitch, roll (rad) of ``C_np = Rz(yaw) Ry(pitch) Rx(roll)``: the inverse of
    :func:`dcm_from_ypr`, pitch in ``[-pi/2, pi/2]``.

    At pitch +-90 deg (gimbal lock) only yaw - roll (or yaw + roll) is defined: yaw is taken as
    0, so ``C = Ry(pitch) Rx(roll)``, whose row 1 is ``(0, cos r, -sin r)``. Hand-written rather
    than ``Rotation.as_euler("ZYX")``, which at gimbal lock zeroes the third angle (roll) and
    warns: a bench position "x up" reads better as yaw 0 and a roll.
    """
    m = np.asarray(c, dtype=float)
    s20 = max(-1.0, min(1.0, float(m[2, 0])))
    pitch = math.asin(-s20)
    if abs(s20) > 1.0 - 1e-12:
        return 0.0, pitch, math.atan2(-float(m[1, 2]), float(m[1, 1]))
    return (
        math.atan2(float(m[1, 0]), float(m[0, 0])),
        pitch,
        math.atan2(float(m[2, 1]), float(m[2, 2])),
    )


QUATERNION_NORM_TOLERANCE = 1e-3
"""A quaternion's norm may differ from 1 by this much; it is then normalized. A hand-typed
4-digit unit quaternion has a norm within about 1e-4 of 1; beyond 1e-3 it is more likely a
wrong quaternion (a component mistyped, or another convention) than round-off."""


def dcm_from_quaternion(
    q_wxyz: ArrayLike, *, norm_tolerance: float = QUATERNION_NORM_TOLERANCE
) -> FloatArray:
    """DCM of a unit quaternion ``[w, x, y, z]``, shape (3, 3); a near-unit one is normalized.

    Raises
    ------
    InputError
        If the norm differs from 1 by more than ``norm_tolerance`` (kind ``quaternion_norm``).
    """
    q = np.asarray(q_wxyz, dtype=float)
    if q.shape != (4,) or not np.all(np.isfinite(q)):
        raise InputError("quaternion", "expected 4 finite numbers [w, x, y, z]", kind="shape")
    n = float(np.linalg.norm(q))
    if abs(n - 1.0) > norm_tolerance:
        raise InputError(
            "quaternion",
            f"quaternion norm is {n:.9g}; it must be 1 within {norm_tolerance:g}",
            kind="quaternion_norm",
        )
    return quat_dcm(q / n)


def quaternion_from_dcm(dcm: ArrayLike) -> FloatArray:
    """Unit quaternion ``[w, x, y, z]`` (w >= 0) of a rotation matrix, shape (4,)."""
    x, y, z, w = Rotation.from_matrix(np.asarray(dcm, dtype=float)).as_quat(canonical=True)
    return np.array([w, x, y, z])


def rotvec_from_dcm(dcm: ArrayLike) -> FloatArray:
    """Rotation vector (axis times angle, rad) of rotation matrices, shape (..., 3)."""
    m = np.asarray(dcm, dtype=float)
    out = Rotation.from_matrix(m.reshape(-1, 3, 3)).as_rotvec()
    return np.asarray(out).reshape(m.shape[:-2] + (3,))


def cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cross product over the last axis of (..., 3) arrays.

    Written out because ``np.cross`` spends most of its time on axis bookkeeping for the
    small arrays of the interval loop.
    """
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def quat_apply(q: FloatArray, v: FloatArray) -> FloatArray:
    """``R(q) v`` for unit quaternions (n, 4) or (1, 4) and vectors (n, 3)."""
    w = q[:, :1]
    u = q[:, 1:]
    t = 2.0 * cross(u, v)
    return np.asarray(v + w * t + cross(u, t))


def quat_apply_conj(q: FloatArray, v: FloatArray) -> FloatArray:
    """``R(q)^T v`` for unit quaternions (n, 4) or (1, 4) and vectors (n, 3)."""
    w = q[:, :1]
    u = -q[:, 1:]
    t = 2.0 * cross(u, v)
    return np.asarray(v + w * t + cross(u, t))


def quat_mul(p: FloatArray, q: FloatArray) -> FloatArray:
    """Hamilton product ``p q`` (broadcast over leading axes), shape (..., 4)."""
    pw, pv = p[..., :1], p[..., 1:]
    qw, qv = q[..., :1], q[..., 1:]
    w = pw * qw - np.sum(pv * qv, axis=-1, keepdims=True)
    v = pw * qv + qw * pv + cross(pv, qv)
    return np.concatenate([w, v], axis=-1)


def quat_from_axis_angle(axis: FloatArray, angle: FloatArray) -> FloatArray:
    """Quaternions of rotations by ``angle`` (n,) about unit ``axis`` (n, 3) or (3,)."""
    h = 0.5 * np.asarray(angle)
    return np.concatenate([np.cos(h)[:, None], np.sin(h)[:, None] * axis], axis=-1)


def quat_rotvec(q: FloatArray) -> FloatArray:
    """Rotation vectors (n, 3) of unit quaternions (n, 4), angle in [0, pi].

    ``2 atan2(|u|, w) u / |u|`` keeps full relative precision for tiny angles, where the
    series ``2 u / w`` is used to avoid 0/0.
    """
    q = np.where(q[:, :1] < 0.0, -q, q)
    u = q[:, 1:]
    s = np.linalg.norm(u, axis=1)
    w = q[:, 0]
    with np.errstate(invalid="ignore", divide="ignore"):
        scale = np.where(s > 1e-8, 2.0 * np.arctan2(s, w) / s, 2.0 / w * (1.0 - (s / w) ** 2 / 3.0))
    return np.asarray(u * scale[:, None])


def quat_rotvec_in_place(w: FloatArray, v: FloatArray) -> None:
    """Turn the vector parts ``v`` (n, 3) of quaternions ``(w, v)`` into rotation vectors, angle
    in [0, pi] (as :func:`quat_rotvec`, without temporaries); ``w`` is overwritten."""
    x, y, z = v[:, 0], v[:, 1], v[:, 2]
    s = x * x
    s += y * y
    s += z * z
    np.sqrt(s, out=s)
    sign = np.copysign(1.0, w)
    aw = np.abs(w, out=w)
    with np.errstate(invalid="ignore", divide="ignore"):
        small = s <= 1e-8
        scale = np.arctan2(s, aw)
        scale *= 2.0
        scale /= s
        if np.any(small):
            ratio = s[small] / aw[small]
            scale[small] = 2.0 / aw[small] * (1.0 - ratio * ratio / 3.0)
    scale *= sign
    v *= scale[:, None]


def quat_from_rotvec(phi: FloatArray) -> FloatArray:
    """Unit quaternions (n, 4) of rotation vectors (n, 3), full relative precision."""
    th = np.sqrt(np.einsum("ij,ij->i", phi, phi))
    half = 0.5 * np.sinc(th / (2.0 * np.pi))  # sin(th/2)/th
    return np.concatenate([np.cos(0.5 * th)[:, None], half[:, None] * phi], axis=1)


def quat_dcm_plain(q: tuple[float, float, float, float]) -> tuple[float, ...]:
    """Rotation matrix of a unit quaternion ``(w, x, y, z)`` in plain floats, row-major 9-tuple."""
    w, x, y, z = q
    return (
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    )  # fmt: skip


def quat_dcm(q: ArrayLike) -> FloatArray:
    """Rotation matrix (3, 3) of one unit quaternion ``[w, x, y, z]``, shape (4,) or (1, 4)."""
    w, x, y, z = (float(c) for c in np.asarray(q, dtype=float).reshape(4))
    return np.array(quat_dcm_plain((w, x, y, z))).reshape(3, 3)


def skew(v: ArrayLike) -> FloatArray:
    """Cross-product matrices ``[v x]`` of vectors (..., 3), shape (..., 3, 3)."""
    v = np.asarray(v, dtype=float)
    z = np.zeros(v.shape[:-1])
    return np.stack(
        [
            np.stack([z, -v[..., 2], v[..., 1]], -1),
            np.stack([v[..., 2], z, -v[..., 0]], -1),
            np.stack([-v[..., 1], v[..., 0], z], -1),
        ],
        -2,
    )
