"""Stage ``simulate``: write one simulated run as a ROS 2 MCAP (the default campaign's raw data).

The arrays come from :func:`pipeline.campaign_sim.simulate_run_in_memory`; this stage only
encodes them. Topics: ``sensor_msgs/msg/Imu`` at the IMU rate (REP-103 FLU; the full IMU300CC error model of
:mod:`pipeline.sim.imu_sensor`, mounting misalignment and warm-up drift included), speed as
``geometry_msgs/msg/TwistStamped`` (twist.linear.x) from the pulse-counting wheel-speed circuit,
rear-wheel ticks as ``motonav_msgs/msg/WheelTicks`` (one message per tick, eq. E.1 radius), and
the truth as ``nav_msgs/msg/Odometry`` (ENU pose with the full attitude, so roll is in the
orientation). The per-run draws (the truth kept from the estimator) are the MCAP metadata
record ``motonav`` key ``sim_truth`` (JSON), for reports only.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from pipeline import __version__
from pipeline.campaign import imu_model, speed_circuit_model
from pipeline.frames import FLU_TO_FRD, euler_ned_to_quat_enu_flu
from pipeline.io.mcap import CdrColumns, Channel, write_ros2_mcap
from pipeline.progress import Progress
from pipeline.sim.effects import Effects
from pipeline.stages.registry import RUN_PARAMS, Arg, Param, Stage

__all__ = ["simulate_crossbow", "simulate_run"]

# pipeline.campaign_sim (the simulator: scipy.signal, numba, ~1.5 s to import) is imported where a
# run is simulated, not here: the Snakefile reads every stage's parameters through this module
# (pipeline.stages.registry), and a no-op rerun should not pay for the simulator.


#: Truth fields the MCAP does not carry, released once the IMU's input is built (memory).
_NOT_WRITTEN = ("specific_force", "lean", "lat_accel", "camber", "grade", "route_s")


def _messages(sim_run: Any, sim: dict[str, Any]) -> tuple[CdrColumns, ...]:
    """The run's ROS 2 messages as columns the writer encodes a block at a time: IMU,
    speed (TwistStamped), rear-wheel ticks, and the truth as Odometry (the reference)."""
    truth, idx = sim_run.truth, sim_run.imu_idx
    t_imu = sim_run.imu["t_ns"]
    gyro_frd, accel_frd = sim_run.imu["gyro"], sim_run.imu["accel"]
    n = idx.size
    orient_cov = np.zeros(9)
    orient_cov[0] = -1.0  # REP-145: orientation not provided
    # The IMU's own axes are the body FRD axes up to its mounting misalignment (not corrected by
    # the pipeline, as on a real bike); the message carries them as FLU, a 180° turn about x.
    # Messages are encoded a block at a time by the writer (CdrColumns): memory stays a few
    # columns per sample, whatever the log's length.
    imu_rows = CdrColumns(
        "sensor_msgs/msg/Imu",
        n,
        {
            "stamp_ns": t_imu,
            "orientation": np.array([0.0, 0.0, 0.0, 1.0]),
            "orientation_covariance": orient_cov,
            "angular_velocity": lambda i: gyro_frd[i] @ FLU_TO_FRD.T,
            "linear_acceleration": lambda i: accel_frd[i] @ FLU_TO_FRD.T,
        },
        frame_id="imu_link",
    )
    t_speed, v_meas = sim_run.speed["t_ns"], sim_run.speed["speed"]
    speed_rows = CdrColumns(
        "geometry_msgs/msg/TwistStamped",
        t_speed.size,
        {
            "stamp_ns": t_speed,
            "linear": lambda i: np.column_stack([v_meas[i], np.zeros((i.size, 2))]),
            "angular": np.zeros(3),
        },
        frame_id="base_link",
    )
    # Rear-wheel ticks: the same tone ring as the speed circuit, time-stamped to 1 µs.
    t_tick_ns = sim_run.ticks_ns
    increment = 2.0 * np.pi / sim["speed_circuit"]["pulses_per_rev"]
    tick_rows = CdrColumns(
        "motonav_msgs/msg/WheelTicks",
        t_tick_ns.size,
        {
            "stamp_ns": t_tick_ns,
            "count": lambda i: (i + 1).astype(np.uint32),
            "increment_rad": np.float64(increment),
        },
        frame_id="rear_wheel",
    )

    # The truth at the IMU samples, row by row as the writer asks (never copied whole).
    def at(field):
        return lambda i: getattr(truth, field)[idx[i]]

    odom_rows = CdrColumns(
        "nav_msgs/msg/Odometry",
        n,
        {
            "stamp_ns": t_imu,
            # ENU: east, north, up
            "position": lambda i: np.column_stack([at("y")(i), at("x")(i), -at("z")(i)]),
            "orientation": lambda i: euler_ned_to_quat_enu_flu(
                at("psi")(i), at("phi")(i), at("theta")(i)
            ),
            "linear": lambda i: np.column_stack([at("speed")(i), np.zeros((i.size, 2))]),
            "angular": lambda i: at("gyro")(i) @ FLU_TO_FRD.T,
        },
        frame_id="map",
        child_frame_id="base_link",
    )
    return imu_rows, speed_rows, tick_rows, odom_rows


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
    from pipeline.campaign_sim import simulate_run_in_memory

    sim_run = simulate_run_in_memory(
        run,
        survey_cfg,
        sim,
        t0_ns,
        progress=lambda f: progress.update(k=2 * f),
        release=_NOT_WRITTEN,
    )
    progress.update(k=2)
    seed = run["simulate"]["seed"]
    t_imu, t_speed, t_tick_ns = sim_run.imu["t_ns"], sim_run.speed["t_ns"], sim_run.ticks_ns
    imu_rows, speed_rows, tick_rows, odom_rows = _messages(sim_run, sim)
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
            # Truth kept from the estimator (issue #16 item 2): for reports only, read by no
            # ingest/condition/navigate code.
            "sim_truth": json.dumps(sim_run.drawn, sort_keys=True),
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
    # The drawn machine and road as in simulate_run, and the same IMU input conditioning (the
    # IMU's anti-alias filter over truth plus vibration, per ``simulation.effects``); only the
    # IMU's own error draw comes from the Crossbow stream [seed, 3].
    from pipeline.campaign_sim import (
        draw_run,
        imu_indices,
        imu_sampler_input,
        simulate_run_truth,
    )

    drawn = draw_run(run, sim)
    truth = simulate_run_truth(run, survey_cfg, sim, t0_ns, drawn)
    imu_in = imu_sampler_input(truth, sim, drawn, spec["seed"], imu_indices(truth, sim))
    model = imu_model(sim)
    if not Effects.from_config(sim.get("effects")).sensor_errors:
        model = model.noiseless()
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
        model,
        clock_offset_ns=round(spec["clock_offset_s"] * 1e9),
        log_kind=spec["companion"],
        imu_rate_hz=sim["imu_rate_hz"],
        speed_model=replace(
            speed_circuit_model(sim),
            calibrated_radius_m=drawn["wheel_radius_rear_m"]
            * (1 + drawn["speed_calibration_error"]),
        ),
        imu_input=imu_in,
    )


# --------------------------------------------------------------------------------------------
# Stage contracts (pipeline.stages.registry)
# --------------------------------------------------------------------------------------------
def _t0_ns(cfg: dict[str, Any], run_id: str | None) -> int:
    """A simulated run's clock epoch: ``simulation.epoch_ns`` plus one hour per run before it."""
    from pipeline.runs import run_index

    return cfg["simulation"]["epoch_ns"] + run_index(cfg, run_id) * 3_600_000_000_000


_SIM_PARAMS = (*RUN_PARAMS, Param("simulation", dict, "simulation"))

STAGES = (
    Stage(
        name="simulate",
        help="write a simulated run as ROS 2 MCAP",
        outputs=(Arg("--out"),),
        params=(
            *_SIM_PARAMS,
            Param("topics", dict, "ingest.topics"),
            Param("t0_ns", int, _t0_ns, per_run=True),
        ),
        call=lambda a, p: simulate_run(
            a.out, p["run_id"], p["run"], p["survey"], p["simulation"], p["topics"], p["t0_ns"]
        ),
    ),
    Stage(
        name="simulate-crossbow",
        help="write a simulated run as a Crossbow serial capture plus companion log",
        outputs=(Arg("--out"), Arg("--out-log")),
        params=(
            *_SIM_PARAMS,
            Param("topics", dict, "ingest.topics"),
            Param("t0_ns", int, _t0_ns, per_run=True),
        ),
        call=lambda a, p: simulate_crossbow(
            a.out, a.out_log, p["run_id"], p["run"], p["survey"], p["simulation"], p["t0_ns"]
        ),
    ),
)
