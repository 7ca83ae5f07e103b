"""Real-like logs from the simulator, with the true value of every estimate that carries a ±.

A real log is not the simulator's: the phone is mounted at any angle (flat in a holder at any
yaw, upright on the bars), the machine leans on its side stand wherever it stands, each stream
is stamped on a clock of its own, the reference is a GNSS receiver at 1 or 10 Hz with metres of
noise, the speed reads a few per cent off and the logger may start and stop while moving.
:func:`field_log` takes one configured run through :func:`pipeline.campaign_sim.
simulate_run_in_memory` and applies a :class:`FieldLogDraws` to its streams;
:func:`write_field_log` writes the result as the ROS 2 MCAP a phone logger would (no truth
topic), so ``motonav init`` and the stages run on it as on a real log.

The :attr:`FieldLog.truth` values are what the log contains, computed from the simulated data
(the simulator draws its own mounting error, speed calibration, gyro bias, drift and wheel radii
per run, none of which the draws state), in the conventions of the estimators that report them:

* ``mounting_roll_deg`` / ``mounting_pitch_deg``: :func:`pipeline.core.motion.tilt_deg` of the
  vehicle's up axis in the sensor frame; ``mounting_yaw_deg``: the vehicle's forward axis in
  the levelled sensor frame, from sensor x towards sensor y, i.e. minus the sensor's yaw on
  the vehicle (what
  :func:`pipeline.core.motion.mounting_from_specific_force` measures).
* ``speed_offset_ns`` / ``reference_offset_ns``: added to the stream's stamps, puts its content
  on the IMU's (:func:`pipeline.stages.alignment.estimate_clock_offsets`). Besides the stamp
  shift drawn, the content of each stream lags its stamp by the sensor's own latency: the IMU's
  anti-alias filter (its group delay at low frequency) and the speed circuit's averaging window
  (half its length: the speed is a mean over the window ending at the stamp, eq. E.2 averaged).
* ``gyro_bias_frd_z_rad_s``: the mean over the log of the logged yaw rate (rotated to FRD body
  axes by the true mounting) minus the true body rate: the turn-on bias, its drift and the
  scale-factor error times the mean turn rate.
* ``speed_scale``: the true ground speed (of the track the GNSS samples) over the logged speed,
  the median over motion, each on its own content time (the condition stage's
  ``scale_reference_over_speed``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pipeline.frames import FLU_TO_FRD

#: Ground speed [m/s] above which a sample is "moving" for the truths (and ``trim_rests``).
MOVING_MPS = 2.0
#: Truth speed [m/s] below which the machine stands (on its side stand, when leant).
STANDING_MPS = 0.05


@dataclass(frozen=True)
class FieldLogDraws:
    """What is done to a simulated run to make it a field log (all drawn by the caller).

    ``mounting_rpy_deg``: the sensor frame relative to the vehicle's (FLU, ZYX: yaw about up,
    pitch, roll), on top of the simulator's own small misalignment. ``side_stand_lean_deg``:
    the machine leant about its forward axis wherever it stands (positive: left side down, a
    left side stand). ``speed_offset_s`` / ``reference_offset_s``: each stream's stamps minus
    the IMU clock's truth. ``gnss_rate_hz``: 1 or 10; ``gnss_noise_m``: horizontal 1σ per axis
    (a first-order Gauss-Markov error of correlation time ``gnss_noise_tau_s``; 0: white). A
    receiver's position error is mostly slow (multipath, atmosphere: tens of seconds), and
    white metres at 10 Hz would be a velocity noise no receiver's filter lets through.
    ``speed_scale``: multiplies the logged speed. ``trim_rests``: the logger starts and
    stops while moving (no rest in the log). ``seed``: the GNSS noise's stream.
    """

    mounting_rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    side_stand_lean_deg: float = 0.0
    speed_offset_s: float = 0.0
    reference_offset_s: float = 0.0
    gnss_rate_hz: float = 10.0
    gnss_noise_m: float = 0.0
    gnss_noise_tau_s: float = 0.0
    speed_scale: float = 1.0
    trim_rests: bool = False
    seed: int = 0


@dataclass
class FieldLog:
    """The streams as a phone logger records them, and the truths (see the module docstring).

    ``imu``: ``t_ns``, ``gyro`` [rad/s], ``accel`` [m/s², specific force] in sensor FLU axes as
    a ROS Imu carries them; ``speed``: ``t_ns``, ``speed_mps``; ``gnss``: ``t_ns``, ``north_m``,
    ``east_m`` (local tangent plane of the simulated site). ``truth`` holds the true estimates
    and ``trajectory`` the true track on the IMU clock (``t_ns``, ``x`` north, ``y`` east,
    ``yaw`` [rad], ``speed`` [m/s], ``body_rate_frd`` [rad/s]) for scoring.
    """

    imu: dict[str, NDArray]
    speed: dict[str, NDArray]
    gnss: dict[str, NDArray]
    truth: dict[str, Any]
    trajectory: dict[str, NDArray] = field(default_factory=dict)


def rot_zyx(rpy_deg: tuple[float, float, float]) -> NDArray:
    """R = Rz(yaw)·Ry(pitch)·Rx(roll) from (roll, pitch, yaw) [deg]."""
    r, p, y = np.deg2rad(np.asarray(rpy_deg, dtype=np.float64))
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rz @ ry @ rx


def mounting_truth_deg(r_flu_from_sensor: NDArray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [deg] of a mounting as the estimator defines them (module docstring)."""
    from pipeline.core.motion import _rot_taking, tilt_deg

    r = np.asarray(r_flu_from_sensor, dtype=np.float64)
    up_s, fwd_s = r.T @ [0.0, 0.0, 1.0], r.T @ [1.0, 0.0, 0.0]
    roll, pitch = tilt_deg(up_s)
    f_l = _rot_taking(up_s / np.linalg.norm(up_s), np.array([0.0, 0.0, 1.0])) @ fwd_s
    return roll, pitch, float(np.degrees(np.arctan2(f_l[1], f_l[0])))


