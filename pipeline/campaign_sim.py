"""One configured run simulated in memory: truth, IMU, speed, ticks and the drawn machine.

Entry point for studies (issue #16 item 4)::

    from pipeline.campaign_sim import simulate_run_in_memory
    sim = simulate_run_in_memory(run_cfg, survey_cfg, sim_cfg)   # validated config dicts
    sim.truth            # vehicle truth at 1 kHz (pipeline.sim.vehicle.Truth)
    sim.imu              # {"t_ns", "gyro", "accel"}: IMU300CC output, IMU axes (FRD), SI
    sim.speed            # {"t_ns", "speed"}: wheel-speed circuit output [m/s]
    sim.ticks_ns         # rear-wheel tick times [ns]
    sim.drawn            # the per-run truth kept from the estimator (JSON-able dict)

``sim_cfg["effects"]`` switches effects off one at a time (:class:`pipeline.sim.effects.Effects`);
every random draw is made whatever the switches say, in a fixed order from its own seeded
stream, so switching one effect off leaves every other draw unchanged. Nothing is written; the
``simulate`` stage (:mod:`pipeline.stages.simulate`) encodes the same arrays into an MCAP.

Truth kept from the estimator (issue #16 item 2). Per run, from ``SeedSequence([seed, 4])``, in
this order: rear tyre radius, front and rear crown radius, CoM height (``simulation.draws``
sigmas about the catalogue values the config states, ``machine_draws``), the speed circuit's
calibration error (the circuit is calibrated on a radius (1 + ε)·R_true, ε ~ N(0, σ_cal)), the
start heading error (the rider starts at the side's direction + δψ₀ and corrects it) and the
rider's lean ratio. The IMU mounting misalignment (σ = ``simulation.imu.misalignment_deg`` per
axis) is the first draw of the IMU stream ``[seed, 1]``. With ``sensor_errors`` off the IMU is
ideal, the circuit is calibrated on the true radius and δψ₀ = 0. The drawn values are recorded
(``drawn``; the MCAP's ``sim_truth`` metadata record) for reports only.

Random streams: ``[seed, 0]`` route wander, ``[seed, 1]`` IMU, ``[seed, 2]`` speed circuit,
``[seed, 3]`` Crossbow capture, ``[seed, 4]`` draws, ``[seed, 5]`` road, ``[seed, 6]`` vibration.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pipeline.campaign import imu_model, speed_circuit_model, start_pose, survey_from_config
from pipeline.frames import G
from pipeline.sim.effects import Effects
from pipeline.sim.imu_sensor import draw_imu_errors, simulate_imu
from pipeline.sim.road import block_road
from pipeline.sim.route import add_wander, block_route, figure_eight_route, weave_route
from pipeline.sim.vehicle import RiderParams, Truth, VehicleParams, simulate_truth
from pipeline.sim.vibration import VibrationParams, imu_input
from pipeline.sim.wheel_sensor import wheel_speed_circuit, wheel_tick_times

TRUTH_RATE_HZ = 1000.0

__all__ = [
    "TRUTH_RATE_HZ",
    "SimRun",
    "draw_run",
    "imu_indices",
    "imu_sampler_input",
    "simulate_run_in_memory",
    "simulate_run_truth",
]


@dataclass
class SimRun:
    truth: Truth
    imu: dict[str, NDArray]
    speed: dict[str, NDArray]
    ticks_ns: NDArray[np.int64]
    drawn: dict[str, Any]
    imu_idx: NDArray[np.int64]  # truth samples at the IMU times


def _effects(sim: dict[str, Any]) -> Effects:
    return Effects.from_config(sim.get("effects"))


def draw_run(run: dict[str, Any], sim: dict[str, Any]) -> dict[str, float]:
    """The per-run draws of ``SeedSequence([seed, 4])`` (fixed order; switches applied after)."""
    fx = _effects(sim)
    d = sim.get("draws") or {}
    rng = np.random.default_rng(np.random.SeedSequence([run["simulate"]["seed"], 4]))
    z = rng.standard_normal(7)
    m = 1.0 if fx.machine_draws else 0.0
    se = 1.0 if fx.sensor_errors else 0.0
    r_rear = sim["wheel_radius_rear_m"] * (1 + m * d.get("tyre_radius_sigma", 0.005) * z[0])
    return {
        "wheel_radius_rear_m": float(r_rear),
        "crown_radius_front_m": float(
            sim["crown_radius_front_m"] * (1 + m * d.get("crown_radius_sigma", 0.1) * z[1])
        ),
        "crown_radius_rear_m": float(
            sim["crown_radius_rear_m"] * (1 + m * d.get("crown_radius_sigma", 0.1) * z[2])
        ),
        "com_height_m": float(sim["com_height_m"] + m * d.get("com_height_sigma_m", 0.02) * z[3]),
        "speed_calibration_error": float(se * d.get("speed_calibration_sigma", 0.015) * z[4]),
        "start_heading_error_rad": float(
            se * np.deg2rad(d.get("start_heading_sigma_deg", 1.0)) * z[5]
        ),
        "rider_lean_ratio": float(
            (d.get("rider_lean_ratio_mean", 0.0) + d.get("rider_lean_ratio_sigma", 0.3) * z[6])
            if fx.rider_lean
            else 0.0
        ),
    }


def _route(run: dict[str, Any], survey_cfg: dict[str, Any], sim: dict[str, Any]):
    survey = survey_from_config(survey_cfg)
    spec = run["simulate"]
    rng = np.random.default_rng(np.random.SeedSequence([spec["seed"], 0]))
    kind = spec["route"]
    if kind == "block":
        route = block_route(
            survey,
            run["direction"],
            laps=spec["laps"],
            start_along_m=run["start"]["along_m"],
            lane_offset_m=sim["lane_offset_m"],
            corner_radius_m=max(survey.corner_radius_m, 8.0),
            transition_m=sim["corner_transition_m"],
        )
    else:  # laid out from the run's start pose; scored against its truth rather than the block
        p0 = start_pose(run, survey)
        if kind == "figure_eight":
            route = figure_eight_route(
                spec["radius_m"], spec["laps"], x0=p0.x, y0=p0.y, psi0=p0.psi
            )
        else:
            length = spec["laps"] * spec["wavelength_m"]
            route = weave_route(
                spec["amplitude_m"], spec["wavelength_m"], length, x0=p0.x, y0=p0.y, psi0=p0.psi
            )
    return survey, add_wander(route, rng, sim["wander_m"], 60.0)


def simulate_run_truth(
    run: dict[str, Any],
    survey_cfg: dict[str, Any],
    sim: dict[str, Any],
    t0_ns: int,
    drawn: dict[str, float] | None = None,
    progress: Callable[[float], None] | None = None,
) -> Truth:
    """Vehicle truth at 1 kHz for one configured run (the drawn machine, the road, the rider);
    ``progress(fraction)`` along the rider's loop."""
    fx = _effects(sim)
    drawn = drawn if drawn is not None else draw_run(run, sim)
    spec = run["simulate"]
    survey, route = _route(run, survey_cfg, sim)
    road = None
    road_spec = sim.get("road") or {}
    if fx.road and route.side is not None:
        rng_road = np.random.default_rng(np.random.SeedSequence([spec["seed"], 5]))
        road = block_road(route, run["direction"], survey, road_spec, rng_road)
    rider = RiderParams(
        cruise_speed_mps=spec["cruise_speed_mps"],
        # A run may corner harder than the campaign's rider (a second speed range in the turns).
        max_lateral_accel_mps2=spec.get("max_lateral_accel_g", sim["max_lateral_accel_g"]) * G,
        rest_start_s=spec["rest_start_s"],
        rest_end_s=spec["rest_end_s"],
        stops_m=tuple(sim["stops"]),
        stop_s=sim["stop_s"],
        heading_error_rad=drawn["start_heading_error_rad"],
        **(sim.get("rider") or {}),
    )
    vp = vehicle_params_drawn(sim, drawn)
    return simulate_truth(
        route, vp, rider, fs_hz=TRUTH_RATE_HZ, t0_ns=t0_ns, effects=fx, road=road, progress=progress
    )


