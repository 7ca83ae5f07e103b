"""The fused roll (pendulum at low frequency, roll-rate gyro at high) on analytic cases."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from pipeline.core.roll import roll_fused, roll_fused_complementary, roll_fused_kalman

FS = 100.0
T = np.arange(0, 120, 1 / FS)
T_NS = (T * 1e9).astype(np.int64)


def _lean_step(amp_deg=20.0, t0=40.0, width=0.5):
    phi = np.deg2rad(amp_deg) * 0.5 * (1 + np.tanh((T - t0) / width))
    return phi, np.gradient(phi, T)


def test_steady_turn_fused_is_the_pendulum():
    """u, ω constant and no roll rate: every estimate is the steady-turn roll of eq. 2."""
    u, w = np.full(T.size, 8.0), np.full(T.size, 0.35)
    phi_p = np.arcsin(1.1 * u * w / 9.80665)
    for name in ("fused", "fused_kf"):
        phi, _ = roll_fused(name, T_NS, u, w, np.zeros(T.size), {"lam": 1.1}, max_roll=1.0)
        np.testing.assert_allclose(phi, phi_p, atol=1e-9)


def test_lean_step_error_is_the_pendulum_lag_low_passed():
    """The lean leads the pendulum by τ = 0.4 s; with an exact roll-rate gyro the complementary
    error is L(φ_p − φ), so |error| ≤ ‖h‖∞ · ∫|φ_p − φ| dt = ‖h‖∞ · Δφ τ (h: L's impulse response)."""
    phi, rate = _lean_step()
    tau = 0.4
    phi_p = np.interp(T - tau, T, phi)  # the pendulum lags the lean
    fc = 0.1
    fused = roll_fused_complementary(T_NS, phi_p, rate, fc)
    sos = signal.butter(2, fc, output="sos", fs=FS)
    imp = np.zeros(T.size)
    imp[T.size // 2] = FS  # unit area
    h = signal.sosfiltfilt(sos, imp)
    bound = np.max(np.abs(h)) * np.deg2rad(20.0) * tau
    err = fused - phi
    assert np.max(np.abs(err[1000:-1000])) <= 1.05 * bound
    assert bound < 0.5 * np.max(np.abs(phi_p - phi))  # the bound is worth having
    # The Kalman filter of the same bandwidth is not the same filter, but of the same order.
    kf, _ = roll_fused_kalman(T_NS, phi_p, rate, fc)
    assert np.max(np.abs(kf - phi)[1000:-1000]) <= 1.5 * bound


def test_constant_roll_rate_bias_is_removed():
    """ω₁ = φ̇ + b: the integrated gyro drifts by b·t (12° over the record at b = 0.1°/s); the
    complementary filter removes the ramp (its zero-phase low-pass passes a ramp whole), the
    Kalman filter estimates b."""
    phi, rate = _lean_step()
    b = np.deg2rad(0.1)
    fused = roll_fused_complementary(T_NS, phi, rate + b, 0.1)
    mid = slice(T.size // 5, 4 * T.size // 5)
    assert np.max(np.abs(fused - phi)[mid]) < 0.01 * b * T[-1]
    kf, bias = roll_fused_kalman(T_NS, phi, rate + b, 0.1)
    assert np.median(bias[mid]) == pytest.approx(b, rel=0.05)
    assert np.max(np.abs(kf - phi)[mid]) < 0.01 * b * T[-1]


def test_fused_roll_runs_in_the_basic_algorithm():
    from pipeline.core.navigate import Pose2D, navigate_basic

    u, w = np.full(T.size, 8.0), np.full(T.size, 0.2)
    with pytest.raises(ValueError, match="roll-rate gyro"):
        navigate_basic(T_NS, u, w, Pose2D(0, 0, 0), roll="fused")
    nav = navigate_basic(T_NS, u, w, Pose2D(0, 0, 0), roll="fused", roll_rate=np.zeros(T.size))
    assert nav.info["lambda"] == 1.1 and nav.info["crossover_hz"] == 0.1