def sensor_latencies_s(sim: dict[str, Any]) -> tuple[float, float]:
    """(IMU, speed) content latency [s] behind the stamp: the anti-alias filter's group delay at
    0.2 Hz (the band the clock estimators correlate in) and half the speed circuit's window."""
    from scipy import signal

    from pipeline.campaign import speed_circuit_model
    from pipeline.campaign_sim import TRUTH_RATE_HZ, vibration_params

    vp = vibration_params(sim, {"wheel_radius_rear_m": sim["wheel_radius_rear_m"]})
    b, a = signal.butter(vp.anti_alias_order, vp.anti_alias_hz, fs=TRUTH_RATE_HZ)
    _, gd = signal.group_delay((b, a), w=[0.2], fs=TRUTH_RATE_HZ)
    return float(gd[0]) / TRUTH_RATE_HZ, 0.5 * speed_circuit_model(sim).window_s


def field_log(
    run: dict[str, Any], survey: dict[str, Any], sim: dict[str, Any], draws: FieldLogDraws
) -> FieldLog:
    """One configured run (``runs.<id>``, ``survey``, ``simulation`` sections) as a field log."""
    from pipeline.campaign_sim import simulate_run_in_memory

    return field_log_from_sim(simulate_run_in_memory(run, survey, sim), sim, draws)


def _kept(t_ns: NDArray, a: int, b: int) -> NDArray[np.bool_]:
    return (t_ns >= a) & (t_ns <= b)


