"""Appendix E error budget: E.17, E.16, E.21/E.22 (re-derived) against hand and Monte Carlo."""

import numpy as np
import pytest

from pipeline.core.error_budget import (
    circle_error_coefficients,
    gyro_error_allowed,
    lateral_error_straight,
    position_error_circle,
    position_error_circle_bound,
)
from pipeline.core.navigate import Pose2D, integrate_position, integrate_yaw, navigate_basic
from pipeline.frames import G


def test_gyro_error_allowed_hand_calculation():
    # e_y = 1 m after D = 1 km at 10 m/s: ∫δω₃ < 2·1/1000 = 2e-3 rad; C < 2·1·10/1000² = 2e-5 rad/s
    a = gyro_error_allowed(1.0, 1000.0, 10.0)
    assert a.integrated_rad == pytest.approx(2e-3)
    assert a.bias_rad_s == pytest.approx(2e-5)
    assert a.duration_s == pytest.approx(100.0)
    assert a.bias_rad_s * a.duration_s == pytest.approx(a.integrated_rad)
    # The allowed bias gives exactly e_y after D (E.16 at t = D/v).
    assert lateral_error_straight(a.duration_s, 10.0, a.bias_rad_s) == pytest.approx(1.0)
    with pytest.raises(ValueError):
        gyro_error_allowed(1.0, 0.0, 10.0)


def test_lateral_error_straight_hand_calculation():
    # ½ · 10 m/s · 1e-3 rad/s · (10 s)² = 0.5 m
    assert lateral_error_straight(10.0, 10.0, 1e-3) == pytest.approx(0.5)
    np.testing.assert_allclose(lateral_error_straight(np.array([0.0, 2.0]), 4.0, 0.01), [0, 0.08])


def test_circle_coefficients_hand_calculation():
    v, w, phi = 10.0, 0.5, 0.3
    # Gyro bias only: K = δω₃ sec φ, A = −vK/ψ̇², B = vK/ψ̇.
    a, b = circle_error_coefficients(v, w, phi=phi, d_omega3=1e-3)
    k = 1e-3 / np.cos(0.3)  # 1.04675e-3
    assert a == pytest.approx(-10 * k / 0.25)  # −0.041870
    assert b == pytest.approx(10 * k / 0.5)  # 0.020935
    # Radius error only: ε = δr₁/(r₁ + r₂ cos φ), A = vε/ψ̇, B = 0.
    a, b = circle_error_coefficients(v, w, phi=phi, r1=0.23, r2=0.09, d_r1=1e-3)
    assert a == pytest.approx(10 * 1e-3 / (0.23 + 0.09 * np.cos(0.3)) / 0.5)
    assert b == 0
    assert position_error_circle_bound(np.array([0.0, 10.0]), v, w, phi=phi, d_omega3=1e-3)[
        1
    ] == pytest.approx(0.041870 + 0.020935 * 10, rel=1e-4)
    with pytest.raises(ValueError):
        circle_error_coefficients(v, 0.0)


def _circle_x(v, w, t):
    """North coordinate of a circle from the origin heading north at speed v, yaw rate w."""
    return v / w * np.sin(w * t)


