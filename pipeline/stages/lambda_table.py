"""Stage ``lambda_table``: fit λ(u, ω) where truth has roll, with leave-one-run-out validation.

For each held-out run the table is fitted on the other runs and the Basic Algorithm is run on
the held-out run with (a) λ(u, ω) looked up per sample and (b) the constant λ that was best on
the other runs (from the λ sweep); both are scored against the survey.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from pipeline.campaign import survey_from_config
from pipeline.core.lambda_table import fit_lambda_table, lambda_needed, lambda_needed_yaw
from pipeline.core.metrics import distance_travelled, first_lap_index, xte_scores
from pipeline.core.navigate import integrate_position, integrate_yaw, yaw_rate_basic
from pipeline.io.tables import read_table
from pipeline.stages.navigate import initial_pose
from pipeline.stages.registry import Arg, Param, Stage

U_EDGES = np.array([0.5, 4.0, 5.5, 7.0, 8.5, 12.0])
W_EDGES = np.array([0.0, 0.15, 0.3, 0.45, 0.6, 1.0])


def _basic_with_lambda(sig: dict, pose0: Any, lam: np.ndarray | float, max_roll: float):
    t, u, w = sig["t_ns"], sig["speed_mps"], sig["gyro_z"]
    _, psi_dot, _ = yaw_rate_basic(u, w, lam, max_roll)
    psi = integrate_yaw(t, psi_dot, pose0.psi)
    return integrate_position(t, u, psi, pose0.x, pose0.y)


def lambda_table_cv(
    runs: dict[str, dict[str, str]],
    sweep_table: str,
    out_json: str,
    out_figure: str,
    cfg_runs: dict[str, Any],
    survey_cfg: dict[str, Any],
    navigate: dict[str, Any],
) -> None:
    """``runs``: run id → {"signals": path, "reference": path}."""
    from pipeline.report.figures import figure_lambda_table

    data = {}
    for rid, p in runs.items():
        sig, _ = read_table(p["signals"], "signals")
        ref, _ = read_table(p["reference"], "reference")
        if ref["t_ns"].size == 0 or not np.isfinite(ref["roll_rad"]).all():
            continue
        phi = np.interp(sig["t_ns"], ref["t_ns"], ref["roll_rad"])
        t_ref = (ref["t_ns"] - ref["t_ns"][0]) * 1e-9
        psi_dot = np.interp(sig["t_ns"], ref["t_ns"], np.gradient(np.unwrap(ref["yaw_rad"]), t_ref))
        targets = {
            "roll": lambda_needed(sig["speed_mps"], sig["gyro_z"], phi),
            "yaw": lambda_needed_yaw(sig["speed_mps"], sig["gyro_z"], psi_dot),
        }
        data[rid] = (sig, targets, p["reference"])
    out: dict[str, Any] = {"u_edges_mps": U_EDGES.tolist(), "omega_edges_rad_s": W_EDGES.tolist()}
    if len(data) < 2:
        out["note"] = "fewer than two runs with a reference roll: no λ(u, ω) table"
        Path(out_json).write_text(json.dumps(out, indent=1) + "\n")
        figure_lambda_table(None, [], out_figure)
        return
    sweep = pq.read_table(sweep_table).to_pydict()
    survey = survey_from_config(survey_cfg)
    max_roll = np.deg2rad(navigate["max_roll_deg"])

    def fit(ids: list[str], target: str):
        u = np.concatenate([data[r][0]["speed_mps"] for r in ids])
        w = np.concatenate([data[r][0]["gyro_z"] for r in ids])
        lam = np.concatenate([data[r][1][target] for r in ids])
        return fit_lambda_table(u, w, lam, U_EDGES, W_EDGES)

    def best_constant(ids: list[str]) -> float:
        keys = zip(sweep["run"], sweep["algorithm"], sweep["roll_model"], strict=True)
        rows = [
            i for i, (r, a, m) in enumerate(keys) if r in ids and a == "basic" and m == "pendulum"
        ]
        grid = sorted({sweep["lambda"][i] for i in rows})
        mean = [
            np.mean([sweep["xte_rms_m"][i] for i in rows if sweep["lambda"][i] == g]) for g in grid
        ]
        return float(grid[int(np.argmin(mean))])

    cv = []
    for held in data:
        train = [r for r in data if r != held]
        lam_c = best_constant(train)
        tables = {target: fit(train, target) for target in ("roll", "yaw")}
        sig = data[held][0]
        pose0, _ = initial_pose(
            navigate["initial_pose"], cfg_runs[held], survey_cfg, data[held][2], navigate
        )
        dist = distance_travelled(sig["t_ns"], sig["speed_mps"])
        lap = first_lap_index(dist, survey.perimeter_m)
        row: dict[str, Any] = {
            "held_out": held,
            "direction": cfg_runs[held]["direction"],
            "constant_lambda": lam_c,
        }
        cases = [
            (f"table_{k}", tb.lookup(sig["speed_mps"], sig["gyro_z"])) for k, tb in tables.items()
        ]
        for name, lam in [*cases, ("constant", lam_c)]:
            x, y = _basic_with_lambda(sig, pose0, lam, max_roll)
            xte = survey.cross_track_error(x, y, cfg_runs[held]["direction"])
            sc = xte_scores(sig["t_ns"], xte, dist, survey.half_width_m, lap)
            row[f"{name}_xte_rms_m"] = sc["xte_rms_m"]
            row[f"{name}_on_road_fraction"] = sc["on_road_fraction"]
        cv.append(row)
    full = {target: fit(list(data), target) for target in ("roll", "yaw")}
    for target, tb in full.items():
        out[f"lambda_table_{target}"] = [
            [None if not np.isfinite(v) else v for v in r] for r in tb.values.tolist()
        ]
        out[f"counts_{target}"] = tb.counts.tolist()
        out[f"fallback_lambda_{target}"] = tb.fallback
    out["cross_validation"] = cv
    for name in ("table_roll", "table_yaw", "constant"):
        out[f"mean_xte_rms_{name}_m"] = float(np.mean([r[f"{name}_xte_rms_m"] for r in cv]))
    Path(out_json).write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    figure_lambda_table(full["yaw"], cv, out_figure)


# --------------------------------------------------------------------------------------------
# Stage contract (pipeline.stages.registry)
# --------------------------------------------------------------------------------------------
def _run_tables(items: list[str]) -> dict[str, dict[str, str]]:
    """``RUN:SIGNALS:REFERENCE`` options -> ``{run: {"signals": ..., "reference": ...}}``."""
    runs = {}
    for item in items:
        rid, sig, ref = item.split(":")
        runs[rid] = {"signals": sig, "reference": ref}
    return runs


STAGES = (
    Stage(
        name="lambda-table",
        help="λ(u, ω) table fitted on the truth, leave-one-run-out validated",
        inputs=(
            Arg("--run-tables", many="append", metavar="RUN:SIGNALS:REFERENCE"),
            Arg("--sweep-table"),
        ),
        outputs=(Arg("--out-json"), Arg("--out-figure")),
        params=(
            Param("runs", dict, "runs"),
            Param("survey", dict, "survey"),
            Param("navigate", dict, "navigate"),
        ),
        call=lambda a, p: lambda_table_cv(
            _run_tables(a.run_tables),
            a.sweep_table,
            a.out_json,
            a.out_figure,
            p["runs"],
            p["survey"],
            p["navigate"],
        ),
    ),
)
