"""The simulated Crossbow path (stage ``simulate-crossbow``) conditions the IMU's input as the
MCAP path does: the IMU's anti-alias filter over truth plus engine and road vibration, per
``simulation.effects`` (issue #16 item 3)."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from pipeline.campaign_sim import simulate_run_in_memory
from pipeline.io.crossbow import read_crossbow
from pipeline.sim.imu_sensor import IMU300CC
from pipeline.stages.simulate import simulate_crossbow


def _short(cfg, **effects):
    run = copy.deepcopy(cfg["runs"]["cw1"])
    run["simulate"].update(
        laps=0.2, rest_start_s=4.0, rest_end_s=2.0, clock_offset_s=0.5, companion="speed"
    )
    sim = copy.deepcopy(cfg["simulation"])
    sim["effects"] = {**sim.get("effects", {}), **effects}
    return run, sim


def _crossbow(tmp_path, cfg, name, **effects):
    run, sim = _short(cfg, **effects)
    cap, log = tmp_path / f"{name}.bin", tmp_path / f"{name}.csv"
    simulate_crossbow(cap, log, "cw1", run, cfg["survey"], sim, 0)
    return read_crossbow(cap), run, sim


def test_crossbow_imu_sees_the_mcap_paths_input(tmp_path, default_config) -> None:
    """With the sensors ideal, the decoded Crossbow packets equal the MCAP path's IMU output to
    the packets' quantisation (1 LSB; both quantise the same analogue value, the one shared
    conditioning, so any stage one path skipped, anti-alias or vibration, would show as the
    vibration's ≳ 0.05 m/s² at rest, tens of LSB)."""
    cap, run, sim = _crossbow(tmp_path, default_config, "ideal", sensor_errors=False)
    mcap = simulate_run_in_memory(run, default_config["survey"], sim)
    assert len(cap) == mcap.imu["t_ns"].size
    assert np.max(np.abs(cap.gyro - mcap.imu["gyro"])) <= IMU300CC.gyro.lsb + 1e-12
    assert np.max(np.abs(cap.accel - mcap.imu["accel"])) <= IMU300CC.accel.lsb + 1e-12


def test_crossbow_vibration_only_when_on(tmp_path, default_config) -> None:
    """The idling engine shakes the Crossbow at rest (> 0.05 m/s² rms on z after the 50 Hz
    anti-alias filter, as on the MCAP path) only with ``effects.vibration`` on."""
    on, _, sim = _crossbow(tmp_path, default_config, "on", sensor_errors=False)
    off, _, _ = _crossbow(tmp_path, default_config, "off", sensor_errors=False, vibration=False)
    d = on.accel - off.accel
    rest = np.arange(len(on)) < 3.5 * sim["imu_rate_hz"]  # the first 3.5 s of the 4 s rest
    assert np.sqrt(np.mean(d[rest, 2] ** 2)) > 0.05
    # Off, at rest, the ideal unit reads gravity (the rigid-body truth) to a few LSB.
    assert np.std(off.accel[rest, 2]) < 3 * IMU300CC.accel.lsb
    assert np.mean(off.accel[rest, 2]) == pytest.approx(-9.81, abs=0.05)
