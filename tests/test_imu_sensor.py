"""IMU300CC error model (:mod:`pipeline.sim.imu_sensor`)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from pipeline.frames import G
from pipeline.io.crossbow import quantise_accel, quantise_rates
from pipeline.sim.imu_sensor import (
    ACCEL_IMU300CC,
    GYRO_IMU300CC,
    IMU300CC,
    ImuErrorModel,
    ImuErrors,
    TemperatureProfile,
    TriadErrors,
    corrupt_triad,
    draw_imu_errors,
    gauss_markov,
    rotvec_to_matrix,
    simulate_imu,
)

# ------------------------------------------------------------------------------------------
# IMU
# ------------------------------------------------------------------------------------------


@pytest.mark.parametrize("fs", [50.0, 100.0, 200.0])
def test_gauss_markov_steady_state_sigma_independent_of_rate(fs: float) -> None:
    sigma, tau = 0.3, 5.0
    rng = np.random.default_rng(int(fs))
    x = gauss_markov(rng, int(4 * fs), 1 / fs, sigma, tau, (8000,))
    # Every sample is in steady state: σ at the start and at the end, over 8000 realisations.
    for row in (x[0], x[-1], x[len(x) // 2]):
        assert np.std(row) == pytest.approx(sigma, rel=0.03)
    # Exact discretisation: lag-one correlation e^{−Δt/τ}.
    r1 = np.mean(x[1:] * x[:-1]) / np.mean(x**2)
    assert r1 == pytest.approx(np.exp(-1 / (fs * tau)), abs=2e-3)


def test_saturation_and_quantisation_step_exact() -> None:
    model = IMU300CC.noiseless()
    n = 200001  # ramp step 0.002 °/s < 1 LSB
    t = np.arange(n) / 100.0
    w = np.zeros((n, 3))
    w[:, 0] = np.deg2rad(np.linspace(-200, 200, n))  # beyond the ±150 °/s int16 span
    w[:, 1] = np.deg2rad(0.01)
    f = np.zeros((n, 3))
    f[:, 2] = np.linspace(-4 * G, 4 * G, n)
    gm, am, _, c = simulate_imu(np.random.default_rng(0), t, w, f, model)
    lsb_g, lsb_a = model.gyro.lsb, model.accel.lsb
    assert lsb_g == pytest.approx(np.deg2rad(1.5 * 100 / 2**15), rel=1e-15)
    assert lsb_a == pytest.approx(1.5 * 2 * G / 2**15, rel=1e-15)
    # Saturation at the int16 limits, i.e. ±1.5× the rated range.
    assert gm[:, 0].max() == pytest.approx(32767 * lsb_g, rel=1e-15)
    assert gm[:, 0].min() == pytest.approx(-32768 * lsb_g, rel=1e-15)
    assert c["gyro"][:, 0].max() == 32767 and c["gyro"][:, 0].min() == -32768
    assert am[:, 2].min() == pytest.approx(-32768 * lsb_a, rel=1e-15)
    # Quantisation: output = LSB·round(x/LSB), every step exactly one LSB.
    inside = np.abs(w[:, 0]) < 140 * np.pi / 180
    np.testing.assert_array_equal(
        c["gyro"][inside, 0], np.rint(w[inside, 0] / lsb_g).astype(np.int16)
    )
    steps = np.unique(np.diff(c["gyro"][inside, 0]))
    np.testing.assert_array_equal(steps, [0, 1])
    assert np.max(np.abs(gm[inside, 0] - w[inside, 0])) <= 0.5 * lsb_g * (1 + 1e-12)
    # Same counts as the Crossbow encoder's quantisers.
    np.testing.assert_array_equal(c["gyro"], quantise_rates(np.clip(w, -np.pi, np.pi)))
    np.testing.assert_array_equal(c["accel"], quantise_accel(f))


def test_linear_map_scale_cross_axis_misalignment_temperature_gsens() -> None:
    """Noise off: y = (I + diag(k + k_T ΔT) + M)·C_sb·x + b₀ + b_T ΔT + G_g·f_s, exactly."""
    gyro = replace(GYRO_IMU300CC.noiseless(), quantise=False)
    accel = replace(ACCEL_IMU300CC.noiseless(), quantise=False)
    model = replace(IMU300CC, gyro=gyro, accel=accel)
    rng = np.random.default_rng(5)

    def triad(g_sens: bool) -> TriadErrors:
        cross = rng.normal(0, 0.01, (3, 3))
        np.fill_diagonal(cross, 0)
        gs = rng.normal(0, 1e-3, (3, 3)) if g_sens else np.zeros((3, 3))
        return TriadErrors(
            rng.normal(0, 0.01, 3),
            rng.normal(0, 0.02, 3),
            cross,
            rng.normal(0, 1e-3, 3),
            rng.normal(0, 1e-4, 3),
            gs,
        )

    rv = np.deg2rad([0.7, -0.4, 1.1])
    r_bs = rotvec_to_matrix(rv)
    errs = ImuErrors(triad(True), triad(False), r_bs)
    n = 500
    t = np.arange(n) / 100.0
    w_b = rng.normal(0, 0.5, (n, 3))
    f_b = rng.normal(0, 3, (n, 3)) + np.array([0, 0, -G])
    temp = 20.0 + 10 * np.sin(t)
    gm, am, temp_out, _ = simulate_imu(rng, t, w_b, f_b, model, temp, errors=errs)
    np.testing.assert_array_equal(temp_out, temp)
    c_sb = r_bs.T
    w_s, f_s = w_b @ c_sb.T, f_b @ c_sb.T
    for meas, x, e, ref, extra in (
        (gm, w_s, errs.gyro, gyro.reference_temp_c, f_s @ errs.gyro.g_sens.T),
        (am, f_s, errs.accel, accel.reference_temp_c, 0.0),
    ):
        dt = temp - ref
        a = (
            np.eye(3)
            + e.cross
            + np.einsum("ni,ij->nij", e.scale + np.outer(dt, e.temp_scale), np.eye(3))
        )
        want = np.einsum("nij,nj->ni", a, x) + e.bias + np.outer(dt, e.temp_bias) + extra
        np.testing.assert_allclose(meas, want, rtol=0, atol=1e-12)
    # The mounting rotation is a proper rotation, and Rodrigues agrees with small-angle I + [δ]×.
    np.testing.assert_allclose(r_bs @ r_bs.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(r_bs) == pytest.approx(1.0)
    skew = np.array([[0, -rv[2], rv[1]], [rv[2], 0, -rv[0]], [-rv[1], rv[0], 0]])
    np.testing.assert_allclose(r_bs, np.eye(3) + skew, atol=np.dot(rv, rv))


def test_drawn_unit_is_reproducible_and_plausible() -> None:
    e1 = draw_imu_errors(np.random.default_rng(9), IMU300CC)
    e2 = draw_imu_errors(np.random.default_rng(9), IMU300CC)
    np.testing.assert_array_equal(e1.r_body_imu, e2.r_body_imu)
    np.testing.assert_array_equal(e1.gyro.g_sens, e2.gyro.g_sens)
    assert np.all(e1.accel.g_sens == 0)
    ang = np.arccos((np.trace(e1.r_body_imu) - 1) / 2)
    assert 0 < ang < np.deg2rad(3)
    fixed = replace(IMU300CC, misalignment_rotvec_rad=(0.01, 0.0, 0.0))
    np.testing.assert_allclose(
        draw_imu_errors(np.random.default_rng(1), fixed).r_body_imu, rotvec_to_matrix([0.01, 0, 0])
    )


def test_temperature_profile_warms_up() -> None:
    tp = TemperatureProfile(ambient_c=18.0, warmup_rise_c=12.0, warmup_tau_s=300.0)
    t = np.array([0.0, 300.0, 3000.0])
    np.testing.assert_allclose(
        tp(t), [18.0, 18 + 12 * (1 - np.exp(-1)), 18 + 12 * (1 - np.exp(-10))]
    )


def test_corrupt_triad_compatible_and_simple_model_still_works() -> None:
    old = ImuErrorModel(0.0, 0.0, 100.0, 0.0, 10.0, 0.01)  # the original six fields
    x = np.column_stack([np.linspace(-5, 5, 101)] * 3)
    y = corrupt_triad(np.random.default_rng(0), x, 100.0, old)
    np.testing.assert_allclose(y, np.round(x / 0.01) * 0.01, atol=1e-12)
    y = corrupt_triad(np.random.default_rng(0), np.zeros((1000, 3)), 100.0, GYRO_IMU300CC)
    assert y.shape == (1000, 3) and np.isfinite(y).all()
