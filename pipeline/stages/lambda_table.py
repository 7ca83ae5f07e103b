"""Stage ``lambda_table``: a λ(u, ω) table against a constant λ, both fitted on equal terms.

Two targets, each with a table and a constant fitted to it on the same training samples:

* heading rate: per bin (and, for the constant, over all bins) the λ whose ψ̇ = ω/cos φ best
  matches the truth's yaw rate where |uω/g| is large enough to matter
  (:func:`pipeline.core.lambda_table.fit_lambda_table`);
* path: the sweep's objective, mean XTE RMS over the training runs — the constant λ that
  minimises it, and the heading-rate table's shape times the scale that minimises it.

Leave-one-run-out (beyond :data:`MAX_FOLDS` runs, that many folds of consecutive runs): fitted
on the other runs, every variant drives the held-out run and is scored against the survey, so
neither the table nor the constant is judged on its own data.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.campaign import survey_from_config
from pipeline.core.lambda_table import LambdaTable, fit_lambda_table, turning
from pipeline.core.metrics import distance_travelled, first_lap_index, xte_scores
from pipeline.core.navigate import integrate_position, integrate_yaw, yaw_rate_basic
from pipeline.io.tables import read_table
from pipeline.stages.navigate import initial_pose
from pipeline.stages.registry import Arg, Param, Stage

#: Speed bins: the default campaign corners at about 5.8 m/s (0.35 g) and 7 m/s (0.5 g).
U_EDGES = np.array([0.5, 4.0, 6.4, 8.5, 12.0])
#: |ω| bins: corner entries and exits below 0.4 rad/s, the corners' arcs at 0.55–0.75 rad/s.
W_EDGES = np.array([0.0, 0.2, 0.4, 0.55, 0.65, 1.0])
MIN_COUNT = 300  # 3 s at 100 Hz: a bin is fitted on at least one corner's worth of samples
MIN_C = 0.05  # |uω/g|: below, λ moves ψ̇ by under 0.25 % (see turning)
#: λ (constant) and scale (table) grids for the path objective, refined to the grid step.
LAMBDA_GRID = np.round(np.arange(0.80, 1.60 + 1e-9, 0.005), 6)
SCALE_GRID = np.round(np.arange(0.80, 1.25 + 1e-9, 0.005), 6)
VARIANTS = ("constant_yaw", "table_yaw", "constant_xte", "table_xte")
#: Cross-validation folds: leave-one-run-out up to this many runs; beyond, this many folds of
#: consecutive runs (config order), each held out whole. Every fold refits the table's scale on
#: its training runs (91 scales × a path per run), so leave-one-out grows with the square of the
#: runs: 9.5 s for 6 runs, 99 s for 24 and 1555 s for 96 (bench_campaign_scale.py); in six
#: folds the same 96 runs took 111 s, their mean held-out XTE RMS within 0.004 m of leave-one-out.
MAX_FOLDS = 6


def run_folds(ids: list[str], max_folds: int = MAX_FOLDS) -> list[list[str]]:
    """``ids`` in ``min(len(ids), max_folds)`` folds of consecutive runs, sizes differing by at
    most one (run i of n in fold ⌊i·k/n⌋): one run per fold, leave-one-out, when n ≤ max_folds."""
    n = len(ids)
    k = min(n, max_folds)
    return [[ids[i] for i in range(n) if i * k // n == f] for f in range(k)]


def true_yaw_rate(sig_t_ns: np.ndarray, ref: dict[str, np.ndarray]) -> np.ndarray:
    """The reference's yaw rate at the signal times (central differences of the unwrapped yaw)."""
    t_ref = (ref["t_ns"] - ref["t_ns"][0]) * 1e-9
    rate = np.gradient(np.unwrap(ref["yaw_rad"]), t_ref)
    return np.interp(sig_t_ns, ref["t_ns"], rate)


