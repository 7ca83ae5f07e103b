"""Stage ``score``: paths (and the reference, when there is one) against the survey geometry.

Per path variant: signed cross-track error statistics and time on the road (always); the
along-track error at each lap closure and the corner cutting at every corner (from the survey);
and, where the log has a reference trajectory, the position error (ATE after the configured
alignment), KITTI-style drift per segment length and the roll RMS error.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.campaign import survey_from_config
from pipeline.core.calibration import in_spans
from pipeline.core.metrics import (
    along_track_error_at_distance_laps,
    along_track_error_at_laps,
    corner_cutting,
    distance_travelled,
    first_lap_index,
    xte_scores,
)
from pipeline.core.outages import summarise
from pipeline.core.trajectory_metrics import ate, drift_percent, roll_rms_error
from pipeline.io.tables import read_table
from pipeline.progress import Progress
from pipeline.stages.registry import RUN_PARAMS, Arg, Param, Stage, pairs

POLICY_TEXT = {
    "survey": "paths start at the run's surveyed start point and heading (config runs.<run>.start)",
    "reference": "paths start at the reference's position at its first motion, heading along its course at its first moment of steady motion (navigate.start_speed_mps for navigate.start_hold_s) carried back by the yaw gyro (navigate.start_at)",
    "se2": "paths start at the surveyed start pose and are then moved by the rigid motion (SE(2)) that best fits the reference over their first navigate.align_seconds of motion",
}


def _corner_summary(rows: list[dict]) -> dict[str, float | None]:
    if not rows:
        return {"corner_cut_area_mean_m2": None, "corner_cut_peak_max_m": None, "corner_passes": 0}
    return {
        "corner_cut_area_mean_m2": float(np.mean([r["area_m2"] for r in rows])),
        "corner_cut_peak_max_m": float(np.max([r["peak_cut_m"] for r in rows])),
        "corner_passes": len(rows),
    }


def score_path(
    cols: dict, ref: dict, survey: Any, direction: str, score: dict[str, Any]
) -> tuple[dict, list]:
    """All metrics of one path; returns (flat metrics row, per-corner-pass rows).

    Survey metrics (cross-track error, laps, corners) only where there is a survey; reference
    metrics (ATE, mean and final position error, drift, roll error) only where there is a
    reference. A path that never moves scores nothing: a path standing still is exactly on
    a road it never drives, and that is not a result.
    """
    cols = score_window(cols, score.get("window") or {})
    t = cols["t_ns"]
    if t.size < 2:
        raise ValueError("the path has fewer than 2 samples in the scoring window")
    xy = np.column_stack([cols["x_m"], cols["y_m"]])
    if not np.isfinite(xy).all():
        raise ValueError(
            f"the path has {int((~np.isfinite(xy)).any(axis=1).sum())} non-finite positions"
        )
    dist = distance_travelled(t, cols["speed_mps"])
    extent = float(np.hypot(*(xy.max(axis=0) - xy.min(axis=0))))
    if dist[-1] < 1.0 or extent < 1.0:
        raise ValueError(
            f"the path never moves (distance travelled {dist[-1]:.2f} m, extent {extent:.2f} m): "
            "nothing to score"
        )
    row: dict[str, Any] = {}
    corners: list = []
    line = None
    if survey is not None:
        lap = first_lap_index(dist, survey.perimeter_m)
        xte = survey.cross_track_error(cols["x_m"], cols["y_m"], direction)
        row.update(xte_scores(t, xte, dist, survey.half_width_m, lap))
        row["first_lap_time_s"] = None if lap is None else (int(t[lap]) - int(t[0])) * 1e-9
        line = survey.centreline(direction)
        corners = corner_cutting(xy, line, survey.corners(), score["corner_window_m"], t_ns=t)
        row.update(_corner_summary(corners))
    row["duration_s"] = (int(t[-1]) - int(t[0])) * 1e-9
    row["distance_m"] = float(dist[-1])
    if ref["t_ns"].size:
        ref_xy = np.column_stack([ref["x_m"], ref["y_m"]])
        a = ate(
            t,
            xy,
            ref["t_ns"],
            ref_xy,
            alignment=score["alignment"],
            align_seconds=score["align_seconds"],
        )
        row.update(
            position_error_rms_m=a["rmse_m"],
            position_error_max_m=a["max_m"],
            position_error_final_m=a["final_m"],
            ate_alignment=a["alignment"],
        )
        row["position_error_mean_m"] = a["mean_m"]
        ref_on_t = np.column_stack(
            [np.interp(t, ref["t_ns"], ref["x_m"]), np.interp(t, ref["t_ns"], ref["y_m"])]
        )
        ref_dist = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(ref_on_t, axis=0).T))])
        drift = drift_percent(xy, ref_on_t, ref_dist, tuple(score["drift_segments_m"]))
        for seg, d in drift.items():
            row[f"drift_{seg:g}m_pct"] = d["translation_pct"]
            row[f"yaw_drift_{seg:g}m_deg_per_100m"] = d["rotation_deg_per_100m"]
        if line is not None:
            laps = along_track_error_at_laps(t, xy, ref["t_ns"], ref_xy, line)
        if np.isfinite(ref["roll_rad"]).all():
            row["roll_error_rms_deg"] = float(
                np.rad2deg(roll_rms_error(t, cols["roll_rad"], ref["t_ns"], ref["roll_rad"]))
            )
    elif line is not None:
        laps = along_track_error_at_distance_laps(xy, dist, line)
    if line is not None:
        row["along_track_error_laps_m"] = [r["along_track_error_m"] for r in laps]
        row["along_track_error_lap1_m"] = laps[0]["along_track_error_m"] if laps else None
    return row, corners


def score_window(cols: dict, window: dict[str, Any]) -> dict:
    """The path's rows within ``score.window``: at most ``max_s`` seconds and ``max_m`` metres
    from its first row (the reference's first motion under ``initial_pose: reference``)."""
    t = cols["t_ns"]
    keep = np.ones(t.size, bool)
    if window.get("max_s") is not None:
        keep &= (t - t[0]) <= round(window["max_s"] * 1e9)
    if window.get("max_m") is not None:
        keep &= distance_travelled(t, cols["speed_mps"]) <= window["max_m"]
    if keep.all():
        return cols
    return {k: v[keep] for k, v in cols.items()}


def _score_reference(
    ref: dict[str, np.ndarray], survey: Any, direction: str, score: dict[str, Any]
) -> tuple[dict, list]:
    """The truth itself against the survey: how far the rider's line is from the centreline
    (its speed from the steps between its positions; no reference to score it against)."""
    speed = np.concatenate(
        [
            [0.0],
            np.hypot(*np.diff(np.column_stack([ref["x_m"], ref["y_m"]]), axis=0).T)
            / np.maximum(np.diff(ref["t_ns"]) * 1e-9, 1e-9),
        ]
    )
    ref_cols = {
        "t_ns": ref["t_ns"],
        "x_m": ref["x_m"],
        "y_m": ref["y_m"],
        "speed_mps": speed,
        "roll_rad": ref["roll_rad"],
    }
    empty = {k: np.zeros(0) for k in ref} | {"t_ns": np.zeros(0, np.int64)}
    return score_path(ref_cols, empty, survey, direction, score)


def _score_variant(
    algo: str,
    path: str | Path,
    ref: dict,
    survey: Any,
    run_id: str,
    direction: str,
    score: dict[str, Any],
    spans: list[list[int]],
) -> tuple[dict, list] | str:
    """One variant's metrics row and corner rows, or why it is skipped. Path samples inside
    ``spans`` (its calibration's) are left out."""
    cols, meta = read_table(path, "path")
    if spans:
        keep = ~in_spans(cols["t_ns"], spans)
        cols = {k: v[keep] for k, v in cols.items()}
    prov = meta["provenance"]
    if prov.get("skipped"):
        return str(prov["skipped"])
    try:
        row, corners = score_path(cols, ref, survey, direction, score)
    except ValueError as e:
        return str(e)
    if algo in ("noroll", "complete", "simplified") or not np.isfinite(
        prov.get("lambda") or np.nan
    ):
        lam = None
    else:
        lam = prov.get("lambda")
    base = {"run": run_id, "direction": direction, "algorithm": algo}
    return {
        **base,
        "lambda": lam,
        "roll_model": prov.get("roll_model"),
        "roll_clipped_samples": prov.get("roll_clipped", 0),
        **row,
    }, corners


def score_paths(
    paths: dict[str, str | Path],
    reference_path: str | Path,
    out_json: str | Path,
    run_id: str,
    run: dict[str, Any],
    survey_cfg: dict[str, Any],
    params: dict[str, Any],
    score: dict[str, Any],
    calibration_path: str | Path | None = None,
    outages_path: str | Path | None = None,
) -> None:
    """Write per-variant metrics for one run. ``params`` is the ``navigate`` section.

    With a calibration (issue #27), the path samples its calibration used are left out of
    every metric, and metrics.json says which were used for what; with an outage table, each
    variant's row carries its outage medians and p95s, and the baselines get rows of their own
    (``outage_rows``)."""
    survey = survey_from_config(survey_cfg)
    rows, corner_rows = [], []
    ref, _ = read_table(reference_path, "reference")
    cal = json.loads(Path(calibration_path).read_text()) if calibration_path else None
    spans = (cal or {}).get("calibration_spans_ns", []) if (cal or {}).get("applied") else []
    # What the paths are scored against: with neither a survey nor a reference only distance
    # and duration are written (no error metrics, never a score of zero error).
    against = [
        n for n, have in (("survey", survey is not None), ("reference", ref["t_ns"].size)) if have
    ]
    skipped = {}
    # One step per path (a 1-hour 1 kHz path takes seconds to score): a line at most every 10 s.
    progress = Progress(f"score {run_id}", len(paths) + 1)
    for algo, p in paths.items():
        progress.update()
        got = _score_variant(algo, p, ref, survey, run_id, run["direction"], score, spans)
        if isinstance(got, str):
            skipped[algo] = got
            continue
        row, corners = got
        rows.append(row)
        corner_rows += [{"algorithm": algo, **c} for c in corners]
    if not rows:
        raise ValueError(
            f"run {run_id}: no path variant could be scored: "
            + "; ".join(f"{a}: {r}" for a, r in skipped.items())
        )
    if ref["t_ns"].size and survey is not None:
        row, corners = _score_reference(ref, survey, run["direction"], score)
        rows.append(
            {
                "run": run_id,
                "direction": run["direction"],
                "algorithm": "reference",
                "lambda": None,
                **row,
            }
        )
        corner_rows += [{"algorithm": "reference", **c} for c in corners]
    progress.done()
    outage_rows = _outage_rows(outages_path, rows, run_id, run["direction"])
    out = {
        "run": run_id,
        "initial_pose_policy": params["initial_pose"],
        "initial_pose_policy_text": POLICY_TEXT[params["initial_pose"]],
        "xte_sign": "positive to the right of the direction of travel",
        "on_road": f"|XTE| <= {survey.half_width_m} m (half the road width)"
        if survey is not None
        else "no survey: no survey metrics",
        "ate_alignment": score["alignment"],
        "corner_cutting": "signed area between path and centreline within ±corner_window_m of each corner, positive inside the turn",
        "survey": survey_cfg,
        "metrics": rows,
        "skipped_variants": skipped,
        "scored_against": against
        or "nothing: no survey and no reference (distance and duration only)",
        "score_window": score.get("window") or {},
        "corners": corner_rows,
        "calibration": cal
        if cal
        else "none (calibration.fit is empty): every metric uses every path sample",
        "scored_samples": "path samples outside calibration_spans_ns"
        if spans
        else "every path sample (in score.window)",
        "outage_rows": outage_rows,
    }
    Path(out_json).write_text(json.dumps(_clean(out), indent=1, sort_keys=True) + "\n")


def outage_summary(cols: dict[str, np.ndarray]) -> dict[str, dict[str, Any]]:
    """Per variant, the scored windows' count, median and p95 end error [m] per outage length,
    as metric columns ``outage_windows_<L>s``, ``outage_median_<L>s_m``, ``outage_p95_<L>s_m``."""
    out: dict[str, dict[str, Any]] = {}
    sc = np.asarray(cols["scored"], bool)
    lengths = sorted(set(np.asarray(cols["outage_s"]).tolist()))
    for v in sorted(set(np.asarray(cols["variant"]).tolist())):
        sel = sc & (np.asarray(cols["variant"]) == v)
        summ = summarise(cols["error_m"][sel], cols["outage_s"][sel], lengths)
        row: dict[str, Any] = {}
        for L, d in summ.items():
            row[f"outage_windows_{L:g}s"] = d["windows"]
            row[f"outage_median_{L:g}s_m"] = d["median_m"]
            row[f"outage_p95_{L:g}s_m"] = d["p95_m"]
        out[v] = row
    return out


def _outage_rows(
    outages_path: str | Path | None, rows: list[dict], run_id: str, direction: str
) -> list[dict]:
    """Add each path variant's outage columns to its row; the rest (baselines, uncalibrated
    variants) become rows of their own."""
    if not outages_path:
        return []
    cols, _ = read_table(outages_path, "outages")
    if not cols["variant"].size:
        return []
    summ = outage_summary(cols)
    by_algo = {r["algorithm"]: r for r in rows}
    extra = []
    for v, cells in summ.items():
        if v in by_algo:
            by_algo[v].update(cells)
        else:
            extra.append({"run": run_id, "direction": direction, "algorithm": v, **cells})
    return extra


def _clean(o: Any) -> Any:
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_clean(v) for v in o]
    if isinstance(o, float) and not np.isfinite(o):
        return None
    if isinstance(o, np.generic):
        return _clean(o.item())
    return o


STAGES = (
    Stage(
        name="score",
        help="paths -> metrics against the survey",
        inputs=(
            Arg("--path", many="append", metavar="ALGO=PATH"),
            Arg("--reference"),
            Arg("--calibration", required=False, help="stage calibrate's JSON"),
            Arg("--outages", required=False, help="stage outages' table"),
        ),
        outputs=(Arg("--out"),),
        params=(*RUN_PARAMS, Param("score", dict, "score")),
        call=lambda a, p: score_paths(
            pairs(a.path),
            a.reference,
            a.out,
            p["run_id"],
            p["run"],
            p["survey"],
            p["navigate"],
            p["score"],
            a.calibration,
            a.outages,
        ),
    ),
)