def field_log_from_sim(r: Any, sim: dict[str, Any], draws: FieldLogDraws) -> FieldLog:
    """A :class:`pipeline.campaign_sim.SimRun` made a field log by ``draws`` (see the module)."""
    from pipeline.sim.imu_sensor import rotvec_to_matrix

    tr = r.truth
    t_imu = np.asarray(r.imu["t_ns"], dtype=np.int64)
    v_imu = tr.speed[r.imu_idx]
    # The simulator's IMU axes are FRD up to its drawn misalignment R_b_s; as FLU (a ROS log's
    # axes) that is FLU_TO_FRD·R_b_s·FLU_TO_FRD, and the drawn mounting M comes on top:
    # vehicle FLU ← sensor FLU is R = R_sim·M, so data in the final axes are Mᵀ·(sim sensor).
    r_sim = FLU_TO_FRD @ rotvec_to_matrix(r.drawn["imu_mounting_rotvec_rad"]) @ FLU_TO_FRD
    m = rot_zyx(draws.mounting_rpy_deg)
    r_true = r_sim @ m
    accel = (r.imu["accel"] @ FLU_TO_FRD.T) @ m
    gyro = (r.imu["gyro"] @ FLU_TO_FRD.T) @ m
    if draws.side_stand_lean_deg:
        # Standing, the whole machine is leant about its forward axis: the specific force
        # (gravity, at rest) turns with it, the gyro's bias stays in the sensor's axes.
        lean = rot_zyx((draws.side_stand_lean_deg, 0.0, 0.0))
        lean_s = r_true.T @ lean @ r_true
        at_rest = v_imu < STANDING_MPS
        accel[at_rest] = accel[at_rest] @ lean_s.T
    a, b = int(t_imu[0]), int(t_imu[-1])
    if draws.trim_rests:
        moving = np.flatnonzero(v_imu > MOVING_MPS)
        a, b = int(t_imu[moving[0]]), int(t_imu[moving[-1]])
    ki = _kept(t_imu, a, b)
    t_spd = np.asarray(r.speed["t_ns"], dtype=np.int64)
    ks = _kept(t_spd, a, b)
    u = np.asarray(r.speed["speed"], dtype=np.float64)[ks] * draws.speed_scale
    gnss = _gnss(tr, a, b, draws)
    lat_imu, lat_spd = sensor_latencies_s(sim)
    d_spd = round(draws.speed_offset_s * 1e9)
    d_ref = round(draws.reference_offset_s * 1e9)
    truth = {
        **dict(
            zip(
                ("mounting_roll_deg", "mounting_pitch_deg", "mounting_yaw_deg"),
                mounting_truth_deg(r_true),
                strict=True,
            )
        ),
        "speed_offset_ns": round((lat_imu - lat_spd) * 1e9) - d_spd,
        "reference_offset_ns": round(lat_imu * 1e9) - d_ref,
        "gyro_bias_frd_z_rad_s": _gyro_bias_truth(gyro[ki], r_true, tr.gyro[r.imu_idx][ki]),
        "speed_scale": _scale_truth(tr, t_spd[ks] - round(lat_spd * 1e9), u),
        "r_flu_from_sensor": r_true.tolist(),
        "sim_drawn": r.drawn,
    }
    gnss["t_ns"] = gnss["t_ns"] + d_ref
    ti = t_imu[ki]
    return FieldLog(
        imu={"t_ns": ti, "gyro": gyro[ki], "accel": accel[ki]},
        speed={"t_ns": t_spd[ks] + d_spd, "speed_mps": u},
        gnss=gnss,
        truth=truth,
        trajectory={
            "t_ns": ti,
            "x": tr.x[r.imu_idx][ki],
            "y": tr.y[r.imu_idx][ki],
            "yaw": tr.psi[r.imu_idx][ki],
            "speed": v_imu[ki],
            "body_rate_frd": tr.gyro[r.imu_idx][ki],
        },
    )


def gyro_bias_in_channel(log: FieldLog, r_flu_from_sensor: Any) -> float:
    """The yaw-gyro bias of the channel a mounting ``r_flu_from_sensor`` makes: the mean over
    the log of the logged rate minus the true body rate, both in sensor axes, projected on that
    mounting's FRD z. With the true mounting it is ``truth["gyro_bias_frd_z_rad_s"]``; with an
    estimated one it is what the condition stage can see and remove from the channel it works
    on (a mounting's own error is the mounting's ±, not the bias's)."""
    r_true = np.asarray(log.truth["r_flu_from_sensor"], dtype=np.float64)
    w_true_s = (log.trajectory["body_rate_frd"] @ FLU_TO_FRD.T) @ r_true  # (R_trueᵀ ω_flu)ᵀ
    err = (log.imu["gyro"] - w_true_s) @ np.asarray(r_flu_from_sensor, np.float64).T
    return float(-np.mean(err[:, 2]))


