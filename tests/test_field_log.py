"""The field-log generator's own truths (pipeline.field_log), on a synthetic noise-free run.

A hand-made SimRun (at rest 5 s, then 10 s accelerating straight ahead, then 5 s at a steady
speed) with ideal sensors: every truth the generator states can then be checked exactly against
what the generator did to the streams, and in the estimators' own conventions.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from pipeline.core.motion import mounting_from_specific_force
from pipeline.field_log import (
    FieldLogDraws,
    field_log_from_sim,
    gyro_bias_in_channel,
    mounting_truth_deg,
    rot_zyx,
    sensor_latencies_s,
    write_field_log,
)
from pipeline.frames import FLU_TO_FRD, G

BIAS = 0.01  # rad/s on the IMU's FRD z


@pytest.fixture(scope="module")
def fake_run():
    """1 kHz truth, 100 Hz IMU, 50 Hz speed, no misalignment drawn."""
    t = np.arange(20_000, dtype=np.int64) * 1_000_000  # 20 s at 1 kHz
    ts = t * 1e-9
    a_fwd = np.where((ts >= 5) & (ts < 15), 1.0, 0.0)
    v = np.cumsum(a_fwd) * 1e-3
    truth = SimpleNamespace(
        t_ns=t,
        x=np.cumsum(v) * 1e-3,  # north
        y=np.zeros(t.size),
        psi=np.zeros(t.size),
        speed=v,
        gyro=np.zeros((t.size, 3)),
    )
    idx = np.arange(0, t.size, 10)
    # FRD specific force: forward acceleration along x, gravity's reaction up (−z).
    f = np.column_stack([a_fwd[idx], np.zeros(idx.size), np.full(idx.size, -G)])
    w = np.zeros((idx.size, 3))
    w[:, 2] = BIAS
    spd_idx = np.arange(0, t.size, 20)
    return SimpleNamespace(
        truth=truth,
        imu={"t_ns": t[idx], "gyro": w, "accel": f},
        speed={"t_ns": t[spd_idx], "speed": v[spd_idx]},
        drawn={"imu_mounting_rotvec_rad": [0.0, 0.0, 0.0]},
        imu_idx=idx,
    )


@pytest.fixture(scope="module")
def sim_cfg(default_config):
    return default_config["simulation"]


@pytest.mark.parametrize("rpy", [(3.0, -2.0, 0.0), (0.5, 0.3, 137.0), (-1.0, 4.0, -95.0)])
def test_applied_mounting_is_what_the_estimator_recovers_from_noise_free_vectors(
    fake_run, sim_cfg, rpy
):
    log = field_log_from_sim(fake_run, sim_cfg, FieldLogDraws(mounting_rpy_deg=rpy))
    tr = log.truth
    # A phone flat at any yaw: the estimator's yaw is the forward axis seen from the sensor,
    # minus the sensor's yaw on the vehicle (small tilts barely move it).
    assert tr["mounting_yaw_deg"] == pytest.approx(-rpy[2], abs=0.2)
    # The rest (gravity) gives roll and pitch; the accelerating straight gives yaw.
    t = log.imu["t_ns"] * 1e-9
    rest = [(0, int(np.searchsorted(t, 4.9)))]
    dv = np.interp(t, fake_run.truth.t_ns * 1e-9, np.gradient(fake_run.truth.speed, 1e-3))
    m = mounting_from_specific_force(log.imu["accel"], rest, dv, t > 0, min_stretches=1)
    assert m is not None
    assert m.roll_deg == pytest.approx(tr["mounting_roll_deg"], abs=1e-9)
    assert m.pitch_deg == pytest.approx(tr["mounting_pitch_deg"], abs=1e-9)
    assert m.yaw_deg == pytest.approx(tr["mounting_yaw_deg"], abs=1e-6)
    # The rotation the estimator applies is the true one.
    np.testing.assert_allclose(m.rotation, tr["r_flu_from_sensor"], atol=1e-9)


def test_mounting_truth_convention_is_the_up_axis_tilt():
    """The estimator's angles are of the sensor-from-vehicle rotation: minus the drawn tilt
    (vehicle from sensor) to first order; exactly the up axis's tilt (tilt_deg)."""
    r, p, y = mounting_truth_deg(rot_zyx((2.0, -3.0, 40.0)))
    assert mounting_truth_deg(rot_zyx((2.0, -3.0, 0.0)))[:2] == pytest.approx((-2.0, 3.0), abs=0.01)
    # Yaw outermost (ZYX): the up axis in the sensor frame, and so roll and pitch, stay put.
    assert (r, p) == pytest.approx(mounting_truth_deg(rot_zyx((2.0, -3.0, 0.0)))[:2], abs=1e-12)
    assert y == pytest.approx(-40.0, abs=0.2)  # ... and the yaw is the forward axis's


def test_offsets_shift_the_stamps_by_the_stated_amount(fake_run, sim_cfg):
    d = FieldLogDraws(speed_offset_s=0.731, reference_offset_s=1.25, gnss_rate_hz=1.0)
    base = field_log_from_sim(fake_run, sim_cfg, FieldLogDraws(gnss_rate_hz=1.0))
    log = field_log_from_sim(fake_run, sim_cfg, d)
    assert np.all(log.speed["t_ns"] - base.speed["t_ns"] == 731_000_000)
    assert np.all(log.gnss["t_ns"] - base.gnss["t_ns"] == 1_250_000_000)
    np.testing.assert_array_equal(log.imu["t_ns"], base.imu["t_ns"])
    # The truths: minus the shift, plus the sensors' own latencies (IMU filter, speed window).
    lat_imu, lat_spd = sensor_latencies_s(sim_cfg)
    assert 0.001 < lat_imu < 0.01 and lat_spd == pytest.approx(0.025)
    assert log.truth["speed_offset_ns"] == round((lat_imu - lat_spd) * 1e9) - 731_000_000
    assert log.truth["reference_offset_ns"] == round(lat_imu * 1e9) - 1_250_000_000


