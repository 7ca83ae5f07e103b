"""Stage ``score``: paths (and the reference, when there is one) against the survey geometry."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.campaign import survey_from_config
from pipeline.core.metrics import distance_travelled, first_lap_index, xte_scores
from pipeline.io.tables import read_table

POLICY_TEXT = {
    "survey": "paths start at the run's surveyed start point and heading (config runs.<run>.start)",
    "reference": "paths start at the reference trajectory's first pose",
}


def score_paths(
    paths: dict[str, str | Path],
    reference_path: str | Path,
    out_json: str | Path,
    run_id: str,
    run: dict[str, Any],
    survey_cfg: dict[str, Any],
    params: dict[str, Any],
) -> None:
    """Write per-algorithm metrics for one run. ``params`` is the ``navigate`` section."""
    survey = survey_from_config(survey_cfg)
    rows = []
    ref, _ = read_table(reference_path, "reference")
    for algo, p in paths.items():
        cols, meta = read_table(p, "path")
        t = cols["t_ns"]
        dist = distance_travelled(t, cols["speed_mps"])
        lap = first_lap_index(dist, survey.perimeter_m)
        xte = survey.cross_track_error(cols["x_m"], cols["y_m"], run["direction"])
        m = xte_scores(t, xte, dist, survey.half_width_m, lap)
        row = {
            "run": run_id,
            "direction": run["direction"],
            "algorithm": algo,
            "lambda": meta["provenance"].get("lambda"),
            **m,
            "first_lap_time_s": None if lap is None else (int(t[lap]) - int(t[0])) * 1e-9,
            "duration_s": (int(t[-1]) - int(t[0])) * 1e-9,
            "distance_m": float(dist[-1]),
            "roll_clipped_samples": meta["provenance"].get("roll_clipped", 0),
        }
        if ref["t_ns"].size:
            # Position and roll error against the reference at the path's time stamps.
            rx = np.interp(t, ref["t_ns"], ref["x_m"])
            ry = np.interp(t, ref["t_ns"], ref["y_m"])
            err = np.hypot(cols["x_m"] - rx, cols["y_m"] - ry)
            row["position_error_rms_m"] = float(np.sqrt(np.mean(err**2)))
            row["position_error_final_m"] = float(err[-1])
            if algo != "noroll":
                rphi = np.interp(t, ref["t_ns"], ref["roll_rad"])
                row["roll_error_rms_deg"] = float(
                    np.rad2deg(np.sqrt(np.mean((cols["roll_rad"] - rphi) ** 2)))
                )
        rows.append(row)
    if ref["t_ns"].size:
        xte = survey.cross_track_error(ref["x_m"], ref["y_m"], run["direction"])
        dist = np.concatenate(
            [[0.0], np.cumsum(np.hypot(np.diff(ref["x_m"]), np.diff(ref["y_m"])))]
        )
        lap = first_lap_index(dist, survey.perimeter_m)
        rows.append(
            {
                "run": run_id,
                "direction": run["direction"],
                "algorithm": "reference",
                "lambda": None,
                **xte_scores(ref["t_ns"], xte, dist, survey.half_width_m, lap),
            }
        )
    out = {
        "run": run_id,
        "initial_pose_policy": params["initial_pose"],
        "initial_pose_policy_text": POLICY_TEXT[params["initial_pose"]],
        "xte_sign": "positive to the right of the direction of travel",
        "on_road": f"|XTE| <= {survey.half_width_m} m (half the road width)",
        "survey": survey_cfg,
        "metrics": rows,
    }
    Path(out_json).write_text(json.dumps(_clean(out), indent=1, sort_keys=True) + "\n")


def _clean(o: Any) -> Any:
    if isinstance(o, dict):
        return {k: _clean(v) for k, v in o.items()}
    if isinstance(o, list):
        return [_clean(v) for v in o]
    if isinstance(o, float) and not np.isfinite(o):
        return None
    if isinstance(o, np.generic):
        return _clean(o.item())
    return o
