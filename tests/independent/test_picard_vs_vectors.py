"""The independent Picard solver against the shared reference vectors and exact cases.

The vectors (MODEL.md section 5 scenario, 1e3 s and 1e4 s) come from a DOP853 integration
of the drift quaternion; the solver here is written from MODEL.md alone (no ``core``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from .picard import EARTH_RATE_RAD_S, normal_gravity, solve_picard, ypr_dcm

VECTORS = Path(__file__).resolve().parents[3] / "shared" / "vectors" / "seed_scenario.json"
HORIZONS = ("horizon_1000s", "horizon_10000s")
G0 = 9.80665  # the "g" of per-g units (not the local gravity)

_RATE_UNITS = {
    "rad/s": 1.0,
    "deg/s": math.pi / 180.0,
    "deg/h": math.pi / 180.0 / 3600.0,
}
_ACC_UNITS = {"m/s^2": 1.0, "m/s2": 1.0, "g": G0}


@pytest.fixture(scope="module")
def vectors() -> dict[str, Any]:
    if not VECTORS.is_file():
        pytest.fail(
            f"reference vectors not found at {VECTORS} (the shared/ folder next to the repo)"
        )
    with VECTORS.open() as fh:
        data: dict[str, Any] = json.load(fh)
    return data


def request_inputs(req: dict[str, Any]) -> dict[str, Any]:
    """Solver inputs from a v1-contract request (site, attitude, drift.terms, output)."""
    site = req["site"]
    lat = math.radians(site["latitude_deg"])
    att = req["attitude"]
    c_np0 = ypr_dcm(*(math.radians(att[k]) for k in ("yaw_deg", "pitch_deg", "roll_deg")))
    drift = req["drift"]
    rate = _RATE_UNITS[drift.get("rate_unit", "rad/s")]
    acc = _ACC_UNITS[drift.get("acceleration_unit", "m/s^2")]
    powers = np.array([t["powers"] for t in drift["terms"]], dtype=np.int64).reshape(-1, 3)
    coefs = np.array([t["coefficients"] for t in drift["terms"]], dtype=float).reshape(-1, 3)
    order = powers.sum(axis=1)
    coefs = coefs * rate / acc ** order[:, None]
    out = req["output"]
    n = int(round(out["t_end_s"] / out["step_s"])) + 1
    t = np.linspace(0.0, out["t_end_s"], n)
    g = normal_gravity(lat, site.get("height_m", 0.0))
    return {"lat": lat, "C_np0": c_np0, "powers": powers, "coefs": coefs, "t": t, "g": g}


def _xyz(d: dict[str, list[float]]) -> np.ndarray:
    return np.stack([np.asarray(d[c], dtype=float) for c in "xyz"], axis=1)


# ------------------------------------------------------------------------------------------
# Helpers
# ------------------------------------------------------------------------------------------


def test_normal_gravity_wgs84() -> None:
    assert normal_gravity(0.0) == pytest.approx(9.7803253359, rel=1e-15)
    assert normal_gravity(math.pi / 2) == pytest.approx(9.8321849378, rel=1e-15)
    assert normal_gravity(math.radians(47.23), 0.0) == pytest.approx(9.80821448581026, rel=2e-16)
    # free-air gradient near -3.086e-6 s^-2 at mid latitudes
    lat = math.radians(45.0)
    grad = (normal_gravity(lat, 100.0) - normal_gravity(lat, 0.0)) / 100.0
    assert grad == pytest.approx(-3.086e-6, rel=2e-3)


def test_ypr_dcm() -> None:
    c = ypr_dcm(0.3, -0.2, 1.1)
    assert np.allclose(c @ c.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(c) == pytest.approx(1.0, abs=1e-15)
    # platform to NED: yaw 90 puts X East, pitch 90 puts X Up (-Down), roll 90 puts Y Down
    assert np.allclose(ypr_dcm(math.pi / 2, 0, 0) @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    assert np.allclose(ypr_dcm(0, math.pi / 2, 0) @ [1, 0, 0], [0, 0, -1], atol=1e-15)
    assert np.allclose(ypr_dcm(0, 0, math.pi / 2) @ [0, 1, 0], [0, 0, 1], atol=1e-15)
    # intrinsic z-y'-x'': the roll acts first on platform vectors
    y, p, r = 0.4, 0.25, -0.6
    expect = ypr_dcm(y, 0, 0) @ ypr_dcm(0, p, 0) @ ypr_dcm(0, 0, r)
    assert np.allclose(ypr_dcm(y, p, r), expect, atol=1e-15)


# ------------------------------------------------------------------------------------------
# Reference vectors
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("horizon", HORIZONS)
def test_vectors(vectors: dict[str, Any], horizon: str) -> None:
    case = vectors[horizon]
    inp = request_inputs(case["request"])
    assert inp["g"] == pytest.approx(case["gravity_m_s2_used"], rel=1e-14)
    t_ref = np.asarray(case["t_s"], dtype=float)
    assert np.allclose(inp["t"], t_ref, rtol=0, atol=1e-9)

    sol = solve_picard(
        inp["lat"], inp["C_np0"], inp["powers"], inp["coefs"], t_ref, inp["g"], EARTH_RATE_RAD_S
    )
    nu_ref = np.asarray(case["nu_rad_s"], dtype=float)
    om_ref = _xyz(case["omega_platform_rad_s"])
    phi_ref = _xyz(case["drift_angle_rad"])
    scale_nu = nu_ref.max()
    scale_phi = np.abs(phi_ref).max()

    dev_nu = np.abs(sol["nu_rad_s"] - nu_ref).max() / scale_nu
    dev_om = np.abs(sol["omega_platform_rad_s"] - om_ref).max() / scale_nu
    dev_phi = np.abs(sol["drift_angle_rad"] - phi_ref).max() / scale_phi
    assert dev_nu < 1e-9, dev_nu
    assert dev_om < 1e-9, dev_om
    assert dev_phi < 1e-9, dev_phi

    # internal consistency of the other outputs
    assert np.allclose(
        np.linalg.norm(sol["omega_inertial_rad_s"], axis=1), sol["nu_rad_s"], rtol=1e-14, atol=0
    )
    assert np.allclose(
        np.linalg.norm(sol["omega_platform_rad_s"], axis=1), sol["nu_rad_s"], rtol=1e-14, atol=0
    )
    assert sol["rotation_angle_rad"][0] == 0.0
    assert np.all(np.diff(sol["rotation_angle_rad"]) > 0)
    # the drift angle is a rotation about a slowly turning axis: its norm cannot exceed the
    # rotation angle, and it is close to it
    pn = np.linalg.norm(sol["drift_angle_rad"], axis=1)
    assert np.all(pn <= sol["rotation_angle_rad"] * (1 + 1e-14))
    assert pn[-1] > 0.95 * sol["rotation_angle_rad"][-1]


@pytest.mark.parametrize("horizon", HORIZONS)
def test_output_grid_and_refinement_do_not_matter(vectors: dict[str, Any], horizon: str) -> None:
    inp = request_inputs(vectors[horizon]["request"])
    t = inp["t"]
    fine_t = np.linspace(0.0, t[-1], 10 * (t.size - 1) + 1)
    a = solve_picard(inp["lat"], inp["C_np0"], inp["powers"], inp["coefs"], t, inp["g"])
    b = solve_picard(inp["lat"], inp["C_np0"], inp["powers"], inp["coefs"], fine_t, inp["g"])
    c = solve_picard(
        inp["lat"], inp["C_np0"], inp["powers"], inp["coefs"], t, inp["g"], refine=3, nodes=11
    )
    scale = a["nu_rad_s"].max()
    for other, sl in ((b, slice(None, None, 10)), (c, slice(None))):
        assert (
            np.abs(other["omega_platform_rad_s"][sl] - a["omega_platform_rad_s"]).max()
            < 1e-13 * scale
        )
        assert (
            np.abs(other["drift_angle_rad"][sl] - a["drift_angle_rad"]).max()
            < 1e-13 * np.abs(a["drift_angle_rad"]).max()
        )
        assert (
            np.abs(other["rotation_angle_rad"][sl] - a["rotation_angle_rad"]).max()
            < 1e-13 * a["rotation_angle_rad"][-1]
        )


# ------------------------------------------------------------------------------------------
# Exact cases
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("bias", [(1.0e-6, -0.8e-6, 0.5e-6), (1.2e-4, 0.9e-4, -1.5e-4)])
def test_bias_only_is_exact(bias: tuple[float, float, float]) -> None:
    """Constant drift: phi = b t, nu = |b|, omega^i = C_np0 b, angle = |b| t (the second bias
    turns the platform by 2.1 rad, beyond one Picard window)."""
    b = np.array(bias)
    c = ypr_dcm(*np.radians([30.0, 10.0, -5.0]))
    t = np.linspace(0.0, 1.0e4, 201)
    sol = solve_picard(math.radians(47.23), c, [[0, 0, 0]], [b], t, 9.80821448581026)
    nb = np.linalg.norm(b)
    assert np.allclose(sol["omega_platform_rad_s"], b, rtol=1e-15, atol=0)
    assert np.allclose(sol["nu_rad_s"], nb, rtol=1e-15, atol=0)
    assert np.abs(sol["drift_angle_rad"] - np.outer(t, b)).max() <= 1e-14 * nb * t[-1]
    assert np.abs(sol["omega_inertial_rad_s"] - c @ b).max() <= 1e-14 * nb
    assert np.abs(sol["rotation_angle_rad"] - nb * t).max() <= 1e-14 * nb * t[-1]


@pytest.mark.parametrize("attitude_deg", [(37.0, 0.0, 0.0), (-120.0, 0.0, 180.0)])
def test_north_pole_z_on_earth_axis_fz_terms_is_constant(attitude_deg: tuple[float, ...]) -> None:
    """At the pole with platform Z on the Earth axis, gravity stays on Z; drift about Z only
    keeps it there, so omega = (0, 0, w(fZ)) is constant (terms in fX are multiplied by 0)."""
    c = ypr_dcm(*np.radians(attitude_deg))
    g = normal_gravity(math.pi / 2)
    fz = (c.T @ [0.0, 0.0, -g])[2]
    assert abs(abs(fz) - g) < 1e-14 * g
    powers = [[0, 0, 0], [0, 0, 1], [0, 0, 2], [0, 0, 3], [1, 0, 1], [2, 0, 0], [0, 1, 0]]
    coefs = [
        [0.0, 0.0, 2.0e-6],
        [0.0, 0.0, 1.0e-7],
        [0.0, 0.0, -3.0e-9],
        [0.0, 0.0, 4.0e-11],
        [5.0e-9, -2.0e-9, 1.0e-9],
        [3.0e-9, 1.0e-9, 0.0],
        [1.0e-7, -2.0e-7, 3.0e-7],
    ]
    w = 2.0e-6 + 1.0e-7 * fz - 3.0e-9 * fz**2 + 4.0e-11 * fz**3
    t = np.linspace(0.0, 2.0e4, 101)
    sol = solve_picard(math.pi / 2, c, powers, coefs, t, g)
    tol = 1e-13 * abs(w)
    assert np.abs(sol["omega_platform_rad_s"] - [0.0, 0.0, w]).max() < tol
    assert np.abs(sol["nu_rad_s"] - abs(w)).max() < tol
    assert np.abs(sol["omega_inertial_rad_s"] - c @ [0.0, 0.0, w]).max() < tol
    assert np.abs(sol["drift_angle_rad"] - np.outer(t, [0.0, 0.0, w])).max() < tol * t[-1]
    assert np.abs(sol["rotation_angle_rad"] - abs(w) * t).max() < tol * t[-1]


# ------------------------------------------------------------------------------------------
# Acceleration histories: against a plain DOP853 integration of the DCM deviation E - I
# ------------------------------------------------------------------------------------------


def _dop853_reference(lat, c0, powers, coefs, t_out, hist):  # type: ignore[no-untyped-def]
    """Integrate D = E - I (dE/dt = E [omega x]) and the rotation angle with DOP853, restarting
    at every history knot. A different formulation from the Picard solver (no Bortz
    equation, no rotation vector until the output)."""
    powers = np.asarray(powers)
    coefs = np.asarray(coefs, dtype=float)
    w_n = EARTH_RATE_RAD_S * np.array([math.cos(lat), 0.0, -math.sin(lat)])
    k_w = np.array([[0.0, -w_n[2], w_n[1]], [w_n[2], 0.0, -w_n[0]], [-w_n[1], w_n[0], 0.0]])
    t_h, a_h, kind = hist
    t_h = np.asarray(t_h, dtype=float)
    a_h = np.asarray(a_h, dtype=float)

    def c_in(t: float) -> np.ndarray:
        from scipy.linalg import expm

        return expm(t * k_w)

    def accel(t: float, seg: int) -> np.ndarray:
        if kind == "previous":
            return a_h[seg]
        s = min(max(seg, 0), t_h.size - 2)
        u = (t - t_h[s]) / (t_h[s + 1] - t_h[s])
        return a_h[s] + u * (a_h[s + 1] - a_h[s])

    def omega_of(d: np.ndarray, t: float, a: np.ndarray) -> np.ndarray:
        e = np.eye(3) + d
        fp = e.T @ (c0.T @ (c_in(t) @ a))
        mono = np.array([fp[0] ** p[0] * fp[1] ** p[1] * fp[2] ** p[2] for p in powers])
        return mono @ coefs

    def rhs(t: float, y: np.ndarray, seg: int) -> np.ndarray:
        d = y[:9].reshape(3, 3)
        om = omega_of(d, t, accel(t, seg))
        sk = np.array([[0.0, -om[2], om[1]], [om[2], 0.0, -om[0]], [-om[1], om[0], 0.0]])
        return np.concatenate([((np.eye(3) + d) @ sk).ravel(), [np.linalg.norm(om)]])

    cuts = np.unique(np.concatenate([[0.0], t_h[(t_h > 0) & (t_h < t_out[-1])], [t_out[-1]]]))
    y = np.zeros(10)
    states = np.zeros((t_out.size, 10))
    for a, b in zip(cuts[:-1], cuts[1:], strict=True):
        seg = int(np.searchsorted(t_h, 0.5 * (a + b), side="right") - 1)
        sel = (t_out >= a) & (t_out <= b)
        t_eval = np.unique(np.concatenate([t_out[sel], [b]]))
        r = solve_ivp(
            rhs, (a, b), y, method="DOP853", rtol=1e-13, atol=1e-18, args=(seg,), t_eval=t_eval
        )
        assert r.success
        states[sel] = r.y.T[np.searchsorted(t_eval, t_out[sel])]
        y = r.y[:, -1]

    out_om, out_phi = [], []
    for t, st in zip(t_out, states, strict=True):
        d = st[:9].reshape(3, 3)
        seg = int(np.clip(np.searchsorted(t_h, t, side="right") - 1, 0, t_h.size - 1))
        a = (
            a_h[seg]
            if kind == "previous"
            else np.array([np.interp(t, t_h, a_h[:, j]) for j in range(3)])
        )
        out_om.append(omega_of(d, t, a))
        v = 0.5 * np.array([d[2, 1] - d[1, 2], d[0, 2] - d[2, 0], d[1, 0] - d[0, 1]])
        s = np.linalg.norm(v)
        th = math.atan2(s, 1.0 + 0.5 * np.trace(d))
        out_phi.append(v * (th / s if s > 0 else 1.0))
    return np.array(out_om), np.array(out_phi), states[:, 9]


@pytest.mark.parametrize("kind", ["linear", "previous"])
def test_history_against_dop853(kind: str) -> None:
    g = normal_gravity(math.radians(47.23))
    if kind == "linear":
        t_h = [0.0, 2000.0, 2500.0, 4000.0, 4500.0, 10000.0]
        a_h = [[0, 0, -g], [0, 0, -g], [0.5 * g, 0, -g], [0.5 * g, 0, -g], [0, 0, -g], [0, 0, -g]]
    else:
        t_h = [0.0, 3000.0, 4321.5, 7000.0]
        a_h = [[0, 0, -g], [0.3 * g, -0.2 * g, -1.1 * g], [-0.1 * g, 0.4 * g, -0.9 * g], [0, 0, -g]]
    c = ypr_dcm(*np.radians([30.0, 10.0, -5.0]))
    powers = [[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0], [0, 0, 2]]
    coefs = [
        [1.0e-6, -0.8e-6, 0.5e-6],
        [0.9e-7, -0.2e-7, 0.35e-7],
        [0.3e-7, 1.1e-7, -0.6e-7],
        [-0.4e-7, 0.5e-7, 0.8e-7],
        [2.0e-9, -1.5e-9, 1.0e-9],
        [0.5e-9, -0.75e-9, 1.0e-9],
    ]
    t = np.linspace(0.0, 1.0e4, 101)
    hist = (np.array(t_h), np.array(a_h, dtype=float), kind)
    sol = solve_picard(math.radians(47.23), c, powers, coefs, t, g, history=hist)
    om_ref, phi_ref, ang_ref = _dop853_reference(math.radians(47.23), c, powers, coefs, t, hist)
    scale = np.linalg.norm(om_ref, axis=1).max()
    assert np.abs(sol["omega_platform_rad_s"] - om_ref).max() < 1e-10 * scale
    assert np.abs(sol["drift_angle_rad"] - phi_ref).max() < 1e-10 * np.abs(phi_ref).max()
    assert np.abs(sol["rotation_angle_rad"] - ang_ref).max() < 1e-10 * ang_ref[-1]
    if kind == "previous":  # the steps really change the drift rate
        i = int(np.searchsorted(t, 3000.0))
        assert abs(sol["nu_rad_s"][i] - sol["nu_rad_s"][i - 1]) > 1e-2 * scale
