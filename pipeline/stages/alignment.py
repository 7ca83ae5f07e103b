"""Ingest-time alignment of a real log's streams: the IMU's mounting and the streams' clocks.

Called by :func:`pipeline.stages.ingest.ingest_mcap` when the config asks for an estimate
(``imu_mounting_rotation: estimate``, ``stream_clock_offsets: {speed: estimate, reference:
estimate}``, per run or for the campaign). Every estimate, applied or refused, is reported in
``qa.json`` with its quality, so a reader sees what was done to the log and why.

* Mounting: :func:`pipeline.core.motion.mounting_from_specific_force` on the raw sensor axes,
  over straight, steady stretches while moving (rest only as a flagged fallback).
* Reference clock: the yaw gyro (body FRD z) against the reference's course rate: in a turn
  both must agree (eq. 1), so the lag of the correlation peak is the clock offset.
* Speed clock: the forward accelerometer against d(speed)/dt; when the accelerometer cannot tell
  (a placeholder axis, a flat ride), d(speed)/dt against the reference's, chained through the
  reference's offset.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline.core.conditioning import butter_lowpass
from pipeline.core.motion import (
    MIN_STRETCHES,
    STRAIGHT_MAX_ACCEL_MPS2,
    STRAIGHT_MAX_YAW_RATE_RAD_S,
    STRAIGHT_MIN_DURATION_S,
    STRAIGHT_MIN_SPEED_MPS,
    block_sigma,
    clock_offset_xcorr,
    coverage_factor,
    heading_rate_from_course,
    mounting_from_specific_force,
    reference_velocity,
    straight_stretches,
    stretches_of,
)
from pipeline.frames import G


def _smooth(t_ns: np.ndarray, x: np.ndarray, cutoff_hz: float) -> np.ndarray:
    """Zero-phase low-pass at the stream's own median rate (nothing when too short to filter)."""
    if t_ns.size < 30:
        return np.asarray(x, dtype=np.float64)
    dt = float(np.median(np.diff(t_ns)))
    if not dt > 0:  # stamps that do not increase (ingest refuses them): no rate to filter at
        return np.asarray(x, dtype=np.float64)
    fs = 1e9 / dt
    if not 0 < cutoff_hz < 0.45 * fs:
        return np.asarray(x, dtype=np.float64)
    return butter_lowpass(np.nan_to_num(np.asarray(x, np.float64)), fs, cutoff_hz, 2)


#: Rest, for the fallback tilt: speed below this [m/s] (where a speed stream exists) ...
REST_MAX_SPEED_MPS = 0.2
#: ... and the gyro's smoothed rate within this [rad/s] of its median (the idle level).
REST_MAX_GYRO_RAD_S = 0.05
#: The yaw's fit uses samples turning slower than this [rad/s] (the straight stretches' limit)
#: ... where there are at least this many; otherwise all motion.
YAW_FIT_MAX_RATE = STRAIGHT_MAX_YAW_RATE_RAD_S
YAW_FIT_MIN_SAMPLES = 500
#: A rest interval shorter than this [s] is not used.
REST_MIN_DURATION_S = 2.0


#: The accelerometer's turn-on bias [mg, 1σ per axis] the tilt's ± carries as a floor. A bias b
#: along a horizontal axis tilts the measured up axis by b/g (10 mg ≈ 0.57°), the same on every
#: stretch, so no scatter shows it and no accelerometer-only estimate can tell it from a mount's
#: tilt. 10 mg is the turn-on bias of the thesis's Crossbow IMU300CC class as the simulator
#: models it (``simulation.imu.accel_turn_on_bias_mg``); a phone's MEMS accelerometer is worse
#: (Bosch BMI160 datasheet: zero-g offset ±40 mg typical; ST LSM6DSO: ±20 mg), so a phone log's
#: tilt ± is optimistic by up to that ratio unless the phone was calibrated.
MOUNTING_ACCEL_BIAS_MG = 10.0
#: The road's crossfall [deg, 1σ] the roll's ± carries as a floor: on a cambered straight a
#: toroidal tyre leans the balanced frame by part of the crossfall (Appendix A: the contact
#: point moves up the crown), the same way on every straight of a one-way ride. ~0.2° on the
#: simulator's 2-2.5 % crossfall (a common design cross slope), measured as the default one-way
#: block laps' roll bias with the accelerometer's errors off (tests/test_mounting_straights.py).
MOUNTING_CROSSFALL_ROLL_DEG = 0.2


