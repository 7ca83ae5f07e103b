"""Issue #27: the GNSS-outage score and the calibration from the reference, against analytic
cases and independent re-computations (not against the code's own earlier output)."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.core.calibration import (
    apply_calibration,
    block_labels,
    fit_lambda,
    fit_speed_scale,
    fit_yaw_gyro,
    in_spans,
    overlaps_spans,
    split_masks,
)
from pipeline.core.navigate import Pose2D, navigate_basic
from pipeline.core.outages import (
    Windows,
    constant_velocity_end,
    dead_reckoned_end,
    end_errors,
    outage_starts,
    outage_windows,
)
from pipeline.frames import G

FS = 100.0


def _t(seconds: float) -> np.ndarray:
    return np.arange(int(seconds * FS), dtype=np.int64) * int(1e9 / FS)


def test_starts_every_10_s_of_motion_not_of_standing():
    t = _t(70.0)
    s = t * 1e-9
    moving = (s < 25.0) | (s >= 45.0)
    starts = (outage_starts(t, moving, 10.0) * 1e-9).round(2)
    # 0, 10, 20 s of motion; then the stop (25-45 s) does not count: 30 s of motion at 50 s.
    assert starts.tolist() == [0.0, 10.0, 20.0, 50.0, 60.0]
    win = outage_windows(outage_starts(t, moving, 10.0), [10.0, 30.0], int(t[-1]))
    # A window must end within the data: 10 s from 0/10/20/50 (not 60), 30 s from 0/10/20.
    assert sorted(
        zip(win.length_s.tolist(), (win.t_start_ns * 1e-9).round(2).tolist(), strict=True)
    ) == [
        (10.0, 0.0),
        (10.0, 10.0),
        (10.0, 20.0),
        (10.0, 50.0),
        (30.0, 0.0),
        (30.0, 10.0),
        (30.0, 20.0),
    ]


def test_a_window_from_the_free_path_equals_navigating_from_the_start_pose():
    """The rigid-motion shortcut against an independent re-navigation from each start."""
    t = _t(80.0)
    s = t * 1e-9
    rng = np.random.default_rng(3)
    u = 6.0 + np.sin(0.2 * s)
    w = 0.25 * np.sin(0.11 * s) + 0.002 * rng.standard_normal(t.size)
    free = navigate_basic(t, u, w, Pose2D(3.0, -2.0, 0.7), lam=1.1)
    win = outage_windows(np.array([t[1000], t[2550]]), [10.0, 30.0], int(t[-1]))
    x0 = np.array([100.0, -40.0, 100.0, -40.0])
    y0 = np.array([5.0, 20.0, 5.0, 20.0])
    c0 = np.array([1.2, -2.5, 1.2, -2.5])
    xe, ye = dead_reckoned_end(t, free.x, free.y, free.psi, win, x0, y0, c0)
    for k in range(win.length_s.size):
        i0 = int(np.searchsorted(t, win.t_start_ns[k]))
        i1 = int(np.searchsorted(t, win.t_end_ns[k]))
        again = navigate_basic(t[i0:], u[i0:], w[i0:], Pose2D(x0[k], y0[k], c0[k]), lam=1.1)
        assert xe[k] == pytest.approx(again.x[i1 - i0], abs=1e-6)
        assert ye[k] == pytest.approx(again.y[i1 - i0], abs=1e-6)


def test_along_and_cross_track_signs_on_a_known_case():
    # Heading east (course π/2): 1 m further east is ahead, 2 m south is to the right.
    err, along, cross = end_errors(
        np.array([-2.0]), np.array([11.0]), np.array([0.0]), np.array([10.0]), np.array([np.pi / 2])
    )
    assert err[0] == pytest.approx(np.sqrt(5.0))
    assert along[0] == pytest.approx(1.0)
    assert cross[0] == pytest.approx(2.0)


def test_constant_velocity_on_a_circle_misses_by_the_chord_geometry():
    """On a circle of radius R at speed v, holding the start velocity for L seconds misses the
    arc's end by |(vL − R sin θ, R(1 − cos θ))|, θ = vL/R."""
    R, v, L = 50.0, 8.0, 10.0
    theta = v * L / R
    win = Windows(np.array([0], np.int64), np.array([int(L * 1e9)], np.int64), np.array([L]))
    # Start at (0, 0) heading north, turning right (clockwise) about (0, R).
    xe, ye = constant_velocity_end(win, np.zeros(1), np.zeros(1), np.array([v]), np.zeros(1))
    x1, y1 = R * np.sin(theta), R * (1 - np.cos(theta))
    err, _, cross = end_errors(xe, ye, np.array([x1]), np.array([y1]), np.array([theta]))
    assert err[0] == pytest.approx(np.hypot(v * L - R * np.sin(theta), R * (1 - np.cos(theta))))
    assert cross[0] < 0  # the straight line ends outside (left of) a right-hand turn


def test_a_speed_scale_error_is_an_along_track_error_of_its_size():
    """Straight at V, speed logged as V·(1 + e): after L seconds the path is e·V·L ahead."""
    e, V, L = 0.03, 7.0, 60.0
    t = _t(100.0)
    free = navigate_basic(t, np.full(t.size, V * (1 + e)), np.zeros(t.size), Pose2D(0, 0, 0))
    win = outage_windows(np.array([t[500]]), [L], int(t[-1]))
    c = np.array([0.4])
    xe, ye = dead_reckoned_end(t, free.x, free.y, free.psi, win, np.zeros(1), np.zeros(1), c)
    x1, y1 = V * L * np.cos(c), V * L * np.sin(c)
    _, along, cross = end_errors(xe, ye, x1, y1, c)
    assert along[0] == pytest.approx(e * V * L, rel=1e-6)
    assert abs(cross[0]) < 1e-6


