"""Wheel-speed circuit and wheel-tick generator (:mod:`pipeline.sim.wheel_sensor`)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from pipeline.sim.wheel_sensor import (
    SpeedCircuitModel,
    SpeedSensorModel,
    wheel_angle,
    wheel_speed,
    wheel_speed_circuit,
    wheel_tick_times,
)

R1, R2 = 0.23, 0.09  # rear tyre: major and minor radius (E.1); R₀ = r₁ + r₂ = 0.32 m


# ------------------------------------------------------------------------------------------
# Wheel ticks and speed
# ------------------------------------------------------------------------------------------


def _ride(fs: float = 1000.0, dur: float = 60.0):
    t = np.arange(int(dur * fs) + 1) / fs
    speed = 6.0 + 2.0 * np.sin(0.3 * t)
    phi = 0.45 * np.sin(0.2 * t)
    return t, speed, R1 + R2 * np.cos(phi)


def test_tick_times_invert_wheel_angle_below_1us() -> None:
    # ω_w = A + B sin Ωt is integrable in closed form; ρ(t) arbitrary, v = ρ ω_w sampled at 1 kHz.
    a, b, om = 20.0, 6.0, 0.7
    t = np.arange(60001) / 1000.0
    rho = R1 + R2 * np.cos(0.5 * np.sin(0.25 * t))
    speed = rho * (a + b * np.sin(om * t))
    inc = 2 * np.pi / 48
    th0 = 0.05
    tk = wheel_tick_times(t, speed, rho, inc, theta0_rad=th0)
    theta = a * tk + b * (1 - np.cos(om * tk)) / om
    want = np.arange(1, tk.size + 1) * inc - th0
    err_s = np.abs(theta - want) / (a + b * np.sin(om * tk))
    print(f"{tk.size} ticks, max inversion error {err_s.max() * 1e9:.3f} ns")
    assert tk.size == int((a * 60 + b * (1 - np.cos(om * 60)) / om + th0) // inc)
    assert err_s.max() < 1e-6
    # The piecewise-quartic angle itself is consistent with the tick times to ~1e-12 s.
    th = wheel_angle(t, speed, rho)
    assert np.max(np.abs(th(tk) - want)) < 1e-9
    # From rest at constant acceleration: t_i = √(2ρ iΦ / a).
    acc = 1.5
    v = acc * t[:5001]
    tk = wheel_tick_times(t[:5001], v, 0.31, inc)
    np.testing.assert_allclose(
        tk, np.sqrt(2 * 0.31 * np.arange(1, tk.size + 1) * inc / acc), atol=1e-9
    )


def test_speed_from_ticks_matches_truth_within_quantisation() -> None:
    t, speed, rho = _ride()
    inc = 2 * np.pi / 48
    res = 1e-6
    tk = wheel_tick_times(t, speed, rho, inc, resolution_s=res)
    dt = np.diff(tk)
    r_at = np.interp(tk[1:], t, rho)  # the true R at each tick
    v_e2 = r_at * inc / dt  # eq. E.2
    # Truth: mean speed over each tick interval (closed-form integral of 6 + 2 sin 0.3t).
    dist = 6 * dt - 2 / 0.3 * (np.cos(0.3 * tk[1:]) - np.cos(0.3 * tk[:-1]))
    v_bar = dist / dt
    # Timing quantisation: |δΔt| < res → |δv|/v < res/Δt; plus ρ varying within the interval.
    rho_dot = np.max(np.abs(np.gradient(rho, t)))
    tol = v_e2 * (res / dt + rho_dot * dt / R1)
    err = np.abs(v_e2 - v_bar)
    print(
        f"E.2 max |err| {err.max() * 1e3:.3f} mm/s; max allowed {tol.min() * 1e3:.3f}..{tol.max() * 1e3:.3f}"
    )
    assert np.all(err <= tol)
    # Counting ticks over a window T: within one tick of distance, R Φ / T.
    win = 0.1
    edges = np.arange(1.0, 59.0, win)
    counts = np.diff(np.searchsorted(tk, edges))
    v_count = counts * R1 * inc / win  # R irrelevant scale: compare in wheel angle instead
    th = wheel_angle(t, speed, rho)
    turned = np.diff(th(edges))
    assert np.all(np.abs(counts * inc - turned) <= inc)
    assert v_count.shape == turned.shape


def test_steady_turn_speed_reads_high_by_r0_over_rho() -> None:
    phi = 0.5
    rho = R1 + R2 * np.cos(phi)
    t = np.arange(20001) / 1000.0
    v = np.full(t.size, 8.0)
    model = SpeedCircuitModel(calibrated_radius_m=R1 + R2, residual_probability=0.0)
    t_out, v_out = wheel_speed_circuit(np.random.default_rng(0), t, v, np.full(t.size, rho), model)
    ss = t_out > 0.5
    expect = 8.0 * (R1 + R2) / rho
    print(f"reads {v_out[ss].mean():.5f} m/s, expected v·R₀/ρ = {expect:.5f} (truth 8)")
    assert expect > 8.0 * 1.01
    np.testing.assert_allclose(v_out[ss], expect, rtol=5e-5)
    # Upright it reads the truth.
    _, v_up = wheel_speed_circuit(np.random.default_rng(0), t, v, np.full(t.size, R1 + R2), model)
    np.testing.assert_allclose(v_up[ss], 8.0, rtol=5e-5)


def _stop_ride():
    t = np.arange(30001) / 1000.0
    # 6 m/s, brake at 2 m/s² from t = 5 s to rest at 8 s, rest until 30 s.
    v = np.clip(6.0 - 2.0 * np.clip(t - 5.0, 0, None), 0, None)
    return t, v, np.full(t.size, R1 + R2)


def test_residual_velocity_after_stop_decays_as_modelled() -> None:
    t, v, rho = _stop_ride()
    model = SpeedCircuitModel(residual_probability=1.0, residual_tau_s=1.5, timeout_s=0.3)
    th0 = 0.01
    t_out, v_out = wheel_speed_circuit(np.random.default_rng(0), t, v, rho, model, t0_theta_rad=th0)
    p = wheel_tick_times(t, v, rho, model.increment_rad, theta0_rad=th0)
    p_last = np.floor(p[-1] / model.timer_resolution_s) * model.timer_resolution_s
    assert 7.5 < p_last < 8.0
    fresh = t_out - p_last <= model.timeout_s
    v_hold = v_out[fresh][-1]
    assert v_hold > 0.1
    after = t_out - p_last > model.timeout_s
    model_v = v_hold * np.exp(-(t_out[after] - p_last - model.timeout_s) / model.residual_tau_s)
    model_v[model_v < model.residual_floor_mps] = 0.0
    np.testing.assert_allclose(v_out[after], model_v, rtol=1e-12, atol=0)
    # Visible "at rest" for a few seconds, then exactly zero.
    at_rest = t_out > 8.0
    nonzero = t_out[at_rest & (v_out > 0)]
    print(
        f"v_hold {v_hold:.3f} m/s; residual visible until {nonzero.max() - 8.0:.2f} s after the stop"
    )
    assert 1.0 < nonzero.max() - 8.0 < 10.0
    assert np.all(v_out[t_out > 20.0] == 0.0)
    # Without the residual the circuit reads 0 once the timeout has passed.
    clean = replace(model, residual_probability=0.0)
    _, v0 = wheel_speed_circuit(np.random.default_rng(0), t, v, rho, clean, t0_theta_rad=th0)
    assert np.all(v0[after] == 0.0)
    np.testing.assert_array_equal(v0[fresh], v_out[fresh])


def test_speed_circuit_lag_and_reproducibility() -> None:
    t, speed, rho = _ride(dur=20.0)
    m = SpeedCircuitModel(jitter_s=2e-5, calibration_error_sigma=0.003, resolution_mps=0.01)
    a = wheel_speed_circuit(np.random.default_rng(4), t, speed, rho, m)
    b = wheel_speed_circuit(np.random.default_rng(4), t, speed, rho, m)
    np.testing.assert_array_equal(a[1], b[1])
    t_out, v_out = a
    assert np.allclose(np.diff(t_out), 1 / m.rate_hz)
    v_true = np.interp(t_out, t, speed * (R1 + R2) / rho)
    ss = t_out > 1
    assert np.median(np.abs(v_out[ss] - v_true[ss])) < 0.05


def test_simple_speed_model_still_works() -> None:
    v = wheel_speed(
        np.random.default_rng(0),
        np.full(100, 5.0),
        np.full(100, 0.3),
        0.32,
        1000.0,
        SpeedSensorModel(),
    )
    assert v.shape == (100,)