def tilt_sigma_deg(
    scatter_deg: float | None,
    stretches: int,
    floor_deg: float,
) -> float | None:
    """The ± of a roll or pitch from the stretches: their weighted standard error times
    :func:`pipeline.core.motion.coverage_factor` (``stretches`` − 1), and ``floor_deg`` (what
    every stretch shares: the accelerometer's bias, the crossfall) in quadrature. None without a
    scatter (one stretch): a floor alone would hide that nothing was measured."""
    if scatter_deg is None or stretches < 2:
        return None
    return float(np.hypot(coverage_factor(stretches - 1) * scatter_deg, floor_deg))


def _criteria() -> dict[str, float]:
    """The straight-stretch thresholds used, for qa.json (defaults in pipeline.core.motion)."""
    return {
        "max_yaw_rate_rad_s": STRAIGHT_MAX_YAW_RATE_RAD_S,
        "max_accel_mps2": STRAIGHT_MAX_ACCEL_MPS2,
        "min_speed_mps": STRAIGHT_MIN_SPEED_MPS,
        "min_duration_s": STRAIGHT_MIN_DURATION_S,
        "min_stretches": MIN_STRETCHES,
    }


def _placeholder_axes(accel_sensor: np.ndarray) -> str | None:
    """Why the specific force cannot level the IMU, if an axis is constant: a placeholder, not
    a measurement (some loggers write 0 and 9.81 for axes they do not have)."""
    a = np.asarray(accel_sensor, dtype=np.float64)
    flat = [ax for i, ax in enumerate("xyz") if a.shape[0] > 1 and np.nanstd(a[:, i]) < 1e-9]
    if not flat:
        return None
    return (
        f"accelerometer axis {', '.join(flat)} is constant (a placeholder): the mounting is "
        "not observable; the identity rotation is used"
    )


def _rests_and_straights(
    t_imu: np.ndarray,
    accel_sensor: np.ndarray,
    gyro_sensor: np.ndarray,
    t_spd: np.ndarray,
    speed: np.ndarray,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray, list, list, bool, bool]:
    """What :func:`estimate_mounting` levels on: the smoothed specific force, d(speed)/dt on
    the IMU clock (None without speed), the samples the yaw is fitted over (moving and nearly
    straight, or all motion where too few run straight), the rests and the straight, steady
    stretches, whether there was a speed stream, and whether the yaw's samples are the nearly
    straight ones."""
    t_imu = np.asarray(t_imu, dtype=np.int64)
    have_speed = t_spd is not None and np.asarray(t_spd).size > 1
    u = (
        np.interp(t_imu.astype(np.float64), np.asarray(t_spd, np.float64), speed)
        if have_speed
        else None
    )
    f = _smooth(t_imu, accel_sensor, 1.0)
    w = _smooth(t_imu, gyro_sensor, 1.0)
    finite = np.isfinite(f).all(axis=1) & np.isfinite(w).all(axis=1)
    moving = (u > 1.0) if u is not None else np.zeros(t_imu.size, bool)
    dv = None
    if u is not None and t_imu.size > 10:
        us = _smooth(t_imu, u, 0.5)
        dv = np.gradient(us, t_imu.astype(np.float64) * 1e-9)
    # The yaw rate needs an up axis before the mounting is known: the mean specific force over
    # the motion is within a few degrees of it (the bias this module removes is ~1°), and a
    # few degrees leak only sin(few°) of the roll rate into the yaw rate.
    base = moving & finite if (moving & finite).sum() >= 100 else finite
    up0 = f[base].mean(axis=0) if base.any() else np.full(3, np.nan)
    n_up0 = float(np.linalg.norm(up0))
    # Rests: the fallback's tilt, and the gyro's bias, taken out of the yaw rate before the
    # straights are sought (a consumer gyro's bias of a few 0.01 rad/s is most of the threshold).
    quiet = np.linalg.norm(np.nan_to_num(w) - np.nanmedian(w, axis=0), axis=1)
    rest = finite & (quiet < REST_MAX_GYRO_RAD_S)
    if u is not None:
        rest &= np.abs(u) < REST_MAX_SPEED_MPS
    rests = stretches_of(rest, t_imu, REST_MIN_DURATION_S)
    at_rest = np.zeros(t_imu.size, bool)
    for i0, i1 in rests:
        at_rest[i0:i1] = True
    straights: list[tuple[int, int]] = []
    yaw_on_straights = False
    if dv is not None and np.isfinite(up0).all() and 0.5 * G < n_up0 < 1.5 * G:
        yaw_rate = np.where(finite, np.nan_to_num(w) @ (up0 / n_up0), np.nan)
        if at_rest.any():
            yaw_rate = yaw_rate - float(np.mean(yaw_rate[at_rest]))
        straights = straight_stretches(t_imu, yaw_rate, u, np.where(finite, dv, np.nan))
        # The yaw is fitted where the machine runs nearly straight: in a turn the frame leans
        # past balance on toroidal tyres (Appendix A), a lateral specific force that on a ride
        # turning one way correlates with the braking before and the drive out of every corner
        # and turns the fitted forward axis by degrees.
        near_straight = moving & (np.abs(np.nan_to_num(yaw_rate, nan=np.inf)) < YAW_FIT_MAX_RATE)
        if near_straight.sum() >= YAW_FIT_MIN_SAMPLES:
            moving, yaw_on_straights = near_straight, True
    return f, dv, moving, rests, straights, have_speed, yaw_on_straights