def vehicle_params_drawn(sim: dict[str, Any], drawn: dict[str, float]) -> VehicleParams:
    """The simulated machine: the config's vehicle with the per-run draws."""
    extra = {}
    if "imu_lever_arm_m" in sim:
        extra["imu_lever_arm_m"] = tuple(float(v) for v in sim["imu_lever_arm_m"])
    return VehicleParams(
        com_height_m=drawn["com_height_m"],
        crown_radius_front_m=drawn["crown_radius_front_m"],
        crown_radius_rear_m=drawn["crown_radius_rear_m"],
        wheel_radius_rear_m=drawn["wheel_radius_rear_m"],
        sideslip_per_g_rad=sim["sideslip_per_g_rad"],
        rider_lean_ratio=drawn["rider_lean_ratio"],
        **extra,
    )


def vibration_params(sim: dict[str, Any], drawn: dict[str, float]) -> VibrationParams:
    v = dict(sim.get("vibration") or {})
    for k in (
        "engine_accel_mps2",
        "engine_gyro_rad_s",
        "road_accel_rms_mps2",
        "road_gyro_rms_rad_s",
    ):
        if k in v:
            v[k] = tuple(float(x) for x in v[k])
    if "road_band_hz" in v:
        v["road_band_hz"] = tuple(float(x) for x in v["road_band_hz"])
    aa = (sim.get("imu") or {}).get("anti_alias_hz")
    if aa is not None:
        v["anti_alias_hz"] = float(aa)
    return VibrationParams(wheel_radius_m=drawn["wheel_radius_rear_m"], **v)


def imu_indices(truth: Truth, sim_cfg: dict[str, Any]) -> NDArray[np.int64]:
    """The truth samples at which the IMU samples: every ``TRUTH_RATE_HZ / imu_rate_hz``-th."""
    ratio = TRUTH_RATE_HZ / sim_cfg["imu_rate_hz"]
    step = round(ratio)
    if abs(ratio - step) > 1e-9:
        raise ValueError(f"simulation.imu_rate_hz must divide {TRUTH_RATE_HZ:g} Hz")
    return np.arange(0, truth.t_ns.size, step)


