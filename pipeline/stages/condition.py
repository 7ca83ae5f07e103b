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
from dataclasses import dataclass, field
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
    STRAIGHT_MAX_YAW_RATE_RAD_S,
    block_sigma,
    gyro_bias_from_course,
    heading_rate_from_course,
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
    the ``course`` bias where there is no rest; see :func:`condition_run`. The steps: the
    streams checked to overlap, the low-pass filters (Figs. 9, 10), the rest intervals, the
    speed checked against the reference, the gyro bias removed, the speed signals (circuit,
    accelerometer (Fig. 11), wheel ticks (eq. E.3)).
    """
    t = imu["t_ns"]
    _check_overlap(t, spd["t_ns"])
    fs = sample_rate_hz(t)
    lp = params["lowpass"]
    gyro = np.column_stack([imu[f"gyro_{a}"] for a in "xyz"])
    accel = np.column_stack([imu[f"accel_{a}"] for a in "xyz"])
    # Speed onto the IMU clock: linear interpolation, held at the ends (no extrapolation).
    u_raw = np.interp(t.astype(np.float64), spd["t_ns"].astype(np.float64), spd["speed_mps"])
    gyro_f = butter_lowpass(gyro, fs, *_lowpass_for(lp, "gyro"))
    accel_f = butter_lowpass(accel, fs, *_lowpass_for(lp, "accel"))
    ref_v = None  # the reference's (speed, course, valid) on the IMU clock
    if ref is not None:
        ref_v = reference_velocity(
            ref["t_ns"], ref["x_m"], ref["y_m"], t, params.get("reference_window_s", 1.0)
        )
    rest = find_rest(t, u_raw, gyro_f, params["stationary"], ref_v)
    checks: dict[str, Any] = {}
    if ref_v is not None:
        at_rest = params.get("speed_check", {}).get("at_rest", "zero")
        moving_at_rest, checks = _speed_checks(
            t, u_raw, rest.stationary, ref_v[0], ref_v[2], params["stationary"], ref_v[1]
        )
        if at_rest == "zero":
            u_raw = np.where(moving_at_rest, 0.0, u_raw)
        checks["at_rest"] = at_rest
    # Ringing of the filter at a stop must not make a stopped wheel roll backwards.
    u_f = np.maximum(butter_lowpass(u_raw, fs, *_lowpass_for(lp, "speed")), 0.0)
    bias = remove_gyro_bias(t, gyro, gyro_f, u_f, fs, params, rest, ref_v)
    no_accel_speed = accel_speed_unavailable(imu, rest.stationary)
    speeds = speed_signals(
        t, u_f, accel_f, rest.stationary, no_accel_speed, params["speed_source"], wt, wheel_radius_m
    )
    cols = {**speeds, "stationary": rest.stationary}
    cols.update({f"gyro_{a}": bias.gyro[:, i] for i, a in enumerate("xyz")})
    cols.update({f"accel_{a}": accel_f[:, i] for i, a in enumerate("xyz")})
    t0 = int(t[0])
    summary = {
        "sample_rate_hz": fs,
        "lowpass": {"type": "butterworth, zero-phase (sosfiltfilt)", **lp},
        "bias_method": bias.method,
        "gyro_bias_rad_s": bias.summary,
        "stationary_intervals_s": [
            [_rel_s(iv.t_start_ns, t0), _rel_s(iv.t_stop_ns, t0)] for iv in rest.intervals
        ],
        "speed_source": params["speed_source"],
    }
    if bias.first is not None:
        summary["bias_interval"] = {
            "start_s": _rel_s(bias.first.t_start_ns, t0),
            "stop_s": _rel_s(bias.first.t_stop_ns, t0),
        }
    if bias.requested != bias.method or bias.extra:
        summary["bias_method_requested"] = bias.requested
        summary.update(bias.extra)
    if params["stationary"].get("adaptive_gyro_threshold", False):
        summary["gyro_threshold_rad_s"] = rest.threshold
    if checks:
        summary["speed_check"] = checks
    if no_accel_speed is not None:
        summary["speed_accel"] = no_accel_speed
    return cols, summary


def _check_overlap(t: np.ndarray, ts: np.ndarray) -> None:
    """Enough samples, and speed and IMU streams that overlap in time."""
    if t.size < 10 or ts.size < 2:
        raise ValueError(f"too few IMU ({t.size}) or speed ({ts.size}) samples to condition")
    # Streams that do not overlap in time cannot be combined: interpolation would hold the
    # speed's first or last value over the whole IMU log (a path that never moves, or one that
    # moves at a made-up speed), so refuse, with both spans. A speed logger that starts late or
    # stops early is normal; one that covers under a tenth of the IMU log is on another clock.
    overlap = min(int(t[-1]), int(ts[-1])) - max(int(t[0]), int(ts[0]))
    span = int(t[-1]) - int(t[0])
    if overlap <= 0.1 * span:
        raise ValueError(
            f"the speed stream ({ts[0] * 1e-9:.3f}-{ts[-1] * 1e-9:.3f} s) overlaps the IMU "
            f"stream ({t[0] * 1e-9:.3f}-{t[-1] * 1e-9:.3f} s) for {max(overlap, 0) * 1e-9:.1f} s "
            f"of its {span * 1e-9:.1f} s: the streams are on different clocks (set "
            "stream_clock_offsets or clock_offset_ns) or from different rides"
        )


@dataclass
class Rest:
    """The rest intervals found: per sample, as intervals, and the gyro threshold used."""

    stationary: np.ndarray
    intervals: list
    threshold: float


def find_rest(
    t: np.ndarray,
    u_raw: np.ndarray,
    gyro_f: np.ndarray,
    st: dict[str, Any],
    ref_v: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
) -> Rest:
    """Rest: slow (by the speed, or by the reference where it can tell) and a quiet gyro, for at
    least ``stationary.min_duration_s``."""
    slow = np.abs(u_raw) <= st["speed_threshold_mps"]
    if ref_v is not None:
        ref_speed, _, ref_ok = ref_v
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
    return Rest(stationary, intervals, threshold)


@dataclass
class Bias:
    """The bias-corrected gyro, how its bias was got (method asked and used) and its summary."""

    gyro: np.ndarray
    method: str
    requested: str
    summary: Any
    first: Any = None  # the rest interval an ``initial`` or ``interpolated`` bias starts from
    extra: dict[str, Any] = field(default_factory=dict)


def remove_gyro_bias(
    t: np.ndarray,
    gyro: np.ndarray,
    gyro_f: np.ndarray,
    u_f: np.ndarray,
    fs: float,
    params: dict[str, Any],
    rest: Rest,
    ref_v: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
) -> Bias:
    """The gyro bias by ``condition.bias``: from the first rest (``initial``), interpolated
    between rests, or from the motion (``auto`` picks by what the log has)."""
    st, intervals, threshold = params["stationary"], rest.intervals, rest.threshold
    t0 = int(t[0])
    method, opts = _bias_spec(params["bias"])
    requested = method
    if method == "auto":
        method = "interpolated" if intervals else ("course" if ref_v is not None else "median")
    found = (
        ", ".join(
            f"{_rel_s(iv.t_start_ns, t0):.1f}-{_rel_s(iv.t_stop_ns, t0):.1f} s" for iv in intervals
        )
        or "none"
    )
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
        extra = rest_bias_sigma(t, gyro[:, 2], gyro_f[:, 2] - bias[2], [first], st["trim_s"], fs)
        return Bias(gyro_f - bias, method, requested, bias.tolist(), first, extra)
    if method == "interpolated":
        if not intervals:
            raise ValueError(
                f"condition.bias = interpolated needs at least one rest interval (speed <= "
                f"{st['speed_threshold_mps']} m/s and gyro activity <= {threshold:.3g} rad/s "
                f"for >= {st['min_duration_s']} s) and the log has none; use condition.bias: "
                "auto (bias from the motion), course (with a reference) or fixed"
            )
        bias_t = bias_from_rest_intervals(t, gyro, intervals, st["trim_s"])
        per_rest = [bias_from_interval(gyro, iv, st["trim_s"], fs).tolist() for iv in intervals]
        extra = rest_bias_sigma(
            t, gyro[:, 2], gyro_f[:, 2] - bias_t[:, 2], intervals, st["trim_s"], fs, bias_t[:, 2]
        )
        return Bias(gyro_f - bias_t, method, requested, per_rest, intervals[0], extra)
    ref_speed, ref_course, ref_ok = ref_v if ref_v is not None else (None, None, None)
    bias, extra = _bias_from_motion(method, opts, t, gyro_f, u_f, ref_course, ref_ok, ref_speed, fs)
    return Bias(gyro_f - bias, method, requested, bias.tolist(), None, extra)


#: Gyro bias instability [rad/s, 1σ] and its correlation time [s] (a first-order Gauss-Markov
#: drift) for the drift of a rest-based bias away from its rests: 18 °/h over 300 s, the
#: simulator's model of the thesis's Crossbow IMU300CC (``simulation.imu.gyro_bias_*``).
GYRO_BIAS_INSTABILITY_RAD_S = float(np.deg2rad(18.0 / 3600.0))
GYRO_BIAS_TAU_S = 300.0
#: Gyro scale-factor error [1σ]: a rest sees none of it, but over a ride that turns one way it
#: adds s·(mean turn rate) to the mean of logged minus true rate; 0.2 %, the same model's.
GYRO_SCALE_SIGMA = 0.002


def rest_bias_sigma(
    t: np.ndarray,
    gyro_z: np.ndarray,
    rate_z: np.ndarray,
    intervals: list,
    trim_s: float,
    fs: float,
    bias_t: np.ndarray | None = None,
) -> dict[str, Any]:
    """The ± of a yaw-gyro bias from rests, as the mean over the log of the bias removed.

    Three terms in quadrature: (1) each rest's mean has the standard error of its samples
    (std/√n_eff, n_eff from the lag-1 autocorrelation ρ: n(1 − ρ)/(1 + ρ)), weighted by how much
    of the log each rest's value stands for; (2) the drift away from the rests, a Gauss-Markov
    bias (:data:`GYRO_BIAS_INSTABILITY_RAD_S`, :data:`GYRO_BIAS_TAU_S`) at the mean distance in
    time from the nearest rest; (3) the scale-factor error (:data:`GYRO_SCALE_SIGMA`) times the
    mean bias-free yaw rate ``rate_z`` over the log, which a rest cannot see. It does not cover a
    gyro worse than these constants, nor a rest that was not one (a slow roll past the
    thresholds). ``bias_t``: the interpolated bias per sample (None: one constant rest).
    """
    k = round(trim_s * fs)
    t_mid, se = [], []
    for iv in intervals:
        a, b = iv.start + k, iv.stop - k
        if b - a < 10:
            a, b = iv.start, iv.stop
        x = np.asarray(gyro_z[a:b], dtype=np.float64)
        d = x - x.mean()
        rho = float(np.clip((d[1:] @ d[:-1]) / max(d @ d, 1e-300), 0.0, 0.99))
        n_eff = max(x.size * (1 - rho) / (1 + rho), 1.0)
        se.append(float(x.std(ddof=1)) / np.sqrt(n_eff) if x.size > 1 else np.inf)
        t_mid.append(0.5 * (iv.t_start_ns + iv.t_stop_ns))
    tq = np.asarray(t, dtype=np.float64)
    mids = np.asarray(t_mid)
    # How much of the log each rest's value stands for (linear interpolation's weights).
    w = np.zeros(mids.size)
    for j in range(mids.size):
        e = np.zeros(mids.size)
        e[j] = 1.0
        w[j] = float(np.mean(np.interp(tq, mids, e))) if mids.size > 1 else 1.0
    noise = float(np.sqrt(np.sum((w * np.asarray(se)) ** 2)))
    dist = float(np.mean(np.min(np.abs(tq[:, None] - mids[None, :]), axis=1))) * 1e-9
    drift = GYRO_BIAS_INSTABILITY_RAD_S * np.sqrt(2 * (1 - np.exp(-dist / GYRO_BIAS_TAU_S)))
    scale = GYRO_SCALE_SIGMA * abs(float(np.mean(rate_z)))
    mean_bias = float(np.mean(bias_t)) if bias_t is not None else None
    return {
        "bias_sigma_rad_s": float(np.sqrt(noise**2 + drift**2 + scale**2)),
        "bias_sigma_terms_rad_s": {"rest_noise": noise, "drift": drift, "scale_factor": scale},
        "bias_sigma_basis": "yaw axis; the rests' standard errors, a Gauss-Markov drift away "
        "from them and the gyro's scale-factor error times the mean yaw rate, in quadrature",
        **({"bias_mean_rad_s": mean_bias} if mean_bias is not None else {}),
    }


def speed_signals(
    t: np.ndarray,
    u_f: np.ndarray,
    accel_f: np.ndarray,
    stationary: np.ndarray,
    no_accel_speed: str | None,
    source: str,
    wt: dict[str, np.ndarray] | None,
    wheel_radius_m: float,
) -> dict[str, np.ndarray]:
    """The speed signals: the speed circuit's (zero at rest), the accelerometer's (Fig. 11),
    and ``speed_mps``, the one ``condition.speed_source`` picks (or the wheel ticks', eq. E.3)."""
    u_circuit = suppress_residual_speed(u_f, stationary)
    # The accelerometer speed is anchored at rest (Fig. 11); a log without rest has none, and
    # neither has one whose forward axis is a placeholder (see accel_speed_unavailable).
    u_accel = (
        speed_from_accel(t, accel_f[:, 0], stationary)
        if no_accel_speed is None
        else np.full(t.size, np.nan)
    )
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
        u = np.interp(t.astype(np.float64), t_v.astype(np.float64), v, left=0.0, right=0.0)
        u = suppress_residual_speed(u, stationary)
    return {
        "t_ns": t,
        "speed_mps": u,
        "speed_accel_mps": u_accel,
        "speed_circuit_mps": u_circuit,
    }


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
    ref_course: np.ndarray | None = None,
) -> tuple[np.ndarray, dict[str, Any]]:
    """The speed signal against the reference: the samples that read motion at rest, and the
    QA entry (scale, seconds of motion at rest, dropouts).

    The scale is fitted where the reference runs straight (course rate below
    STRAIGHT_MAX_YAW_RATE_RAD_S), where there are enough such samples: the reference's speed is
    a chord over its window (and, at 1 Hz, between fixes joined by straight lines), shorter than
    the arc by θ²/24 to θ²/6 of the course change θ across it. In the turns of a figure of
    eight that was -0.8 % on simulated logs, against a ± of 0.5 %; on a straight it is nil.
    Without straights the scale stays, with no ± (the shortening is shared by every block)."""
    dt = np.diff(t, append=t[-1]) * 1e-9
    moving_at_rest = stationary & (u > st["speed_threshold_mps"])
    dropout = ref_ok & (ref_speed > 1.5) & (u < 0.2)
    both = ref_ok & (ref_speed > 1.5) & (u > 1.0)
    basis = "all motion"
    straight = both
    if ref_course is not None:
        rate = np.gradient(np.unwrap(ref_course), t.astype(np.float64) * 1e-9)
        straight = both & (np.abs(rate) < STRAIGHT_MAX_YAW_RATE_RAD_S)
    if straight.sum() > SCALE_MIN_STRAIGHT_SAMPLES:
        both, basis = straight, "straights"
    scale = float(np.median(ref_speed[both] / u[both])) if both.sum() > 100 else None
    scale_sigma, blocks = _scale_sigma(t, ref_speed, u, both) if scale is not None else (None, 0)
    if basis != "straights" and ref_course is not None:
        scale_sigma = None  # the chord's shortening is in every block: no scatter shows it
    return moving_at_rest, {
        "scale_basis": basis,
        "reference": "reference speed from a central difference of its positions",
        "speed_while_reference_and_imu_stand_s": float(dt[moving_at_rest].sum()),
        "speed_while_reference_and_imu_stand_samples": int(moving_at_rest.sum()),
        "speed_zero_while_reference_moves_s": float(dt[dropout].sum()),
        "scale_reference_over_speed": scale,
        "scale_sigma": scale_sigma,
        "scale_sigma_blocks": blocks,
    }


