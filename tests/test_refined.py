"""The Refined Algorithm (Flowchart 4): wheel ticks, R = r₁ + r₂ cos φ, ψ̇ = ω₃ sec φ, E.4."""

import numpy as np
import pytest
from _campaigns import CONSISTENT_VEHICLE, consistent_block_truth

from pipeline.core.navigate import Pose2D
from pipeline.core.refined import navigate_refined
from pipeline.core.roll import roll_model, roll_pendulum
from pipeline.frames import G

PHI_INC = 2 * np.pi / 48  # 48 ticks per wheel revolution
R1, R2 = 0.23, 0.09


def _gyro_time(duration_s: float, fs: float = 1000.0):
    return np.round(np.arange(int(duration_s * fs) + 1) * (1e9 / fs)).astype(np.int64)


@pytest.mark.parametrize("psi_dot", [0.35, -0.35])
@pytest.mark.parametrize("formula", ["E.2", "E.3"])
def test_steady_circle_exact(psi_dot, formula):
    v, dur = 9.0, 40.0
    phi = np.arctan(v * psi_dot / G)  # thin-tyre balance, so sin φ = vω₃/g exactly (eq. 2)
    t_ns = _gyro_time(dur)
    omega3 = np.full(t_ns.size, psi_dot * np.cos(phi))
    radius = R1 + R2 * np.cos(phi)  # E.1
    t_tick = 0.05 + np.arange(int((dur - 0.1) * v / (radius * PHI_INC))) * radius * PHI_INC / v
    t_tick_ns = np.round(t_tick * 1e9).astype(np.int64)
    pose0 = Pose2D(10.0, 20.0, np.deg2rad(-45))
    nav = navigate_refined(
        t_ns,
        omega3,
        t_tick_ns,
        PHI_INC,
        R1,
        R2,
        pose0,
        roll="pendulum",
        roll_params={"lam": 1.0},
        formula=formula,
    )
    # Tick times are rounded to 1 ns: Δt relative error ≤ 1.5e-7, hence v to 1e-6, φ to 1e-6 rad.
    np.testing.assert_allclose(nav.phi, phi, atol=1e-6)
    np.testing.assert_allclose(nav.u, v, rtol=1e-6)
    rc = v / psi_dot
    cx, cy = pose0.x - rc * np.sin(pose0.psi), pose0.y + rc * np.cos(pose0.psi)
    psi_true = pose0.psi + psi_dot * (t_tick_ns - t_tick_ns[0]) * 1e-9
    np.testing.assert_allclose(nav.psi, psi_true, atol=1e-7)
    np.testing.assert_allclose(np.hypot(nav.x - cx, nav.y - cy), abs(rc), atol=1e-6)
    np.testing.assert_allclose(nav.x, cx + rc * np.sin(psi_true), atol=1e-5)
    np.testing.assert_allclose(nav.y, cy - rc * np.cos(psi_true), atol=1e-5)
    assert nav.t_ns.size == t_tick_ns.size and nav.info["roll_clipped"] == 0


def test_upright_radius_would_overshoot_the_distance():
    """On a lean the torus radius shrinks: with r₂ the path length is v·t, without it longer."""
    v, psi_dot, dur = 9.0, 0.35, 30.0
    phi = np.arctan(v * psi_dot / G)
    t_ns = _gyro_time(dur)
    omega3 = np.full(t_ns.size, psi_dot * np.cos(phi))
    radius = R1 + R2 * np.cos(phi)
    t_tick = 0.05 + np.arange(int((dur - 0.1) * v / (radius * PHI_INC))) * radius * PHI_INC / v
    t_tick_ns = np.round(t_tick * 1e9).astype(np.int64)
    nav = navigate_refined(t_ns, omega3, t_tick_ns, PHI_INC, R1, R2, Pose2D(0, 0, 0))
    nav_up = navigate_refined(t_ns, omega3, t_tick_ns, PHI_INC, R1 + R2, 0.0, Pose2D(0, 0, 0))
    assert np.mean(nav_up.u) / np.mean(nav.u) == pytest.approx((R1 + R2) / radius, rel=1e-6)


