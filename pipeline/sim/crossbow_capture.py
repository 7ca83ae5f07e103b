"""Write a simulated run as a raw Crossbow IMU300CC serial capture plus a companion speed log.

Capture (bytes, what a host logging the serial port would store)::

    [version string, e.g. b"IMU300CC-100 SIM 1.0$"]   reply to 'v' (optional)
    [b"C"]                                            ack of 'c' (scaled mode, optional)
    18-byte scaled-mode packets, continuous mode     :func:`pipeline.io.crossbow.encode_crossbow`

Packet rate: 100 Hz by default. The IMU300CC's continuous-mode rate is unverified (crossbow doc
§2: the AHRS400 manages ≤ 70 Hz with larger packets and on-board attitude computation; the
38400-baud 8N1 wire carries at most 213 18-byte packets/s). 100 Hz keeps the link under half
loaded, gives a timer step of 12 658 ticks (well inside the 65 536-tick wrap) and matches the
pipeline's default ``imu_rate_hz``. Samples are exactly periodic on the IMU clock; the count-down
timer (0.79 µs/tick) starts at a random value and stamps each sample
(:func:`pipeline.io.crossbow.timer_for_times`).

Companion log (:mod:`pipeline.io.companion_log`, clock ``host``): host time =
IMU time (decoder convention: 0 at the first packet) + ``clock_offset_ns``, so that
``estimate_clock_offset`` should return ``clock_offset_ns``. ``log_kind="speed"``: the output of
:func:`pipeline.sim.wheel_sensor.wheel_speed_circuit`. ``log_kind="wheel_ticks"``: one row per rear-wheel
pulse (the thesis's t_i, Appendix E), cumulative count 1, 2, …, stamped to ``host_resolution_ns``.

Reproducible: every random draw comes from ``rng`` through two spawned child generators (IMU,
speed), so the same seed gives the same bytes.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.io.companion_log import write_companion_log
from pipeline.io.crossbow import DEFAULT_TICK_S, encode_crossbow, timer_for_times
from pipeline.sim.imu_sensor import IMU300CC, Imu300ccModel, simulate_imu
from pipeline.sim.wheel_sensor import (
    SPEED_CIRCUIT_DEFAULT,
    SpeedCircuitModel,
    wheel_speed_circuit,
    wheel_tick_times,
)

__all__ = ["DEFAULT_IMU_RATE_HZ", "DEFAULT_VERSION", "CrossbowRun", "write_crossbow_run"]

DEFAULT_IMU_RATE_HZ = 100.0
DEFAULT_VERSION = "IMU300CC-100 SIM 1.0$"


@dataclass
class CrossbowRun:
    """What was written, for checking: IMU sample times (s, truth clock), model outputs, log."""

    t_imu_s: NDArray
    gyro: NDArray  # rad/s, IMU axes (quantised)
    accel: NDArray  # m/s², IMU axes
    temperature_c: NDArray
    counts: dict[str, NDArray]
    timer: NDArray  # uint16
    header_bytes: int  # bytes before the first packet
    log_t_ns: NDArray  # host clock
    log_values: NDArray
    log_kind: str


def write_crossbow_run(
    out_capture: str | os.PathLike[str],
    out_log: str | os.PathLike[str],
    t_s: ArrayLike,
    gyro_frd: ArrayLike,
    f_frd: ArrayLike,
    speed: ArrayLike,
    rolling_radius: ArrayLike,
    rng: np.random.Generator,
    model: Imu300ccModel = IMU300CC,
    clock_offset_ns: int = 0,
    log_kind: str = "speed",
    *,
    imu_rate_hz: float = DEFAULT_IMU_RATE_HZ,
    speed_model: SpeedCircuitModel = SPEED_CIRCUIT_DEFAULT,
    ack: bool = True,
    version: str | None = DEFAULT_VERSION,
    tick_s: float = DEFAULT_TICK_S,
    host_resolution_ns: int = 1000,
    imu_input: tuple[ArrayLike, ArrayLike] | None = None,
) -> CrossbowRun:
    """Simulate the IMU and the speed sensor from truth arrays and write both files.

    ``t_s`` (n,) are truth times (s, any uniform rate ≥ the IMU rate, e.g. 1 kHz), ``gyro_frd`` and
    ``f_frd`` (n, 3) body rates and specific force (FRD), ``speed`` the rear contact-point speed
    and ``rolling_radius`` ρ = r₁ + r₂ cos φ (eq. E.1), as in :class:`pipeline.sim.vehicle.Truth`.
    IMU samples are taken every 1/``imu_rate_hz`` from ``t_s[0]``. ``imu_input`` is what the
    IMU's sampler sees at those times, (body rate, specific force) each (n_imu, 3) FRD, e.g. the
    anti-aliased truth plus vibration of :func:`pipeline.campaign_sim.imu_sampler_input`; None:
    the truth linearly interpolated (no anti-alias filter, no vibration).
    """
    if log_kind not in ("speed", "wheel_ticks"):
        raise ValueError(f"log_kind must be 'speed' or 'wheel_ticks', not {log_kind!r}")
    t = np.asarray(t_s, dtype=np.float64)
    g = np.asarray(gyro_frd, dtype=np.float64)
    f = np.asarray(f_frd, dtype=np.float64)
    v = np.asarray(speed, dtype=np.float64)
    rho = np.broadcast_to(np.asarray(rolling_radius, dtype=np.float64), t.shape)
    rng_imu, rng_speed = rng.spawn(2)

    n_imu = int(np.floor((t[-1] - t[0]) * imu_rate_hz + 1e-9)) + 1
    t_imu = t[0] + np.arange(n_imu) / imu_rate_hz
    if imu_input is None:
        g_i = np.column_stack([np.interp(t_imu, t, g[:, k]) for k in range(3)])
        f_i = np.column_stack([np.interp(t_imu, t, f[:, k]) for k in range(3)])
    else:
        g_i, f_i = (np.asarray(x, dtype=np.float64) for x in imu_input)
        if g_i.shape != (n_imu, 3) or f_i.shape != (n_imu, 3):
            raise ValueError(f"imu_input must be two ({n_imu}, 3) arrays at the IMU times")
    gyro, accel, temp, counts = simulate_imu(rng_imu, t_imu, g_i, f_i, model)
    timer_start = int(rng_imu.integers(0, 65536))
    timer = timer_for_times(t_imu - t_imu[0], tick_s, start=timer_start)
    packets = encode_crossbow(counts["gyro"], counts["accel"], counts["temperature"], timer)
    head = (version.encode("ascii") if version else b"") + (b"C" if ack else b"")
    with open(out_capture, "wb") as fh:
        fh.write(head + packets)

    def host_ns(ts: NDArray) -> NDArray:
        ns = np.rint((ts - t_imu[0]) * 1e9 / host_resolution_ns).astype(np.int64)
        return ns * host_resolution_ns + int(clock_offset_ns)

    if log_kind == "speed":
        t_out, v_out = wheel_speed_circuit(rng_speed, t, v, rho, speed_model)
        log_t, log_v = host_ns(t_out), v_out
        write_companion_log(out_log, "speed", log_t, log_v)
    else:
        inc = speed_model.increment_rad
        th0 = float(rng_speed.uniform(0.0, inc))
        ticks = wheel_tick_times(
            t, v, rho, inc, theta0_rad=th0, rng=rng_speed, jitter_s=speed_model.jitter_s
        )
        log_t = host_ns(ticks)
        log_v = np.arange(1, ticks.size + 1, dtype=np.int64)
        write_companion_log(out_log, "wheel_ticks", log_t, log_v, increment_rad=inc)
    return CrossbowRun(
        t_imu_s=t_imu,
        gyro=gyro,
        accel=accel,
        temperature_c=temp,
        counts=counts,
        timer=timer,
        header_bytes=len(head),
        log_t_ns=log_t,
        log_values=np.asarray(log_v),
        log_kind=log_kind,
    )
