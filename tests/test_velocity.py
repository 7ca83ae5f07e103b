"""Speed sources: D.26 with the linear adjustment, E.2/E.3 from ticks, rest-interval biases."""

import numpy as np
import pytest

from pipeline.core.conditioning import intervals_from_mask
from pipeline.core.velocity import (
    bias_from_rest_intervals,
    e3_weights,
    speed_from_accel,
    speed_from_ticks,
    suppress_residual_speed,
)

FS = 100.0


def _profile():
    """Rest 5 s, ride 30 s (sin² bump to 12 m/s), rest 5 s, ride 20 s (to 6 m/s), rest 5 s."""
    t = np.arange(0, 65.0 + 0.5 / FS, 1 / FS)
    v = np.zeros_like(t)
    a = np.zeros_like(t)
    for t0, dur, vmax in ((5.0, 30.0, 12.0), (40.0, 20.0, 6.0)):
        m = (t > t0) & (t < t0 + dur)
        arg = np.pi * (t[m] - t0) / dur
        v[m] = vmax * np.sin(arg) ** 2
        a[m] = vmax * np.pi / dur * np.sin(2 * arg)
    rest = v == 0
    return np.round(t * 1e9).astype(np.int64), v, a, rest


def test_speed_from_accel_zero_at_rest_and_recovers_profile_with_bias():
    t_ns, v, a, rest = _profile()
    for bias in (0.0, 0.05, -0.2):
        u = speed_from_accel(t_ns, a + bias, rest)  # f₁ = forward acceleration on level ground
        assert np.all(u[rest] == 0.0)
        np.testing.assert_allclose(u, v, atol=2e-3)  # trapezoid error, O(dt²)
    # A constant bias integrates to a linear drift, which the adjustment removes exactly.
    np.testing.assert_allclose(
        speed_from_accel(t_ns, a + 0.05, rest), speed_from_accel(t_ns, a, rest), atol=1e-10
    )


def test_speed_from_accel_sign_convention():
    """Positive forward specific force (accelerating) must give positive speed (s₁ = −f₁)."""
    t_ns, _, a, rest = _profile()
    u = speed_from_accel(t_ns, a, rest)
    assert u.max() == pytest.approx(12.0, abs=2e-3)


def test_speed_from_accel_single_ended_segments():
    t = np.arange(0, 20.0, 1 / FS)
    t_ns = np.round(t * 1e9).astype(np.int64)
    rest = t < 5.0  # rests only at the start: the ride is anchored there, no drift removed
    a = np.where(rest, 0.0, 0.5)
    u = speed_from_accel(t_ns, a + 0.1, rest)
    assert np.all(u[rest] == 0.0)
    i = np.flatnonzero(rest)[-1]
    np.testing.assert_allclose(u[i:], 0.6 * (t[i:] - t[i]), atol=0.01)
    with pytest.raises(ValueError, match="rest sample"):
        speed_from_accel(t_ns, a, np.zeros(t.size, bool))


def test_suppress_residual_speed():
    u = np.array([0.03, 0.02, 5.0, 6.0, 0.01])
    rest = np.array([True, True, False, False, True])
    out = suppress_residual_speed(u, rest)
    np.testing.assert_array_equal(out, [0, 0, 5.0, 6.0, 0])
    assert u[0] == 0.03  # input untouched


def _ticks_const_accel(v0: float, acc: float, d: float, n: int):
    s = d * np.arange(n)
    t = (-v0 + np.sqrt(v0**2 + 2 * acc * s)) / acc if acc else s / v0
    return t


def test_e2_e3_constant_speed_exact():
    phi_inc, r = 2 * np.pi / 48, 0.3
    t = _ticks_const_accel(9.0, 0.0, r * phi_inc, 200) + 1.0
    t_ns = np.round(t * 1e9).astype(np.int64)
    for formula in ("E.2", "E.3"):
        tt, v = speed_from_ticks(t_ns, phi_inc, r, formula=formula)
        np.testing.assert_allclose(v, 9.0, rtol=1e-6)
        assert tt.size == 200 - (1 if formula == "E.2" else 2)
    h = 0.01
    assert e3_weights(h, h) == pytest.approx(1 / h)
    # The printed E.3 (2Δt_{i-1}² in the numerator) would give 3/(2h) here: a typo.
    assert (2 * h**2 + 2 * h * h - h**2) / (2 * h * h * h) == pytest.approx(1.5 / h)