@pytest.mark.parametrize("rate", [1.0, 10.0])
def test_gnss_rate_count_and_noise(fake_run, sim_cfg, rate):
    log = field_log_from_sim(fake_run, sim_cfg, FieldLogDraws(gnss_rate_hz=rate, gnss_noise_m=0.0))
    tg = log.gnss["t_ns"]
    assert np.all(np.diff(tg) == round(1e9 / rate))
    assert tg.size == int(19.99 * rate) + 1  # whole periods in 0 … 19.99 s
    tr = fake_run.truth
    np.testing.assert_allclose(log.gnss["north_m"], np.interp(tg, tr.t_ns, tr.x), atol=1e-9)
    noisy = field_log_from_sim(
        fake_run,
        sim_cfg,
        FieldLogDraws(gnss_rate_hz=rate, gnss_noise_m=2.0, gnss_noise_tau_s=0.0, seed=3),
    )
    err = noisy.gnss["east_m"] - log.gnss["east_m"]
    assert 1.0 < err.std() < 3.5


def test_speed_scale_rests_lean_and_bias_truths(fake_run, sim_cfg):
    d = FieldLogDraws(mounting_rpy_deg=(1.0, 2.0, 30.0), side_stand_lean_deg=12.0, speed_scale=0.97)
    log = field_log_from_sim(fake_run, sim_cfg, d)
    tr = log.truth
    # Reference over logged speed: 1/0.97, less the 25 ms the truth allows for the circuit's
    # window (the fake speed has none; at 1 m/s² over 10 s it reads 0.025 m/s ahead).
    assert tr["speed_scale"] == pytest.approx(1 / 0.97, rel=5e-3)
    assert tr["speed_scale"] < 1 / 0.97
    # The yaw-gyro bias through the mounting: FRD z of the sensor's bias.
    assert tr["gyro_bias_frd_z_rad_s"] == pytest.approx(BIAS, abs=1e-12)
    # ... and of the channel the true mounting makes; a mounting tipped 90° about the vehicle's
    # forward axis (left factor: vehicle axes) has its z on the vehicle's y and sees none of it.
    assert gyro_bias_in_channel(log, tr["r_flu_from_sensor"]) == pytest.approx(BIAS, abs=1e-12)
    r_off = rot_zyx((90.0, 0.0, 0.0)) @ np.asarray(tr["r_flu_from_sensor"])
    assert abs(gyro_bias_in_channel(log, r_off)) < 1e-3 * BIAS
    # Standing, the machine leans 12° about its forward axis (vehicle axes); moving, upright.
    r = np.asarray(tr["r_flu_from_sensor"])
    f_veh = log.imu["accel"] @ r.T
    rest = log.trajectory["speed"] < 0.05
    lean = np.degrees(np.arctan2(-f_veh[rest, 1], f_veh[rest, 2]))
    assert lean == pytest.approx(np.full(rest.sum(), -12.0), abs=1e-9) or lean == pytest.approx(
        np.full(rest.sum(), 12.0), abs=1e-9
    )
    moving = ~rest
    assert np.abs(f_veh[moving, 1]).max() < 1e-9
    # Trimmed: the log starts and ends moving.
    trimmed = field_log_from_sim(fake_run, sim_cfg, FieldLogDraws(trim_rests=True))
    assert trimmed.trajectory["speed"].min() > 2.0 - 0.02
    assert trimmed.speed["t_ns"][0] >= trimmed.imu["t_ns"][0]
    assert trimmed.gnss["t_ns"][-1] <= trimmed.imu["t_ns"][-1]


def test_written_log_reads_back_with_the_three_topics(fake_run, sim_cfg, tmp_path):
    from pipeline.io.mcap import read_topic

    d = FieldLogDraws(mounting_rpy_deg=(0.0, 0.0, 90.0), speed_offset_s=0.2, gnss_noise_m=0.5)
    log = field_log_from_sim(fake_run, sim_cfg, d)
    p = tmp_path / "field.mcap"
    write_field_log(p, log)
    imu = read_topic(p, "/phone/imu")
    spd = read_topic(p, "/bike/speed")
    fix = read_topic(p, "/phone/fix")
    np.testing.assert_array_equal(imu.t_ns, log.imu["t_ns"])
    np.testing.assert_allclose(imu.columns["linear_acceleration"], log.imu["accel"])
    np.testing.assert_array_equal(spd.t_ns, log.speed["t_ns"])
    np.testing.assert_allclose(spd.columns["linear"][:, 0], log.speed["speed_mps"])
    assert fix.t_ns.size == log.gnss["t_ns"].size
    assert np.all(np.abs(fix.columns["latitude"] - 57.7) < 0.01)
    from pipeline.io.mcap import McapIngestError

    with pytest.raises(McapIngestError, match="topic not present"):
        read_topic(p, "/truth/odom")


def test_flu_to_frd_is_its_own_inverse():
    # The generator relies on it (FLU ↔ FRD both ways by the same matrix).
    np.testing.assert_array_equal(FLU_TO_FRD @ FLU_TO_FRD, np.eye(3))
