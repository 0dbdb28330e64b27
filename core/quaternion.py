"""Vectorized quaternion helpers (Hamilton, scalar first), for the drift rotation ``E``."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "cross",
    "quat_apply",
    "quat_apply_conj",
    "quat_mul",
    "quat_rotvec",
    "quat_from_axis_angle",
]

FloatArray = NDArray[np.float64]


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
