"""Stage ``condition``: filter, find rest intervals, remove gyro bias, build the speed signals.

Writes the ``signals`` table (everything on the IMU clock) and a JSON summary for the report.

* Low-pass: zero-phase Butterworth on gyro, accelerometer and speed (Figs. 9, 10).
* Rest intervals: slow speed and little gyro activity, at least ``min_duration_s`` long.
* Gyro bias: ``initial`` = the mean over the initial rest interval (the thesis, Fig. 15 caption);
  ``interpolated`` = the mean over every rest interval, interpolated in time between them.
* Speed sources (all three are kept, ``speed_source`` picks the one the navigation uses):
  ``circuit`` = the logged speed with its residual reading at rest suppressed (Fig. 16);
  ``accel`` = the integrated forward accelerometer with the linear adjustment (Fig. 11);
  ``ticks`` = wheel ticks through E.3 with the nominal rolling radius.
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
from pipeline.core.velocity import (
    bias_from_rest_intervals,
    speed_from_accel,
    speed_from_ticks,
    suppress_residual_speed,
)
from pipeline.io.tables import read_table, write_table


def _rel_s(t: int, t0: int) -> float:
    return (t - t0) * 1e-9


def condition_run(
    imu_path: str | Path,
    speed_path: str | Path,
    out_signals: str | Path,
    out_json: str | Path,
    params: dict[str, Any],
    wheel_ticks_path: str | Path | None = None,
    wheel_radius_m: float = 0.32,
) -> None:
    """``params`` is the ``condition`` config section."""
    imu, imu_meta = read_table(imu_path, "imu")
    spd, spd_meta = read_table(speed_path, "speed")
    wt = read_table(wheel_ticks_path, "wheel_ticks")[0] if wheel_ticks_path else None
    try:
        cols, summary = condition_signals(imu, spd, wt, params, wheel_radius_m)
    except ValueError as e:
        raise ValueError(f"{imu_path}: {e}") from None
    summary["inputs"] = {"imu": imu_meta["provenance"], "speed": spd_meta["provenance"]}
    prov = {
        "stage": "condition",
        **{k: summary[k] for k in ("lowpass", "bias_method", "gyro_bias_rad_s", "speed_source")},
    }
    prov["imu_source_blake3"] = imu_meta["provenance"].get("source_blake3")
    write_table(out_signals, "signals", cols, prov)
    Path(out_json).write_text(json.dumps(summary, indent=1, sort_keys=True) + "\n")


def _lowpass_for(lp: dict[str, Any], signal: str) -> tuple[float, int]:
    """(cutoff, order) for one signal: its own ``lowpass.<signal>`` entries over the common ones."""
    own = lp.get(signal) or {}
    return float(own.get("cutoff_hz", lp["cutoff_hz"])), int(own.get("order", lp["order"]))


def condition_signals(
    imu: dict[str, np.ndarray],
    spd: dict[str, np.ndarray],
    wt: dict[str, np.ndarray] | None,
    params: dict[str, Any],
    wheel_radius_m: float,
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The ``signals`` columns and a summary from canonical imu / speed / wheel-tick columns."""
    t = imu["t_ns"]
    if t.size < 10 or spd["t_ns"].size < 2:
        raise ValueError(
            f"too few IMU ({t.size}) or speed ({spd['t_ns'].size}) samples to condition"
        )
    fs = sample_rate_hz(t)
    lp = params["lowpass"]
    st = params["stationary"]
    gyro = np.column_stack([imu[f"gyro_{a}"] for a in "xyz"])
    accel = np.column_stack([imu[f"accel_{a}"] for a in "xyz"])
    tf = t.astype(np.float64)
    # Speed onto the IMU clock: linear interpolation, held at the ends (no extrapolation).
    u_raw = np.interp(tf, spd["t_ns"].astype(np.float64), spd["speed_mps"])
    gyro_f = butter_lowpass(gyro, fs, *_lowpass_for(lp, "gyro"))
    accel_f = butter_lowpass(accel, fs, *_lowpass_for(lp, "accel"))
    # Ringing of the filter at a stop must not make a stopped wheel roll backwards.
    u_f = np.maximum(butter_lowpass(u_raw, fs, *_lowpass_for(lp, "speed")), 0.0)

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
    first = initial_stationary_interval(intervals, int(t[0]), st["max_start_s"])
    stationary = np.zeros(t.size, bool)
    for iv in intervals:
        stationary[iv.start : iv.stop] = True

    if params["bias"] == "initial":
        bias = bias_from_interval(gyro, first, st["trim_s"], fs)
        gyro_c = gyro_f - bias
        bias_summary: Any = bias.tolist()
    else:
        bias_t = bias_from_rest_intervals(t, gyro, intervals, st["trim_s"])
        gyro_c = gyro_f - bias_t
        bias_summary = [bias_from_interval(gyro, iv, st["trim_s"], fs).tolist() for iv in intervals]

    u_circuit = suppress_residual_speed(u_f, stationary)
    u_accel = speed_from_accel(t, accel_f[:, 0], stationary)
    source = params["speed_source"]
    if source == "circuit":
        u = u_circuit
    elif source == "accel":
        u = u_accel
    else:
        if wt is None or wt["t_ns"].size < 3:
            raise ValueError(
                "condition.speed_source = ticks, but the run has fewer than 3 wheel ticks"
            )
        t_v, v = speed_from_ticks(
            wt["t_ns"], float(wt["increment_rad"][0]), wheel_radius_m, formula="E.3"
        )
        u = np.interp(tf, t_v.astype(np.float64), v, left=0.0, right=0.0)
        u = suppress_residual_speed(u, stationary)

    cols = {
        "t_ns": t,
        "speed_mps": u,
        "speed_accel_mps": u_accel,
        "speed_circuit_mps": u_circuit,
        "stationary": stationary,
    }
    cols.update({f"gyro_{a}": gyro_c[:, i] for i, a in enumerate("xyz")})
    cols.update({f"accel_{a}": accel_f[:, i] for i, a in enumerate("xyz")})
    t0 = int(t[0])
    summary = {
        "sample_rate_hz": fs,
        "lowpass": {"type": "butterworth, zero-phase (sosfiltfilt)", **lp},
        "bias_method": params["bias"],
        "gyro_bias_rad_s": bias_summary,
        "bias_interval": {
            "start_s": _rel_s(first.t_start_ns, t0),
            "stop_s": _rel_s(first.t_stop_ns, t0),
        },
        "stationary_intervals_s": [
            [_rel_s(iv.t_start_ns, t0), _rel_s(iv.t_stop_ns, t0)] for iv in intervals
        ],
        "speed_source": source,
    }
    return cols, summary
