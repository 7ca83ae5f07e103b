"""Figures: paths over the surveyed road (thesis Figs. 1, 15) and metrics against λ."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from pipeline.campaign import survey_from_config
from pipeline.core.geometry import RoundedRectangle
from pipeline.io.tables import read_table

#: PNG metadata without the matplotlib version or a date, so figures are byte-reproducible.
PNG_META = {"Software": None}

STYLE = {
    "reference": {"color": "0.15", "lw": 1.0, "label": "truth (reference)"},
    "basic": {"color": "#1f5fbf", "lw": 1.6, "label": "Basic (roll from eq. 2)"},
    "noroll": {"color": "#d62728", "lw": 1.3, "label": "No-roll (ψ̇ = ω)"},
}


def _save(fig: plt.Figure, out: str | Path) -> None:
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130, metadata=PNG_META)
    plt.close(fig)


def draw_survey(ax: plt.Axes, survey: RoundedRectangle, direction: str = "cw") -> None:
    """The road as a grey band (centreline ± half width) with a dashed centreline; east right, north up."""
    line = survey.centreline(direction).points
    closed = np.vstack([line, line[:1]])
    d = np.diff(closed, axis=0)
    d = np.vstack([d, d[:1]])
    d /= np.hypot(d[:, 0], d[:, 1])[:, None]
    right = np.column_stack([-d[:, 1], d[:, 0]])
    for sgn in (-1, 1):
        edge = closed + sgn * survey.half_width_m * right
        ax.plot(edge[:, 1], edge[:, 0], color="0.55", lw=0.8)
    outer = closed + survey.half_width_m * right
    inner = closed - survey.half_width_m * right
    ring = np.vstack([outer, inner[::-1]])
    ax.fill(ring[:, 1], ring[:, 0], color="0.88", lw=0, zorder=0)
    ax.plot(closed[:, 1], closed[:, 0], color="0.6", lw=0.6, ls=(0, (4, 4)))
    ax.set_aspect("equal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")


def figure_run_paths(
    paths: dict[str, str],
    reference: str,
    signals: str,
    out: str,
    run_id: str,
    run: dict[str, Any],
    survey_cfg: dict[str, Any],
) -> None:
    """Map of every path over the road, cross-track error against time, and roll against time."""
    survey = survey_from_config(survey_cfg)
    ref, _ = read_table(reference, "reference")
    fig = plt.figure(figsize=(12, 6.2), layout="constrained")
    gs = fig.add_gridspec(2, 2, width_ratios=[1.25, 1])
    ax = fig.add_subplot(gs[:, 0])
    ax_x = fig.add_subplot(gs[0, 1])
    ax_r = fig.add_subplot(gs[1, 1], sharex=ax_x)
    draw_survey(ax, survey, run["direction"])
    t0 = None
    if ref["t_ns"].size:
        ax.plot(ref["y_m"], ref["x_m"], **STYLE["reference"])
        t0 = int(ref["t_ns"][0])
        ax_r.plot((ref["t_ns"] - t0) * 1e-9, np.rad2deg(ref["roll_rad"]), **STYLE["reference"])
    for algo, p in paths.items():
        cols, meta = read_table(p, "path")
        t0 = int(cols["t_ns"][0]) if t0 is None else t0
        st = dict(STYLE.get(algo, {"label": algo}))
        lam = meta["provenance"].get("lambda")
        if algo == "basic" and lam is not None:
            st["label"] = f"Basic, λ = {lam:g}"
        ax.plot(cols["y_m"], cols["x_m"], **st)
        ts = (cols["t_ns"] - t0) * 1e-9
        xte = survey.cross_track_error(cols["x_m"], cols["y_m"], run["direction"])
        ax_x.plot(ts, xte, **st)
        if algo != "noroll":
            ax_r.plot(ts, np.rad2deg(cols["roll_rad"]), **st)
        pose = meta["provenance"].get("initial_pose")
    if pose:
        ax.plot(
            pose["y_m"],
            pose["x_m"],
            marker="o",
            ms=6,
            mfc="white",
            mec="k",
            ls="",
            label="start (survey)",
        )
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=2, frameon=False, fontsize=9)
    ax.set_title(
        f"Run {run_id} ({'clockwise' if run['direction'] == 'cw' else 'counter-clockwise'})"
    )
    hw = survey.half_width_m
    ax_x.axhspan(-hw, hw, color="0.9", zorder=0)
    ax_x.set_ylim(-4 * hw, 4 * hw)
    ax_x.set_ylabel("cross-track error [m]\n(+ right of travel)")
    ax_x.set_title(f"road edge at ±{hw:g} m (grey band)", fontsize=9)
    ax_r.set_ylabel("roll φ [deg] (+ right side down)")
    ax_r.set_xlabel("time [s]")
    for a in (ax_x, ax_r):
        a.grid(alpha=0.3)
    _save(fig, out)


def sweep_table_and_figure(
    sweeps: list[str], out_table: str, out_figure: str, params: dict[str, Any]
) -> None:
    """Concatenate per-run sweep tables into one tidy table and plot metrics against λ."""
    tables = [pq.read_table(s) for s in sweeps]
    table = pa.concat_tables([t.replace_schema_metadata(None) for t in tables])
    meta = {
        "table": "sweep",
        "tyre_lambda": params.get("tyre_lambda"),
        "configured_lambda": params["navigate"]["lambda"],
    }
    table = table.replace_schema_metadata({"motonav": json.dumps(meta, sort_keys=True)})
    Path(out_table).parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, out_table, compression="zstd")
    d = table.to_pydict()
    runs = list(dict.fromkeys(d["run"]))
    panels = [
        ("xte_rms_m", "XTE RMS [m]"),
        ("xte_p95_m", "XTE 95th percentile [m]"),
        ("on_road_fraction", "fraction of time on the road"),
        ("time_to_leave_road_s", "time until leaving the road [s]\n(run length if never)"),
    ]
    fig, axes = plt.subplots(2, 2, figsize=(11, 7), layout="constrained", sharex=True)
    cw_colors = plt.cm.Blues(
        np.linspace(0.5, 0.95, max(1, sum(1 for r in runs if _dir(d, r) == "cw")))
    )
    ccw_colors = plt.cm.Oranges(
        np.linspace(0.5, 0.95, max(1, sum(1 for r in runs if _dir(d, r) == "ccw")))
    )
    ci = {"cw": 0, "ccw": 0}
    for r in runs:
        m = np.array([x == r for x in d["run"]])
        lam = np.array(d["lambda"])[m]
        direction = _dir(d, r)
        color = (cw_colors if direction == "cw" else ccw_colors)[ci[direction]]
        ci[direction] += 1
        for ax, (key, _) in zip(axes.flat, panels, strict=True):
            y = np.array(
                [np.nan if v is None else v for v in np.array(d[key], dtype=object)[m]], dtype=float
            )
            if key == "time_to_leave_road_s":  # never left: the whole run
                y = np.where(np.isnan(y), np.array(d["duration_s"])[m], y)
            ax.plot(lam, y, color=color, lw=1.4, label=f"{r} ({direction})")
    for ax, (_, label) in zip(axes.flat, panels, strict=True):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
        ax.axvline(params["navigate"]["lambda"], color="k", ls=":", lw=1)
        if params.get("tyre_lambda"):
            ax.axvline(params["tyre_lambda"], color="0.4", ls="--", lw=1)
    for ax in axes[1]:
        ax.set_xlabel("λ (eq. 2)")
    axes[0, 0].legend(fontsize=8, ncol=2)
    note = f"dotted: configured λ = {params['navigate']['lambda']:g}"
    if params.get("tyre_lambda"):
        note += f"; dashed: λ implied by the simulated tyres = {params['tyre_lambda']:.3f}"
    fig.suptitle(f"Basic Algorithm over the λ grid — {note}", fontsize=10)
    _save(fig, out_figure)


def _dir(d: dict[str, list], run: str) -> str:
    return d["direction"][d["run"].index(run)]


def figure_campaign_montage(
    runs: dict[str, dict[str, Any]],
    paths: dict[str, dict[str, str]],
    out: str,
    survey_cfg: dict[str, Any],
) -> None:
    """Thesis Fig. 15: every run's paths over the survey, clockwise runs left, counter-clockwise right."""
    survey = survey_from_config(survey_cfg)
    cw = [r for r in runs if runs[r]["direction"] == "cw"]
    ccw = [r for r in runs if runs[r]["direction"] == "ccw"]
    nrow = max(len(cw), len(ccw), 1)
    fig, axes = plt.subplots(nrow, 2, figsize=(9, 3.3 * nrow), layout="constrained", squeeze=False)
    for col, group in enumerate((cw, ccw)):
        for row in range(nrow):
            ax = axes[row, col]
            if row >= len(group):
                ax.axis("off")
                continue
            run = group[row]
            draw_survey(ax, survey, runs[run]["direction"])
            for algo, p in paths[run].items():
                cols, _ = read_table(p, "path" if algo != "reference" else "reference")
                if cols["t_ns"].size:
                    st = dict(STYLE.get(algo, {"label": algo}))
                    ax.plot(cols["y_m"], cols["x_m"], **st)
            ax.set_title(f"{run} ({'clockwise' if col == 0 else 'counter-clockwise'})", fontsize=10)
    h, lab = axes[0, 0].get_legend_handles_labels()
    fig.legend(h, lab, loc="outside lower center", ncol=3, frameon=False)
    _save(fig, out)
