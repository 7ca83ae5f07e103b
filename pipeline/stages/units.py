"""Units and signs of a log's IMU and speed: applied at ingest (config ``ingest.units``), and
checked against the reference (GNSS) or, without one, for plausibility.

Loggers get these wrong in a handful of ways that all pass the stream contracts and then
spoil the navigation by tens of metres: an IMU in deg/s (REP-103 asks for rad/s), a speed in
km/h or mph, a speed with its sign reversed, a yaw gyro mirrored (a left-handed sensor triad),
an accelerometer in g. Each has a figure that gives it away:

* the yaw gyro against the reference's course rate: in a turn both are ψ̇ (thesis eq. 3, with
  cos φ ≈ 1), so their ratio is 1 for rad/s, 180/π for deg/s, and −1 for a mirrored gyro;
* the speed against the reference's ground speed: 1 for m/s, 3.6 for km/h, 2.237 for mph, −1
  for a reversed sign, anything else a plain calibration ratio (a wrong wheel circumference);
* without a reference, what a two-wheeler can do: |ω| of a few rad/s at most, a speed below
  ~90 m/s that is positive while it rides, and a specific force at rest of g = 9.81 m/s²
  (about 1 means the accelerometer is in g).

:func:`check_units` measures these figures in ``ingest`` (they go to ``qa.json``);
:func:`problems` turns them into named problems with the fix ``motonav init`` writes, or a
refusal when the figure cannot tell.
"""

from __future__ import annotations

from typing import Any

import numpy as np

#: Factors to SI of each unit the config names.
GYRO_UNITS = {"rad_s": 1.0, "deg_s": np.pi / 180.0}
SPEED_UNITS = {"m_s": 1.0, "km_h": 1.0 / 3.6, "mph": 0.44704}
ACCEL_UNITS = {"m_s2": 1.0, "g": 9.80665}
DEFAULT_UNITS: dict[str, Any] = {
    "gyro": "rad_s",
    "speed": "m_s",
    "accel": "m_s2",
    "speed_sign": 1,
    "speed_scale": 1.0,
    "gyro_signs": [1, 1, 1],
}
#: Largest plausible |ω| of a two-wheeler's frame [rad/s] (roll rates in a quick flick stay
#: under ~3 rad/s; a deg/s gyro read as rad/s shows tens).
MAX_PLAUSIBLE_RATE_RAD_S = 8.0
#: Largest plausible speed [m/s] (≈ 320 km/h).
MAX_PLAUSIBLE_SPEED_MPS = 90.0
#: A speed ratio within this of 1 (after the units) is reported, not corrected: GNSS ground
#: speed and a speed circuit differ by a few per cent on clean logs.
CALIBRATION_TOLERANCE = 0.05
#: A speed ratio names a unit when it lies within this factor of the unit's nominal ratio (the
#: rest is a calibration); km/h and mph lie 1.61 apart, and a speed circuit more than 15 % off
#: is more likely another mistake than a rolling radius.
_UNIT_MATCH = 1.15
#: The yaw-rate ratio: rad/s and deg/s differ by 57; cos φ and GNSS noise move it by < 2x.
_GYRO_MATCH = 2.5
G = 9.80665


def merged_units(params: dict[str, Any], run: dict[str, Any]) -> dict[str, Any]:
    """The units in force for a run: the defaults, the campaign's ``ingest.units``, then the
    run's ``runs.<run>.units``, key by key."""
    return {**DEFAULT_UNITS, **(params.get("units") or {}), **(run.get("units") or {})}


def is_default(units: dict[str, Any]) -> bool:
    """True when ``units`` change nothing."""
    return all(units.get(k, v) == v for k, v in DEFAULT_UNITS.items())


