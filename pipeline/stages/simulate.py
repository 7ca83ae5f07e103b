"""Stage ``simulate``: write one simulated run as a ROS 2 MCAP (the default campaign's raw data).

Topics: ``sensor_msgs/msg/Imu`` at the IMU rate (REP-103 FLU), speed as
``geometry_msgs/msg/TwistStamped`` (twist.linear.x) at the speed-sensor rate, and the truth as
``nav_msgs/msg/Odometry`` (ENU pose with the full attitude, so roll is in the orientation).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pipeline import __version__
from pipeline.campaign import survey_from_config, vehicle_params
from pipeline.frames import FLU_TO_FRD, G, euler_ned_to_quat_enu_flu
from pipeline.io import cdr
from pipeline.io.mcap_ros2 import Channel, write_ros2_mcap
from pipeline.sim.route import add_wander, block_route
from pipeline.sim.sensors import (
    ACCEL_IMU300CC,
    GYRO_IMU300CC,
    SpeedSensorModel,
    corrupt_triad,
    wheel_speed,
)
from pipeline.sim.vehicle import RiderParams, Truth, simulate_truth

TRUTH_RATE_HZ = 1000.0


def simulate_run_truth(
    run: dict[str, Any], survey_cfg: dict[str, Any], sim: dict[str, Any], t0_ns: int
) -> Truth:
    """Vehicle truth at 1 kHz for one configured run."""
    survey = survey_from_config(survey_cfg)
    spec = run["simulate"]
    rng = np.random.default_rng(np.random.SeedSequence([spec["seed"], 0]))
    route = block_route(
        survey,
        run["direction"],
        laps=spec["laps"],
        start_along_m=run["start"]["along_m"],
        lane_offset_m=sim["lane_offset_m"],
        corner_radius_m=max(survey.corner_radius_m, 8.0),
        transition_m=sim["corner_transition_m"],
    )
    route = add_wander(route, rng, sim["wander_m"], 60.0)
    rider = RiderParams(
        cruise_speed_mps=spec["cruise_speed_mps"],
        max_lateral_accel_mps2=sim["max_lateral_accel_g"] * G,
        rest_start_s=spec["rest_start_s"],
        rest_end_s=spec["rest_end_s"],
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
    truth = simulate_run_truth(run, survey_cfg, sim, t0_ns)
    seed = run["simulate"]["seed"]
    rng_imu = np.random.default_rng(np.random.SeedSequence([seed, 1]))
    rng_speed = np.random.default_rng(np.random.SeedSequence([seed, 2]))
    step = round(TRUTH_RATE_HZ / sim["imu_rate_hz"])
    idx = np.arange(0, truth.t_ns.size, step)
    imu_rate = TRUTH_RATE_HZ / step
    gyro_frd = corrupt_triad(rng_imu, truth.gyro[idx], imu_rate, GYRO_IMU300CC)
    accel_frd = corrupt_triad(rng_imu, truth.specific_force[idx], imu_rate, ACCEL_IMU300CC)
    t_imu = truth.t_ns[idx]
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
    speed_model = SpeedSensorModel()
    v_meas = wheel_speed(
        rng_speed,
        truth.speed,
        truth.rolling_radius,
        sim["wheel_radius_rear_m"],
        TRUTH_RATE_HZ,
        speed_model,
    )
    sidx = np.arange(3, truth.t_ns.size, round(TRUTH_RATE_HZ / speed_model.rate_hz))
    ns = sidx.size
    speed_rows = cdr.encode(
        "geometry_msgs/msg/TwistStamped",
        frame_id="base_link",
        stamp_ns=truth.t_ns[sidx],
        linear=np.column_stack([v_meas[sidx], np.zeros(ns), np.zeros(ns)]),
        angular=np.zeros((ns, 3)),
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
    channels = [
        Channel(topics["imu"], "sensor_msgs/msg/Imu", imu_rows, t_imu + 2_000_000),
        Channel(
            topics["speed"],
            "geometry_msgs/msg/TwistStamped",
            speed_rows,
            truth.t_ns[sidx] + 5_000_000,
        ),
    ]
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
    )
