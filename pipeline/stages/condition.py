"""Stage ``condition``: filter, find rest intervals, remove gyro bias, put speed on the IMU clock.

Writes the ``signals`` table and a JSON summary (bias, rest intervals, filter) for the report.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.core.conditioning import (
    bias_from_interval,
    butter_lowpass,
    initial_stationary_interval,
    intervals_from_mask,
    sample_rate_hz,
    stationary_mask,
)
from pipeline.io.tables import read_table, write_table


def condition_run(
    imu_path: str | Path,
    speed_path: str | Path,
    out_signals: str | Path,
    out_json: str | Path,
    params: dict[str, Any],
) -> None:
    """``params`` is the ``condition`` config section."""
    imu, imu_meta = read_table(imu_path, "imu")
    spd, spd_meta = read_table(speed_path, "speed")
    t = imu["t_ns"]
    if t.size < 10 or spd["t_ns"].size < 2:
        raise ValueError(
            f"{imu_path}: too few IMU ({t.size}) or speed ({spd['t_ns'].size}) samples to condition"
        )
    fs = sample_rate_hz(t)
    lp = params["lowpass"]
    st = params["stationary"]
    gyro = np.column_stack([imu[f"gyro_{a}"] for a in "xyz"])
    accel = np.column_stack([imu[f"accel_{a}"] for a in "xyz"])
    # Speed onto the IMU clock: linear interpolation, held at the ends (no extrapolation).
    u_raw = np.interp(t.astype(np.float64), spd["t_ns"].astype(np.float64), spd["speed_mps"])
    gyro_f = butter_lowpass(gyro, fs, lp["cutoff_hz"], lp["order"])
    accel_f = butter_lowpass(accel, fs, lp["cutoff_hz"], lp["order"])
    # Ringing of the filter at a stop must not make a stopped wheel roll backwards.
    u_f = np.maximum(butter_lowpass(u_raw, fs, lp["cutoff_hz"], lp["order"]), 0.0)

    slow = np.abs(u_raw) <= st["speed_threshold_mps"]
    # Gyro activity relative to the rate seen while slow, so a large turn-on bias does not hide rest.
    ref = np.median(gyro_f[slow], axis=0) if slow.any() else np.zeros(3)
    activity = np.linalg.norm(gyro_f - ref, axis=1)
    mask = stationary_mask(
        u_raw,
        activity,
        speed_threshold=st["speed_threshold_mps"],
        gyro_threshold=st["gyro_threshold_rad_s"],
    )
    intervals = intervals_from_mask(mask, t, st["min_duration_s"])
    try:
        first = initial_stationary_interval(intervals, int(t[0]), st["max_start_s"])
    except ValueError as e:
        raise ValueError(f"{imu_path}: {e}") from None
    bias = bias_from_interval(gyro, first, st["trim_s"], fs)
    gyro_c = gyro_f - bias
    stationary = np.zeros(t.size, bool)
    for iv in intervals:
        stationary[iv.start : iv.stop] = True
    cols = {"t_ns": t, "speed_mps": u_f, "stationary": stationary}
    cols.update({f"gyro_{a}": gyro_c[:, i] for i, a in enumerate("xyz")})
    cols.update({f"accel_{a}": accel_f[:, i] for i, a in enumerate("xyz")})
    summary = {
        "sample_rate_hz": fs,
        "lowpass": {"type": "butterworth, zero-phase (sosfiltfilt)", **lp},
        "gyro_bias_rad_s": bias.tolist(),
        "bias_interval": {
            "start_s": (first.t_start_ns - int(t[0])) * 1e-9,
            "stop_s": (first.t_stop_ns - int(t[0])) * 1e-9,
        },
        "stationary_intervals_s": [
            [(iv.t_start_ns - int(t[0])) * 1e-9, (iv.t_stop_ns - int(t[0])) * 1e-9]
            for iv in intervals
        ],
        "inputs": {"imu": imu_meta["provenance"], "speed": spd_meta["provenance"]},
    }
    write_table(
        out_signals,
        "signals",
        cols,
        {
            "stage": "condition",
            **{k: summary[k] for k in ("lowpass", "gyro_bias_rad_s", "bias_interval")},
            "imu_source_sha256": imu_meta["provenance"].get("source_sha256"),
        },
    )
    Path(out_json).write_text(json.dumps(summary, indent=1, sort_keys=True) + "\n")