@pytest.mark.parametrize(
    "errs",
    [
        {"d_omega3": 2e-4},
        {"d_phi": 3e-3},
        {"d_r1": 5e-4, "d_r2": -3e-4},
        {"d_omega3": -1e-4, "d_phi": 2e-3, "d_r1": 3e-4},
    ],
)
def test_circle_formula_matches_exact_perturbed_motion(errs):
    """δx = x − x̂ for actual and predicted steady circles vs the corrected E.21, first order."""
    r1, r2 = 0.23, 0.09
    v_hat, w_hat = 10.0, 0.4
    phi_hat = np.arctan(v_hat * w_hat / G)
    d_phi, d_om = errs.get("d_phi", 0.0), errs.get("d_omega3", 0.0)
    d_r1, d_r2 = errs.get("d_r1", 0.0), errs.get("d_r2", 0.0)
    # Actual = predicted + δ (D.13). Gyro: ω̂₃ = ψ̂̇ cos φ̂, ω₃ = ω̂₃ + δω₃, ψ̇ = ω₃ sec φ (E.5).
    phi = phi_hat + d_phi
    w = (w_hat * np.cos(phi_hat) + d_om) / np.cos(phi)
    # Distance: the wheel turns at Ω; d = RΦ with R = r₁ + r₂ cos φ (E.1).
    r_hat = r1 + r2 * np.cos(phi_hat)
    r_act = (r1 + d_r1) + (r2 + d_r2) * np.cos(phi)
    v = v_hat * r_act / r_hat
    t = np.linspace(0, 60, 6001)
    dx_exact = _circle_x(v, w, t) - _circle_x(v_hat, w_hat, t)
    kw = {"phi": phi_hat, "r1": r1, "r2": r2, **errs}
    dx_lin = position_error_circle(t, v_hat, w_hat, **kw)
    scale = np.max(np.abs(dx_exact))
    assert np.max(np.abs(dx_lin - dx_exact)) < 0.03 * scale  # neglected terms are second order
    assert np.all(np.abs(dx_exact) <= position_error_circle_bound(t, v_hat, w_hat, **kw) * 1.03)
    _, b = circle_error_coefficients(v_hat, w_hat, **kw)
    if b:
        # The printed E.21 (t cos ψ̂/ψ̂̇², and ψ̂̇δφ without sin φ̂ from E.19) does not match.
        eps = (d_r1 + d_r2 * np.cos(phi_hat) - d_phi * r2 * np.sin(phi_hat)) / r_hat  # E.9
        k_printed = (w_hat * d_phi + d_om) / np.cos(phi_hat)  # E.19 as printed
        dx_printed = v_hat * eps / w_hat * np.sin(w_hat * t) - k_printed * v_hat * (
            np.sin(w_hat * t) / w_hat**2 - t * np.cos(w_hat * t) / w_hat**2  # E.21 as printed
        )
        assert np.max(np.abs(dx_printed - dx_exact)) > 0.3 * scale


def _fit_exponent(t, e):
    return np.polyfit(np.log(t), np.log(e), 1)[0]


def test_monte_carlo_straight_line_error_grows_like_t_squared():
    rng = np.random.default_rng(11)
    fs, dur, v = 50.0, 120.0, 10.0
    t_ns = np.round(np.arange(int(dur * fs) + 1) * 1e9 / fs).astype(np.int64)
    t = t_ns * 1e-9
    u = np.full(t.size, v)
    lat = []
    for _ in range(40):
        bias = rng.normal(0, 5e-4)  # constant gyro bias [rad/s]
        om = bias + rng.normal(0, 2e-4, t.size)  # plus white noise (heading random walk ≪ Ct)
        nav = navigate_basic(t_ns, u, om, Pose2D(0, 0, 0), lam=1.1)
        lat.append(np.abs(nav.y))  # truth: y = 0
        np.testing.assert_allclose(
            nav.y[-1], lateral_error_straight(dur, v, bias), rtol=0.05, atol=0.5
        )
    rms = np.sqrt(np.mean(np.square(lat), axis=0))
    sel = (t >= 10) & (t <= dur)
    assert _fit_exponent(t[sel], rms[sel]) == pytest.approx(2.0, abs=0.1)


def test_monte_carlo_circle_error_grows_like_t():
    rng = np.random.default_rng(12)
    fs, v, w = 50.0, 10.0, 0.4
    n_rev = 24
    dur = n_rev * 2 * np.pi / w
    t_ns = np.round(np.arange(int(dur * fs) + 1) * 1e9 / fs).astype(np.int64)
    t = t_ns * 1e-9
    phi = np.arctan(v * w / G)
    x_true = v / w * np.sin(w * t)
    y_true = v / w * (1 - np.cos(w * t))
    env = []
    for _ in range(20):
        bias = rng.normal(0, 2e-4)
        om = w * np.cos(phi) + bias
        # Roll treated as a primary signal (E.3's assumption): ψ̂̇ = ω̂₃ sec φ.
        psi = integrate_yaw(t_ns, om / np.cos(phi) * np.ones(t.size), 0.0)
        x, y = integrate_position(t_ns, np.full(t.size, v), psi, 0.0, 0.0)
        dx = x_true - x  # δx = actual − predicted
        bound = position_error_circle_bound(t, v, w, phi=phi, d_omega3=-bias)
        assert np.all(np.abs(dx) <= 1.02 * bound + 1e-6)
        err = np.hypot(x - x_true, y - y_true)
        rev = (t // (2 * np.pi / w)).astype(int)
        env.append([err[rev == k].max() for k in range(1, n_rev)])
    env = np.sqrt(np.mean(np.square(env), axis=0))
    t_rev = (np.arange(1, n_rev) + 1) * 2 * np.pi / w
    assert _fit_exponent(t_rev, env) == pytest.approx(1.0, abs=0.1)
