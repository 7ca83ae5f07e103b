"""Stage ``sweep``: one job per run evaluates the whole parameter space, scored, as a tidy table.

Axes: the λ grid of the pendulum model (one compiled pass, :func:`pipeline.core.sweep.sweep_lambda`),
every configured roll model and algorithm at the configured settings, and a list of low-pass
cutoffs (the run is re-conditioned for each). Rows: run, direction, algorithm, roll model, λ,
cutoff and every metric.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.campaign import lambda_grid, survey_from_config
from pipeline.core.metrics import distance_travelled, first_lap_index, xte_scores
from pipeline.core.sweep import METRIC_KEYS, sweep_lambda
from pipeline.io.tables import read_table
from pipeline.stages.condition import condition_signals
from pipeline.stages.navigate import initial_pose, navigate_variant, variants

METRICS = (*METRIC_KEYS, "on_road_first_lap")


def sweep_run(
    tables: dict[str, str | Path],
    out_path: str | Path,
    run_id: str,
    run: dict[str, Any],
    survey_cfg: dict[str, Any],
    navigate: dict[str, Any],
    sweep: dict[str, Any],
    condition: dict[str, Any],
    wheel_radius_m: float,
) -> None:
    """``tables``: paths of the run's ``imu``, ``speed``, ``wheel_ticks`` and ``reference`` tables."""
    imu, _ = read_table(tables["imu"], "imu")
    spd, _ = read_table(tables["speed"], "speed")
    wt, _ = read_table(tables["wheel_ticks"], "wheel_ticks")
    survey = survey_from_config(survey_cfg)
    pose0 = initial_pose(navigate["initial_pose"], run, survey_cfg, tables["reference"])
    lambdas = lambda_grid(sweep["lambda"])
    cutoffs = sweep["cutoff_hz"] or [condition["lowpass"]["cutoff_hz"]]
    others = [
        v
        for v in variants({**navigate, "algorithms": sweep["algorithms"] or navigate["algorithms"]})
        if v != "basic"
    ]
    cols: dict[str, list] = {
        k: []
        for k in (
            "run",
            "direction",
            "algorithm",
            "roll_model",
            "lambda",
            "cutoff_hz",
            "duration_s",
            *METRICS,
        )
    }

    def add(
        algo: str, model: str, lam: np.ndarray, cutoff: float, duration: float, m: dict
    ) -> None:
        k = lam.size
        cols["run"] += [run_id] * k
        cols["direction"] += [run["direction"]] * k
        cols["algorithm"] += [algo] * k
        cols["roll_model"] += [model] * k
        cols["lambda"] += lam.tolist()
        cols["cutoff_hz"] += [float(cutoff)] * k
        cols["duration_s"] += [duration] * k
        for key in METRICS:
            cols[key] += np.atleast_1d(m[key]).tolist()

    for cutoff in cutoffs:
        cond = {**condition, "lowpass": {**condition["lowpass"], "cutoff_hz": float(cutoff)}}
        sig, _ = condition_signals(imu, spd, wt, cond, wheel_radius_m)
        t, u, w = sig["t_ns"], sig["speed_mps"], sig["gyro_z"]
        dist = distance_travelled(t, u)
        lap = first_lap_index(dist, survey.perimeter_m)
        duration = (int(t[-1]) - int(t[0])) * 1e-9
        max_roll = np.deg2rad(navigate["max_roll_deg"])
        # The block's closed-form distance or a surveyed polyline's (through a grid): both exact.
        m = sweep_lambda(
            t, u, w, pose0, lambdas, survey, run["direction"], dist, lap, max_roll=max_roll
        )
        add("basic", "pendulum", lambdas, cutoff, duration, m)
        for name in others:
            nav = navigate_variant(name, sig, pose0, navigate, wt)
            d = distance_travelled(nav.t_ns, nav.u)
            xte = survey.cross_track_error(nav.x, nav.y, run["direction"])
            sc = xte_scores(
                nav.t_ns, xte, d, survey.half_width_m, first_lap_index(d, survey.perimeter_m)
            )
            algo, _, model = name.partition("-")
            model = model or nav.info.get("roll_model", "none")
            lam = (
                np.array([nav.info["lambda"]])
                if np.isfinite(nav.info.get("lambda", np.nan))
                else np.array([np.nan])
            )
            add(algo, model, lam, cutoff, duration, sc)
    table = pa.table(cols)
    meta = {
        "table": "sweep",
        # Under the se2 policy the sweep still starts every path at the surveyed pose, unaligned.
        "initial_pose_policy": "survey"
        if navigate["initial_pose"] == "se2"
        else navigate["initial_pose"],
        "lambda_grid": sweep["lambda"],
    }
    table = table.replace_schema_metadata({"motonav": json.dumps(meta, sort_keys=True)})
    Path(out_path).parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, out_path, compression="zstd")