def test_e3_exact_under_constant_acceleration_e2_not():
    phi_inc, r, v0, acc = 2 * np.pi / 48, 0.3, 2.0, 1.5
    d = r * phi_inc
    t = _ticks_const_accel(v0, acc, d, 400)
    t_ns = np.round(t * 1e9).astype(np.int64)
    tt, v3 = speed_from_ticks(t_ns, phi_inc, r, formula="E.3")
    v_true = v0 + acc * tt * 1e-9
    np.testing.assert_allclose(v3, v_true, atol=1e-5)  # exact but for the 1 ns tick rounding
    tt2, v2 = speed_from_ticks(t_ns, phi_inc, r, formula="E.2")
    err2 = v2 - (v0 + acc * tt2 * 1e-9)
    dt = np.diff(t)
    # E.2 is the interval mean, i.e. v at the interval midpoint: it lags by a·Δt/2.
    np.testing.assert_allclose(err2, -acc * dt / 2, rtol=1e-3)
    assert np.min(np.abs(err2)) > 100 * np.max(np.abs(v3 - v_true))


def test_ticks_with_roll_dependent_radius():
    """R = r₁ + r₂ cos φ per tick (E.1): constant speed with a leaning (shrinking) radius."""
    phi_inc, r1, r2, v = 2 * np.pi / 48, 0.23, 0.09, 10.0
    phi = np.deg2rad(30) * np.sin(np.linspace(0, 3, 300)) ** 2
    radius = r1 + r2 * np.cos(phi)
    t = 0.5 + np.concatenate([[0.0], np.cumsum(radius[1:] * phi_inc / v)])
    t_ns = np.round(t * 1e9).astype(np.int64)
    _, v2 = speed_from_ticks(t_ns, phi_inc, radius, formula="E.2")
    np.testing.assert_allclose(v2, v, rtol=1e-6)
    _, v_wrong = speed_from_ticks(t_ns, phi_inc, r1 + r2, formula="E.2")
    assert np.max(v_wrong - v) > 0.1  # the upright radius reads fast while leaned
    with pytest.raises(ValueError, match="formula"):
        speed_from_ticks(t_ns, phi_inc, r1, formula="E.4")


def test_bias_from_every_rest_interval():
    t = np.arange(0, 120.0, 1 / FS)
    t_ns = np.round(t * 1e9).astype(np.int64)
    rest = (t < 10) | ((t > 50) & (t < 60)) | (t > 110)
    drift = 0.01 + 2e-4 * t  # linearly drifting bias
    rng = np.random.default_rng(3)
    x = drift + np.where(rest, 0.0, rng.normal(0, 0.5, t.size))  # motion hides the bias
    ivs = intervals_from_mask(rest, t_ns, 1.0)
    assert len(ivs) == 3
    # Spikes at the interval ends are removed by the trim.
    x[[ivs[1].start, ivs[1].stop - 1]] += 5.0
    b = bias_from_rest_intervals(t_ns, x, ivs, trim=0.5)
    mids = [0.5 * (iv.t_start_ns + iv.t_stop_ns) * 1e-9 for iv in ivs]
    inside = (t >= mids[0]) & (t <= mids[-1])
    np.testing.assert_allclose(b[inside], drift[inside], atol=1e-4)  # linear between midpoints
    assert np.all(b[t < mids[0]] == b[np.argmax(t >= mids[0]) - 1])  # held before the first
    np.testing.assert_allclose(b[t < mids[0]], 0.01 + 2e-4 * mids[0], atol=1e-4)
    np.testing.assert_allclose(b[t > mids[-1]], 0.01 + 2e-4 * mids[-1], atol=1e-4)
    b2 = bias_from_rest_intervals(t_ns, np.column_stack([x, -x]), ivs, trim=0.5)
    np.testing.assert_allclose(b2, np.column_stack([b, -b]))
    with pytest.raises(ValueError):
        bias_from_rest_intervals(t_ns, x, [], trim=0.5)
