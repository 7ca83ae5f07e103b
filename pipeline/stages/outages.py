"""Stage ``outages``: the GNSS-outage score of one run (issue #27; numerics in
:mod:`pipeline.core.outages`).

For each outage length of ``outages.lengths_s`` and each start every ``outages.every_s``
seconds of the reference's motion, every variant takes the reference's position and course at
the start and dead-reckons through the outage; the table holds the error at its end against
the reference, split along and across the reference's track. The variants:

* ``basic`` and the roll models of ``outages.variants`` (``basic-fused`` ...), from the
  conditioned signals, with the run's calibration applied when there is one (speed scale, yaw
  gyro, λ, the fused roll's crossover), and each again as ``<variant>-uncalibrated`` on the
  same windows;
* ``constant_velocity``: the reference's last velocity held (what a receiver reports);
* ``naive``: the plain Basic Algorithm, no filtering, no bias removal, speed as logged, at
  ``navigate.lambda`` (the development logs' naive bar).

An outage that overlaps a sample its calibration used is kept with ``scored = false`` and left
out of every summary. Writes ``results/<run>/outages.parquet`` (schema ``outages`` in
:mod:`pipeline.io.tables`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.core.calibration import apply_calibration, calibrated_navigate, overlaps_spans
from pipeline.core.motion import reference_velocity
from pipeline.core.navigate import Pose2D, navigate_basic
from pipeline.core.outages import (
    Windows,
    constant_velocity_end,
    dead_reckoned_end,
    end_errors,
    outage_starts,
    outage_windows,
)
from pipeline.io.tables import read_columns, read_table, write_table
from pipeline.stages.registry import RUN_PARAMS, Arg, Param, Stage

#: The reference's course and speed at a start: a central difference over this window [s]
#: (the naive bar's 1 s), and the speed above which the reference counts as moving [m/s].
COURSE_WINDOW_S = 1.0


def _free_path(t, u, w, wx, navigate: dict[str, Any], variant: str, lam: float):
    model = "pendulum" if variant == "basic" else variant.split("-", 1)[1]
    nav = navigate_basic(
        t,
        u,
        w,
        Pose2D(0.0, 0.0, 0.0),
        lam=lam,
        max_roll=np.deg2rad(navigate["max_roll_deg"]),
        roll=model,
        roll_params=navigate["roll_params"].get(model, {}),
        roll_rate=wx,
    )
    return nav.x, nav.y, nav.psi


def _naive_inputs(imu_path: str, speed_path: str) -> tuple[np.ndarray, ...]:
    imu, _ = read_columns(imu_path, "imu", ["t_ns", "gyro_x", "gyro_z"])
    spd, _ = read_table(speed_path, "speed")
    t = imu["t_ns"]
    ts = spd["t_ns"]
    u = (
        np.interp((t - t[0]) * 1e-9, (ts - t[0]) * 1e-9, spd["speed_mps"])
        if ts.size
        else np.zeros(t.size)
    )
    return t, np.maximum(u, 0.0), imu["gyro_z"], imu["gyro_x"]


def _rows(name: str, win: Windows, xe, ye, ref_end, scored, calibrated: bool) -> dict:
    err, along, cross = end_errors(xe, ye, *ref_end)
    n = win.length_s.size
    return {
        "variant": np.full(n, name, dtype=object),
        "outage_s": win.length_s,
        "t_start_ns": win.t_start_ns,
        "t_end_ns": win.t_end_ns,
        "error_m": err,
        "along_track_m": along,
        "cross_track_m": cross,
        "calibrated": np.full(n, calibrated),
        "scored": scored,
    }


@dataclass(frozen=True)
class RefWindows:
    """The outage windows of a run and the reference at both ends of each: the start pose the
    path takes (position, course, speed for the constant-velocity baseline), the end position
    and course the error is taken against, and whether both ends are valid."""

    win: Windows
    x0: np.ndarray
    y0: np.ndarray
    c0: np.ndarray
    v0: np.ndarray
    end: tuple[np.ndarray, np.ndarray, np.ndarray]
    valid: np.ndarray
    starts: int


def reference_windows(
    t_ns: np.ndarray, ref: dict[str, np.ndarray], params: dict[str, Any], lengths_s: list[float]
) -> RefWindows:
    """Outages of ``lengths_s`` starting every ``params["every_s"]`` s of the reference's motion
    within ``t_ns`` (the path's stamps), with the reference at both ends."""
    tr = ref["t_ns"]
    v, _, ok = reference_velocity(tr, ref["x_m"], ref["y_m"], t_ns, COURSE_WINDOW_S)
    starts = outage_starts(t_ns, ok & (v > params["min_speed_mps"]), params["every_s"])
    win = outage_windows(starts, lengths_s, int(min(t_ns[-1], tr[-1])))
    v0, c0, ok0 = reference_velocity(tr, ref["x_m"], ref["y_m"], win.t_start_ns, COURSE_WINDOW_S)
    _, c1, ok1 = reference_velocity(tr, ref["x_m"], ref["y_m"], win.t_end_ns, COURSE_WINDOW_S)

    def at(t: np.ndarray, k: str) -> np.ndarray:
        return np.interp((t - tr[0]) * 1e-9, (tr - tr[0]) * 1e-9, ref[k])

    x1, y1 = at(win.t_end_ns, "x_m"), at(win.t_end_ns, "y_m")
    return RefWindows(
        win,
        at(win.t_start_ns, "x_m"),
        at(win.t_start_ns, "y_m"),
        c0,
        v0,
        (x1, y1, c1),
        ok0 & ok1,
        int(starts.size),
    )


def p95_end_error(t_ns, x, y, psi, rw: RefWindows) -> float:
    """The 95th percentile of a path's end errors over the valid windows (NaN without any): the
    sweep's ``outage`` objective."""
    if not rw.valid.any():
        return float("nan")
    xe, ye = dead_reckoned_end(t_ns, x, y, psi, rw.win, rw.x0, rw.y0, rw.c0)
    err = end_errors(xe, ye, *rw.end)[0][rw.valid]
    return float(np.percentile(err, 95))


def outage_table(
    sig: dict[str, np.ndarray],
    ref: dict[str, np.ndarray],
    naive: tuple[np.ndarray, ...],
    cal: dict[str, Any] | None,
    params: dict[str, Any],
    navigate: dict[str, Any],
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Every variant's end error over every outage window, and what the table used."""
    t = sig["t_ns"]
    rw = reference_windows(t, ref, params, list(params["lengths_s"]))
    win = rw.win
    spans = (cal or {}).get("calibration_spans_ns", [])
    overlap = overlaps_spans(win.t_start_ns, win.t_end_ns, spans)
    scored = rw.valid & ~overlap
    parts = []
    applied = bool(cal and cal.get("applied"))
    u_cal, w_cal = apply_calibration(sig["speed_mps"], sig["gyro_z"], cal or {})
    nav_cal = calibrated_navigate(navigate, cal)  # λ and fused crossovers, when fitted
    u0, w0 = sig["speed_mps"], sig["gyro_z"]
    for variant in params["variants"]:
        runs = [(variant, u_cal, w_cal, nav_cal, applied)]
        if applied:
            runs.append((f"{variant}-uncalibrated", u0, w0, navigate, False))
        for name, u, w, nav, is_cal in runs:
            x, y, psi = _free_path(t, u, w, sig["gyro_x"], nav, variant, nav["lambda"])
            xe, ye = dead_reckoned_end(t, x, y, psi, win, rw.x0, rw.y0, rw.c0)
            parts.append(_rows(name, win, xe, ye, rw.end, scored, is_cal))
    tn, un, wn, wxn = naive
    x, y, psi = _free_path(tn, un, wn, wxn, navigate, "basic", navigate["lambda"])
    xe, ye = dead_reckoned_end(tn, x, y, psi, win, rw.x0, rw.y0, rw.c0)
    parts.append(_rows("naive", win, xe, ye, rw.end, scored, False))
    xe, ye = constant_velocity_end(win, rw.x0, rw.y0, rw.v0, rw.c0)
    parts.append(_rows("constant_velocity", win, xe, ye, rw.end, scored, False))
    cols = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
    info = {
        "windows": int(win.length_s.size),
        "scored_windows": int(scored.sum()),
        "calibration_overlap_windows": int(overlap.sum()),
        "starts": rw.starts,
        "calibration_applied": applied,
    }
    return cols, info


def outages_run(
    imu_path: str,
    speed_path: str,
    signals_path: str,
    reference_path: str,
    calibration_path: str | None,
    out: str | Path,
    run_id: str,
    params: dict[str, Any],
    navigate: dict[str, Any],
) -> None:
    """Write the run's outage table; a run without a reference gets an empty one, with why."""
    ref, _ = read_table(reference_path, "reference")
    cal = json.loads(Path(calibration_path).read_text()) if calibration_path else None
    prov: dict[str, Any] = {"stage": "outages", "run": run_id, "params": params}
    if ref["t_ns"].size < 10:
        prov["skipped"] = "the run has no reference trajectory"
        write_table(out, "outages", _empty(), prov)
        return
    sig, _ = read_columns(signals_path, "signals", ["t_ns", "speed_mps", "gyro_x", "gyro_z"])
    naive = _naive_inputs(imu_path, speed_path)
    cols, info = outage_table(sig, ref, naive, cal, params, navigate)
    cols["run"] = np.full(cols["outage_s"].size, run_id, dtype=object)
    write_table(out, "outages", cols, {**prov, **info, "calibration": cal})


def _empty() -> dict[str, np.ndarray]:
    from pipeline.io.tables import empty_columns

    return empty_columns("outages")


STAGES = (
    Stage(
        name="outages",
        help="GNSS-outage score: dead-reckoned error after 10-100 s without the reference",
        inputs=(
            Arg("--imu"),
            Arg("--speed"),
            Arg("--signals"),
            Arg("--reference"),
            Arg("--calibration", required=False),
        ),
        outputs=(Arg("--out"),),
        params=(*RUN_PARAMS, Param("outages", dict, "outages")),
        call=lambda a, p: outages_run(
            a.imu,
            a.speed,
            a.signals,
            a.reference,
            a.calibration,
            a.out,
            p["run_id"],
            p["outages"],
            p["navigate"],
        ),
    ),
)
