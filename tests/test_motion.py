"""The real-log numerics of pipeline.core.motion against analytic cases with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.core.motion import (
    clock_offset_xcorr,
    gyro_bias_from_course,
    mounting_from_specific_force,
    quiet_gyro_threshold,
    reference_velocity,
    steady_motion_start,
)
from pipeline.frames import G


def _rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_reference_velocity_on_a_circle_is_speed_and_tangent():
    """A point on a circle of radius R at angular rate Ω: speed RΩ (the central difference
    of a chord: 2R sin(Ωh)/(2h)), course along the tangent, clockwise in NED."""
    r, om = 20.0, 0.25
    t = np.arange(0, 60, 0.1)
    t_ns = (t * 1e9).astype(np.int64)
    x, y = r * np.cos(om * t), r * np.sin(om * t)  # NED: north, east; ψ̇ > 0 = clockwise
    tq = t_ns[20:-20]
    speed, course, ok = reference_velocity(t_ns, x, y, tq, 1.0)
    assert ok.all()
    np.testing.assert_allclose(speed, 2 * r * np.sin(om * 0.5) / 1.0, rtol=1e-3)
    expected = np.arctan2(np.cos(om * tq * 1e-9), -np.sin(om * tq * 1e-9))
    np.testing.assert_allclose(np.angle(np.exp(1j * (course - expected))), 0, atol=2e-3)


def test_reference_velocity_has_no_speed_across_a_long_hole():
    t = np.concatenate([np.arange(0, 10, 0.1), np.arange(15, 25, 0.1)])
    t_ns = (t * 1e9).astype(np.int64)
    x = 3.0 * t
    q = (np.array([5.0, 12.0, 20.0]) * 1e9).astype(np.int64)
    _, _, ok = reference_velocity(t_ns, x, np.zeros_like(x), q, 1.0, max_gap_s=3.0)
    assert ok.tolist() == [True, False, True]


def test_steady_motion_start_skips_a_short_push():
    t = np.arange(0, 30, 0.01)
    speed = np.where((t > 5) & (t < 6.5), 2.0, 0.0) + np.where(t > 12, 3.0, 0.0)
    i = steady_motion_start((t * 1e9).astype(np.int64), speed, np.ones(t.size, bool), 1.5, 3.0)
    assert t[i] == pytest.approx(12.0, abs=0.02)
    assert (
        steady_motion_start((t * 1e9).astype(np.int64), speed * 0.1, np.ones(t.size, bool)) is None
    )


def test_gyro_bias_from_course_recovers_an_injected_bias():
    """ω₃ = ψ̇ cos φ + b (eq. 1 with a bias): the median residual is b, despite outliers."""
    rng = np.random.default_rng(3)
    n = 6000
    psi_dot = 0.3 * np.sin(np.linspace(0, 12, n))
    roll = 0.2 * np.sin(np.linspace(0, 12, n))
    b = 0.021
    omega = psi_dot * np.cos(roll) + b + rng.normal(0, 0.01, n)
    course_rate = psi_dot.copy()
    course_rate[::50] += 5.0  # GNSS course jumps
    est = gyro_bias_from_course(omega, course_rate, roll, np.ones(n, bool))
    assert est is not None
    assert est.bias_rad_s == pytest.approx(b, abs=1e-3)
    assert 0 < est.sigma_rad_s < 5e-3


@pytest.mark.parametrize("offset_s", [0.05, 0.3, 1.0, -2.0])
def test_clock_offset_xcorr_recovers_injected_offsets(offset_s):
    """Stream b is stream a stamped ``offset_s`` late: the offset that puts it back is −offset_s."""
    rng = np.random.default_rng(7)
    t = np.arange(0, 120, 0.01)
    # A turning signal with a broad spectrum (sum of random sines), like a yaw rate.
    sig = sum(
        np.sin(2 * np.pi * f * t + p)
        for f, p in zip(rng.uniform(0.05, 1.0, 8), rng.uniform(0, 6, 8), strict=True)
    )
    t_a = (t * 1e9).astype(np.int64)
    t_b = t_a[::5] + int(offset_s * 1e9)  # a 20 Hz stream on a clock running late
    b = sig[::5] + rng.normal(0, 0.05, t_b.size)
    est = clock_offset_xcorr(t_a, sig, t_b, b, max_lag_s=3.0)
    assert est is not None
    assert est.offset_ns * 1e-9 == pytest.approx(-offset_s, abs=0.01)
    assert est.quality > 0.9


def test_clock_offset_xcorr_quality_is_low_for_unrelated_signals():
    rng = np.random.default_rng(1)
    t = (np.arange(0, 60, 0.01) * 1e9).astype(np.int64)
    est = clock_offset_xcorr(t, rng.normal(size=t.size), t, rng.normal(size=t.size), max_lag_s=2.0)
    assert est is not None and est.quality < 0.2


def test_mounting_of_a_phone_tilted_20_degrees():
    """The sensor reads R·f for a frame tilted 20° about x and turned 30° about z; the estimate
    must map the mean specific force to +z (FLU up) and forward acceleration to +x."""
    rng = np.random.default_rng(5)
    n = 20000
    t = np.arange(n) * 0.01
    dv = 0.8 * np.sin(0.3 * t)  # forward acceleration, FLU x
    lat = 1.5 * np.sin(0.11 * t + 1)  # lateral, FLU y, uncorrelated with dv
    f_flu = np.column_stack([dv, lat, np.full(n, G)]) + rng.normal(0, 0.05, (n, 3))
    r_sensor_from_flu = _rot_z(np.deg2rad(30)) @ _rot_x(np.deg2rad(20))
    f_sensor = f_flu @ r_sensor_from_flu.T
    five = [(k * n // 5, (k + 1) * n // 5) for k in range(5)]
    m = mounting_from_specific_force(f_sensor, five, dv, np.ones(n, bool))
    assert m is not None and m.yaw_sigma_deg is not None
    np.testing.assert_allclose(m.rotation @ r_sensor_from_flu, np.eye(3), atol=0.02)


def test_mounting_yaw_not_observable_without_forward_acceleration():
    n = 5000
    f = np.tile([0.0, 0.0, G], (n, 1)) + np.random.default_rng(2).normal(0, 0.05, (n, 3))
    dv = np.random.default_rng(9).normal(0, 0.5, n)  # speed changes the accelerometer never saw
    five = [(k * n // 5, (k + 1) * n // 5) for k in range(5)]
    m = mounting_from_specific_force(f, five, dv, np.ones(n, bool))
    assert m is not None
    assert m.yaw_sigma_deg is None and m.yaw_deg == 0.0
    assert abs(m.roll_deg) < 0.5 and abs(m.pitch_deg) < 0.5


def test_quiet_threshold_follows_an_idle_floor():
    rng = np.random.default_rng(0)
    # Activity is the norm of the 3-axis rate: vibration of σ per axis gives a Maxwell spread.
    quiet = np.linalg.norm(rng.normal(0, 0.002, (1000, 3)), axis=1)
    idle = np.linalg.norm(rng.normal(0, 0.03, (1000, 3)), axis=1)  # an engine idling
    assert quiet_gyro_threshold(quiet, 0.05) == 0.05  # the configured floor holds
    thr = quiet_gyro_threshold(idle, 0.05)
    assert 0.05 < thr <= 0.2
    assert np.mean(idle <= thr) > 0.9  # the idle stop is found as rest


def test_weighted_standard_error_covers_the_truth_at_its_stated_rate():
    """Eight stretches of random lengths, each a tilt with the same scatter about the truth: the
    weighted mean lies within 2 SE of the truth as often as Student's t with 7 degrees of
    freedom says (91 %), and the SE is not a per-sample figure (it does not shrink with length)."""
    from pipeline.core.motion import weighted_standard_error

    rng = np.random.default_rng(3)
    hits, ses = 0, []
    for _ in range(4000):
        w = rng.uniform(300, 1500, 8)  # samples per stretch
        x = 0.7 + rng.normal(0, 0.2, 8)  # the road differs by stretch, not by sample
        xm = float(w @ x / w.sum())
        se = weighted_standard_error(x, w, xm)
        ses.append(se)
        hits += abs(xm - 0.7) < 2 * se
    assert 0.88 < hits / 4000 < 0.94
    # About 0.2/√8 · (weights' inflation), whatever the sample counts.
    assert 0.06 < np.median(ses) < 0.08
    assert weighted_standard_error(np.array([1.0]), np.array([5.0]), 1.0) is None