def apply_units(
    gyro: np.ndarray | None, accel: np.ndarray | None, speed: np.ndarray | None, units: dict
) -> dict[str, Any]:
    """Scale, in place, the sensor-frame (n, 3) ``gyro`` and ``accel`` and the ``speed`` to SI
    with ``units``; returns the ``qa.json`` entry saying what was applied (factors and signs)."""
    gs = np.asarray(units["gyro_signs"], np.float64) * GYRO_UNITS[units["gyro"]]
    acc = ACCEL_UNITS[units["accel"]]
    spd = SPEED_UNITS[units["speed"]] * float(units["speed_sign"]) * float(units["speed_scale"])
    if gyro is not None and not np.all(gs == 1.0):
        gyro *= gs[None, :]
    if accel is not None and acc != 1.0:
        accel *= acc
    if speed is not None and spd != 1.0:
        speed *= spd
    return {
        "given": {k: units[k] for k in DEFAULT_UNITS},
        "gyro_factors_sensor_xyz": gs.tolist(),
        "accel_factor": acc,
        "speed_factor": spd,
        "changed_nothing": is_default(units),
    }


def first_repeated_stamp(t_sorted: np.ndarray, file_order: np.ndarray | None) -> dict | None:
    """The first message whose stamp repeats (or precedes) the one before it, after sorting:
    its file-order index and how many do. None when the stamps strictly increase."""
    t = np.asarray(t_sorted, dtype=np.int64)
    if t.size < 2:
        return None
    bad = np.flatnonzero(np.diff(t) <= 0) + 1
    if not bad.size:
        return None
    i = int(bad[0])
    idx = int(file_order[i]) if file_order is not None and file_order.size == t.size else i
    return {"message_index": idx, "repeats": int(bad.size), "t_ns": int(t[i])}


def _lowpass(t_ns: np.ndarray, x: np.ndarray, cutoff_hz: float) -> np.ndarray:
    from pipeline.stages.alignment import _smooth

    return _smooth(t_ns, x, cutoff_hz)


def _gyro_vs_course(
    t_imu: np.ndarray, w_frd_z: np.ndarray, ref: dict[str, np.ndarray], max_lag_s: float
) -> dict[str, Any] | None:
    """Ratio and correlation of the yaw gyro (body FRD z) to the reference's course rate."""
    from pipeline.core.motion import clock_offset_xcorr
    from pipeline.stages.alignment import reference_track

    grid, _, rate, ok = reference_track(ref)
    if ok.sum() < 250:  # under 5 s of motion at 50 Hz: no figure
        return None
    w = _lowpass(t_imu, np.asarray(w_frd_z, np.float64), 1.0)
    # Both signs: a mirrored gyro's peak is the negative one (quality −0.5 read as "refused").
    pos = clock_offset_xcorr(t_imu, w, grid, rate, max_lag_s=max_lag_s, valid_b=ok)
    neg = clock_offset_xcorr(t_imu, -w, grid, rate, max_lag_s=max_lag_s, valid_b=ok)
    if pos is None or neg is None:
        return None
    best, sign = (pos, 1.0) if pos.quality >= neg.quality else (neg, -1.0)
    # The gyro at the reference's samples, their clocks lined up at the peak.
    wi = np.interp((grid + best.offset_ns).astype(np.float64), t_imu.astype(np.float64), w)
    r = rate[ok]
    wv = wi[ok]
    r, wv = r - r.mean(), wv - wv.mean()  # a bias moves the means, not the ratio
    spread_r = float(np.sqrt(np.mean(r**2)))
    if spread_r < 0.02:  # a straight ride: no turns to compare
        return None
    # sign · ratio of the spreads: symmetric in the noise of both (a least-squares slope of
    # either on the other is biased toward 0 or away from it by the other's noise).
    ratio = sign * float(np.sqrt(np.mean(wv**2))) / spread_r
    return {
        "ratio": ratio,
        "correlation": sign * best.quality,
        "lag_s": best.offset_ns * 1e-9,
        "course_rate_rms_rad_s": spread_r,
        "samples": int(ok.sum()),
    }


