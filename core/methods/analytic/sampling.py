"""Sampling of the analytic solution on the output grid: one interval's points at a time, or
vectorized across many short intervals."""

from __future__ import annotations

import numpy as np

from core.arrays import FloatArray
from core.methods.analytic.liouville import (
    liouville_nu_theta,
    liouville_nu_theta_into,
)
from core.methods.analytic.local_law import Vec, _Law, _mat_t_vec
from core.model.compiled import CompiledModel, OutputSeries
from core.model.frames import (
    quat_apply,
    quat_dcm_plain,
    quat_mul,
    quat_rotvec_in_place,
)
from core.types import AnalyticInterval, DriftSolution


def _parts_or(problem: CompiledModel, parts: FloatArray | None, e: tuple[float, ...]) -> FloatArray:
    return parts if parts is not None else problem.earth_parts_seen_from(np.array(e).reshape(3, 3))


_SAMPLE_BLOCK = 1024  # points of one interval sampled at once (bounds the temporaries)
_SCALAR_LAWS = 1  # blocks within one interval evaluate its law with scalar parameters
_ACROSS_BLOCK = 512  # points sampled at once across intervals (their constants are gathered)
_PER_INTERVAL_LIMIT = 8  # intervals with output points, up to which they are sampled one by one


def _scale_into(out3: FloatArray, s: FloatArray, v: Vec) -> None:
    """``out3[:, j] = s v_j``: three column writes (a (n, 1) * (3,) broadcast costs 3x more)."""
    np.multiply(s, v[0], out=out3[:, 0])
    np.multiply(s, v[1], out=out3[:, 1])
    np.multiply(s, v[2], out=out3[:, 2])


def _interval_constants(
    q_k: tuple[float, float, float, float], c: Vec, c_np0: tuple[float, ...]
) -> tuple[FloatArray, FloatArray, Vec, Vec]:
    """Per-interval constants of the sampled series, in plain floats but for two small arrays.

    On the interval ``E(tau) = E_k Rot(c, theta)``, whose quaternion is
    ``cos(theta/2) q_k + sin(theta/2) p_k`` with ``p_k = q_k (0, c)``; and since
    ``Rot(c, theta) c = c``, the inertial rate is ``nu C_np0 R(q_k) c``: a fixed direction.
    Returns the vector and the scalar parts of ``[q_k; p_k]`` ((2, 3) and (2,), the factors
    of one matrix product with ``[cos, sin]``), the axis and that direction.
    """
    w, x, y, z = q_k
    cx, cy, cz = c
    pw, px = -(x * cx + y * cy + z * cz), w * cx + y * cz - z * cy
    py, pz = w * cy + z * cx - x * cz, w * cz + x * cy - y * cx
    e = quat_dcm_plain(q_k)
    d = _mat_t_vec(_transpose(e), c)  # R(q_k) c
    direction = _mat_t_vec(_transpose(c_np0), d)
    return np.array([[x, y, z], [px, py, pz]]), np.array([w, pw]), c, direction


def _transpose(m: tuple[float, ...]) -> tuple[float, ...]:
    return (m[0], m[3], m[6], m[1], m[4], m[7], m[2], m[5], m[8])