def _gnss(tr: Any, a: int, b: int, draws: FieldLogDraws) -> dict[str, NDArray]:
    """Fixes at ``gnss_rate_hz`` on whole periods of the true clock within [a, b], white noise."""
    period = round(1e9 / draws.gnss_rate_hz)
    tg = np.arange(-(-a // period) * period, b + 1, period, dtype=np.int64)
    tt = tr.t_ns.astype(np.float64)
    rng = np.random.default_rng(np.random.SeedSequence([draws.seed, 7]))
    z = rng.standard_normal((tg.size, 2))
    if draws.gnss_noise_tau_s > 0:
        # Stationary AR(1) at the fix rate: x_k = a x_(k-1) + sqrt(1 - a²) z_k keeps var 1.
        a_ = float(np.exp(-period * 1e-9 / draws.gnss_noise_tau_s))
        from scipy.signal import lfilter

        z[0] /= np.sqrt(1 - a_**2)  # starts stationary: lfilter's first output is z[0]·sqrt(1-a²)
        z = lfilter([np.sqrt(1 - a_**2)], [1.0, -a_], z, axis=0)
    noise = z * draws.gnss_noise_m
    return {
        "t_ns": tg,
        "north_m": np.interp(tg, tt, tr.x) + noise[:, 0],
        "east_m": np.interp(tg, tt, tr.y) + noise[:, 1],
    }


def _gyro_bias_truth(gyro_sensor_flu: NDArray, r_true: NDArray, body_rate_frd: NDArray) -> float:
    """Mean of the logged yaw rate (FRD z through the true mounting) minus the true one."""
    w_frd_z = -(gyro_sensor_flu @ r_true.T)[:, 2]
    return float(np.mean(w_frd_z - body_rate_frd[:, 2]))


def _scale_truth(tr: Any, t_content_ns: NDArray, u_logged: NDArray) -> float | None:
    """Median over motion of the truth track's ground speed over the logged speed."""
    ts = tr.t_ns.astype(np.float64) * 1e-9
    g = np.hypot(np.gradient(tr.x, ts), np.gradient(tr.y, ts))
    v = np.interp(t_content_ns.astype(np.float64) * 1e-9, ts, g)
    ok = (v > 1.5) & (u_logged > 1.0)
    return float(np.median(v[ok] / u_logged[ok])) if ok.sum() > 10 else None


def write_field_log(
    path: str | os.PathLike[str],
    log: FieldLog,
    origin: tuple[float, float, float] = (57.7, 11.97, 20.0),
) -> None:
    """The log as a phone logger's ROS 2 MCAP: ``/phone/imu`` (sensor_msgs/msg/Imu),
    ``/bike/speed`` (geometry_msgs/msg/TwistStamped) and ``/phone/fix``
    (sensor_msgs/msg/NavSatFix, the local plane placed at ``origin`` (lat, lon [deg], alt [m]))."""
    from pipeline.io.geodesy import enu_to_geodetic
    from pipeline.io.mcap import Channel, write_ros2_mcap
    from pipeline.io.ros2 import cdr

    ti, ts, tg = log.imu["t_ns"], log.speed["t_ns"], log.gnss["t_ns"]
    imu_rows = cdr.encode(
        "sensor_msgs/msg/Imu",
        stamp_ns=ti,
        angular_velocity=log.imu["gyro"],
        linear_acceleration=log.imu["accel"],
    )
    spd_rows = cdr.encode(
        "geometry_msgs/msg/TwistStamped",
        stamp_ns=ts,
        linear=np.column_stack([log.speed["speed_mps"], np.zeros((ts.size, 2))]),
        angular=np.zeros((ts.size, 3)),
    )
    enu = np.column_stack([log.gnss["east_m"], log.gnss["north_m"], np.zeros(tg.size)])
    lat, lon, alt = enu_to_geodetic(enu, *origin)
    fix_rows = cdr.encode(
        "sensor_msgs/msg/NavSatFix",
        stamp_ns=tg,
        status=np.zeros(tg.size, np.int8),
        latitude=lat,
        longitude=lon,
        altitude=alt,
    )
    write_ros2_mcap(
        path,
        [
            Channel("/phone/imu", "sensor_msgs/msg/Imu", imu_rows, ti),
            Channel("/bike/speed", "geometry_msgs/msg/TwistStamped", spd_rows, ts),
            Channel("/phone/fix", "sensor_msgs/msg/NavSatFix", fix_rows, tg),
        ],
    )
