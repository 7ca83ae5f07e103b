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
)
from pipeline.core.motion import (
    gyro_bias_from_course,
    quiet_gyro_threshold,
    reference_velocity,
)
from pipeline.core.velocity import (
    bias_from_rest_intervals,
    speed_from_accel,
    speed_from_ticks,
    suppress_residual_speed,
)
from pipeline.frames import G
from pipeline.io.tables import read_table, write_table
from pipeline.stages.registry import Arg, Param, Stage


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
    reference_path: str | Path | None = None,
) -> None:
    """``params`` is the ``condition`` config section.

    The reference table is read only when ``condition.use_reference`` is set (a GNSS track of a
    real log; never a simulated truth, which would hand the estimator the answer).
    """
    imu, imu_meta = read_table(imu_path, "imu")
    spd, spd_meta = read_table(speed_path, "speed")
    wt = read_table(wheel_ticks_path, "wheel_ticks")[0] if wheel_ticks_path else None
    ref = None
    if params.get("use_reference") and reference_path:
        ref = read_table(reference_path, "reference")[0]
        if ref["t_ns"].size < 2:
            ref = None
    try:
        cols, summary = condition_signals(imu, spd, wt, params, wheel_radius_m, ref)
    except ValueError as e:
        raise ValueError(f"{imu_path}: {e}") from None
    summary["inputs"] = {"imu": imu_meta["provenance"], "speed": spd_meta["provenance"]}
    prov = {
        "stage": "condition",
        **{k: summary[k] for k in ("lowpass", "bias_method", "gyro_bias_rad_s", "speed_source")},
    }
    prov["imu_source_blake3"] = imu_meta["provenance"].get("source_blake3")
    if "speed_accel" in summary:  # why there is none: the navigate stage says so when skipping
        prov["speed_accel"] = summary["speed_accel"]
    write_table(out_signals, "signals", cols, prov)
    Path(out_json).write_text(json.dumps(summary, indent=1, sort_keys=True) + "\n")


def _lowpass_for(lp: dict[str, Any], signal: str) -> tuple[float, int]:
    """(cutoff, order) for one signal: its own ``lowpass.<signal>`` entries over the common ones."""
    own = lp.get(signal) or {}
    return float(own.get("cutoff_hz", lp["cutoff_hz"])), int(own.get("order", lp["order"]))


def _bias_spec(bias: Any) -> tuple[str, dict[str, Any]]:
    """``condition.bias`` as (method, options): a bare name or ``{method: ..., ...}``."""
    if isinstance(bias, str):
        return bias, {}
    return bias["method"], bias