def _sample(
    problem: CompiledModel,
    t_s: FloatArray,
    intervals: list[AnalyticInterval],
    laws: list[_Law],
    quats: list[tuple[float, float, float, float]],
    angles0: list[float],
) -> DriftSolution:
    """Evaluate every interval's closed form on the output grid.

    The grid is sorted, so each interval's points are one slice. With few intervals holding
    points, the grid is taken in blocks: the closed forms and the rotation vectors are one
    vectorized call per block (parameters repeated per point only for the Liouville law), and
    the per-interval products are written straight into the output slices. With many, chunks
    of the grid are sampled vectorized across intervals.
    """
    start = np.array([iv.t_start_s for iv in intervals])
    bounds = np.searchsorted(t_s, start, side="left")
    bounds[0] = 0
    ends = np.append(bounds[1:], t_s.size)
    busy = np.flatnonzero(ends > bounds).tolist()
    out = OutputSeries(t_s.size)
    c_np0 = problem.c_np0
    if len(busy) > _PER_INTERVAL_LIMIT:
        _sample_across(out, t_s, start, intervals, laws, quats, angles0, c_np0)
        return out.solution(
            "analytic", t_s, problem, {"intervals": float(len(intervals))}, tuple(intervals)
        )
    consts = []
    c_np0_plain = tuple(c_np0.ravel().tolist())
    for k in busy:
        axis = intervals[k].axis
        c = (float(axis[0]), float(axis[1]), float(axis[2]))
        consts.append(_interval_constants(quats[k], c, c_np0_plain))
    lows = [int(bounds[k]) for k in busy]
    highs = [int(ends[k]) for k in busy]
    liouville = all(laws[k].elliptic is None for k in busy)
    nu0 = [laws[k].nu0 for k in busy]
    alpha = [laws[k].liouville.half_log_slope for k in busy]
    c0 = [laws[k].liouville.c0 for k in busy]
    t0 = [intervals[k].t_start_s for k in busy]
    a0 = [angles0[k] for k in busy]
    first = 0
    for block_lo in range(0, t_s.size, _SAMPLE_BLOCK):
        block_hi = min(block_lo + _SAMPLE_BLOCK, t_s.size)
        while highs[first] <= block_lo:
            first += 1
        last = first
        while last + 1 < len(busy) and lows[last + 1] < block_hi:
            last += 1
        sel = slice(first, last + 1)
        counts = [min(highs[i], block_hi) - max(lows[i], block_lo) for i in range(first, last + 1)]
        part = slice(block_lo, block_hi)
        # The output arrays are the working space: nu and theta go straight into out.nu and
        # out.angle, the quaternion's vector part into out.phi, then each is finished in place.
        nu, theta, phi = out.nu[part], out.angle[part], out.phi[part]
        if last - first < _SCALAR_LAWS or not liouville:
            # One law call per interval, with scalar parameters (the cheap closed form).
            tau = np.empty(block_hi - block_lo)
            at = 0
            for i, n in zip(range(first, last + 1), counts, strict=True):
                span = slice(at, at + n)
                grid = slice(block_lo + at, block_lo + at + n)
                np.subtract(t_s[grid], t0[i], out=tau[span])
                if liouville:
                    liouville_nu_theta_into(
                        nu0[i],
                        alpha[i],
                        c0[i],
                        tau[span],
                        nu[span],
                        theta[span],
                    )
                else:
                    nu[span], theta[span] = laws[busy[i]].nu_theta(tau[span])
                at += n
        else:
            tau = t_s[part] - np.repeat(t0[sel], counts)
            liouville_nu_theta_into(
                np.repeat(nu0[sel], counts),
                np.repeat(alpha[sel], counts),
                np.repeat(c0[sel], counts),
                tau,
                nu,
                theta,
            )
        # out.omega_i is the scratch space for cos and sin of theta / 2 until it is written:
        # each interval's quaternion q_k cos + p_k sin is then one small matrix product.
        scratch = out.omega_i[part]
        half = np.multiply(theta, 0.5, out=tau)  # tau is no longer needed
        np.cos(half, out=scratch[:, 0])
        np.sin(half, out=scratch[:, 1])
        w = half  # reused: the scalar parts of the quaternions
        at = 0
        for i, n in zip(range(first, last + 1), counts, strict=True):
            vectors, scalars = consts[i][0], consts[i][1]
            span = slice(at, at + n)
            hs = scratch[span, :2]
            np.dot(hs, vectors, out=phi[span])
            np.dot(hs, scalars, out=w[span])
            _scale_into(out.omega_p[block_lo + at : block_lo + at + n], nu[span], consts[i][2])
            at += n
        quat_rotvec_in_place(w, phi)
        at = 0
        for i, n in zip(range(first, last + 1), counts, strict=True):
            span = slice(at, at + n)
            _scale_into(scratch[span], nu[span], consts[i][3])
            at += n
        if first == last:
            theta += a0[first]
        else:
            theta += np.repeat(a0[sel], counts)
    return out.solution(
        "analytic", t_s, problem, {"intervals": float(len(intervals))}, tuple(intervals)
    )


def _sample_across(
    out: OutputSeries,
    t_s: FloatArray,
    start: FloatArray,
    intervals: list[AnalyticInterval],
    laws: list[_Law],
    quats: list[tuple[float, float, float, float]],
    angles0: list[float],
    c_np0: FloatArray,
) -> None:
    """Sampling vectorized across intervals, block by block of the grid.

    The same formulas as the per-interval sampler (the quaternion ``cos(theta/2) q_k +
    sin(theta/2) p_k``, the fixed inertial direction), with each point's interval constants
    gathered by index; the blocks bound the gathered arrays.
    """
    axes = np.array([iv.axis for iv in intervals])
    nu0 = np.array([law.nu0 for law in laws])
    alpha = np.array([law.liouville.half_log_slope for law in laws])
    c0 = np.array([law.liouville.c0 for law in laws])
    elliptic = np.array([law.elliptic is not None for law in laws])
    q_start = np.array(quats)
    # p_k = q_k (0, c_k) and the inertial direction C_np0 R(q_k) c_k, for every interval.
    p_start = quat_mul(q_start, np.concatenate([np.zeros((axes.shape[0], 1)), axes], axis=1))
    direction = quat_apply(q_start, axes) @ c_np0.T
    angle_start = np.array(angles0)
    any_elliptic = bool(np.any(elliptic))
    for lo in range(0, t_s.size, _ACROSS_BLOCK):
        part = slice(lo, min(lo + _ACROSS_BLOCK, t_s.size))
        t = t_s[part]
        idx = np.searchsorted(start, t, side="right") - 1
        np.clip(idx, 0, start.size - 1, out=idx)
        tau = t - start[idx]
        nu, theta, phi = out.nu[part], out.angle[part], out.phi[part]
        if any_elliptic:
            sel = ~elliptic[idx]
            k = idx[sel]
            nu[sel], theta[sel] = liouville_nu_theta(nu0[k], alpha[k], c0[k], tau[sel])
            for j in np.unique(idx[~sel]).tolist():
                at = idx == j
                nu[at], theta[at] = laws[j].nu_theta(tau[at])
        else:
            liouville_nu_theta_into(nu0[idx], alpha[idx], c0[idx], tau, nu, theta)
        half = np.multiply(theta, 0.5, out=tau)
        ch = np.cos(half)
        sh = np.sin(half, out=half)
        np.take(q_start[:, 1:], idx, axis=0, out=phi)
        phi *= ch[:, None]
        tmp = np.take(p_start[:, 1:], idx, axis=0)
        tmp *= sh[:, None]
        phi += tmp
        w = q_start[idx, 0] * ch
        w += p_start[idx, 0] * sh
        quat_rotvec_in_place(w, phi)
        omega_p, omega_i = out.omega_p[part], out.omega_i[part]
        np.take(axes, idx, axis=0, out=omega_p)
        omega_p *= nu[:, None]  # (the gathered rows are in place already)
        np.take(direction, idx, axis=0, out=omega_i)
        omega_i *= nu[:, None]
        theta += angle_start[idx]
