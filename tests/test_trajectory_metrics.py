"""Trajectory metrics against analytic cases: alignment, ATE, drift, along-track, corners, roll."""

import numpy as np
import pytest
from _lines import loop_run, point_at

from pipeline.core.geometry import RoundedRectangle
from pipeline.core.trajectory_metrics import (
    align_se2,
    ate,
    drift_percent,
    heading_from_path,
    interpolate_reference,
    roll_rms_error,
)

SV = RoundedRectangle(167.0, 124.0, 7.3)


def rot(deg):
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


# ------------------------------------------------------------------------------ alignment / ATE


def test_se2_recovers_rotation_and_shift_exactly():
    t_ns, s = loop_run(SV.centreline("cw"), laps=1.0)
    ref = point_at(SV.centreline("cw"), s)
    est = ref @ rot(3.0).T + np.array([2.0, -1.0])
    rmat, t, yaw = align_se2(est, ref)
    np.testing.assert_allclose(est @ rmat.T + t, ref, atol=1e-10)
    assert yaw == pytest.approx(np.radians(-3.0), abs=1e-13)
    assert np.linalg.det(rmat) == pytest.approx(1.0)

    res = ate(t_ns, est, t_ns, ref, alignment="se2")
    assert res["rmse_m"] < 1e-10 and res["max_m"] < 1e-10
    assert res["align_n_poses"] == t_ns.size and res["n_poses"] == t_ns.size
    assert res["align_yaw_rad"] == pytest.approx(np.radians(-3.0), abs=1e-13)
    for alignment in ("none", "origin"):
        other = ate(t_ns, est, t_ns, ref, alignment=alignment)
        assert other["rmse_m"] > 1.0, alignment
    assert ate(t_ns, est, t_ns, ref, alignment="origin")["align_n_poses"] == 1
    assert ate(t_ns, est, t_ns, ref)["align_n_poses"] == 0


def test_se2_matches_closed_form_and_guards_reflection():
    rng = np.random.default_rng(1)
    ref = rng.normal(size=(200, 2)) * 50
    est = ref @ rot(-40).T + rng.normal(size=(200, 2)) + [10, 3]
    _, _, yaw = align_se2(est, ref)
    ec, rc = est - est.mean(0), ref - ref.mean(0)
    # 2-D closed form: θ = atan2(Σ e×r, Σ e·r) maximises Σ rᵀR(θ)e.
    theta = np.arctan2(
        np.sum(ec[:, 0] * rc[:, 1] - ec[:, 1] * rc[:, 0]), np.sum(np.sum(ec * rc, axis=1))
    )
    assert yaw == pytest.approx(theta, abs=1e-12)
    # A mirrored estimate still gets a proper rotation (reflection guard).
    rmat, _, _ = align_se2(est * [1, -1], ref)
    assert np.linalg.det(rmat) == pytest.approx(1.0)


def test_collinear_points_fix_rotation_but_one_point_is_degenerate():
    ref = np.column_stack([np.linspace(0, 50, 11), np.zeros(11)])  # due north
    est = ref @ rot(25).T + [5, 5]
    _, _, yaw = align_se2(est, ref)
    assert yaw == pytest.approx(np.radians(-25), abs=1e-12)
    with pytest.raises(ValueError, match="degenerate"):
        align_se2(np.ones((5, 2)), ref[:5])
    with pytest.raises(ValueError, match="at least 2"):
        align_se2(est, ref, mask=np.arange(11) == 3)
    with pytest.raises(ValueError, match="mask"):
        align_se2(est, ref, mask=np.ones(3, bool))


def test_align_seconds_uses_only_the_first_poses():
    t_ns, s = loop_run(SV.centreline("cw"), laps=1.0, rate_hz=20.0)
    ref = point_at(SV.centreline("cw"), s)
    est = ref @ rot(3.0).T + np.array([2.0, -1.0])
    t_s = t_ns * 1e-9
    est[t_s > 10.0] += np.column_stack([0.1 * (t_s[t_s > 10.0] - 10.0), np.zeros((t_s > 10).sum())])
    res = ate(t_ns, est, t_ns, ref, alignment="se2", align_seconds=10.0)
    assert res["align_n_poses"] == 201  # 0 … 10 s at 20 Hz inclusive
    assert res["align_yaw_rad"] == pytest.approx(np.radians(-3.0), abs=1e-12)
    full = ate(t_ns, est, t_ns, ref, alignment="se2")
    assert abs(full["align_yaw_rad"] - np.radians(-3.0)) > 1e-4


def test_ate_of_constant_lateral_offset():
    # Straight run north with the estimate 1.5 m to the east (right of travel).
    t_ns = np.arange(500, dtype=np.int64) * 20_000_000
    ref = np.column_stack([10.0 * t_ns * 1e-9, np.zeros(500)])
    res = ate(t_ns, ref + np.array([0.0, 1.5]), t_ns, ref)
    assert res["rmse_m"] == pytest.approx(1.5) and res["max_m"] == pytest.approx(1.5)
    assert res["median_m"] == pytest.approx(1.5) and res["std_m"] == pytest.approx(0, abs=1e-12)
    # A circle of radius 80 m with the estimate on the concentric 81.5 m circle.
    ang = np.linspace(0, 2 * np.pi, 720)
    unit = np.column_stack([np.cos(ang), np.sin(ang)])
    t2 = np.arange(720, dtype=np.int64) * 10**8
    assert ate(t2, 81.5 * unit, t2, 80 * unit)["rmse_m"] == pytest.approx(1.5)