def estimate_mounting(
    t_imu: np.ndarray,
    accel_sensor: np.ndarray,
    gyro_sensor: np.ndarray,
    t_spd: np.ndarray,
    speed: np.ndarray,
    accel_bias_mg: float = MOUNTING_ACCEL_BIAS_MG,
) -> tuple[list[list[float]] | None, dict[str, Any]]:
    """The mounting rotation sensor → FLU from the log itself, and its QA entry.

    Roll and pitch come from the specific force over straight, steady stretches while moving
    (:func:`pipeline.core.motion.straight_stretches`): only there is the frame upright on any
    tyre (in a turn toroidal tyres lean it past eq. 2's balance, Appendix A, so a ride that
    turns more one way than the other biases a mean over all motion). With fewer than
    ``MIN_STRETCHES`` of them, rest is the fallback, flagged in the QA (``fallback: true``): a
    machine on its side stand leans 10-15° and a rider's foot holds it at any angle, so a tilt
    from rest is the stand's, not the mount's, unless the machine stood upright. With neither,
    the identity is kept and the QA says why. Yaw from forward acceleration against
    d(speed)/dt over all motion, as :func:`mounting_from_specific_force` says.

    The ± of roll and pitch (:func:`tilt_sigma_deg`) is the stretches' scatter and a floor for
    what no scatter shows: the accelerometer's turn-on bias ``accel_bias_mg`` (b/g of tilt,
    :data:`MOUNTING_ACCEL_BIAS_MG`) and, for roll, the road's crossfall
    (:data:`MOUNTING_CROSSFALL_ROLL_DEG`). It does not cover a side stand's lean in a fallback
    from one rest (None there) nor an accelerometer worse than ``accel_bias_mg``.
    """
    placeholder = _placeholder_axes(accel_sensor)
    if placeholder:
        return None, {"method": "estimate", "applied": False, "reason": placeholder}
    f, dv, moving, rests, straights, have_speed, yaw_on_straights = _rests_and_straights(
        t_imu, accel_sensor, gyro_sensor, t_spd, speed
    )
    entry: dict[str, Any] = {
        "method": "estimate",
        "straight_stretches": len(straights),
        "rest_intervals": len(rests),
        "stretch_criteria": _criteria(),
    }
    m = None
    if len(straights) >= MIN_STRETCHES:
        m = mounting_from_specific_force(f, straights, dv, moving if dv is not None else None)
        entry |= {
            "tilt_from": "straight_stretches",
            "fallback": False,
            "basis": "mean specific force over straight, steady stretches while moving "
            "(the frame upright on any tyre), weighted by length",
        }
        if m is None:
            return None, {
                **entry,
                "applied": False,
                "reason": "the mean specific force over the straight stretches is far from g: "
                "the identity rotation is used",
            }
    else:
        few = (
            f"{len(straights)} straight, steady stretch(es) while moving, fewer than the "
            f"{MIN_STRETCHES} the tilt needs" + ("" if have_speed else " (no speed stream)")
        )
        if rests:
            m = mounting_from_specific_force(
                f, rests, dv, moving if dv is not None else None, min_stretches=1
            )
        if m is None:
            return None, {
                **entry,
                "applied": False,
                "tilt_from": None,
                "fallback": False,
                "reason": few
                + (
                    f", and no rest of {REST_MIN_DURATION_S:g} s or more to fall back on"
                    if not rests
                    else ", and the specific force at rest is far from g"
                )
                + ": the identity rotation is used",
            }
        entry |= {
            "tilt_from": "rest",
            "fallback": True,
            "basis": "mean specific force at rest (gravity)",
            "warning": few + ": roll and pitch from the rests instead, which hold only if the "
            "machine stood upright (a side stand leans it 10-15°, a rider's foot at any angle)",
        }
    out = {**entry, **_mounting_entry(m, accel_bias_mg, entry["fallback"])}
    if out["yaw_sigma_deg"] is not None and not yaw_on_straights:
        # Fitted through the turns, the forward axis is turned by the toroidal tyres' lateral
        # specific force (see _rests_and_straights), the same way in every block of a ride
        # that brakes into and drives out of its corners alike: +4-6° on simulated figures of
        # eight, where no scatter showed it. The yaw is kept, without a ±.
        out["yaw_sigma_deg"] = None
        out["yaw"] = (
            f"from forward acceleration against d(speed)/dt through the turns (fewer than "
            f"{YAW_FIT_MIN_SAMPLES} samples nearly straight): no ±, the tyres' lateral force "
            "biases it"
        )
    return m.rotation.tolist(), out