def test_split_masks_and_spans():
    t = _t(200.0)
    s = t * 1e-9
    moving = s >= 20.0
    cal, scored = split_masks(t, moving, "window", 30.0, 0.0)
    assert not (cal & scored).any() and (cal | scored).all()
    # The first 30 s of motion (20-50 s) calibrate; the rest before motion counts too.
    assert s[cal].max() == pytest.approx(50.0, abs=0.02)
    cal, scored = split_masks(t, moving, "blocks", 0.0, 40.0)
    assert cal[(s >= 20) & (s < 60)].all() and scored[(s >= 60) & (s < 100)].all()
    assert cal[(s >= 100) & (s < 140)].all()
    cal, scored = split_masks(t, moving, "other_runs", 30.0, 40.0)
    assert not cal.any() and scored.all()
    spans = [[int(20e9), int(50e9)]]
    assert in_spans(t, spans).sum() == int(30 * FS) + 1
    assert overlaps_spans(
        np.array([0, int(45e9), int(51e9)]), np.array([int(10e9), int(55e9), int(60e9)]), spans
    ).tolist() == [False, True, False]


def _correlated(rng: np.random.Generator, n: int, tau_s: float, sigma: float) -> np.ndarray:
    """AR(1) noise of correlation time ``tau_s`` at FS: neighbouring samples not independent."""
    a = np.exp(-1.0 / (FS * tau_s))
    z = rng.standard_normal(n) * sigma * np.sqrt(1 - a * a)
    out = np.empty(n)
    out[0] = z[0] / np.sqrt(1 - a * a)
    for i in range(1, n):
        out[i] = a * out[i - 1] + z[i]
    return out


def test_speed_scale_and_its_jackknife_sigma_cover_the_truth():
    """Over 200 synthetic logs with correlated speed noise (1 s correlation time, so a σ that
    counted every sample as independent would be ~10× too small), the truth lies within 2σ in
    85-99 % of them, and the fit is unbiased against its σ."""
    rng = np.random.default_rng(11)
    k_true = 0.97
    t = _t(120.0)
    s = t * 1e-9
    v = 6.0 + 2.0 * np.sin(0.05 * s)
    hits, errs, sigmas = 0, [], []
    for _ in range(200):
        u = v / k_true + _correlated(rng, t.size, 1.0, 0.15)
        fit = fit_speed_scale(v, u, block_labels(t, np.ones(t.size, bool), 5.0))
        assert fit is not None and fit.sigma is not None and fit.blocks == 24
        hits += abs(fit.value - k_true) <= 2 * fit.sigma
        errs.append(fit.value - k_true)
        sigmas.append(fit.sigma)
    assert 0.85 <= hits / 200 <= 0.99
    assert abs(np.mean(errs)) < 0.5 * np.median(sigmas)


def test_yaw_gyro_scale_and_bias_are_recovered():
    t = _t(120.0)
    s = t * 1e-9
    rate = 0.3 * np.sin(0.2 * s) + 0.1 * np.sin(0.05 * s)
    roll = np.zeros(t.size)
    rng = np.random.default_rng(5)
    w = 1.02 * rate + 0.015 + _correlated(rng, t.size, 0.5, 0.01)
    k, b = fit_yaw_gyro(w, rate, roll, block_labels(t, np.ones(t.size, bool), 5.0), True)
    assert k.value == pytest.approx(1.02, abs=3 * k.sigma)
    assert b.value == pytest.approx(0.015, abs=3 * b.sigma)
    assert k.sigma < 0.01 and b.sigma < 0.002


def test_lambda_is_recovered_from_the_course_rate():
    """ψ̇ built from eqs. 2-3 with λ = 1.17 (no noise): the fit lands on it between grid points."""
    t = _t(120.0)
    s = t * 1e-9
    u = 7.0 + np.sin(0.1 * s)
    w = 0.4 * np.sin(0.15 * s)
    phi = np.arcsin(1.17 * u * w / G)
    rate = w / np.cos(phi)
    grid = np.round(np.arange(0.8, 1.6001, 0.02), 10)
    fit = fit_lambda(u, w, rate, block_labels(t, np.ones(t.size, bool), 5.0), grid, np.deg2rad(60))
    assert fit.value == pytest.approx(1.17, abs=0.002)
    assert fit.sigma is not None and fit.sigma < 0.002


def test_a_correction_within_2_sigma_of_none_is_not_applied():
    from pipeline.core.calibration import significant

    u, w = np.array([10.0]), np.array([0.1])
    weak = {"value": 0.001, "sigma": 0.001, "applied": False}
    strong = {"value": 0.97, "sigma": 0.003, "applied": True}
    assert not significant(weak, 0.0) and significant(strong, 1.0)
    assert significant({"value": 0.001, "sigma": None}, 0.0)  # no ± to test against
    u2, w2 = apply_calibration(u, w, {"speed_scale": strong, "gyro_bias_rad_s": weak})
    assert u2[0] == pytest.approx(9.7) and w2[0] == 0.1
    # Without the mark (an older calibration file), a fit is applied as before.
    _, w3 = apply_calibration(u, w, {"gyro_bias_rad_s": {"value": 0.001, "sigma": 0.001}})
    assert w3[0] == pytest.approx(0.099)
