"""pipeline.core.iir against scipy.signal, the independent reference, bit for bit.

The estimator's Butterworth low-pass (design and zero-phase pass) is done without scipy.signal
to spare every job its import (issue #28); these tests hold it to the same doubles, so the
pipeline's outputs did not move when it changed, and to the filter's defining properties.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from pipeline.core.iir import (
    bilinear,
    butter_bandpass_sos,
    butter_lowpass_sos,
    lfilter,
    sosfilt,
    sosfilt_zi,
    sosfiltfilt,
)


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


# --------------------------------------------------------------- the simulator's filters
@pytest.mark.parametrize("order", [1, 2, 3, 4])
def test_band_pass_design_is_scipys_to_the_bit(order):
    rng = np.random.default_rng(order)
    for _ in range(60):
        fs = rng.uniform(50.0, 5000.0)
        lo = rng.uniform(0.005, 0.4) * fs / 2
        hi = rng.uniform(lo / (fs / 2) + 0.01, 0.99) * fs / 2
        want = signal.butter(order, [lo, hi], btype="bandpass", fs=fs, output="sos")
        np.testing.assert_array_equal(butter_bandpass_sos(order, (lo, hi), fs), want)


def test_band_pass_design_passes_its_band():
    """Unit gain at the geometric centre of the band (pre-warped), -3 dB at both edges."""
    fs, band = 4000.0, (2.0, 8.0)
    sos = butter_bandpass_sos(2, band, fs)
    _, h = signal.sosfreqz(sos, worN=[np.sqrt(band[0] * band[1]), *band], fs=fs)
    np.testing.assert_allclose(np.abs(h), [1.0, 2**-0.5, 2**-0.5], rtol=1e-3)


@pytest.mark.parametrize(
    "shape, axis, order",
    [((3000,), -1, 2), ((3000, 6), 0, 2), ((3000, 6), 0, 4), ((2999, 1), 0, 1), ((4, 2500), 1, 2)],
)
def test_forward_pass_with_states_is_scipys_to_the_bit(shape, axis, order):
    # (n, k) along axis 0 is the column kernel's path, the others the rows'
    rng = np.random.default_rng(len(shape) + order)
    x = rng.standard_normal(shape)
    sos = signal.butter(order, [2.0, 8.0], btype="bandpass", fs=400.0, output="sos")
    np.testing.assert_array_equal(sosfilt(sos, x, axis=axis), signal.sosfilt(sos, x, axis=axis))
    zi_shape = list(shape)
    zi_shape[axis] = 2  # scipy's: x's shape with the filtered axis replaced by 2
    zi = rng.standard_normal((sos.shape[0], *zi_shape))
    zi_given = zi.copy()
    y, zf = sosfilt(sos, x, axis=axis, zi=zi)
    y_ref, zf_ref = signal.sosfilt(sos, x, axis=axis, zi=zi)
    np.testing.assert_array_equal(y, y_ref)
    np.testing.assert_array_equal(zf, zf_ref)
    np.testing.assert_array_equal(zi, zi_given)  # the caller's states are not written
    # in two blocks, the states carried over: the same doubles as in one
    half = shape[axis] // 2
    first, zm = sosfilt(sos, np.take(x, range(half), axis=axis), axis=axis, zi=zi)
    second, _ = sosfilt(sos, np.take(x, range(half, shape[axis]), axis=axis), axis=axis, zi=zm)
    np.testing.assert_array_equal(np.concatenate([first, second], axis=axis), y_ref)


@pytest.mark.parametrize(
    "b, a",
    [
        ([2 * 0.3 * 7.0, 49.0], [1.0, 2 * 0.3 * 7.0, 49.0]),  # road.py's suspension modes
        ([9.0], [1.0, 2 * 0.7 * 3.0, 9.0]),  # vehicle.py's second-order lag
        ([1.0], [2.0, 1.0]),
        ([0.0, 1.0, 0.5], [1.0, 0.4, 3.0, 2.0]),
    ],
)
@pytest.mark.parametrize("fs", [100.0, 333.3, 1000.0])
def test_bilinear_and_lfilter_are_scipys_to_the_bit(b, a, fs):
    bz, az = bilinear(b, a, fs)
    bz_ref, az_ref = signal.bilinear(b, a, fs=fs)
    np.testing.assert_array_equal(bz, bz_ref)
    np.testing.assert_array_equal(az, az_ref)
    rng = np.random.default_rng(int(fs))
    x = rng.standard_normal((2000, 3))
    np.testing.assert_array_equal(
        lfilter(bz, az, x, axis=0), signal.lfilter(bz_ref, az_ref, x, axis=0)
    )
    np.testing.assert_array_equal(lfilter(b, a, x[:, 0]), signal.lfilter(b, a, x[:, 0]))


def test_first_order_lag_is_scipys_and_settles_to_its_input():
    a = float(np.exp(-1.0 / (100.0 * 0.05)))
    x = np.ones(400)
    y = lfilter([1 - a], [1.0, -a], x)
    np.testing.assert_array_equal(y, signal.lfilter([1 - a], [1.0, -a], x))
    assert y[0] == pytest.approx(1 - a) and y[-1] == pytest.approx(1.0, abs=1e-12)
    with pytest.raises(ValueError, match="at least two terms"):
        lfilter([1.0], [1.0], x)


@pytest.mark.parametrize("shape, axis", [((300, 6), 0), ((6, 300), 1), ((300,), 0)])
def test_forward_pass_refuses_states_of_the_wrong_shape(shape, axis):
    sos = butter_lowpass_sos(4, 3.0, 100.0)
    zi_shape = list(shape)
    zi_shape[axis] = 3  # not 2
    with pytest.raises(ValueError, match="zi has shape"):
        sosfilt(sos, np.ones(shape), axis=axis, zi=np.zeros((sos.shape[0], *zi_shape)))