def _mounting_entry(m: Any, accel_bias_mg: float, fallback: bool) -> dict[str, Any]:
    """The QA entry of an applied mounting: angles, their ± (:func:`tilt_sigma_deg`) and why.
    A tilt from rest (``fallback``) has no ±: a stand's lean (10-15°) or a rider's foot is in
    it by an amount no scatter between rests measures (each stop leans the same way)."""
    bias_deg = float(np.degrees(accel_bias_mg * 1e-3))  # b/g [rad] for b in units of g
    roll_floor = float(np.hypot(bias_deg, MOUNTING_CROSSFALL_ROLL_DEG))
    roll_s = None if fallback else tilt_sigma_deg(m.roll_sigma_deg, m.stretches, roll_floor)
    pitch_s = None if fallback else tilt_sigma_deg(m.pitch_sigma_deg, m.stretches, bias_deg)
    return {
        "applied": True,
        "roll_deg": m.roll_deg,
        "pitch_deg": m.pitch_deg,
        "yaw_deg": m.yaw_deg,
        "roll_sigma_deg": roll_s,
        "pitch_sigma_deg": pitch_s,
        "roll_pitch_sigma_deg": None if roll_s is None else max(roll_s, pitch_s),
        "roll_scatter_sigma_deg": m.roll_sigma_deg,
        "pitch_scatter_sigma_deg": m.pitch_sigma_deg,
        "accel_bias_floor_deg": bias_deg,
        "crossfall_roll_floor_deg": MOUNTING_CROSSFALL_ROLL_DEG,
        "sigma": "weighted standard error over the stretches times Student's t/2 for their "
        "number, and in quadrature the accelerometer's turn-on bias (accel_bias_floor_deg) and, "
        "for roll, the road's crossfall (crossfall_roll_floor_deg), which every stretch shares "
        "(None: a single stretch, or a tilt from rest)",
        "yaw_sigma_deg": m.yaw_sigma_deg,
        "yaw": "from forward acceleration against d(speed)/dt"
        if m.yaw_sigma_deg is not None
        else "not observable (accelerometer does not follow d(speed)/dt); kept at 0",
        "stretches": m.stretches,
        "samples": m.samples,
        "rotation_flu_from_sensor": m.rotation.tolist(),
    }