def test_reference_is_interpolated_to_the_estimate_stamps():
    # Reference at 100 Hz, estimate at 37 Hz with an offset; straight constant-speed motion.
    ref_t = np.arange(1000, dtype=np.int64) * 10_000_000
    ref = np.column_stack([7.0 * ref_t * 1e-9, -2.0 * ref_t * 1e-9])
    t = 3_000_000 + np.arange(400, dtype=np.int64) * 27_027_027
    est = np.column_stack([7.0 * t * 1e-9, -2.0 * t * 1e-9 + 1.5])
    res = ate(t, est, ref_t, ref)
    assert res["rmse_m"] == pytest.approx(1.5, abs=1e-9)
    assert res["n_poses"] == int((t <= ref_t[-1]).sum()) < 400  # no extrapolation
    vals, inside = interpolate_reference(t, ref_t, ref)
    assert np.isnan(vals[~inside]).all()


def test_ate_rejects_bad_options():
    t = np.arange(3, dtype=np.int64)
    xy = np.zeros((3, 2))
    with pytest.raises(ValueError, match="alignment"):
        ate(t, xy, t, xy, alignment="sim3")
    with pytest.raises(ValueError, match="strictly increasing"):
        ate(t, xy, t[::-1], xy)


# ------------------------------------------------------------------------------------ drift


def test_drift_of_a_scaled_straight_path_is_the_scale_error():
    s = np.arange(0.0, 1000.0, 0.5)
    ref = np.column_stack([s, 0.3 * s]) / np.hypot(1, 0.3) + [100.0, -50.0]
    est = ref[0] + 1.02 * (ref - ref[0])
    out = drift_percent(est, ref, s, (100, 200, 400), step=10)
    for length in (100.0, 200.0, 400.0):
        assert out[length]["translation_pct"] == pytest.approx(2.0, rel=1e-9)
        assert out[length]["rotation_deg_per_100m"] == pytest.approx(0.0, abs=1e-9)
    assert out[400.0]["n_segments"] == len(range(0, 1200, 10))  # starts with s ≤ 599.5


def test_drift_of_a_scaled_circle_follows_the_chord():
    radius = 150.0
    s = np.arange(0.0, 2 * np.pi * radius * 1.5, 0.25)
    ref = radius * np.column_stack([np.sin(s / radius), 1 - np.cos(s / radius)])  # clockwise
    est = 1.02 * ref
    out = drift_percent(est, ref, s, (100, 400))
    for length in (100.0, 400.0):
        expect = 2.0 * 2 * radius * np.sin(length / (2 * radius)) / length
        assert out[length]["translation_pct"] == pytest.approx(expect, rel=2e-3)
    # Heading drift: estimate on the circle, reference a straight line, same speed.
    line = np.column_stack([s, np.zeros_like(s)])
    rot_err = drift_percent(ref, line, s, (100,))[100.0]["rotation_deg_per_100m"]
    assert rot_err == pytest.approx(np.degrees(100.0 / radius), rel=2e-3)
    assert drift_percent(ref, line, s, (5000,))[5000.0]["n_segments"] == 0


def test_heading_from_path_is_ned_and_skips_stops():
    xy = np.array([[0, 0], [0, 1], [0, 1], [0, 2], [1, 2]], float)  # east, pause, east, north
    psi = heading_from_path(xy)
    assert psi[0] == pytest.approx(np.pi / 2)  # moving east: ψ = +90°
    assert np.isfinite(psi).all()


# -------------------------------------------------------------------------------------- roll


def test_roll_rms_of_a_known_offset_and_wrap():
    ref_t = np.arange(2000, dtype=np.int64) * 5_000_000
    phi_ref = 0.4 * np.sin(ref_t * 1e-9)
    t = np.arange(700, dtype=np.int64) * 13_000_000
    phi_est = 0.4 * np.sin(t * 1e-9) + 0.02
    assert roll_rms_error(t, phi_est, ref_t, phi_ref) == pytest.approx(0.02, rel=1e-3)
    # A sinusoidal error of amplitude a has RMS a/√2 (whole periods, same stamps).
    tt = np.arange(1000, dtype=np.int64) * 10**7
    e = 0.05 * np.sin(2 * np.pi * tt * 1e-9)
    assert roll_rms_error(tt, e, tt, np.zeros(1000)) == pytest.approx(0.05 / np.sqrt(2))
    # Differences are wrapped: π − 0.01 against −π + 0.01 is 0.02 apart.
    z = np.array([0, 1], dtype=np.int64)
    assert roll_rms_error(z, [np.pi - 0.01] * 2, z, [-np.pi + 0.01] * 2) == pytest.approx(0.02)
