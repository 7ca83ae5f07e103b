"""pipeline.core.iir against scipy.signal, the independent reference, bit for bit.

The estimator's Butterworth low-pass (design and zero-phase pass) is done without scipy.signal
to spare every job its import (issue #28); these tests hold it to the same doubles, so the
pipeline's outputs did not move when it changed, and to the filter's defining properties.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from pipeline.core.iir import butter_lowpass_sos, sosfilt_zi, sosfiltfilt


@pytest.mark.parametrize("order", range(1, 11))
def test_design_is_scipys_to_the_bit(order):
    for fs in (50.0, 100.0, 200.0, 1000.0, 4000.0):
        for fc in (0.01, 0.1, 0.3, 1.0, 3.0, 10.0, 0.33 * fs, 0.49 * fs):
            if not fc < fs / 2:
                continue
            ref = signal.butter(order, fc, btype="low", output="sos", fs=fs)
            ours = butter_lowpass_sos(order, fc, fs)
            assert ours.shape == ref.shape
            assert np.array_equal(ours, ref), (order, fs, fc)
            assert np.array_equal(sosfilt_zi(ours), signal.sosfilt_zi(ref)), (order, fs, fc)


def test_design_is_a_butterworth_low_pass():
    """|H|² = 1 / (1 + (ω_a/ω_c)^(2N)) with the bilinear transform's warped frequency."""
    order, fc, fs = 4, 3.0, 100.0
    sos = butter_lowpass_sos(order, fc, fs)
    f = np.array([0.0, 1.0, 3.0, 10.0, 30.0])
    _, h = signal.sosfreqz(sos, worN=f, fs=fs)
    warp = np.tan(np.pi * f / fs) / np.tan(np.pi * fc / fs)
    np.testing.assert_allclose(np.abs(h) ** 2, 1.0 / (1.0 + warp ** (2 * order)), rtol=1e-9)


@pytest.mark.parametrize("order", [1, 2, 3, 4, 6])
@pytest.mark.parametrize(
    ("shape", "axis"), [((1000,), 0), ((1000, 3), 0), ((3, 1000), -1), ((2, 500), 1)]
)
@pytest.mark.parametrize("padlen", [None, 0, 5, 15])
def test_zero_phase_pass_is_scipys_to_the_bit(order, shape, axis, padlen):
    rng = np.random.default_rng(order * 100 + len(shape))
    x = rng.standard_normal(shape).cumsum(axis=axis)
    sos = signal.butter(order, 3.0, output="sos", fs=100.0)
    ours = sosfiltfilt(sos, x, axis=axis, padlen=padlen)
    assert ours.shape == x.shape
    assert np.array_equal(ours, signal.sosfiltfilt(sos, x, axis=axis, padlen=padlen))


def test_zero_phase_pass_keeps_dc_and_has_no_lag():
    t = np.arange(2000) / 100.0
    x = 2.0 + np.sin(2 * np.pi * 0.2 * t)  # well inside the 3 Hz pass band
    y = sosfiltfilt(butter_lowpass_sos(4, 3.0, 100.0), x, padlen=27)
    np.testing.assert_allclose(y[200:-200], x[200:-200], atol=1e-6)
    const = sosfiltfilt(butter_lowpass_sos(4, 3.0, 100.0), np.full(500, 7.25))
    np.testing.assert_allclose(const, 7.25, rtol=1e-12)


def test_bad_designs_and_inputs_are_refused():
    with pytest.raises(ValueError, match="cutoff_hz"):
        butter_lowpass_sos(4, 60.0, 100.0)
    with pytest.raises(ValueError, match="cutoff_hz"):
        butter_lowpass_sos(4, 0.0, 100.0)
    with pytest.raises(ValueError, match="order"):
        butter_lowpass_sos(0, 3.0, 100.0)
    with pytest.raises(ValueError, match="padlen"):
        sosfiltfilt(butter_lowpass_sos(2, 3.0, 100.0), np.ones(10), padlen=10)
    with pytest.raises(ValueError, match="sos"):
        sosfiltfilt(np.ones((2, 5)), np.ones(100))