def _speed_vs_reference(
    t_spd: np.ndarray, u: np.ndarray, ref: dict[str, np.ndarray]
) -> dict[str, Any] | None:
    """Median ratio of the logged speed to the reference's ground speed where it moves."""
    from pipeline.stages.alignment import reference_track

    grid, sp, _, ok = reference_track(ref)
    moving = ok & (sp > 1.5)
    if moving.sum() < 250 or t_spd.size < 10:
        return None
    ui = np.interp(grid.astype(np.float64), t_spd.astype(np.float64), np.asarray(u, np.float64))
    ui, s = ui[moving], sp[moving]
    ratio = float(np.median(ui / s))
    return {
        "ratio": ratio,
        "iqr": [float(np.percentile(ui / s, 25)), float(np.percentile(ui / s, 75))],
        "samples": int(moving.sum()),
    }


def _accel_at_rest(t_imu: np.ndarray, gyro: np.ndarray, accel: np.ndarray) -> dict | None:
    """|specific force| over the quiet samples (gyro still): g for m/s², 1 for g units."""
    if t_imu.size < 30:
        return None
    w = _lowpass(t_imu, np.asarray(gyro, np.float64), 1.0)
    quiet = np.linalg.norm(w - np.median(w, axis=0), axis=1) < 0.05
    if quiet.sum() < 100:
        quiet = np.ones(t_imu.size, bool)  # no still stretch: the mean over the ride
    f = np.asarray(accel, np.float64)[quiet]
    f = f[np.isfinite(f).all(axis=1)]
    if not f.size:
        return None
    return {"norm_m_s2": float(np.linalg.norm(f.mean(axis=0))), "samples": int(f.shape[0])}


#: The checks look at the IMU at this rate at most: block means (a boxcar against aliasing)
#: keep a one-hour 1 kHz log's extra memory to a tenth of its columns.
CHECK_RATE_HZ = 100.0