def test_roll_iteration_is_self_consistent():
    """φ at each tick solves the roll model for the reported v, and v uses R(φ) (E.1–E.3)."""
    rng = np.random.default_rng(5)
    dur = 20.0
    t_ns = _gyro_time(dur)
    t = t_ns * 1e-9
    omega3 = 0.3 * np.sin(0.5 * t) + 0.01 * rng.standard_normal(t.size)
    v_true = 6.0 + 2.0 * np.sin(0.2 * t)
    dist = np.concatenate([[0.0], np.cumsum(0.5 * (v_true[1:] + v_true[:-1]) * np.diff(t))])
    d = (R1 + R2 * 0.97) * PHI_INC
    t_tick = np.interp(np.arange(d, dist[-1] - d, d), dist, t)
    t_tick_ns = np.round(t_tick * 1e9).astype(np.int64)
    nav = navigate_refined(
        t_ns,
        omega3,
        t_tick_ns,
        PHI_INC,
        R1,
        R2,
        Pose2D(0, 0, 0),
        roll="pendulum",
        roll_params={"lam": 1.1},
    )
    w_tick = np.interp(t_tick_ns, t_ns, omega3)
    phi_check, _ = roll_model("pendulum", nav.u, w_tick, {"lam": 1.1}, max_roll=None)
    assert np.max(np.abs(phi_check - nav.phi)) < 1e-6


@pytest.fixture(scope="module", params=["cw", "ccw"])
def truth_and_ticks(request):
    veh = CONSISTENT_VEHICLE
    tr = consistent_block_truth(request.param, fs_hz=500.0)
    # Wheel angle ∫ v / R(φ) dt (R = the sim's rolling radius, E.1); a tick every Φ.
    rate = tr.speed / tr.rolling_radius
    t = tr.t_ns * 1e-9
    angle = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t))])
    k = np.arange(1, int(angle[-1] / PHI_INC))
    t_tick = np.interp(k * PHI_INC, angle, t)
    return veh, tr, np.round(t_tick * 1e9).astype(np.int64)


def test_refined_tracks_the_block_route(truth_and_ticks):
    veh, tr, t_tick_ns = truth_and_ticks
    r2 = veh.crown_radius_rear_m
    r1 = veh.wheel_radius_rear_m - r2
    xt = np.interp(t_tick_ns, tr.t_ns, tr.x)
    yt = np.interp(t_tick_ns, tr.t_ns, tr.y)
    pt = np.interp(t_tick_ns[0], tr.t_ns, tr.psi)
    pose0 = Pose2D(float(xt[0]), float(yt[0]), float(pt))
    nav = navigate_refined(
        tr.t_ns,
        tr.gyro[:, 2],
        t_tick_ns,
        PHI_INC,
        r1,
        r2,
        pose0,
        roll="toroidal",
        roll_params={"h": veh.com_height_m, "t": veh.crown_radius_m},
    )
    # Tolerance 0.3 m over the ≈ 560 m lap with the matching roll model (observed ≈ 0.1 m).
    assert np.max(np.hypot(nav.x - xt, nav.y - yt)) < 0.3
    moving = np.interp(t_tick_ns, tr.t_ns, tr.speed) > 2.0
    np.testing.assert_allclose(
        nav.u[moving], np.interp(t_tick_ns, tr.t_ns, tr.speed)[moving], atol=0.05
    )
    phi_true = np.interp(t_tick_ns, tr.t_ns, tr.phi)
    # The sim's roll leads its steady-turn roll by the rider lag 2/ω_n ≈ 33 ms, ≈ 0.9° at the
    # fastest roll rates of corner entry (the same model fed true speed is as far off), so the
    # tick-speed pipeline is checked against the model on true signals, and truth loosely.
    phi_model, _ = roll_model(
        "toroidal",
        np.interp(t_tick_ns, tr.t_ns, tr.speed),
        np.interp(t_tick_ns, tr.t_ns, tr.gyro[:, 2]),
        {"h": veh.com_height_m, "t": veh.crown_radius_m},
        max_roll=None,
    )
    assert np.max(np.abs(nav.phi - phi_model)[moving]) < np.deg2rad(0.1)
    assert np.max(np.abs(nav.phi - phi_true)) < np.deg2rad(1.5)


def test_input_validation():
    t_ns = _gyro_time(2.0)
    w = np.zeros(t_ns.size)
    ticks = np.array([int(0.5e9), int(1.0e9), int(1.5e9)])
    with pytest.raises(ValueError, match="formula"):
        navigate_refined(t_ns, w, ticks, PHI_INC, R1, R2, Pose2D(0, 0, 0), formula="E.9")
    with pytest.raises(ValueError, match="within"):
        navigate_refined(t_ns, w, ticks + int(5e9), PHI_INC, R1, R2, Pose2D(0, 0, 0))
    nav = navigate_refined(t_ns, w, ticks, PHI_INC, R1, R2, Pose2D(0, 0, 0), formula="E.2")
    np.testing.assert_allclose(nav.x, np.arange(3) * (R1 + R2) * PHI_INC)
    assert roll_pendulum(np.array([1.0]), np.array([0.0]))[0][0] == 0
