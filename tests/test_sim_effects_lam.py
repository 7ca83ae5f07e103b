"""``simulation.effects``: each switch off removes exactly its effect from the simulated truth."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.campaign import (
    SIM_EFFECTS,
    effect_overrides,
    imu_model,
    sim_effects,
    speed_circuit_model,
    survey_from_config,
    vehicle_params,
)
from pipeline.sim.effects import Effects
from pipeline.sim.route import block_route
from pipeline.sim.vehicle import RiderParams, roll_steady_toroidal, simulate_truth

SIM = {
    "com_height_m": 0.55,
    "crown_radius_front_m": 0.06,
    "crown_radius_rear_m": 0.09,
    "wheel_radius_rear_m": 0.32,
    "roll_natural_freq_rad_s": 5.0,
    "sideslip_per_g_rad": 0.09,
    "imu": {
        "gyro_turn_on_bias_deg_s": 0.5,
        "gyro_bias_instability_deg_h": 18.0,
        "gyro_bias_tau_s": 300.0,
        "gyro_arw_deg_rt_h": 1.5,
        "gyro_scale_factor_sigma": 0.002,
        "gyro_cross_axis_sigma": 0.001,
        "accel_turn_on_bias_mg": 10.0,
        "accel_bias_instability_mg": 1.2,
        "accel_vrw_mg_rt_hz": 0.5,
        "misalignment_deg": 0.5,
    },
    "speed_circuit": {
        "pulses_per_rev": 48,
        "rate_hz": 50.0,
        "window_s": 0.05,
        "residual_probability": 0.5,
        "residual_tau_s": 1.5,
    },
}


def _truth(**effects: bool):
    survey = survey_from_config(
        {"length_m": 167.0, "width_m": 124.0, "road_width_m": 7.3, "corner_radius_m": 10.0,
         "origin_en_m": [0.0, 0.0], "heading_deg": 90.0}
    )  # fmt: skip
    route = block_route(
        survey, "cw", laps=0.6, start_along_m=40.0, lane_offset_m=0.0, corner_radius_m=10.0,
        transition_m=4.0,
    )  # fmt: skip
    vp = vehicle_params({**SIM, "effects": effects})
    return simulate_truth(
        route,
        vp,
        RiderParams(rest_start_s=2.0, rest_end_s=2.0),
        fs_hz=200.0,
        effects=Effects.from_config(effects),
    )


def test_all_on_by_default_and_unknown_refused() -> None:
    assert sim_effects(SIM) == dict.fromkeys(SIM_EFFECTS, True)
    assert effect_overrides(SIM) == {"vehicle": {}, "ideal_sensors": False}
    with pytest.raises(ValueError, match="unknown"):
        sim_effects({"effects": {"sidesleep": False}})


def test_sideslip_off_body_yaw_is_the_path_heading() -> None:
    on, off = _truth(), _truth(sideslip=False)
    heading = np.unwrap(np.arctan2(np.gradient(off.y), np.gradient(off.x)))
    moving = off.speed > 1.0
    # The path is Euler-integrated at 200 Hz: the chords' central-difference heading is half a
    # step (ψ̇Δt/2 ≈ 2e-3 rad in the corners) off the heading itself.
    assert np.max(np.abs(np.unwrap(off.psi)[moving] - heading[moving])) < 4e-3
    assert np.max(np.abs(on.psi - off.psi)) > 0.01  # ~0.09 rad/g · 0.35 g


def test_lean_dynamics_off_is_the_steady_lean() -> None:
    tr = _truth(lean_dynamics=False)
    t_s = (tr.t_ns - tr.t_ns[0]) * 1e-9
    psi_dot_path = np.gradient(np.unwrap(np.arctan2(np.gradient(tr.y), np.gradient(tr.x))), t_s)
    steady = roll_steady_toroidal(tr.speed * psi_dot_path, 0.55, 0.075)
    inner = slice(50, -50)
    # Against the lean of the positions' own curvature (numerical differences: a few spikes of
    # ~2° where the curvature ramps), the steady lean fits to 0.3° RMS; the lagged lean misses
    # it by several times that.
    rms = np.sqrt(np.mean((tr.phi[inner] - steady[inner]) ** 2))
    lagged = _truth()
    rms_lag = np.sqrt(np.mean((lagged.phi[inner] - steady[inner]) ** 2))
    assert rms < np.deg2rad(0.3) and rms_lag > 3 * np.deg2rad(0.3)


def test_leaned_wheel_radius_off_rolls_on_the_upright_radius() -> None:
    on, off = _truth(), _truth(leaned_wheel_radius=False)
    np.testing.assert_array_equal(off.rolling_radius, 0.32)
    np.testing.assert_allclose(on.phi, off.phi)  # the lean itself is unchanged
    lean = np.abs(on.phi) > 0.3
    np.testing.assert_allclose(on.rolling_radius[lean], 0.32 - 0.09 * (1 - np.cos(on.phi[lean])))


def test_braking_pitch_off_leaves_only_the_crown_pitch() -> None:
    tr = _truth(braking_pitch=False)
    crown = (0.09 - 0.06) * (1 - np.cos(tr.phi)) / 1.41
    np.testing.assert_allclose(tr.theta, crown, atol=1e-12)
    assert np.max(np.abs(_truth().theta - crown)) > 1e-3


def test_sensor_errors_off_gives_ideal_sensors() -> None:
    off = {**SIM, "effects": {"sensor_errors": False}}
    m = imu_model(off)
    assert m.misalignment_sigma_rad == 0.0
    assert m.gyro.turn_on_bias_sigma == 0.0 and m.gyro.noise_density == 0.0
    assert m.accel.noise_density == 0.0
    c = speed_circuit_model(off)
    assert c.residual_probability == 0.0 and c.timer_resolution_s == 0.0
    assert c.calibration_error_sigma == 0.0 and c.calibrated_radius_m == 0.32