def _decimated(t_ns: np.ndarray, *cols: np.ndarray) -> tuple[np.ndarray, ...]:
    """``t_ns`` and ``cols`` (rows in time) as means over blocks, to at most CHECK_RATE_HZ."""
    t = np.asarray(t_ns, np.int64)
    if t.size < 2 or t[-1] <= t[0]:
        return (t, *cols)
    k = int((t.size - 1) / ((int(t[-1]) - int(t[0])) * 1e-9) // CHECK_RATE_HZ)
    if k < 2:
        return (t, *cols)
    n = (t.size // k) * k
    out = [t[:n:k]]
    for c in cols:
        c = np.asarray(c[:n], np.float64)
        out.append(c.reshape(n // k, k, *c.shape[1:]).mean(axis=1))
    return tuple(out)


def check_units(
    t_imu: np.ndarray,
    gyro_sensor: np.ndarray,
    accel_sensor: np.ndarray,
    rotation: list[list[float]] | np.ndarray,
    t_spd: np.ndarray | None,
    u: np.ndarray | None,
    ref: dict[str, np.ndarray] | None,
    *,
    max_lag_s: float,
    speed_from_reference: bool = False,
) -> dict[str, Any]:
    """The figures that tell a log's units and signs (after the configured ones are applied).

    ``gyro_sensor``/``accel_sensor`` are (n, 3) in the sensor frame, ``rotation`` the mounting
    (FLU from sensor) the navigation will use, ``ref`` the reference table (or None). The
    ``qa.json`` ``units.check`` entry; :func:`problems` reads it.
    """
    out: dict[str, Any] = {}
    t_imu, g, accel_sensor = _decimated(t_imu, gyro_sensor, accel_sensor)
    g = np.asarray(g, np.float64)
    w_frd_z = -(g @ np.asarray(rotation, np.float64)[2])  # FLU z is up, FRD z down
    if g.shape[0] >= 10:
        out["gyro_abs_p99_rad_s"] = float(np.nanpercentile(np.abs(g), 99))
    have_ref = ref is not None and ref["t_ns"].size >= 10
    if have_ref:
        out["yaw_gyro_vs_course"] = _gyro_vs_course(t_imu, w_frd_z, ref, max_lag_s)
    if u is not None and t_spd is not None and u.size >= 10 and not speed_from_reference:
        uu = np.asarray(u, np.float64)
        moving = np.abs(uu) > 1.0
        out["speed_abs_p99_mps"] = float(np.nanpercentile(np.abs(uu), 99))
        out["speed_negative_fraction_moving"] = (
            float((uu[moving] < 0).mean()) if moving.any() else None
        )
        if have_ref:
            out["speed_vs_reference"] = _speed_vs_reference(t_spd, uu, ref)
    out["accel_at_rest"] = _accel_at_rest(t_imu, g, accel_sensor)
    return out


def _near(x: float, nominal: float, factor: float) -> bool:
    return nominal / factor <= x <= nominal * factor


def problems(
    check: dict[str, Any], units: dict[str, Any], up_axis: int | None = None
) -> list[dict[str, Any]]:
    """Problems in a ``units.check`` entry, each ``{"what", "figure", "fix"}`` where ``fix`` is the
    ``units`` keys that mend it (relative to ``units``, the ones in force), or ``{"what",
    "figure", "refuse"}`` when the figure cannot tell. ``up_axis`` is the sensor axis (0-2) that
    the mounting makes the yaw axis (None: not one axis, a mirror cannot be mended by a sign).
    """
    out: list[dict[str, Any]] = []
    out += _gyro_problems(check, units, up_axis)
    out += _speed_problems(check, units)
    out += _accel_problems(check, units)
    return out


def _gyro_problems(
    check: dict[str, Any], units: dict[str, Any], up_axis: int | None
) -> list[dict[str, Any]]:
    """The gyro's scale and the yaw gyro's sign, against the GNSS course rate, else plausible."""
    out: list[dict[str, Any]] = []
    gvc = check.get("yaw_gyro_vs_course")
    p99 = check.get("gyro_abs_p99_rad_s")
    if gvc and abs(gvc["correlation"]) >= 0.6:
        ratio = gvc["ratio"]
        fig = (
            f"yaw gyro / GNSS course rate = {ratio:+.2f} "
            f"(correlation {gvc['correlation']:+.2f} over {gvc['samples']} samples)"
        )
        mag = abs(ratio)
        if _near(mag, 1.0, _GYRO_MATCH):
            pass
        elif _near(mag, 180.0 / np.pi, _GYRO_MATCH) and units["gyro"] == "rad_s":
            out.append(
                {"what": "gyro in deg/s, not rad/s", "figure": fig, "fix": {"gyro": "deg_s"}}
            )
        else:
            out.append(
                {
                    "what": "yaw gyro scale matches neither rad/s nor deg/s",
                    "figure": fig,
                    "refuse": "give ingest.units.gyro",
                }
            )
        if ratio < 0:
            if up_axis is None:
                out.append(
                    {
                        "what": "yaw gyro mirrored (turns against the GNSS course)",
                        "figure": fig,
                        "refuse": "the mounting makes no single sensor axis the yaw axis; "
                        "give runs.<run>.units.gyro_signs",
                    }
                )
            else:
                signs = [int(s) for s in units["gyro_signs"]]
                signs[up_axis] = -signs[up_axis]
                out.append(
                    {
                        "what": f"yaw gyro mirrored (sensor {'xyz'[up_axis]} turns against the "
                        "GNSS course)",
                        "figure": fig,
                        "fix": {"gyro_signs": signs},
                    }
                )
    elif p99 is not None and p99 > MAX_PLAUSIBLE_RATE_RAD_S:
        fig = f"|ω| 99th percentile {p99:.1f} rad/s (a two-wheeler: < {MAX_PLAUSIBLE_RATE_RAD_S:g})"
        if units["gyro"] == "rad_s" and p99 * np.pi / 180 < MAX_PLAUSIBLE_RATE_RAD_S:
            out.append(
                {"what": "gyro in deg/s, not rad/s", "figure": fig, "fix": {"gyro": "deg_s"}}
            )
        else:
            out.append(
                {
                    "what": "gyro rates implausible",
                    "figure": fig,
                    "refuse": "give ingest.units.gyro",
                }
            )
    return out


def _speed_problems(check: dict[str, Any], units: dict[str, Any]) -> list[dict[str, Any]]:
    """The speed's unit, calibration and sign, against the GNSS ground speed, else plausible."""
    out: list[dict[str, Any]] = []
    svr = check.get("speed_vs_reference")
    if svr:
        ratio = svr["ratio"]
        fig = f"speed / GNSS ground speed = {ratio:+.3f} (median over {svr['samples']} samples)"
        fix: dict[str, Any] = {}
        what = []
        if ratio < 0:
            fix["speed_sign"] = -int(units["speed_sign"])
            what.append("speed sign reversed")
        mag = abs(ratio)
        cur = SPEED_UNITS[units["speed"]]
        for name, f in SPEED_UNITS.items():
            nominal = cur / f  # the ratio this unit would give, read in the current one
            if name != units["speed"] and _near(mag, nominal, _UNIT_MATCH):
                fix["speed"] = name
                what.append(
                    f"speed in {name.replace('_', '/')}, not {units['speed'].replace('_', '/')}"
                )
                mag /= nominal
                break
        if not fix.get("speed") and not _near(mag, 1.0, _UNIT_MATCH):
            out.append(
                {
                    "what": "speed scale matches no unit (m/s, km/h, mph)",
                    "figure": fig,
                    "refuse": "give ingest.units.speed or speed_scale",
                }
            )
        elif abs(mag - 1.0) > CALIBRATION_TOLERANCE:
            # Scale the speed to the reference's: a calibration ratio (rolling radius).
            fix["speed_scale"] = round(float(units["speed_scale"]) / mag, 4)
            what.append(f"speed calibration off by {100 * (mag - 1):+.1f} %")
        if fix:
            out.append({"what": "; ".join(what), "figure": fig, "fix": fix})
    else:
        neg = check.get("speed_negative_fraction_moving")
        top = check.get("speed_abs_p99_mps")
        if neg is not None and neg > 0.5:
            out.append(
                {
                    "what": "speed sign reversed",
                    "figure": f"{100 * neg:.0f} % of the moving samples are negative",
                    "fix": {"speed_sign": -int(units["speed_sign"])},
                }
            )
        if top is not None and top > MAX_PLAUSIBLE_SPEED_MPS:
            out.append(
                {
                    "what": "speed implausible for a two-wheeler",
                    "figure": f"|speed| 99th percentile {top:.1f} m/s",
                    "refuse": "no reference to tell km/h from mph; give ingest.units.speed",
                }
            )
    return out


def _accel_problems(check: dict[str, Any], units: dict[str, Any]) -> list[dict[str, Any]]:
    """The accelerometer's unit: |f| at rest is g in m/s², ~1 in g."""
    out: list[dict[str, Any]] = []
    acc = check.get("accel_at_rest")
    if acc:
        n = acc["norm_m_s2"]
        fig = f"|specific force| at rest = {n:.2f} (g = 9.81 m/s²)"
        if units["accel"] == "m_s2" and _near(n, 1.0, 1.3):
            out.append(
                {"what": "accelerometer in g, not m/s²", "figure": fig, "fix": {"accel": "g"}}
            )
    return out


def up_sensor_axis(rotation: list[list[float]] | None) -> int | None:
    """The sensor axis the mounting rotation (FLU from sensor) makes the vehicle's up axis, when
    one axis is (within ~25°); None otherwise."""
    r = np.eye(3) if rotation is None else np.asarray(rotation, np.float64)
    up = r[2]
    k = int(np.argmax(np.abs(up)))
    return k if abs(up[k]) > 0.9 else None