#: Block length [s] for the speed scale's ±.
SCALE_BLOCK_S = 12.0
#: Straight samples (IMU rate) the speed scale needs to be fitted on straights only: 3 blocks'
#: worth of 5 s at 100 Hz.
SCALE_MIN_STRAIGHT_SAMPLES = 1500


def _scale_sigma(
    t: np.ndarray, ref_speed: np.ndarray, u: np.ndarray, both: np.ndarray
) -> tuple[float | None, int]:
    """The ± of ``scale_reference_over_speed``: :func:`pipeline.core.motion.block_sigma` of
    the same median on :data:`SCALE_BLOCK_S` blocks of the log (those with 5 s of motion).

    It covers the reference's noise and what the route does to a ratio of speeds (a central
    difference cuts the corners: the chord is shorter than the arc); it does not cover an error
    every block shares (a GNSS antenna's lever arm, a reference that is itself scaled).
    Returns (±, blocks used)."""
    blk = ((t - t[0]) // int(SCALE_BLOCK_S * 1e9)).astype(np.int64)
    per = []
    for k in np.unique(blk[both]):
        sel = both & (blk == k)
        if (t[sel][-1] - t[sel][0]) * 1e-9 >= 5.0 if sel.any() else False:
            per.append(float(np.median(ref_speed[sel] / u[sel])))
    return block_sigma(np.asarray(per)), len(per)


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
        # The body's yaw rate leads the course's by the sideslip's change (at the corners'
        # ends): without it the residual's scatter, and with it the ±, was twice the error.
        rate = heading_rate_from_course(t, np.where(ref_ok, ref_speed, 0.0), rate)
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
