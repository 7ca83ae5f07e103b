"""Zero-phase filtering, rest intervals and bias removal."""

import numpy as np
import pytest

from pipeline.core.conditioning import (
    bias_from_interval,
    butter_lowpass,
    initial_stationary_interval,
    intervals_from_mask,
    stationary_mask,
)

FS = 100.0


def test_lowpass_has_unity_dc_gain():
    x = np.full(3000, 2.5)
    np.testing.assert_allclose(butter_lowpass(x, FS, 3.0, 4), 2.5, rtol=1e-10)


def test_lowpass_has_no_lag_on_a_slow_sine():
    t = np.arange(6000) / FS
    x = np.sin(2 * np.pi * 0.2 * t)
    y = butter_lowpass(x, FS, 3.0, 4)
    inner = slice(500, -500)  # away from the edge padding
    # Zero phase: the filtered sine matches the input sample by sample, no delay.
    np.testing.assert_allclose(y[inner], x[inner], atol=1e-6)
    lags = np.arange(-20, 21)
    xc = [np.dot(np.roll(y, k)[inner], x[inner]) for k in lags]
    assert lags[int(np.argmax(xc))] == 0


def test_lowpass_attenuates_above_cutoff():
    t = np.arange(6000) / FS
    y = butter_lowpass(np.sin(2 * np.pi * 20 * t), FS, 3.0, 4)
    assert np.abs(y[500:-500]).max() < 1e-5


def test_lowpass_rejects_cutoff_above_nyquist():
    with pytest.raises(ValueError, match="cutoff"):
        butter_lowpass(np.zeros(100), FS, 60.0)


def test_bias_removal_recovers_a_known_offset():
    rng = np.random.default_rng(3)
    n = 6000
    t_ns = (np.arange(n) * 1e7).astype(np.int64)
    bias = np.array([0.01, -0.02, 0.005])
    gyro = bias + rng.normal(0, 0.003, (n, 3))
    speed = np.zeros(n)
    moving = np.arange(n) >= 1500
    speed[moving] = 7.0
    gyro[moving] += rng.normal(0, 0.3, (moving.sum(), 3))  # turning and vibrating
    activity = np.linalg.norm(butter_lowpass(gyro, FS, 3.0) - bias, axis=1)
    mask = stationary_mask(speed, activity, speed_threshold=0.05, gyro_threshold=0.05)
    ivs = intervals_from_mask(mask, t_ns, 3.0)
    first = initial_stationary_interval(ivs, int(t_ns[0]))
    # The zero-phase filter spreads motion onset a few samples back in time; never later.
    assert first.start == 0 and 1480 <= first.stop <= 1500
    est = bias_from_interval(gyro, first, 0.5, FS)
    # Mean of ~1400 samples of σ = 0.003: the error is ~1e-4; 5σ bound.
    np.testing.assert_allclose(est, bias, atol=5 * 0.003 / np.sqrt(1400))


def test_no_initial_rest_is_an_error():
    t_ns = (np.arange(100) * 1e7).astype(np.int64)
    with pytest.raises(ValueError, match="no stationary interval"):
        initial_stationary_interval([], int(t_ns[0]))


def test_per_signal_lowpass_overrides_the_common_one():
    from pipeline.stages.condition import condition_signals

    rng = np.random.default_rng(4)
    n = 3000
    t_ns = (np.arange(n) * 1e7).astype(np.int64)
    imu = {"t_ns": t_ns}
    for a in "xyz":
        imu[f"gyro_{a}"] = rng.normal(0, 0.01, n)
        imu[f"accel_{a}"] = rng.normal(0, 0.05, n)
    spd = {"t_ns": t_ns, "speed_mps": np.zeros(n)}
    base = {
        "lowpass": {"order": 4, "cutoff_hz": 5.0},
        "bias": "initial",
        "speed_source": "circuit",
        "stationary": {
            "speed_threshold_mps": 0.05,
            "gyro_threshold_rad_s": 0.05,
            "min_duration_s": 3.0,
            "trim_s": 0.5,
            "max_start_s": 5.0,
        },
    }
    common, _ = condition_signals(imu, spd, None, base, 0.32)
    own = {**base, "lowpass": {**base["lowpass"], "gyro": {"cutoff_hz": 1.0}}}
    split, _ = condition_signals(imu, spd, None, own, 0.32)
    # White noise through a 1 Hz instead of a 5 Hz low-pass keeps about √(1/5) of its RMS.
    ratio = np.std(split["gyro_x"][300:-300]) / np.std(common["gyro_x"][300:-300])
    assert 0.35 < ratio < 0.55
    np.testing.assert_array_equal(split["accel_x"], common["accel_x"])