class RunData:
    """One run's signals, true yaw rate, start pose and survey scoring."""

    def __init__(
        self,
        sig: dict[str, np.ndarray],
        psi_dot: np.ndarray,
        pose0: Any,
        direction: str,
        survey: Any,
        max_roll: float,
    ) -> None:
        self.t, self.u, self.w = sig["t_ns"], sig["speed_mps"], sig["gyro_z"]
        self.psi_dot, self.pose0, self.direction = psi_dot, pose0, direction
        self.survey, self.max_roll = survey, max_roll
        self.dist = distance_travelled(self.t, self.u)
        self.lap = first_lap_index(self.dist, survey.perimeter_m)
        self._grid_xte: np.ndarray | None = None

    def scores(self, lam: np.ndarray | float) -> dict[str, Any]:
        """XTE scores of the Basic Algorithm with λ per sample (or one constant)."""
        _, psi_dot, _ = yaw_rate_basic(self.u, self.w, lam, self.max_roll)
        psi = integrate_yaw(self.t, psi_dot, self.pose0.psi)
        x, y = integrate_position(self.t, self.u, psi, self.pose0.x, self.pose0.y)
        xte = self.survey.cross_track_error(x, y, self.direction)
        return xte_scores(self.t, xte, self.dist, self.survey.half_width_m, self.lap)

    def sweep(self, lambdas: np.ndarray) -> np.ndarray:
        """XTE RMS for each constant λ (the sweep's compiled pass, the same objective)."""
        from pipeline.core.sweep import sweep_lambda

        m = sweep_lambda(
            self.t, self.u, self.w, self.pose0, lambdas, self.survey, self.direction,
            self.dist, self.lap, max_roll=self.max_roll,
        )  # fmt: skip
        return m["xte_rms_m"]

    def grid_xte(self) -> np.ndarray:
        """:meth:`sweep` on :data:`LAMBDA_GRID`, computed once: every fold this run trains in
        asks for the same numbers."""
        if self._grid_xte is None:
            self._grid_xte = self.sweep(LAMBDA_GRID)
        return self._grid_xte


def _concat(runs: list[RunData], key: str) -> np.ndarray:
    return np.concatenate([getattr(r, key) for r in runs])


def fit_variants(train: list[RunData]) -> tuple[dict[str, Any], LambdaTable]:
    """The four variants' λ (a constant or a table lookup function) fitted on ``train``."""
    u, w, pd = _concat(train, "u"), _concat(train, "w"), _concat(train, "psi_dot")
    max_roll = train[0].max_roll
    table = fit_lambda_table(
        u, w, pd, U_EDGES, W_EDGES, min_count=MIN_COUNT, min_c=MIN_C, max_roll=max_roll
    )
    xte = np.mean([r.grid_xte() for r in train], axis=0)
    lam_xte = float(LAMBDA_GRID[int(np.argmin(xte))])
    shapes = [table.lookup(r.u, r.w) for r in train]
    per_scale = [
        np.mean([r.scores(s * sh)["xte_rms_m"] for r, sh in zip(train, shapes, strict=True)])
        for s in SCALE_GRID
    ]
    scale = float(SCALE_GRID[int(np.argmin(per_scale))])
    return {
        "constant_yaw": table.fallback,
        "table_yaw": table,
        "constant_xte": lam_xte,
        "table_xte": (table, scale),
    }, table


def _apply(v: Any, run: RunData) -> np.ndarray | float:
    if isinstance(v, LambdaTable):
        return v.lookup(run.u, run.w)
    if isinstance(v, tuple):
        return v[1] * v[0].lookup(run.u, run.w)
    return float(v)


def _table_json(tb: LambdaTable) -> dict[str, Any]:
    return {
        "values": [[None if not np.isfinite(v) else v for v in r] for r in tb.values.tolist()],
        "counts": tb.counts.tolist(),
        "fallback_lambda": tb.fallback,
    }


