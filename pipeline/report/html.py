"""The campaign HTML page: metrics table, best-λ table and every figure, with provenance."""

from __future__ import annotations

import csv
import html
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from pipeline import __version__
from pipeline.io.tables import read_sweep_table

METRIC_COLUMNS = [
    ("run", "run", None),
    ("direction", "dir.", None),
    ("algorithm", "algorithm", None),
    ("lambda", "λ", "{:.2f}"),
    ("xte_rms_m", "XTE RMS [m]", "{:.2f}"),
    ("xte_p95_m", "XTE p95 [m]", "{:.2f}"),
    ("xte_max_m", "XTE max [m]", "{:.2f}"),
    ("on_road_fraction", "on road", "{:.1%}"),
    ("time_to_leave_road_s", "leaves road at [s]", "{:.1f}"),
    ("distance_to_leave_road_m", "… after [m]", "{:.0f}"),
    ("first_lap_time_s", "first lap done [s]", "{:.1f}"),
    ("on_road_first_lap", "on road through lap 1", None),
    ("along_track_error_lap1_m", "along-track error at lap 1 [m]", "{:.2f}"),
    ("corner_cut_area_mean_m2", "corner cut, mean area [m²]", "{:.1f}"),
    ("corner_cut_peak_max_m", "corner cut, peak [m]", "{:.2f}"),
    ("position_error_rms_m", "ATE RMS [m]", "{:.2f}"),
    ("position_error_mean_m", "mean pos. error [m]", "{:.2f}"),
    ("position_error_final_m", "final pos. error [m]", "{:.2f}"),
    ("drift_100m_pct", "drift 100 m [%]", "{:.2f}"),
    ("drift_400m_pct", "drift 400 m [%]", "{:.2f}"),
    ("roll_error_rms_deg", "roll error RMS [°]", "{:.2f}"),
]

SUMMARY_COLUMNS = [
    ("xte_rms_m", "mean XTE RMS [m]", "{:.2f}"),
    ("on_road_fraction", "mean time on road", "{:.1%}"),
    ("position_error_rms_m", "mean ATE RMS [m]", "{:.2f}"),
    ("position_error_mean_m", "mean position error [m]", "{:.2f}"),
    ("roll_error_rms_deg", "mean roll error RMS [°]", "{:.2f}"),
    ("drift_400m_pct", "mean drift 400 m [%]", "{:.2f}"),
]

CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;max-width:1250px;margin:2em auto;padding:0 1em;color:#222}
h1{font-size:1.6em}h2{font-size:1.25em;margin-top:2em;border-bottom:1px solid #ddd}
table{border-collapse:collapse;font-size:0.85em;margin:1em 0}
th,td{border:1px solid #ccc;padding:3px 7px;text-align:right}th{background:#f3f3f3}
td.l{text-align:left}tr.basic td{background:#f2f6fd}tr.noroll td{background:#fdf3f3}
figure{margin:1.2em 0}figure img{max-width:100%;border:1px solid #eee}figcaption{font-size:0.85em;color:#555}
.note{font-size:0.85em;color:#555}code{background:#f5f5f5;padding:0 3px}
"""


def _fmt(v: Any, f: str | None) -> str:
    if v is None or (isinstance(v, float) and np.isnan(v)):
        return "never" if f == "{:.1f}" or f == "{:.0f}" else "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return f.format(v) if f else str(v)


def lambda_table_section(lt: dict[str, Any]) -> list[str]:
    """The λ(u, ω) table against constants fitted on the same target and data, held out."""
    h = ["<h3>A λ(u, ω) table (the thesis's future work)</h3>"]
    h.append(
        "<p class='note'>Each (u, |ω|) bin's λ is the one whose yaw rate ω / cos φ (eqs. 2–3) best "
        "matches the truth's over the bin's samples with |uω/g| ≥ "
        f"{lt['min_abs_u_omega_over_g']:g}; a bin with fewer than {lt['min_count']} samples uses "
        "the constant fitted to the same target on the same samples. On the path objective (mean "
        "XTE RMS of the training runs, the sweep's), the constant λ is fitted directly and the "
        "table keeps its shape with one fitted scale. "
        + (
            f"Cross-validated in {lt['cross_validation_folds']} folds of consecutive runs: "
            "fitted on the other folds, scored on each held-out run.</p>"
            if lt.get("cross_validation_folds")
            else "Leave-one-run-out: fitted on the other runs, scored on the held-out one.</p>"
        )
    )
    names = [
        ("constant_yaw", "constant, yaw rate"),
        ("table_yaw", "λ(u,ω), yaw rate"),
        ("constant_xte", "constant, XTE"),
        ("table_xte", "λ(u,ω) × scale, XTE"),
    ]
    rows = [
        [html.escape(r["held_out"])] + [f"{r[f'{k}_xte_rms_m']:.2f}" for k, _ in names]
        for r in lt["cross_validation"]
    ]
    rows.append(["mean"] + [f"{lt[f'mean_xte_rms_{k}_m']:.2f}" for k, _ in names])
    h += _table(["held-out run"] + [f"XTE RMS [m], {label}" for _, label in names], rows)
    h.append(
        f"<p class='note'>Fitted on all runs: constant λ {lt['constant_yaw_lambda']:.3f} on the "
        f"yaw rate, {lt['constant_xte_lambda']:.3f} on the XTE; table scale on the XTE "
        f"{lt['table_xte_scale']:.3f}. The yaw-rate target cannot see the speed the wheel reads "
        "high when leaned (it moves the path, not the heading rate); the path objective can, "
        "which is one reason the two constants differ.</p>"
    )
    return h


def lambda_study_section(ls: dict[str, Any]) -> list[str]:
    """Where λ* comes from: effects switched off, parameter sensitivity, cw/ccw over seeds."""
    dec = ls["decomposition"]
    rows = dec["rows"]
    base = rows[0]["lambda_star"]
    tl = dec["tyre_lambda_0p3g"]
    lo_, hi_ = ls["lambda_grid"][0], ls["lambda_grid"][1]
    h = ["<h3>Where the best λ comes from (simulated campaign)</h3>"]
    h.append(
        "<p class='note'>The campaign's simulated runs re-simulated in memory (same models and "
        "seeds as the simulate stage) with one effect of <code>simulation.effects</code> switched "
        f"off at a time; λ* is the best constant on the sweep's objective ({html.escape(ls['objective'])}; "
        f"grid {lo_:g}–{hi_:g} step {ls['lambda_grid'][2]:g}). The steady-turn tyre λ "
        f"(tan φ / tan φ₀ at 0.3 g) is {tl:.3f}; with every modelled effect off λ* is "
        f"{rows[-1]['lambda_star']:.3f}. Each Δλ* is measured with the other effects on, so "
        "they need not add up.</p>"
    )
    left, cut = ls.get("runs_left_out"), ls.get("laps_cut_to")
    if left or cut:  # the study's limits bit (lambda_study.max_runs, max_laps)
        h.append(
            f"<p class='note'>The study re-simulated {len(ls['runs'])} of the campaign's runs "
            f"({html.escape(', '.join(ls['runs']))})"
            + (f", at most {cut['max_laps']:g} laps each" if cut else "")
            + "; see <code>lambda_study.max_runs</code> and <code>max_laps</code>.</p>"
        )
    h += _table(
        ["effect switched off", "λ*", "Δλ* vs all on", "mean XTE RMS at λ* [m]"],
        [
            [
                html.escape(r["switched_off"].replace("_", " ")),
                f"{r['lambda_star']:.3f}",
                f"{r['delta_lambda_star']:+.3f}",
                f"{r['xte_rms_m']:.2f}",
            ]
            for r in rows
        ]
        + [["(tyre geometry, steady turn, 0.3 g)", f"{tl:.3f}", f"{tl - base:+.3f}", "–"]],
    )
    h.append(
        "<p class='note'>Sensitivity: λ* with each uncertain simulator parameter at its nominal "
        "value × (1 ± the change), all effects on.</p>"
    )
    h += _table(
        ["parameter", "change", "λ* at −", "λ* at +", "dλ*/(relative change)"],
        [
            [
                html.escape(r["parameter"]),
                f"±{100 * r['relative_change']:g} %",
                f"{r['lambda_star_minus']:.3f}",
                f"{r['lambda_star_plus']:.3f}",
                f"{r['dlambda_star_per_unit_change']:+.2f}",
            ]
            for r in ls["sensitivity"]
        ],
    )
    d = ls.get("direction")
    if d:
        lo, hi = d["bootstrap_95ci"]
        verdict = (
            "larger than the seed-to-seed spread: a direction effect"
            if d["exceeds_seed_spread"]
            else "within the seed-to-seed spread: the per-direction best λ above does not "
            "show an effect of the direction"
        )
        h.append(
            f"<p class='note'>Clockwise against counter-clockwise: run {html.escape(d['templates']['cw'])} "
            f"and run {html.escape(d['templates']['ccw'])} each driven with {d['seeds_per_direction']} "
            "seeds (route wander, IMU unit, speed circuit). Per-run λ*: cw "
            f"{d['mean_cw']:.3f} ± {d['sd_cw']:.3f}, ccw {d['mean_ccw']:.3f} ± {d['sd_ccw']:.3f} "
            f"(mean ± SD); cw − ccw = {d['difference_cw_minus_ccw']:+.3f}, bootstrap 95 % interval "
            f"[{lo:+.3f}, {hi:+.3f}], Welch t = {d['welch']['t']:.2f} (p = {d['welch']['p']:.2f}): "
            f"{verdict}.</p>"
        )
    return h


def best_lambda(sweep: dict[str, list], objective: str = "xte_rms_m") -> list[dict[str, Any]]:
    """Best λ (smallest ``objective``) per run, per direction (mean over its runs) and overall.

    Each row says whether the optimum lies on the grid's edge (then the grid does not contain
    the optimum, and the number is a bound, not a result)."""
    lam = np.array(sweep["lambda"])
    val = np.array(sweep[objective], dtype=float)
    runs = np.array(sweep["run"])
    dirs = np.array(sweep["direction"])
    grid = np.unique(lam)
    rows = []

    def row(scope: str, g: np.ndarray, v: np.ndarray) -> dict[str, Any] | None:
        if not np.isfinite(v).any():
            return None
        i = int(np.nanargmin(v))
        return {
            "scope": scope,
            "best_lambda": float(g[i]),
            "objective": float(v[i]),
            "xte_rms_m": float(v[i]),
            "on_grid_edge": bool(g[i] in (grid.min(), grid.max())),
        }

    for r in dict.fromkeys(sweep["run"]):
        m = runs == r
        if (b := row(f"run {r}", lam[m], val[m])) is not None:
            rows.append(b)
    for label, mask in [
        ("clockwise runs", dirs == "cw"),
        ("counter-clockwise runs", dirs == "ccw"),
        ("all runs", np.ones_like(dirs, bool)),
    ]:
        if not mask.any():
            continue
        mean = np.array([np.nanmean(val[mask & (lam == g)]) for g in grid])
        if (b := row(label, grid, mean)) is not None:
            rows.append(b)
    return rows


def best_lambda_cv(sweep: dict[str, list], objective: str) -> list[dict[str, Any]]:
    """Leave-one-run-out: the λ best on the other runs (mean objective), scored on the held-out
    run beside that run's own best, so the campaign's λ is not judged on the run it was fitted to."""
    lam = np.array(sweep["lambda"])
    val = np.array(sweep[objective], dtype=float)
    runs = np.array(sweep["run"])
    grid = np.unique(lam)
    ids = list(dict.fromkeys(sweep["run"]))
    out = []
    if len(ids) < 2:
        return out
    for r in ids:
        other = runs != r
        mean = np.array([np.nanmean(val[other & (lam == g)]) for g in grid])
        if not np.isfinite(mean).any():
            continue
        g = grid[int(np.nanargmin(mean))]
        held = val[(runs == r) & (lam == g)]
        own = val[runs == r]
        if not held.size or not np.isfinite(own).any():
            continue
        out.append(
            {
                "held_out": r,
                "lambda_from_others": float(g),
                "objective_held_out": float(held[0]),
                "objective_own_best": float(np.nanmin(own)),
            }
        )
    return out


OBJECTIVES = {
    "xte": ("xte_rms_m", "XTE RMS [m]"),
    "position": ("position_error_mean_m", "mean position error [m]"),
}


def sweep_objective(sweep: dict[str, list], wanted: str) -> str:
    """``sweep.objective`` resolved: ``auto`` = xte where the sweep has survey scores."""
    if wanted != "auto":
        return wanted
    xte = np.array(sweep.get("xte_rms_m", []), dtype=float)
    return "xte" if np.isfinite(xte).any() else "position"


def _img(src: str, out: Path, alt: str, caption: str) -> str:
    rel = os.path.relpath(src, out)
    return (
        f"<figure><img src='{html.escape(rel)}' alt='{html.escape(alt)}'>"
        f"<figcaption>{caption}</figcaption></figure>"
    )


def _table(header: list[str], rows: list[list[str]], classes: list[str] | None = None) -> list[str]:
    h = ["<table><tr>" + "".join(f"<th>{html.escape(t)}</th>" for t in header) + "</tr>"]
    for k, r in enumerate(rows):
        cls = f" class='{html.escape(classes[k])}'" if classes else ""
        h.append(f"<tr{cls}>" + "".join(f"<td>{c}</td>" for c in r) + "</tr>")
    h.append("</table>")
    return h


def campaign_report(
    metrics: list[str],
    figures: list[str],
    sweep_table: str,
    sweep_figure: str,
    out_dir: str,
    params: dict[str, Any],
    out_table: str | None = None,
    *,
    qa: list[str] = (),
    conditions: list[str] = (),
    gis: list[str] = (),
    foxglove: list[str] = (),
    montage: str | None = None,
    extra_json: list[str] = (),
    extra_figures: list[str] = (),
) -> None:
    """The campaign page: every metric of every path of every run, and every figure."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    runs = [json.loads(Path(m).read_text()) for m in metrics]
    rows = [r for run in runs for r in run["metrics"]]
    if out_table:
        Path(out_table).parent.mkdir(parents=True, exist_ok=True)
        keys = [k for k, _, _ in METRIC_COLUMNS]
        with open(out_table, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore", lineterminator="\n")
            w.writeheader()
            for r in rows:
                w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})
    extras = {Path(p).stem: json.loads(Path(p).read_text()) for p in extra_json}
    by_name: dict[str, list[str]] = {}
    for fpath in extra_figures:
        by_name.setdefault(Path(fpath).name, []).append(fpath)
    sweep = read_sweep_table(sweep_table).to_pydict()
    grid = [
        i
        for i, (a, m) in enumerate(zip(sweep["algorithm"], sweep["roll_model"], strict=True))
        if (a, m) == ("basic", "pendulum")
    ]
    basic_sweep = {k: [v[i] for i in grid] for k, v in sweep.items()}
    objective = sweep_objective(basic_sweep, params["sweep"].get("objective", "auto"))
    obj_key, obj_label = OBJECTIVES[objective]
    if obj_key not in basic_sweep:
        basic_sweep[obj_key] = [float("nan")] * len(grid)
    best = best_lambda(basic_sweep, obj_key)
    cv = best_lambda_cv(basic_sweep, obj_key)
    has_survey = any(r.get("xte_rms_m") is not None for r in rows)
    qas = [json.loads(Path(q).read_text()) | {"run": Path(q).parent.name} for q in qa]
    gnss = any((q.get("reference") or {}).get("schema") == "sensor_msgs/msg/NavSatFix" for q in qas)
    ref_name = "the GNSS reference" if gnss else "the reference trajectory"
    camp = params["campaign"]
    policy = runs[0]["initial_pose_policy_text"] if runs else ""
    algos = list(dict.fromkeys(r["algorithm"] for r in rows))
    n_runs = len(runs)
    h = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>motonav — {html.escape(camp['name'])}</title><style>{CSS}</style></head><body>",
        f"<h1>Campaign {html.escape(camp['name'])}</h1>",
        f"<p>{html.escape(camp.get('description', ''))}</p>",
    ]
    lap_ok = {
        a: sum(1 for r in rows if r["algorithm"] == a and r.get("on_road_first_lap")) for a in algos
    }
    if not has_survey:
        h.append(
            "<p><strong>No survey</strong>: these runs are scored against "
            f"{ref_name} only (position error after the stated initial pose); no road, so no "
            "cross-track, on-road or corner metrics.</p>"
        )
    skipped = [
        (run["run"], a, why) for run in runs for a, why in run.get("skipped_variants", {}).items()
    ]
    if skipped:
        h.append(
            "<p class='note'>Variants skipped (they could not run; the others scored):</p><ul>"
        )
        h += [
            f"<li>{html.escape(r)} / {html.escape(a)}: {html.escape(w)}</li>" for r, a, w in skipped
        ]
        h.append("</ul>")
    if has_survey and "basic" in lap_ok and "noroll" in lap_ok:
        h.append(
            f"<p><strong>Basic</strong> (λ = {params['navigate']['lambda']:g}) stayed on the road through the "
            f"first full lap in {lap_ok['basic']} of {n_runs} runs; the roll-blind <strong>No-roll</strong> path "
            f"in {lap_ok['noroll']} of {n_runs}.</p>"
        )
    h += [
        "<h2>Summary by algorithm</h2>",
        "<p class='note'>Means over the runs. Initial pose: "
        + html.escape(policy)
        + ". ATE uses alignment "
        f"<code>{html.escape(str(runs[0].get('ate_alignment', 'none')) if runs else '')}</code>.</p>",
    ]
    summary_cols = [c for c in SUMMARY_COLUMNS if any(r.get(c[0]) is not None for r in rows)]
    metric_cols = [c for c in METRIC_COLUMNS if any(r.get(c[0]) is not None for r in rows)]
    srows, scls = [], []
    for a in algos:
        sel = [r for r in rows if r["algorithm"] == a]
        cells = [html.escape(a)] + ([f"{lap_ok[a]} / {len(sel)}"] if has_survey else [])
        for k, _, f in summary_cols:
            vals = [r[k] for r in sel if isinstance(r.get(k), int | float) and r.get(k) is not None]
            cells.append(html.escape(_fmt(float(np.mean(vals)) if vals else None, f)))
        srows.append(cells)
        scls.append(a.split("-")[0])
    h += _table(
        [
            "algorithm",
            *(["on road through lap 1"] if has_survey else []),
            *[t for _, t, _ in summary_cols],
        ],
        srows,
        scls,
    )
    h += [
        "<h2>Every metric of every run</h2>",
    ]
    h += (
        [
            "<p class='note'>Signed cross-track error (XTE) to the surveyed centreline, positive to the right of travel; "
            f"on road = |XTE| ≤ half the road width ({params['survey']['road_width_m'] / 2:g} m). Statistics over the "
            "whole run, rest included. Along-track error: how far ahead (+) of the reference the path is when the "
            "reference completes its first lap. Corner cut: signed area between path and centreline around each corner, "
            "positive inside the turn (mean over passes). ATE, drift (KITTI-style, % of segment length) and roll error "
            "are against the reference trajectory. The <em>reference</em> rows score the truth itself.</p>",
        ]
        if has_survey
        else [
            f"<p class='note'>Position error against {ref_name}, interpolated to the path's "
            "time stamps, from the path's start (the reference's first moment of steady motion) "
            "for at most <code>score.window</code>; drift KITTI-style in % of segment length.</p>"
        ]
    )
    mrows, mcls = [], []
    for r in rows:
        mrows.append([html.escape(_fmt(r.get(k), f)) for k, _, f in metric_cols])
        mcls.append(r["algorithm"].split("-")[0])
    h += _table([t for _, t, _ in metric_cols], mrows, mcls)
    if conditions:
        h.extend(
            condition_table(
                [json.loads(Path(c).read_text()) | {"run": Path(c).parent.name} for c in conditions]
            )
        )
    h.append("<h2>Paths over the survey</h2>" if has_survey else f"<h2>Paths over {ref_name}</h2>")
    if montage:
        h.append(
            _img(
                montage,
                out,
                "all runs over the survey",
                "Every run over the surveyed road, clockwise runs "
                "left and counter-clockwise right (thesis Fig. 15): truth (black), Basic (blue), No-roll (red)."
                if has_survey
                else f"Every run in metres east and north of the local origin: {ref_name} (black), "
                "Basic (blue), No-roll (red).",
            )
        )
    for fpath in figures:
        run = Path(fpath).parent.name
        h.append(f"<h3>Run {html.escape(run)}</h3>")
        links = [g for g in gis if Path(g).parent.name == run]
        if links:
            h.append(
                "<p class='note'>For a map (QGIS, Google Earth, geojson.io): "
                + ", ".join(
                    f"<a href='{html.escape(os.path.relpath(g, out))}'>{html.escape(Path(g).name)}</a>"
                    for g in links
                )
                + "</p>"
            )
        for g in (g for g in foxglove if Path(g).parent.name == run):
            h.append(
                f"<p class='note'><a href='{html.escape(os.path.relpath(g, out))}'>"
                f"{html.escape(Path(g).name)}</a>: open in Foxglove (File → Open local file) "
                "for the paths, the reference and the survey in 3D and on a map, with roll, yaw "
                "rate and the errors to plot against the log's time</p>"
            )
        h.append(
            _img(
                fpath,
                out,
                f"paths of run {run}",
                f"Run {html.escape(run)}: truth, Basic and No-roll paths "
                "over the road (thesis Fig. 1); cross-track error and roll against time."
                if has_survey
                else f"Run {html.escape(run)}: {ref_name}, Basic and No-roll paths; position "
                "error and roll against time.",
            )
        )
        for name, cap in (
            (
                "signals.png",
                "raw against filtered signals (Figs. 9, 10), the accelerometer velocity "
                "before and after the rest adjustment (Fig. 11) and the speed sources (Fig. 16)",
            ),
            (
                "algorithms.png",
                "yaw and roll of every algorithm and roll model (Figs. 12, 13) and "
                "Basic against Simplified (Fig. 14)",
            ),
        ):
            for extra in by_name.get(name, []):
                if Path(extra).parent.name == run:
                    h.append(
                        _img(extra, out, f"{name} of run {run}", f"Run {html.escape(run)}: {cap}.")
                    )
    h.append("<h2>λ sweep</h2>")
    tl = params.get("tyre_lambda")
    h.append(
        "<p class='note'>Basic Algorithm evaluated over the λ grid "
        f"{params['sweep']['lambda']['start']:g}…{params['sweep']['lambda']['stop']:g} step "
        f"{params['sweep']['lambda']['step']:g}; best = smallest {html.escape(obj_label)} "
        f"(<code>sweep.objective: {objective}</code>; mean over runs for a direction). "
        + (
            f"The simulated machine's toroidal tyres imply λ = tan φ / tan φ₀ = {tl:.3f} at 0.3 g (steady turn)."
            if tl
            else ""
        )
        + "</p>"
    )
    brows = [
        [
            html.escape(b["scope"]),
            f"{b['best_lambda']:.2f}" + (" (grid edge!)" if b["on_grid_edge"] else ""),
            f"{b['objective']:.2f}",
        ]
        for b in best
    ]
    if tl:
        brows.append(["tyre geometry (simulator, steady turn)", f"{tl:.3f}", "–"])
    h += _table(["scope", "best λ", f"{obj_label} at best λ"], brows)
    if (extras.get("lambda_study") or {}).get("direction"):
        h.append(
            "<p class='note'>The clockwise and counter-clockwise rows differ by each run's own "
            "draw (wander, IMU unit, speed circuit) as much as by its direction: see the seed "
            "comparison under \u201cWhere the best λ comes from\u201d below.</p>"
        )
    if any(b["on_grid_edge"] for b in best):
        h.append(
            "<p class='note'><strong>Warning:</strong> a best λ on the edge of the grid is a bound, "
            "not an optimum: widen <code>sweep.lambda</code>.</p>"
        )
    if cv:
        h.append(
            "<p class='note'>Leave-one-run-out: λ chosen on the other runs, scored on the held-out "
            "run, beside that run's own best (what fitting λ on the scored run would flatter).</p>"
        )
        h += _table(
            [
                "held-out run",
                "λ from the others",
                f"{obj_label}, held out",
                f"{obj_label}, own best",
            ],
            [
                [
                    html.escape(c["held_out"]),
                    f"{c['lambda_from_others']:.2f}",
                    f"{c['objective_held_out']:.2f}",
                    f"{c['objective_own_best']:.2f}",
                ]
                for c in cv
            ],
        )
    h.append(
        _img(
            sweep_figure,
            out,
            "metrics against lambda",
            "Metrics of the Basic Algorithm against λ, per run "
            "(blue: clockwise, orange: counter-clockwise); dotted: configured λ, dashed: the tyre geometry's λ.",
        )
    )
    h += roll_section(rows, sweep, obj_key, obj_label, tl)
    lt = extras.get("lambda_table")
    if lt and "cross_validation" in lt:
        h += lambda_table_section(lt)
        for extra in by_name.get("lambda_table.png", []):
            h.append(
                _img(
                    extra,
                    out,
                    "lambda table",
                    "The fitted λ(u, |ω|) table (sample counts in brackets) and its "
                    "cross-validated effect.",
                )
            )
    ls = extras.get("lambda_study")
    if ls and "decomposition" in ls:
        h += lambda_study_section(ls)
        for extra in by_name.get("lambda_study.png", []):
            h.append(
                _img(
                    extra,
                    out,
                    "lambda decomposition",
                    "Δλ* with each simulated effect switched off (dashed: the tyre geometry's λ), "
                    "λ* at ± each parameter's uncertainty, and the per-run λ* of one run per "
                    "direction over several seeds (mean ± SD).",
                )
            )
    mt = extras.get("model_tracking")
    if mt:
        h.append("<h2>Tracking simulated motorcycles (thesis Section 4)</h2>")
        trows = []
        for d in mt.values():
            errs = ", ".join(
                f"λ = {lam}: {v:.2f} m" for lam, v in d["max_position_error_m"].items()
            )
            trows.append(
                [
                    html.escape(d["description"]),
                    f"{d['speed_range_mps'][0]:.1f}–{d['speed_range_mps'][1]:.1f}",
                    f"{d['max_roll_deg']:.1f}",
                    html.escape(errs),
                ]
            )
        h += _table(["model", "speed [m/s]", "max roll [°]", "max position error of Basic"], trows)
        for extra in by_name.get("model_tracking.png", []):
            h.append(
                _img(
                    extra,
                    out,
                    "model tracking",
                    "True (solid) against estimated (dashed) paths, and position "
                    "error against time (thesis Figs. 5 and 7).",
                )
            )
    ea = extras.get("error_analysis")
    if ea:
        h.append("<h2>Error analysis (Appendix E)</h2>")
        h.append(
            "<p class='note'>Eq. E.17: the yaw-gyro error allowed for a lateral error below e_y after a distance "
            "D at speed v, as an integral and as the equivalent constant bias.</p>"
        )
        erows = [
            [
                f"{b['lateral_error_m']:g}",
                f"{b['distance_m']:g}",
                f"{b['speed_mps']:g}",
                f"{b['integrated_gyro_error_rad'] * 1e3:.2f}",
                f"{b['constant_bias_deg_s']:.4f}",
                f"{b['constant_bias_deg_h']:.1f}",
            ]
            for b in ea["budget_E17"]
        ]
        h += _table(
            ["e_y [m]", "D [m]", "v [m/s]", "|∫δω dt| [mrad]", "bias [°/s]", "bias [°/h]"], erows
        )
        m = ea["monte_carlo"]
        h.append(
            f"<p class='note'>Monte Carlo ({m['runs']} runs): fitted growth exponents {m['exponent_line']:.2f} "
            f"(straight line, E.16 predicts 2) and {m['exponent_circle']:.2f} (circle, E.22 predicts 1).</p>"
        )
        for extra in by_name.get("error_growth.png", []):
            h.append(
                _img(
                    extra,
                    out,
                    "error growth",
                    "Lateral error on a straight line and position error on a "
                    "circle against time, log-log.",
                )
            )
    if qas:
        h.extend(qa_table(qas))
    h.append(
        f"<p class='note'>Generated by motonav {__version__}. Tables: <code>results/</code>; every metric "
        "as CSV: <code>results/metrics.csv</code>.</p></body></html>"
    )
    (out / "index.html").write_text("\n".join(h) + "\n")


#: The roll estimates compared side by side: variant -> label.
ROLL_VARIANTS = {
    "basic": "pendulum (eq. 2, λ)",
    "basic-toroidal": "toroidal tyres (no λ)",
    "simplified": "integrated roll gyro (Simplified)",
    "basic-fused": "fused: pendulum + roll gyro, complementary",
    "basic-fused_kf": "fused: pendulum + roll gyro, Kalman + RTS",
}


def best_pair(sweep: dict[str, list], model: str, key: str) -> tuple[list[dict], dict | None]:
    """Best (λ, crossover) of a fused roll model per run and over all runs (mean objective)."""
    sel = [
        i
        for i, (a, m) in enumerate(zip(sweep["algorithm"], sweep["roll_model"], strict=True))
        if a == "basic" and m == model and np.isfinite(sweep.get("crossover_hz", [np.nan])[i])
    ]
    if not sel or key not in sweep:
        return [], None
    lam = np.array([sweep["lambda"][i] for i in sel])
    fc = np.array([sweep["crossover_hz"][i] for i in sel])
    val = np.array([sweep[key][i] for i in sel], dtype=float)
    runs = np.array([sweep["run"][i] for i in sel])
    per = []
    for r in dict.fromkeys(runs.tolist()):
        m = (runs == r) & np.isfinite(val)
        if m.any():
            j = int(np.flatnonzero(m)[np.argmin(val[m])])
            per.append(
                {
                    "run": r,
                    "lambda": float(lam[j]),
                    "crossover_hz": float(fc[j]),
                    "objective": float(val[j]),
                }
            )
    pairs = sorted(set(zip(lam.tolist(), fc.tolist(), strict=True)))
    means = [np.nanmean(val[(lam == a) & (fc == b)]) for a, b in pairs]
    if not np.isfinite(means).any():
        return per, None
    k = int(np.nanargmin(means))
    return per, {"lambda": pairs[k][0], "crossover_hz": pairs[k][1], "objective": float(means[k])}


def roll_section(
    rows: list[dict], sweep: dict[str, list], key: str, label: str, tyre_lambda: float | None
) -> list[str]:
    """Roll estimates side by side: roll error against the truth, XTE, ATE, best λ."""
    present = [v for v in ROLL_VARIANTS if any(r["algorithm"] == v for r in rows)]
    if len(present) < 2:
        return []
    h = [
        "<h2>Roll estimates side by side</h2>",
        "<p class='note'>Means over the runs at the configured settings; best λ (and crossover "
        f"for the fused roll) minimise the mean {html.escape(label)} over all runs in the sweep."
        + (f" The simulated tyres' steady-turn λ is {tyre_lambda:.3f}." if tyre_lambda else "")
        + "</p>",
    ]
    g_lam = np.array(sweep["lambda"], dtype=float)
    out = []
    cv_rows: list[tuple[str, list[dict[str, float]]]] = []
    run_rows: list[tuple[str, str]] = []
    for v in present:
        sel = [r for r in rows if r["algorithm"] == v]

        def mean(k: str, sel: list[dict] = sel) -> str:
            vals = [r[k] for r in sel if isinstance(r.get(k), int | float)]
            return _fmt(float(np.mean(vals)) if vals else None, "{:.2f}")

        best, at_best = "–", "–"
        model = {"basic": "pendulum", "basic-fused": "fused", "basic-fused_kf": "fused_kf"}.get(v)
        if model == "pendulum" and key in sweep:
            m = np.array(
                [
                    a == "basic" and rm == "pendulum"
                    for a, rm in zip(sweep["algorithm"], sweep["roll_model"], strict=True)
                ]
            )
            val = np.array(sweep[key], dtype=float)
            grid = np.unique(g_lam[m])
            mv = [np.nanmean(val[m & (g_lam == x)]) for x in grid]
            if np.isfinite(mv).any():
                best = f"{grid[int(np.nanargmin(mv))]:.2f}"
                at_best = f"{np.nanmin(mv):.2f}"
        elif model:
            _, pair = best_pair(sweep, model, key)
            if pair:
                fcs = [c for c in sweep.get("crossover_hz", []) if np.isfinite(c)]
                edge = pair["crossover_hz"] in (min(fcs), max(fcs)) if fcs else False
                best = f"{pair['lambda']:.2f} (crossover {pair['crossover_hz']:g} Hz" + (
                    ", grid edge!)" if edge else ")"
                )
                at_best = f"{pair['objective']:.2f}"
                per_run, _ = best_pair(sweep, model, key)
                if per_run:
                    run_rows.append(
                        (
                            ROLL_VARIANTS[v],
                            ", ".join(
                                f"{p['run']}: λ {p['lambda']:.2f}, {p['crossover_hz']:g} Hz"
                                for p in per_run
                            ),
                        )
                    )
                cv = pair_cv(sweep, model, key)
                if cv:
                    cv_rows.append((ROLL_VARIANTS[v], cv))
        out.append(
            [
                html.escape(ROLL_VARIANTS[v]),
                mean("roll_error_rms_deg"),
                mean("xte_rms_m"),
                mean("position_error_rms_m"),
                html.escape(best),
                at_best,
            ]
        )
    h += _table(
        [
            "roll estimate",
            "roll error RMS [°]",
            "XTE RMS [m]",
            "ATE RMS [m]",
            "best λ",
            f"{label} at best",
        ],
        out,
    )
    for name, txt in run_rows:
        h.append(f"<p class='note'>{html.escape(name)}, best per run: {html.escape(txt)}.</p>")
    for name, cv in cv_rows:
        h.append(
            f"<p class='note'>{html.escape(name)}, leave-one-run-out: the pair best on the other "
            f"runs gives a mean {html.escape(label)} of {np.mean([c['held_out'] for c in cv]):.2f} "
            f"on the held-out runs (their own best: {np.mean([c['own'] for c in cv]):.2f}).</p>"
        )
    return h


def pair_cv(sweep: dict[str, list], model: str, key: str) -> list[dict[str, float]]:
    """Leave-one-run-out for the fused roll's (λ, crossover): chosen on the others, scored held out."""
    out = []
    runs = list(dict.fromkeys(sweep["run"]))
    if len(runs) < 2:
        return out
    for r in runs:
        keep = [i for i, rr in enumerate(sweep["run"]) if rr != r]
        others = {k: [v[i] for i in keep] for k, v in sweep.items()}
        _, pair = best_pair(others, model, key)
        per, _ = best_pair(
            {k: [v[i] for i in range(len(v)) if sweep["run"][i] == r] for k, v in sweep.items()},
            model,
            key,
        )
        if pair is None or not per:
            continue
        held = [
            sweep[key][i]
            for i in range(len(sweep["run"]))
            if sweep["run"][i] == r
            and sweep["roll_model"][i] == model
            and sweep["lambda"][i] == pair["lambda"]
            and sweep["crossover_hz"][i] == pair["crossover_hz"]
        ]
        if held:
            out.append({"held_out": float(held[0]), "own": per[0]["objective"]})
    return out


def condition_table(conds: list[dict[str, Any]]) -> list[str]:
    """Per run: how the gyro bias was got (method, uncertainty), rest found, speed checks."""
    h = [
        "<h2>Bias and rest per run</h2>",
        "<table><tr><th>run</th><th>bias method</th><th>yaw-gyro bias [rad/s]</th>"
        "<th>± [rad/s]</th><th>rest intervals [s]</th><th>speed at rest set to 0 [s]</th>"
        "<th>reference / speed scale</th></tr>",
    ]
    for c in conds:
        b = c.get("gyro_bias_rad_s")
        bz = b[-1] if b and isinstance(b[0], list) else (b or [None])[-1]
        bz = bz[2] if isinstance(bz, list) else bz
        chk = c.get("speed_check") or {}
        rests = (
            ", ".join(f"{a:.1f}–{e:.1f}" for a, e in c.get("stationary_intervals_s", [])) or "none"
        )
        h.append(
            "<tr>"
            + "".join(
                f"<td class='l'>{html.escape(str(v))}</td>"
                for v in (
                    c["run"],
                    c.get("bias_method"),
                    _fmt(bz, "{:.4f}"),
                    _fmt(c.get("bias_sigma_rad_s"), "{:.4f}"),
                    rests,
                    _fmt(chk.get("speed_while_reference_and_imu_stand_s"), "{:.1f}"),
                    _fmt(chk.get("scale_reference_over_speed"), "{:.3f}"),
                )
            )
            + "</tr>"
        )
    h.append("</table>")
    return h


QA_COLUMNS = [
    ("samples", "samples", "{:d}"),
    ("rate_hz", "rate [Hz]", "{:.2f}"),
    ("rate_mean_hz", "mean rate [Hz]", "{:.2f}"),
    ("span_s", "span [s]", "{:.1f}"),
    ("gaps", "gaps", "{:d}"),
    ("largest_gap_s", "largest gap [s]", "{:.3f}"),
    ("gaps_over_0_5s", "gaps > 0.5 s", "{:d}"),
    ("dropped", "dropped (messages or packets)", "{}"),
    ("invalid", "CRC / checksum failures", "{}"),
    ("salvage", "salvage", "{}"),
]


def qa_table(qas: list[dict[str, Any]]) -> list[str]:
    """Per-run, per-stream ingest QA: rates, gaps, dropped or invalid data, salvage, clock offset."""
    h = ["<h2>Ingest QA</h2>", "<table><tr><th>run</th><th>stream</th>"]
    h[-1] += "".join(f"<th>{html.escape(t)}</th>" for _, t, _ in QA_COLUMNS) + "<th>clock</th></tr>"
    for q in qas:
        clock = q.get("clock_offset")
        if isinstance(clock, dict) and "clock_offset_ns" not in clock:
            clock_txt = "; ".join(
                f"{k}: {v['offset_s']:+.3f} s"
                + (f" (quality {v['quality']:.2f})" if "quality" in v else "")
                + ("" if v.get("applied") else " not applied")
                if "offset_s" in v
                else f"{k}: {v.get('reason', 'none')}"
                for k, v in sorted(clock.items())
            )
            m = q.get("mounting") or {}
            if m.get("method") == "estimate":
                clock_txt += "; mounting " + (
                    f"roll {m['roll_deg']:.1f}°, pitch {m['pitch_deg']:.1f}°"
                    + (" (fallback: from rest)" if m.get("fallback") else "")
                    if m.get("applied")
                    else "not estimated"
                )
        elif isinstance(clock, dict):
            how = "estimated" if clock.get("estimated") else "configured"
            clock_txt = f"offset {clock['clock_offset_ns'] * 1e-9:.3f} s ({how}"
            clock_txt += (
                f", quality {clock['estimate_quality']:.2f})"
                if clock.get("estimate_quality") is not None
                else ")"
            )
        else:
            clock_txt = str(clock)
        for stream in ("imu", "speed", "reference"):
            s = q.get(stream)
            if not s:
                continue
            row = dict(s)
            row["dropped"] = s.get("dropped", s.get("malformed_lines", 0))
            row["invalid"] = s.get("checksum_failures", s.get("crc_failures", 0))
            if s.get("truncated"):
                row["salvage"] = f"truncated; read to byte {s.get('salvaged_to_offset')}"
            elif s.get("bytes_skipped"):
                row["salvage"] = (
                    f"{s['bytes_skipped']} bytes skipped, {s.get('resyncs', 0)} resyncs"
                )
            else:
                row["salvage"] = "complete"
            cells = "".join(
                f"<td>{html.escape(_fmt(row.get(k), f))}</td>" for k, _, f in QA_COLUMNS
            )
            h.append(
                f"<tr><td class='l'>{html.escape(q['run'])}</td><td class='l'>{stream}</td>{cells}"
                f"<td class='l'>{html.escape(clock_txt)}</td></tr>"
            )
    h.append("</table>")
    return h
