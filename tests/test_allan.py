"""Allan deviation (IEEE Std 952) and the static-IMU noise signatures of the sensor model."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from pipeline.frames import G
from pipeline.sim.allan import (
    BI_FACTOR,
    allan_deviation,
    angle_random_walk,
    bias_instability,
    local_slope,
    rate_random_walk,
)
from pipeline.sim.imu_sensor import (
    GYRO_IMU300CC,
    Imu300ccModel,
    TemperatureProfile,
    gm_equivalent_bias_instability,
    simulate_imu,
)

FS = 100.0


def test_white_noise_slope_minus_half_and_arw() -> None:
    rng = np.random.default_rng(1)
    n_density = 0.01
    x = rng.standard_normal(400_000) * n_density * np.sqrt(FS)
    taus, ad = allan_deviation(x, FS, np.logspace(-2, 2, 30))
    sel = taus <= 30
    fit = np.polyfit(np.log(taus[sel]), np.log(ad[sel]), 1)[0]
    assert fit == pytest.approx(-0.5, abs=0.01)
    assert np.all(np.abs(local_slope(taus, ad)[taus <= 3] + 0.5) < 0.03)
    # Exact for white noise: σ(τ) = N/√τ.
    np.testing.assert_allclose(ad[taus <= 30], n_density / np.sqrt(taus[taus <= 30]), rtol=0.05)
    assert angle_random_walk(taus, ad) == pytest.approx(n_density, rel=0.01)


def test_random_walk_slope_plus_half_and_rrw() -> None:
    rng = np.random.default_rng(2)
    k = 1e-3
    x = np.cumsum(rng.standard_normal(400_000)) * k / np.sqrt(FS)
    taus, ad = allan_deviation(x, FS, np.logspace(-1, 2.5, 25))
    assert np.all(np.abs(local_slope(taus, ad)[taus < 100] - 0.5) < 0.08)
    assert rate_random_walk(taus, ad, (0.1, 100)) == pytest.approx(k, rel=0.1)


def test_flicker_floor_reads_bias_instability() -> None:
    # Synthetic flicker (1/f) noise: σ_A = 0.664 B independent of τ.
    rng = np.random.default_rng(3)
    n = 1 << 20
    f = np.fft.rfftfreq(n, 1 / FS)
    b = 1e-3
    psd = np.zeros_like(f)
    psd[1:] = b**2 / (np.pi * f[1:])  # one-sided; two-sided (IEEE 952) S(f) = B²/(2πf)
    spec = (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size)) * np.sqrt(
        psd * FS * n / 4
    )
    x = np.fft.irfft(spec, n)
    taus, ad = allan_deviation(x, FS, np.logspace(-1, 2.5, 25))
    est, _ = bias_instability(taus, ad, (1, 100), kind="min")
    assert est == pytest.approx(b, rel=0.2)
    assert BI_FACTOR == pytest.approx(0.664, abs=5e-4)


def test_static_imu_recovers_arw_and_bias_instability() -> None:
    """3 h static at 100 Hz: ARW (−½ asymptote at 1 s) and GM bias instability within 20 %.

    Separable regimes: ARW 0.3 °/√h, GM σ 0.01 °/s (36 °/h) with τ_c 30 s, RRW off; the −½ /
    hump cross-over is at ≈ 3 s, the hump peaks at ≈ 57 s. Quantisation (LSB 0.0046 °/s vs
    0.05 °/s per-sample noise) and every constant term are left on.
    """
    n = int(3 * 3600 * FS)
    gyro = replace(
        GYRO_IMU300CC,
        noise_density=np.deg2rad(0.3 / 60),
        bias_instability_sigma=np.deg2rad(0.01),
        bias_instability_tau_s=30.0,
        random_walk=0.0,
    )
    model = Imu300ccModel(gyro=gyro, temperature=TemperatureProfile(warmup_rise_c=0.0))
    rng = np.random.default_rng(1)
    t = np.arange(n) / FS
    f = np.tile([0.0, 0.0, -G], (n, 1))
    gm, _, _, _ = simulate_imu(rng, t, np.zeros((n, 3)), f, model)
    taus, ad = allan_deviation(gm, FS)
    b_true = gm_equivalent_bias_instability(gyro.bias_instability_sigma)
    for k in range(3):
        arw = angle_random_walk(taus, ad[:, k])
        bi, tau_b = bias_instability(taus, ad[:, k], (10, 1000))
        arw_err = arw / gyro.noise_density - 1
        bi_err = bi / b_true - 1
        print(f"axis {k}: ARW err {arw_err:+.3%}, BI err {bi_err:+.3%} at τ = {tau_b:.0f} s")
        assert abs(arw_err) < 0.2
        assert abs(bi_err) < 0.2
        assert 20 < tau_b < 150  # the hump: ≈ 1.89 τ_c