def lambda_table_cv(
    runs: dict[str, dict[str, str]],
    out_json: str,
    out_figure: str,
    cfg_runs: dict[str, Any],
    survey_cfg: dict[str, Any],
    navigate: dict[str, Any],
) -> None:
    """``runs``: run id → {"signals": path, "reference": path}."""
    from pipeline.report.figures import figure_lambda_table

    survey = survey_from_config(survey_cfg)
    max_roll = np.deg2rad(navigate["max_roll_deg"])
    data: dict[str, RunData] = {}
    for rid, p in runs.items():
        sig, _ = read_table(p["signals"], "signals")
        ref, _ = read_table(p["reference"], "reference")
        if survey is None or ref["t_ns"].size < 2 or not np.isfinite(ref["yaw_rad"]).all():
            continue
        pose0, _ = initial_pose(
            navigate["initial_pose"], cfg_runs[rid], survey_cfg, p["reference"], navigate
        )
        psi_dot = true_yaw_rate(sig["t_ns"], ref)
        data[rid] = RunData(sig, psi_dot, pose0, cfg_runs[rid]["direction"], survey, max_roll)
    out: dict[str, Any] = {
        "u_edges_mps": U_EDGES.tolist(),
        "omega_edges_rad_s": W_EDGES.tolist(),
        "min_count": MIN_COUNT,
        "min_abs_u_omega_over_g": MIN_C,
    }
    note = "fewer than two runs with a reference yaw and a survey: no λ(u, ω) table"
    if len(data) >= 2:
        try:
            _cross_validate(data, out)
        except ValueError as e:  # too few turning samples in some training set
            note = f"no λ(u, ω) table: {e}"
        else:
            table = out.pop("_table")
            Path(out_json).write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
            figure_lambda_table(
                table, out["cross_validation"], out_figure, out.get("cross_validation_folds")
            )
            return
    out["note"] = note
    Path(out_json).write_text(json.dumps(out, indent=1) + "\n")
    figure_lambda_table(None, [], out_figure)


def _cross_validate(data: dict[str, RunData], out: dict[str, Any]) -> None:
    """Cross-validation rows, one per held-out run (:func:`run_folds`: leave-one-run-out up to
    :data:`MAX_FOLDS` runs), and the all-runs fit, into ``out`` (its table under ``_table``)."""
    cv = []
    folds = run_folds(list(data))
    for fold in folds:
        fitted, table = fit_variants([data[r] for r in data if r not in fold])
        for held in fold:
            run = data[held]
            row: dict[str, Any] = {
                "held_out": held,
                "direction": run.direction,
                "constant_yaw_lambda": fitted["constant_yaw"],
                "constant_xte_lambda": fitted["constant_xte"],
                "table_xte_scale": fitted["table_xte"][1],
                "table_bins_fitted": int(np.isfinite(table.values).sum()),
            }
            for name in VARIANTS:
                sc = run.scores(_apply(fitted[name], run))
                row[f"{name}_xte_rms_m"] = sc["xte_rms_m"]
                row[f"{name}_on_road_fraction"] = sc["on_road_fraction"]
            cv.append(row)
    if len(folds) < len(data):  # written only then: a leave-one-out campaign writes what it did
        out["cross_validation_folds"] = len(folds)
    fitted, table = fit_variants(list(data.values()))
    out["table_yaw"] = _table_json(table)
    out["constant_yaw_lambda"] = fitted["constant_yaw"]
    out["constant_xte_lambda"] = fitted["constant_xte"]
    out["table_xte_scale"] = fitted["table_xte"][1]
    out["turning_samples"] = int(sum(int(turning(r.u, r.w, MIN_C).sum()) for r in data.values()))
    out["in_sample_xte_rms_m"] = {
        name: float(
            np.mean([r.scores(_apply(fitted[name], r))["xte_rms_m"] for r in data.values()])
        )
        for name in VARIANTS
    }
    out["cross_validation"] = cv
    for name in VARIANTS:
        out[f"mean_xte_rms_{name}_m"] = float(np.mean([r[f"{name}_xte_rms_m"] for r in cv]))
    out["_table"] = table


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
        inputs=(Arg("--run-tables", many="append", metavar="RUN:SIGNALS:REFERENCE"),),
        outputs=(Arg("--out-json"), Arg("--out-figure")),
        params=(
            Param("runs", dict, "runs"),
            Param("survey", dict, "survey"),
            Param("navigate", dict, "navigate"),
        ),
        call=lambda a, p: lambda_table_cv(
            _run_tables(a.run_tables),
            a.out_json,
            a.out_figure,
            p["runs"],
            p["survey"],
            p["navigate"],
        ),
    ),
)
