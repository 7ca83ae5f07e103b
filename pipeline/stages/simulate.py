"""Stage ``simulate``: write one simulated run as a ROS 2 MCAP (the default campaign's raw data).

Topics: ``sensor_msgs/msg/Imu`` at the IMU rate (REP-103 FLU; the full IMU300CC error model of
:mod:`pipeline.sim.imu_sensor`, mounting misalignment and warm-up drift included), speed as
``geometry_msgs/msg/TwistStamped`` (twist.linear.x) from the pulse-counting wheel-speed circuit,
rear-wheel ticks as ``motonav_msgs/msg/WheelTicks`` (one message per tick, eq. E.1 radius), and
the truth as ``nav_msgs/msg/Odometry`` (ENU pose with the full attitude, so roll is in the
orientation).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pipeline import __version__
from pipeline.campaign import (
    imu_model,
    speed_circuit_model,
    start_pose,
    survey_from_config,
    vehicle_params,
)
from pipeline.frames import FLU_TO_FRD, G, euler_ned_to_quat_enu_flu
from pipeline.io import cdr
from pipeline.io.mcap_ros2 import Channel, write_ros2_mcap
from pipeline.progress import Progress
from pipeline.sim.imu_sensor import simulate_imu
from pipeline.sim.route import add_wander, block_route, figure_eight_route, weave_route
from pipeline.sim.vehicle import RiderParams, Truth, simulate_truth
from pipeline.sim.wheel_sensor import wheel_speed_circuit, wheel_tick_times

TRUTH_RATE_HZ = 1000.0


def simulate_run_truth(
    run: dict[str, Any], survey_cfg: dict[str, Any], sim: dict[str, Any], t0_ns: int
) -> Truth:
    """Vehicle truth at 1 kHz for one configured run."""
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
    route = add_wander(route, rng, sim["wander_m"], 60.0)
    rider = RiderParams(
        cruise_speed_mps=spec["cruise_speed_mps"],
        max_lateral_accel_mps2=sim["max_lateral_accel_g"] * G,
        rest_start_s=spec["rest_start_s"],
        rest_end_s=spec["rest_end_s"],
        stops_m=tuple(sim["stops"]),
        stop_s=sim["stop_s"],
    )
    return simulate_truth(route, vehicle_params(sim), rider, fs_hz=TRUTH_RATE_HZ, t0_ns=t0_ns)


def simulate_run(
    out_path: str | Path,
    run_id: str,
    run: dict[str, Any],
    survey_cfg: dict[str, Any],
    sim: dict[str, Any],
    topics: dict[str, Any],
    t0_ns: int,
) -> None:
    """Simulate ``run`` and write it to ``out_path``; byte-identical for the same inputs."""
    if "simulate" not in run:
        raise ValueError(f"runs.{run_id}: no 'simulate' section")
    if "along_m" not in (run.get("start") or {}):
        raise ValueError(f"runs.{run_id}.start.along_m is needed to place a simulated run")
    # Steps: truth, IMU, speed and ticks, messages encoded, then the MCAP written (1 step).
    progress = Progress(f"simulate {run_id}", 5)
    truth = simulate_run_truth(run, survey_cfg, sim, t0_ns)
    progress.update()
    seed = run["simulate"]["seed"]
    rng_imu = np.random.default_rng(np.random.SeedSequence([seed, 1]))
    rng_speed = np.random.default_rng(np.random.SeedSequence([seed, 2]))
    step = round(TRUTH_RATE_HZ / sim["imu_rate_hz"])
    idx = np.arange(0, truth.t_ns.size, step)
    t_imu = truth.t_ns[idx]
    t_s = (truth.t_ns - truth.t_ns[0]) * 1e-9
    # The IMU's own axes are the body FRD axes up to its mounting misalignment (not corrected by
    # the pipeline, as on a real bike); the message carries them as FLU, a 180° turn about x.
    gyro_frd, accel_frd, _, _ = simulate_imu(
        rng_imu, t_s[idx], truth.gyro[idx], truth.specific_force[idx], imu_model(sim)
    )
    progress.update()
    n = idx.size
    quat_zero = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    orient_cov = np.zeros((n, 9))
    orient_cov[:, 0] = -1.0  # REP-145: orientation not provided
    imu_rows = cdr.encode(
        "sensor_msgs/msg/Imu",
        frame_id="imu_link",
        stamp_ns=t_imu,
        orientation=quat_zero,
        orientation_covariance=orient_cov,
        angular_velocity=gyro_frd @ FLU_TO_FRD.T,
        linear_acceleration=accel_frd @ FLU_TO_FRD.T,
    )
    circuit = speed_circuit_model(sim)
    t_v, v_meas = wheel_speed_circuit(rng_speed, t_s, truth.speed, truth.rolling_radius, circuit)
    t_speed = truth.t_ns[0] + np.round(t_v * 1e9).astype(np.int64)
    ns = t_speed.size
    speed_rows = cdr.encode(
        "geometry_msgs/msg/TwistStamped",
        frame_id="base_link",
        stamp_ns=t_speed,
        linear=np.column_stack([v_meas, np.zeros(ns), np.zeros(ns)]),
        angular=np.zeros((ns, 3)),
    )
    # Rear-wheel ticks: the same tone ring as the speed circuit, time-stamped to 1 µs.
    t_tick = wheel_tick_times(
        t_s, truth.speed, truth.rolling_radius, circuit.increment_rad, resolution_s=1e-6
    )
    t_tick_ns = truth.t_ns[0] + np.round(t_tick * 1e9).astype(np.int64)
    progress.update()
    tick_rows = cdr.encode(
        "motonav_msgs/msg/WheelTicks",
        frame_id="rear_wheel",
        stamp_ns=t_tick_ns,
        count=np.arange(1, t_tick_ns.size + 1, dtype=np.uint32),
        increment_rad=np.full(t_tick_ns.size, circuit.increment_rad),
    )
    tt = truth.take(idx)
    odom_rows = cdr.encode(
        "nav_msgs/msg/Odometry",
        frame_id="map",
        child_frame_id="base_link",
        stamp_ns=t_imu,
        position=np.column_stack([tt.y, tt.x, np.zeros(n)]),  # ENU: east, north, up
        orientation=euler_ned_to_quat_enu_flu(tt.psi, tt.phi, tt.theta),
        linear=np.column_stack([tt.speed, np.zeros(n), np.zeros(n)]),
        angular=tt.gyro @ FLU_TO_FRD.T,
    )
    progress.update()
    channels = [
        Channel(topics["imu"], "sensor_msgs/msg/Imu", imu_rows, t_imu + 2_000_000),
        Channel(topics["speed"], "geometry_msgs/msg/TwistStamped", speed_rows, t_speed + 5_000_000),
    ]
    if topics.get("wheel_ticks"):
        channels.append(
            Channel(
                topics["wheel_ticks"],
                "motonav_msgs/msg/WheelTicks",
                tick_rows,
                t_tick_ns + 1_000_000,
            )
        )
    if topics.get("reference"):
        channels.append(
            Channel(topics["reference"], "nav_msgs/msg/Odometry", odom_rows, t_imu + 1_000_000)
        )
    Path(out_path).parent.mkdir(parents=True, exist_ok=True)
    write_ros2_mcap(
        out_path,
        channels,
        metadata={
            "generator": f"motonav {__version__} pipeline.stages.simulate",
            "run": run_id,
            "seed": str(seed),
            "direction": run["direction"],
        },
        progress=lambda done, total: progress.update(k=4 + done / total),
    )
    progress.done()


def simulate_crossbow(
    out_capture: str | Path,
    out_log: str | Path,
    run_id: str,
    run: dict[str, Any],
    survey_cfg: dict[str, Any],
    sim: dict[str, Any],
    t0_ns: int,
) -> None:
    """Simulate ``run`` as a raw Crossbow IMU300CC serial capture plus its companion speed log.

    The capture carries 18-byte scaled-mode packets with the count-down timer (IMU axes: x
    forward, y right, z down); the log is on a host clock offset from the IMU clock by
    ``simulate.clock_offset_s`` (what ingest estimates, or is told).
    """
    from pipeline.sim.crossbow_capture import write_crossbow_run

    spec = run["simulate"]
    truth = simulate_run_truth(run, survey_cfg, sim, t0_ns)
    rng = np.random.default_rng(np.random.SeedSequence([spec["seed"], 3]))
    t_s = (truth.t_ns - truth.t_ns[0]) * 1e-9
    Path(out_capture).parent.mkdir(parents=True, exist_ok=True)
    write_crossbow_run(
        out_capture,
        out_log,
        t_s,
        truth.gyro,
        truth.specific_force,
        truth.speed,
        truth.rolling_radius,
        rng,
        imu_model(sim),
        clock_offset_ns=round(spec["clock_offset_s"] * 1e9),
        log_kind=spec["companion"],
        imu_rate_hz=sim["imu_rate_hz"],
        speed_model=speed_circuit_model(sim),
    )