def imu_sampler_input(
    truth: Truth,
    sim_cfg: dict[str, Any],
    drawn: dict[str, float],
    seed: int,
    imu_idx: NDArray[np.int64],
) -> tuple[NDArray, NDArray]:
    """What the IMU's sampler sees at the truth samples ``imu_idx``: (body rate, specific force),
    each (n, 3) FRD, the IMU's anti-alias filter over the rigid-body truth plus, with
    ``effects.vibration``, the engine and road vibration (:func:`pipeline.sim.vibration.imu_input`)
    of stream ``[seed, 6]`` at the drawn wheel radius. Shared by the MCAP and the Crossbow paths,
    so both IMUs see the same conditioned input for the same run.
    """
    fx = _effects(sim_cfg)
    rng_vib = np.random.default_rng(np.random.SeedSequence([seed, 6]))
    t_s = (truth.t_ns - truth.t_ns[0]) * 1e-9
    return imu_input(
        t_s,
        truth.gyro,
        truth.specific_force,
        truth.speed,
        imu_idx,
        vibration_params(sim_cfg, drawn),
        rng_vib if fx.vibration else None,
    )


def simulate_run_in_memory(
    run_cfg: dict[str, Any],
    survey_cfg: dict[str, Any],
    sim_cfg: dict[str, Any],
    t0_ns: int = 0,
    progress: Callable[[float], None] | None = None,
    release: tuple[str, ...] = (),
) -> SimRun:
    """Simulate one run without writing anything (see the module docstring); ``progress``
    (fraction) along the vehicle truth, most of the time a run takes.

    ``release``: truth fields set to None once the IMU's input has been built from them (the
    simulate stage keeps only what it writes: 8 B a sample each, ~30 MB per field per hour at
    1 kHz, which is what holds a long run's peak under its budget)."""
    fx = _effects(sim_cfg)
    drawn = draw_run(run_cfg, sim_cfg)
    truth = simulate_run_truth(run_cfg, survey_cfg, sim_cfg, t0_ns, drawn, progress)
    seed = run_cfg["simulate"]["seed"]
    rng_imu = np.random.default_rng(np.random.SeedSequence([seed, 1]))
    rng_speed = np.random.default_rng(np.random.SeedSequence([seed, 2]))
    idx = imu_indices(truth, sim_cfg)
    t_s = (truth.t_ns - truth.t_ns[0]) * 1e-9
    w_in, f_in = imu_sampler_input(truth, sim_cfg, drawn, seed, idx)
    for name in release:
        setattr(truth, name, None)
    model = imu_model(sim_cfg)
    errors = draw_imu_errors(rng_imu, model)  # the unit: drawn first, whatever the switches
    if not fx.sensor_errors:
        model = model.noiseless()
        errors = draw_imu_errors(np.random.default_rng(0), model)
    gyro, accel, _, _ = simulate_imu(rng_imu, t_s[idx], w_in, f_in, model, errors=errors)
    circuit = speed_circuit_model(sim_cfg)
    r_true = drawn["wheel_radius_rear_m"]
    circuit = replace(
        circuit, calibrated_radius_m=r_true * (1.0 + drawn["speed_calibration_error"])
    )
    t_v, v_meas = wheel_speed_circuit(rng_speed, t_s, truth.speed, truth.rolling_radius, circuit)
    t_tick = wheel_tick_times(
        t_s, truth.speed, truth.rolling_radius, circuit.increment_rad, resolution_s=1e-6
    )
    t0 = int(truth.t_ns[0])
    rv = _rotvec(errors.r_body_imu)
    drawn = {
        **drawn,
        "speed_calibrated_radius_m": float(circuit.calibrated_radius_m),
        "imu_mounting_rotvec_rad": [float(v) for v in rv],
        "gyro_turn_on_bias_rad_s": [float(v) for v in errors.gyro.bias],
        "accel_turn_on_bias_mps2": [float(v) for v in errors.accel.bias],
        "gyro_scale_factor": [float(v) for v in errors.gyro.scale],
        "effects": {k: bool(v) for k, v in vars(fx).items()},
        "catalogue": {
            k: float(sim_cfg[k])
            for k in (
                "wheel_radius_rear_m",
                "crown_radius_front_m",
                "crown_radius_rear_m",
                "com_height_m",
            )
        },
    }
    return SimRun(
        truth=truth,
        imu={"t_ns": truth.t_ns[idx], "gyro": gyro, "accel": accel},
        speed={"t_ns": t0 + np.round(t_v * 1e9).astype(np.int64), "speed": v_meas},
        ticks_ns=t0 + np.round(t_tick * 1e9).astype(np.int64),
        drawn=drawn,
        imu_idx=idx,
    )


def _rotvec(r: NDArray) -> NDArray:
    """Rotation vector of a rotation matrix (log map)."""
    c = float(np.clip((np.trace(r) - 1) / 2, -1.0, 1.0))
    th = float(np.arccos(c))
    v = np.array([r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1]]) / 2
    return v if th < 1e-9 else v * th / np.sin(th)