def condition_signals(
    imu: dict[str, np.ndarray],
    spd: dict[str, np.ndarray],
    wt: dict[str, np.ndarray] | None,
    params: dict[str, Any],
    wheel_radius_m: float,
    ref: dict[str, np.ndarray] | None = None,
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The ``signals`` columns and a summary from canonical imu / speed / wheel-tick columns.

    ``ref`` (a reference table, or None) aids rest detection, checks the speed signal and gives
    the ``course`` bias where there is no rest; see :func:`condition_run`.
    """
    t = imu["t_ns"]
    if t.size < 10 or spd["t_ns"].size < 2:
        raise ValueError(
            f"too few IMU ({t.size}) or speed ({spd['t_ns'].size}) samples to condition"
        )
    # Streams that do not overlap in time cannot be combined: interpolation would hold the
    # speed's first or last value over the whole IMU log (a path that never moves, or one that
    # moves at a made-up speed), so refuse, with both spans. A speed logger that starts late or
    # stops early is normal; one that covers under a tenth of the IMU log is on another clock.
    ts = spd["t_ns"]
    overlap = min(int(t[-1]), int(ts[-1])) - max(int(t[0]), int(ts[0]))
    span = int(t[-1]) - int(t[0])
    if overlap <= 0.1 * span:
        raise ValueError(
            f"the speed stream ({ts[0] * 1e-9:.3f}-{ts[-1] * 1e-9:.3f} s) overlaps the IMU "
            f"stream ({t[0] * 1e-9:.3f}-{t[-1] * 1e-9:.3f} s) for {max(overlap, 0) * 1e-9:.1f} s "
            f"of its {span * 1e-9:.1f} s: the streams are on different clocks (set "
            "stream_clock_offsets or clock_offset_ns) or from different rides"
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

    ref_speed = ref_course = ref_ok = None
    if ref is not None:
        ref_speed, ref_course, ref_ok = reference_velocity(
            ref["t_ns"], ref["x_m"], ref["y_m"], t, params.get("reference_window_s", 1.0)
        )
    slow = np.abs(u_raw) <= st["speed_threshold_mps"]
    if ref_ok is not None:
        # Where the reference can tell, it decides: a stale speed reading (a logger repeating
        # its last value) must not hide a stop, nor a speed dropout invent one.
        slow = np.where(ref_ok, ref_speed <= st.get("reference_speed_threshold_mps", 0.3), slow)
    # Gyro activity relative to the rate seen while slow, so a large turn-on bias does not hide rest.
    med = np.median(gyro_f[slow], axis=0) if slow.any() else np.zeros(3)
    activity = np.linalg.norm(gyro_f - med, axis=1)
    threshold = st["gyro_threshold_rad_s"]
    if st.get("adaptive_gyro_threshold", False):
        threshold = quiet_gyro_threshold(activity[slow], st["gyro_threshold_rad_s"])
    mask = slow & (activity <= threshold)
    intervals = intervals_from_mask(mask, t, st["min_duration_s"])
    stationary = np.zeros(t.size, bool)
    for iv in intervals:
        stationary[iv.start : iv.stop] = True

    checks: dict[str, Any] = {}
    if ref_ok is not None:
        at_rest = params.get("speed_check", {}).get("at_rest", "zero")
        moving_at_rest, checks = _speed_checks(t, u_raw, stationary, ref_speed, ref_ok, st)
        if at_rest == "zero":
            u_raw = np.where(moving_at_rest, 0.0, u_raw)
        checks["at_rest"] = at_rest
    # Ringing of the filter at a stop must not make a stopped wheel roll backwards.
    u_f = np.maximum(butter_lowpass(u_raw, fs, *_lowpass_for(lp, "speed")), 0.0)

    t0 = int(t[0])
    method, opts = _bias_spec(params["bias"])
    requested = method
    if method == "auto":
        method = "interpolated" if intervals else ("course" if ref_ok is not None else "median")
    found = (
        ", ".join(
            f"{_rel_s(iv.t_start_ns, t0):.1f}-{_rel_s(iv.t_stop_ns, t0):.1f} s" for iv in intervals
        )
        or "none"
    )
    first = None
    bias_extra: dict[str, Any] = {}
    if method == "initial":
        try:
            first = initial_stationary_interval(intervals, t0, st["max_start_s"])
        except ValueError:
            raise ValueError(
                f"condition.bias = initial needs a rest interval starting within "
                f"{st['max_start_s']} s of the first sample (speed <= "
                f"{st['speed_threshold_mps']} m/s and gyro activity <= {threshold:.3g} rad/s "
                f"for >= {st['min_duration_s']} s); rest intervals found: {found}. Use "
                "condition.bias: auto, interpolated, course or fixed"
            ) from None
        bias = bias_from_interval(gyro, first, st["trim_s"], fs)
        gyro_c = gyro_f - bias
        bias_summary: Any = bias.tolist()
    elif method == "interpolated":
        if not intervals:
            raise ValueError(
                f"condition.bias = interpolated needs at least one rest interval (speed <= "
                f"{st['speed_threshold_mps']} m/s and gyro activity <= {threshold:.3g} rad/s "
                f"for >= {st['min_duration_s']} s) and the log has none; use condition.bias: "
                "auto (bias from the motion), course (with a reference) or fixed"
            )
        first = intervals[0]
        bias_t = bias_from_rest_intervals(t, gyro, intervals, st["trim_s"])
        gyro_c = gyro_f - bias_t
        bias_summary = [bias_from_interval(gyro, iv, st["trim_s"], fs).tolist() for iv in intervals]
    else:
        bias, bias_extra = _bias_from_motion(
            method, opts, t, gyro_f, u_f, ref_course, ref_ok, ref_speed, fs
        )
        gyro_c = gyro_f - bias
        bias_summary = bias.tolist()

    u_circuit = suppress_residual_speed(u_f, stationary)
    # The accelerometer speed is anchored at rest (Fig. 11); a log without rest has none, and
    # neither has one whose forward axis is a placeholder (see accel_speed_unavailable).
    no_accel_speed = accel_speed_unavailable(imu, stationary)
    u_accel = (
        speed_from_accel(t, accel_f[:, 0], stationary)
        if no_accel_speed is None
        else np.full(t.size, np.nan)
    )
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
    summary = {
        "sample_rate_hz": fs,
        "lowpass": {"type": "butterworth, zero-phase (sosfiltfilt)", **lp},
        "bias_method": method,
        "gyro_bias_rad_s": bias_summary,
        "stationary_intervals_s": [
            [_rel_s(iv.t_start_ns, t0), _rel_s(iv.t_stop_ns, t0)] for iv in intervals
        ],
        "speed_source": source,
    }
    if first is not None:
        summary["bias_interval"] = {
            "start_s": _rel_s(first.t_start_ns, t0),
            "stop_s": _rel_s(first.t_stop_ns, t0),
        }
    if requested != method or bias_extra:
        summary["bias_method_requested"] = requested
        summary.update(bias_extra)
    if st.get("adaptive_gyro_threshold", False):
        summary["gyro_threshold_rad_s"] = threshold
    if checks:
        summary["speed_check"] = checks
    if no_accel_speed is not None:
        summary["speed_accel"] = no_accel_speed
    return cols, summary


def accel_speed_unavailable(imu: dict[str, np.ndarray], stationary: np.ndarray) -> str | None:
    """Why the accelerometer speed (Fig. 11) cannot be formed, or None when it can.

    A forward axis (body x) that never changes is a placeholder, not a measurement (some
    loggers write 0 for an axis they do not have): integrated, it is a speed of 0, so the
    Simplified path would stand still and be skipped as "never moves", hiding the cause.
    """
    fx = np.asarray(imu["accel_x"], dtype=np.float64)
    if fx.size > 1 and float(np.nanstd(fx)) < 1e-9:
        flat = [a for a in "xyz" if float(np.nanstd(imu[f"accel_{a}"])) < 1e-9]
        return (
            f"the accelerometer's forward axis is constant ({fx[0]:g} m/s² throughout; "
            f"constant axes: {', '.join(flat)}): a placeholder, not a measurement"
        )
    if not stationary.any():
        return "the log has no rest interval to anchor it"
    return None


def _speed_checks(
    t: np.ndarray,
    u: np.ndarray,
    stationary: np.ndarray,
    ref_speed: np.ndarray,
    ref_ok: np.ndarray,
    st: dict[str, Any],
) -> tuple[np.ndarray, dict[str, Any]]:
    """The speed signal against the reference: the samples that read motion at rest, and the
    QA entry (scale, seconds of motion at rest, dropouts)."""
    dt = np.diff(t, append=t[-1]) * 1e-9
    moving_at_rest = stationary & (u > st["speed_threshold_mps"])
    dropout = ref_ok & (ref_speed > 1.5) & (u < 0.2)
    both = ref_ok & (ref_speed > 1.5) & (u > 1.0)
    scale = float(np.median(ref_speed[both] / u[both])) if both.sum() > 100 else None
    return moving_at_rest, {
        "reference": "reference speed from a central difference of its positions",
        "speed_while_reference_and_imu_stand_s": float(dt[moving_at_rest].sum()),
        "speed_while_reference_and_imu_stand_samples": int(moving_at_rest.sum()),
        "speed_zero_while_reference_moves_s": float(dt[dropout].sum()),
        "scale_reference_over_speed": scale,
    }


def _bias_from_motion(
    method: str,
    opts: dict[str, Any],
    t: np.ndarray,
    gyro_f: np.ndarray,
    u: np.ndarray,
    ref_course: np.ndarray | None,
    ref_ok: np.ndarray | None,
    ref_speed: np.ndarray | None,
    fs: float,
) -> tuple[np.ndarray, dict[str, Any]]:
    """A constant 3-axis gyro bias by a method that needs no rest interval, and how it was got."""
    if method == "none":
        return np.zeros(3), {"bias_basis": "none: the gyro is used as logged"}
    if method == "fixed":
        v = np.broadcast_to(np.asarray(opts["value_rad_s"], dtype=np.float64), (3,)).copy()
        if np.ndim(opts["value_rad_s"]) == 0:
            v[:2] = 0.0  # a scalar is the yaw gyro's bias
        return v, {"bias_basis": "fixed: condition.bias.value_rad_s"}
    if method == "window":
        a, b = opts["t_s"]
        rel = (t - t[0]) * 1e-9
        sel = (rel >= a) & (rel <= b)
        if sel.sum() < 2:
            raise ValueError(
                f"condition.bias.t_s = [{a}, {b}] s holds no samples (the log spans "
                f"0-{rel[-1]:.1f} s)"
            )
        return gyro_f[sel].mean(axis=0), {"bias_basis": f"window: mean over {a}-{b} s"}
    moving = u > 1.0
    if method == "course":
        if ref_course is None:
            raise ValueError(
                "condition.bias = course needs a reference trajectory and "
                "condition.use_reference: true"
            )
        rate = np.gradient(np.unwrap(ref_course), t.astype(np.float64) * 1e-9)
        # eq. 2 with λ = 1 gives the roll for ψ̇ = ω / cos φ; its effect on the bias is second order.
        roll = np.arcsin(np.clip(u * gyro_f[:, 2] / G, -0.9, 0.9))
        use = ref_ok & (ref_speed > 2.0) & moving
        est = gyro_bias_from_course(gyro_f[:, 2], rate, roll, use)
        if est is None:
            raise ValueError(
                "condition.bias = course: fewer than 20 samples where the reference moves "
                "faster than 2 m/s; no bias can be fitted"
            )
        return np.array([0.0, 0.0, est.bias_rad_s]), {
            "bias_basis": "course: median of ω₃ − ψ̇_ref cos φ over motion (eqs. 1-3)",
            "bias_sigma_rad_s": est.sigma_rad_s,
            "bias_samples": est.samples,
        }
    if method == "median":
        if moving.sum() < 10 * fs:
            raise ValueError(
                "condition.bias = median needs at least 10 s of motion (speed > 1 m/s)"
            )
        w = gyro_f[moving, 2]
        b = float(np.median(w))
        mad = float(np.median(np.abs(w - b)))
        return np.array([0.0, 0.0, b]), {
            "bias_basis": "median of the yaw gyro over motion (assumes left and right turns "
            "balance; biased on a route that circles one way)",
            "bias_sigma_rad_s": 1.4826 * mad / np.sqrt(moving.sum() / fs),
        }
    raise ValueError(f"condition.bias: unknown method {method!r}")


STAGES = (
    Stage(
        name="condition",
        help="filter, rest intervals, gyro bias -> signals table",
        inputs=(
            Arg("--imu"),
            Arg("--speed"),
            Arg("--wheel-ticks", required=False),
            Arg(
                "--reference",
                required=False,
                help="reference table (read when condition.use_reference)",
            ),
        ),
        outputs=(Arg("--out"), Arg("--summary")),
        params=(
            Param("condition", dict, "condition"),
            Param("wheel_radius_m", float, "ingest.wheel_radius_m"),
        ),
        call=lambda a, p: condition_run(
            a.imu,
            a.speed,
            a.out,
            a.summary,
            p["condition"],
            a.wheel_ticks,
            p["wheel_radius_m"],
            a.reference,
        ),
    ),
)