def reference_track(
    ref: dict[str, np.ndarray],
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The reference's speed and course rate on a 50 Hz grid, and where they are valid.

    Returns (grid [ns], speed [m/s], course rate [rad/s, NED], valid); the course rate is 0 and
    invalid where the reference is slower than 1.5 m/s (its course is noise there).
    """
    tr = ref["t_ns"]
    grid = np.arange(int(tr[0]), int(tr[-1]), 20_000_000, dtype=np.int64)
    sp, crs, ok = reference_velocity(tr, ref["x_m"], ref["y_m"], grid, 1.0)
    moving = ok & (sp > 1.5)
    rate = np.where(moving, np.gradient(np.unwrap(crs), grid.astype(np.float64) * 1e-9), 0.0)
    return grid, np.where(ok, sp, 0.0), rate, moving


def check_up_axis(
    t_imu: np.ndarray,
    gyro_sensor: np.ndarray,
    rot: list[list[float]],
    ref: dict[str, np.ndarray] | None,
    *,
    max_lag_s: float,
    min_quality: float,
) -> tuple[list[list[float]], dict[str, Any]]:
    """The estimated mounting's up axis checked against the reference's turns.

    The mean specific force gives the up axis only if the accelerometer reports specific force
    (REP-145: +g up at rest). A logger that writes acceleration (−g) turns the frame upside down,
    and the yaw gyro then turns left where the track turns right. Where the yaw rate correlates
    with the reference's course rate clearly better with its sign flipped, the mounting is turned
    half a turn about its forward axis, and the QA says so.
    """
    if ref is None or ref["t_ns"].size < 10:
        return rot, {"up_axis_check": "no reference to check the up axis against"}
    r = np.asarray(rot, dtype=np.float64)
    w = _smooth(t_imu, np.asarray(gyro_sensor, np.float64) @ r.T, 1.0)[:, 2]  # FLU z, up
    grid, _, rate, ok = reference_track(ref)
    # FLU z is positive turning left, the NED course rate positive turning right.
    same = clock_offset_xcorr(t_imu, -w, grid, rate, max_lag_s=max_lag_s, valid_b=ok)
    flipped = clock_offset_xcorr(t_imu, w, grid, rate, max_lag_s=max_lag_s, valid_b=ok)
    if same is None or flipped is None:
        return rot, {"up_axis_check": "too little motion to check the up axis"}
    entry = {"up_axis_quality": same.quality, "flipped_quality": flipped.quality}
    if flipped.quality >= min_quality and flipped.quality > same.quality + 0.3:
        half_turn = np.diag([1.0, -1.0, -1.0])  # about forward x: up becomes down
        return (half_turn @ r).tolist(), {
            **entry,
            "up_axis_check": "flipped: the yaw gyro follows the reference's turns only upside "
            "down (the accelerometer reports acceleration, not specific force)",
        }
    return rot, {**entry, "up_axis_check": "consistent with the reference's turns"}


#: Block length [s] for the clock offsets' ±: long enough for a turn or a speed change in most
#: blocks of a ride, short enough for several blocks in a minute's log.
OFFSET_BLOCK_S = 12.0
#: Lag searched [s] around the whole log's offset in each block: the blocks refine it, a block
#: with nothing to correlate must not find a peak seconds away.
OFFSET_BLOCK_SEARCH_S = 0.5


#: The clock offsets' correlations leave out this much [s] at each end of a stream: the
#: zero-phase low-pass (0.5-1 Hz, forward and backward) settles over about one period of its
#: cut-off, and a log that starts or stops while moving (no rest) has a ramp there that the
#: two streams' filters distort differently (tens of ms of bias on simulated logs).
OFFSET_EDGE_S = 2.0
#: The speed's offset is refitted on straights (|yaw rate| below STRAIGHT_MAX_YAW_RATE_RAD_S)
#: where they hold at least this share of the samples. In a turn the forward accelerometer
#: sees more than d(speed)/dt: the sideslip turns the body's x into the turn, by k·a_y/g, so
#: it picks up k·a_y²/g of the centripetal acceleration, and the lean carries the IMU inside
#: the wheels' path, whose speed it then does not share. Both come and go with the corners,
#: where the rider also brakes and accelerates, and shifted the peak by +20-40 ms.
OFFSET_STRAIGHT_MIN_SHARE = 0.3
#: ... and this far [s] from a turn: the lean builds up before the yaw rate does.
OFFSET_STRAIGHT_MARGIN_S = 1.0
#: The speed's offset leaves out speeds below this [m/s] (and 1 s around them).
OFFSET_MIN_SPEED_MPS = 2.0
#: A floor [s, 1σ] in quadrature on the ± of the speed's offset from the accelerometer, for a
#: lag every block shares and no scatter shows: the forward accelerometer reads a + g·θ, θ the
#: suspension's pitch under braking and drive (about 0.004 rad per m/s² through a pitch mode
#: near 1.4 Hz, damping 0.5; Cossalter, "Motorcycle Dynamics", ch. 4), which adds a copy of
#: the acceleration 4 % strong and 0.11 s late: 4-5 ms (measured on simulated logs with the
#: effect on and off).
OFFSET_SPEED_PITCH_FLOOR_S = 0.005


def _inside(t_ns: np.ndarray, edge_s: float) -> np.ndarray:
    """Samples more than ``edge_s`` from either end of the stream (see OFFSET_EDGE_S)."""
    t = np.asarray(t_ns, dtype=np.int64)
    e = int(edge_s * 1e9)
    return (t >= t[0] + e) & (t <= t[-1] - e)


def _dilate(t_ns: np.ndarray, mask: np.ndarray, margin_s: float) -> np.ndarray:
    """``mask`` widened by ``margin_s`` on both sides (one stream's median rate)."""
    if not mask.any() or t_ns.size < 2:
        return mask
    dt = float(np.median(np.diff(t_ns))) * 1e-9
    k = max(round(margin_s / dt), 0)
    if k == 0:
        return mask
    return np.convolve(mask.astype(np.float64), np.ones(2 * k + 1), mode="same") > 0.5


def offset_sigma_ns(
    t_a: np.ndarray,
    a: np.ndarray,
    t_b: np.ndarray,
    b: np.ndarray,
    offset_ns: int,
    min_quality: float,
    valid_b: np.ndarray | None = None,
) -> tuple[float | None, int]:
    """The ± [ns] of a clock offset from the same correlation on disjoint blocks of the log.

    The log (``a``'s span) is cut into :data:`OFFSET_BLOCK_S` blocks; in each, ``b`` with the
    whole log's ``offset_ns`` applied is correlated with ``a`` within ±
    :data:`OFFSET_BLOCK_SEARCH_S`; blocks whose peak reaches ``min_quality`` count, and the ±
    is :func:`pipeline.core.motion.block_sigma` of their offsets. It covers the noise of the
    peak and what the manoeuvres do to it; it does not cover a latency that every block shares
    (a filter's delay in one stream that the other lacks is part of the offset measured, and
    reported as such). Returns (±, blocks used); (None, n) below 3 usable blocks.
    """
    ta = np.asarray(t_a, dtype=np.int64)
    tb = np.asarray(t_b, dtype=np.int64) + np.int64(offset_ns)
    lo, hi = max(int(ta[0]), int(tb[0])), min(int(ta[-1]), int(tb[-1]))
    n = int((hi - lo) // int(OFFSET_BLOCK_S * 1e9))
    found = []
    for k in range(n):
        sel = (ta >= lo + k * int(OFFSET_BLOCK_S * 1e9)) & (
            ta < lo + (k + 1) * int(OFFSET_BLOCK_S * 1e9)
        )
        if sel.sum() < 10:
            continue
        est = clock_offset_xcorr(
            ta[sel], a[sel], tb, b, max_lag_s=OFFSET_BLOCK_SEARCH_S, valid_b=valid_b
        )
        # A peak on the search's edge is no peak: the block did not see the offset.
        edge = est is not None and abs(est.offset_ns) >= 0.98 * OFFSET_BLOCK_SEARCH_S * 1e9
        if est is not None and est.quality >= min_quality and not edge:
            found.append(offset_ns + est.offset_ns)
    sig = block_sigma(np.asarray(found, dtype=np.float64))
    return sig, len(found)


def _offset_verdict(
    est: Any, method: str, min_quality: float, base_ns: int, sig: tuple
) -> tuple[int, dict[str, Any]]:
    """The offset applied [ns] and the QA entry of one estimate: refused below ``min_quality``;
    with its ± (:func:`offset_sigma_ns` on the signals ``sig``) where accepted."""
    if est is None:
        return 0, {
            "method": method,
            "applied": False,
            "reason": "streams too short or do not overlap",
        }
    entry = {
        "method": method,
        "offset_s": (est.offset_ns + base_ns) * 1e-9,
        "quality": est.quality,
        "samples": est.samples,
        "min_quality": min_quality,
    }
    if est.quality < min_quality:
        return 0, {
            **entry,
            "applied": False,
            "reason": f"estimate refused: quality {est.quality:.2f} < {min_quality:.2f}",
        }
    if sig:
        sigma, blocks = offset_sigma_ns(*sig[:4], est.offset_ns, min_quality, *sig[4:])
        entry["offset_sigma_s"] = None if sigma is None else sigma * 1e-9
        entry["offset_sigma_blocks"] = blocks
        entry["offset_sigma"] = (
            f"scatter of the offset over {OFFSET_BLOCK_S:g} s blocks (Student's t/2 for "
            "their number); None below 3 blocks whose peak reaches min_quality"
        )
    return est.offset_ns + base_ns, {**entry, "applied": True}


def estimate_clock_offsets(
    want: dict[str, Any],
    imu: dict[str, np.ndarray],
    spd: dict[str, np.ndarray],
    ref: dict[str, np.ndarray] | None,
    *,
    max_lag_s: float,
    min_quality: float,
    forward_known: bool = True,
) -> tuple[dict[str, int], dict[str, Any]]:
    """Offsets [ns] to add to the speed and reference streams' times, and their QA entries.

    ``forward_known`` False (a mounting estimate that was refused, the identity kept): the
    IMU's x is not known to point forward, so the speed's offset is not sought in it (a phone
    flat at any yaw reads turns there; on simulated figures of eight that put the offset
    hundreds of ms off with a ± that did not hold it) but only through the reference.

    ``want`` maps ``speed`` / ``reference`` to an int (given, applied as is) or ``"estimate"``.
    ``imu`` holds FRD ``t_ns``, ``gyro_z``, ``accel_x``; ``spd`` ``t_ns``, ``speed_mps``; ``ref``
    the reference table's ``t_ns``, ``x_m``, ``y_m`` (or None).
    """
    out: dict[str, int] = {}
    qa: dict[str, Any] = {}
    t = imu["t_ns"]
    have_ref = ref is not None and ref["t_ns"].size >= 10

    def given(name: str) -> bool:
        v = want.get(name, 0)
        if v == "estimate":
            return False
        out[name] = int(v)
        qa[name] = {"method": "given", "offset_s": int(v) * 1e-9, "applied": True}
        return True

    def verdict(name: str, est: Any, method: str, base_ns: int = 0, sig: tuple = ()) -> None:
        out[name], qa[name] = _offset_verdict(est, method, min_quality, base_ns, sig)

    w = _smooth(t, imu["gyro_z"], 1.0)
    if not given("reference"):
        if not have_ref:
            out["reference"] = 0
            qa["reference"] = {
                "method": "estimate",
                "applied": False,
                "reason": "no reference stream",
            }
        else:
            grid, sp_ref, rate, ok = reference_track(ref)
            rate = heading_rate_from_course(grid, sp_ref, rate)
            ok = ok & _inside(grid, OFFSET_EDGE_S)
            est = clock_offset_xcorr(t, w, grid, rate, max_lag_s=max_lag_s, valid_b=ok)
            verdict(
                "reference",
                est,
                "yaw gyro against the reference's course rate (sideslip's lead removed)",
                sig=(t, w, grid, rate, ok),
            )
    if not given("speed"):
        est, method, sig = _speed_offset_estimate(
            t,
            w,
            imu["accel_x"],
            spd,
            ref if have_ref else None,
            qa,
            out,
            max_lag_s=max_lag_s,
            min_quality=min_quality,
            forward_known=forward_known,
        )
        verdict("speed", est, method, sig=sig)
        _speed_offset_qa(qa, est, method, forward_known)
        if not qa["speed"].get("applied"):
            out["speed"] = 0
    return out, qa


def _speed_offset_estimate(
    t: np.ndarray,
    w: np.ndarray,
    accel_x: np.ndarray,
    spd: dict[str, np.ndarray],
    ref: dict[str, np.ndarray] | None,
    qa: dict[str, Any],
    out: dict[str, int],
    *,
    max_lag_s: float,
    min_quality: float,
    forward_known: bool,
) -> tuple[Any, str, tuple]:
    """The speed's clock offset (see :func:`estimate_clock_offsets`): the forward
    accelerometer against d(speed)/dt (on straights where there are enough), else through the
    reference when its own offset was accepted. Returns (estimate or None, method, the
    signals for its ±)."""
    u = np.asarray(spd["speed_mps"], np.float64)
    ts = spd["t_ns"]
    est = None
    method = "forward accelerometer against d(speed)/dt"
    sig: tuple = ()
    if ts.size < 30:
        return est, method, sig
    dv = np.gradient(_smooth(ts, u, 0.5), ts.astype(np.float64) * 1e-9)
    # Below a walking pace the circuit's content is not the wheel's: pulses seconds
    # apart, and at a stop the residual it sometimes shows (a decay over seconds while
    # the wheel stands, see pipeline.sim.wheel_sensor). Both lag the deceleration.
    inside = _inside(ts, OFFSET_EDGE_S) & ~_dilate(
        ts, u < OFFSET_MIN_SPEED_MPS, OFFSET_STRAIGHT_MARGIN_S
    )
    if forward_known:
        ax = _smooth(t, accel_x, 0.5)
        est = clock_offset_xcorr(t, ax, ts, dv, max_lag_s=max_lag_s, valid_b=inside)
        sig = (t, ax, ts, dv, inside)
        if est is not None:
            # Straight on the speed's clock: the yaw rate at the stamps the first pass
            # puts on the IMU's.
            wz = np.interp((ts + est.offset_ns).astype(np.float64), t.astype(np.float64), w)
            straight = inside & ~_dilate(
                ts, np.abs(wz) >= STRAIGHT_MAX_YAW_RATE_RAD_S, OFFSET_STRAIGHT_MARGIN_S
            )
            if straight.sum() >= OFFSET_STRAIGHT_MIN_SHARE * inside.sum():
                est2 = clock_offset_xcorr(t, ax, ts, dv, max_lag_s=max_lag_s, valid_b=straight)
                if est2 is not None and est2.quality >= min_quality:
                    est, sig = est2, (t, ax, ts, dv, straight)
                    method = "forward accelerometer against d(speed)/dt, on straights"
    ref_on_imu_clock = bool(qa.get("reference", {}).get("applied"))
    if (est is None or est.quality < min_quality) and ref is not None and ref_on_imu_clock:
        # The reference on the IMU clock (its offset applied), against d(speed)/dt above.
        # Accelerations, not speeds: a stale reading (a constant) then does not correlate.
        # Only with the reference's own offset accepted: a refused one leaves the
        # reference seconds off, and the speed would inherit all of it (1.3 s on a
        # simulated figure of eight whose course rate correlated at 0.55).
        grid, sp, _, _ = reference_track(ref)
        grid = grid + out.get("reference", 0)
        d_ref = np.gradient(_smooth(grid, sp, 0.5), grid * 1e-9)
        est2 = clock_offset_xcorr(grid, d_ref, ts, dv, max_lag_s=max_lag_s, valid_b=inside)
        if est2 is not None and (est is None or est2.quality > est.quality):
            est = est2
            method = "d(speed)/dt against the reference's (on the IMU clock)"
            sig = (grid, d_ref, ts, dv, inside)
    return est, method, sig


def _speed_offset_qa(qa: dict[str, Any], est: Any, method: str, forward_known: bool) -> None:
    """The speed offset's QA entry completed: why none without a forward axis, the pitch
    floor on the accelerometer's ±; through the reference, not applied."""
    if est is None and not forward_known:
        qa["speed"]["reason"] = (
            "the mounting is unknown (its estimate was refused), and so is the "
            "accelerometer's forward axis; no accepted reference offset to go through"
        )
    if method.startswith("forward accelerometer") and qa["speed"].get("offset_sigma_s"):
        qa["speed"]["offset_sigma_s"] = float(
            np.hypot(qa["speed"]["offset_sigma_s"], OFFSET_SPEED_PITCH_FLOOR_S)
        )
        qa["speed"]["offset_sigma_floor_s"] = OFFSET_SPEED_PITCH_FLOOR_S
    if method.startswith("d(speed)/dt against the reference") and qa["speed"].get("applied"):
        # Through the reference the speed's offset carries the reference's error too, and
        # the GNSS's d(speed)/dt (positions differentiated twice) finds wrong peaks: on
        # simulated logs, hundreds of ms off with a ± (blocks' scatter and the reference's
        # in quadrature) of tens, and on real e-bike logs applied it raised the position
        # error against that same GNSS on every log it passed. So it is reported as a
        # figure, not applied; a given reference offset (the user's word) leaves only the
        # blocks' scatter, and the estimate is applied with it.
        if qa["reference"].get("method") != "given":
            qa["speed"].update(
                applied=False,
                offset_sigma_s=None,
                reason="found only through the reference, not trusted (two correlations in series)",
            )
