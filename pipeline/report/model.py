"""What the campaign page shows, as plain data: one dataclass per section, built from the outputs.

The templates under ``pipeline/report/templates/`` only lay these out (``html.py`` renders them).
Table cells are the text a reader sees (numbers already formatted, ``never`` for a road never
left, ``–`` for a missing value); numbers that appear inside prose stay numbers and the template
formats them. Nothing here is HTML: the templates escape every value.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.report.lambda_optima import (
    best_lambda,
    best_lambda_cv,
    best_pair,
    pair_cv,
    sweep_objective,
)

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

OBJECTIVES = {
    "xte": ("xte_rms_m", "XTE RMS [m]"),
    "position": ("position_error_mean_m", "mean position error [m]"),
    "outage": ("outage_p95_m", "p95 GNSS-outage end error [m]"),
}

#: The roll estimates compared side by side: variant -> label.
ROLL_VARIANTS = {
    "basic": "pendulum (eq. 2, λ)",
    "basic-toroidal": "toroidal tyres (no λ)",
    "simplified": "integrated roll gyro (Simplified)",
    "basic-fused": "fused: pendulum + roll gyro, complementary",
    "basic-fused_kf": "fused: pendulum + roll gyro, Kalman + RTS",
}


def fmt(v: Any, f: str | None) -> str:
    """A table cell: ``f`` applied, a missing time or distance is ``never``, any other ``–``."""
    if v is None or (isinstance(v, float) and np.isnan(v)):
        # Only the "leaves road at" columns use these two formats: no value there means the
        # path never left the road, which is a result, not a gap.
        return "never" if f == "{:.1f}" or f == "{:.0f}" else "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return f.format(v) if f else str(v)


@dataclass
class Table:
    """A table as a reader sees it: header texts, rows of cell texts, an optional class per row."""

    header: list[str]
    rows: list[list[str]]
    classes: list[str] | None = None


@dataclass
class Figure:
    """An image: ``src`` relative to the page, the alt text (the caption is the template's)."""

    src: str
    alt: str


@dataclass
class Header:
    """The page's top: campaign, what the runs are scored against, skipped variants, lap 1."""

    name: str
    description: str
    has_survey: bool
    ref_name: str
    skipped: list[tuple[str, str, str]]  # (run, variant, why)
    lam: float | None  # the configured λ, when the Basic/No-roll lap sentence is shown
    lap_ok_basic: int = 0
    lap_ok_noroll: int = 0
    n_runs: int = 0


@dataclass
class Summary:
    """Means over the runs per algorithm (and, with a survey, how many stayed on the road)."""

    policy: str
    ate_alignment: str
    table: Table


@dataclass
class Metrics:
    """Every metric of every path of every run, with the note on what the columns mean."""

    has_survey: bool
    half_road_width_m: float
    ref_name: str
    table: Table


@dataclass
class RunFigures:
    """One run's figures and the links to its map and Foxglove exports."""

    run: str
    gis: list[tuple[str, str]]  # (href, file name)
    foxglove: list[tuple[str, str]]
    paths: Figure
    extras: list[tuple[str, Figure]]  # (figure file name, figure): signals.png, algorithms.png


@dataclass
class Figures:
    """The paths over the survey (or the reference): the montage, then per run."""

    has_survey: bool
    ref_name: str
    montage: Figure | None
    runs: list[RunFigures]


@dataclass
class BestLambda:
    """The λ sweep: best λ per scope, leave-one-run-out, and the sweep figure."""

    grid: tuple[float, float, float]  # start, stop, step
    objective: str  # xte or position
    label: str  # the objective as the reader reads it
    tyre_lambda: float | None
    best: Table
    on_grid_edge: bool
    direction_study: bool  # the λ study compared directions over seeds: say so here
    cv: Table | None
    figure: Figure


@dataclass
class Roll:
    """Roll estimates side by side (only with two or more of them)."""

    label: str
    tyre_lambda: float | None
    table: Table
    per_run: list[tuple[str, str]]  # (roll estimate, its best (λ, crossover) per run)
    cv: list[tuple[str, float, float]]  # (roll estimate, mean held out, mean own best)


@dataclass
class Page:
    """The whole campaign page; a section that is ``None`` (or empty) is left out."""

    header: Header
    summary: Summary
    metrics: Metrics
    conditions: list[list[str]]
    calibration: list[list[str]]  # run, quantity, value ± σ, applied, source (calibration_rows)
    outages: Figure | None  # reports/outages.png, where the runs have a reference (issue #27)
    figures: Figures
    best_lambda: BestLambda
    roll: Roll | None
    lambda_table: dict[str, Any] | None
    lambda_study: dict[str, Any] | None
    tracking: dict[str, Any] | None
    error_analysis: dict[str, Any] | None
    qa: Table | None  # run, stream, the QA_COLUMNS, clock
    version: str


def _figure(src: str, out: Path, alt: str) -> Figure:
    return Figure(os.path.relpath(src, out), alt)


def header_model(
    runs: list[dict[str, Any]], rows: list[dict], params: dict[str, Any], ref_name: str
) -> Header:
    """The top of the page; ``lam`` is set when Basic and No-roll are both scored on a survey."""
    camp = params["campaign"]
    has_survey = any(r.get("xte_rms_m") is not None for r in rows)
    lap = lap_ok(rows)
    show_laps = has_survey and "basic" in lap and "noroll" in lap
    return Header(
        name=camp["name"],
        description=camp.get("description", ""),
        has_survey=has_survey,
        ref_name=ref_name,
        skipped=[
            (run["run"], a, why)
            for run in runs
            for a, why in run.get("skipped_variants", {}).items()
        ],
        lam=params["navigate"]["lambda"] if show_laps else None,
        lap_ok_basic=lap.get("basic", 0),
        lap_ok_noroll=lap.get("noroll", 0),
        n_runs=len(runs),
    )


def lap_ok(rows: list[dict]) -> dict[str, int]:
    """Per algorithm: on how many runs the path stayed on the road through the first lap."""
    algos = dict.fromkeys(r["algorithm"] for r in rows)
    return {
        a: sum(1 for r in rows if r["algorithm"] == a and r.get("on_road_first_lap")) for a in algos
    }


def _mean_cell(sel: list[dict], k: str, f: str) -> str:
    vals = [r[k] for r in sel if isinstance(r.get(k), int | float) and r.get(k) is not None]
    return fmt(float(np.mean(vals)) if vals else None, f)


def summary_model(runs: list[dict[str, Any]], rows: list[dict]) -> Summary:
    """Means over the runs per algorithm; only the columns some path has a value for."""
    has_survey = any(r.get("xte_rms_m") is not None for r in rows)
    cols = [c for c in SUMMARY_COLUMNS if any(r.get(c[0]) is not None for r in rows)]
    lap = lap_ok(rows)
    body, classes = [], []
    for a in lap:
        sel = [r for r in rows if r["algorithm"] == a]
        cells = [a] + ([f"{lap[a]} / {len(sel)}"] if has_survey else [])
        body.append(cells + [_mean_cell(sel, k, f) for k, _, f in cols])
        classes.append(a.split("-")[0])  # basic-fused is coloured as basic
    header = ["algorithm", *(["on road through lap 1"] if has_survey else [])]
    return Summary(
        policy=runs[0]["initial_pose_policy_text"] if runs else "",
        ate_alignment=str(runs[0].get("ate_alignment", "none")) if runs else "",
        table=Table(header + [t for _, t, _ in cols], body, classes),
    )


def metrics_model(rows: list[dict], params: dict[str, Any], ref_name: str) -> Metrics:
    """Every row of every run's metrics.json, in the columns some path has a value for."""
    cols = [c for c in METRIC_COLUMNS if any(r.get(c[0]) is not None for r in rows)]
    return Metrics(
        has_survey=any(r.get("xte_rms_m") is not None for r in rows),
        half_road_width_m=params["survey"]["road_width_m"] / 2,
        ref_name=ref_name,
        table=Table(
            [t for _, t, _ in cols],
            [[fmt(r.get(k), f) for k, _, f in cols] for r in rows],
            [r["algorithm"].split("-")[0] for r in rows],
        ),
    )


def condition_rows(conds: list[dict[str, Any]]) -> list[list[str]]:
    """Per run: how the gyro bias was got (method, uncertainty), rest found, speed checks."""
    out = []
    for c in conds:
        b = c.get("gyro_bias_rad_s")
        # The bias is a vector (x, y, z) or, with several rests, a list of them: the yaw
        # gyro's is the z component of the last one.
        bz = b[-1] if b and isinstance(b[0], list) else (b or [None])[-1]
        bz = bz[2] if isinstance(bz, list) else bz
        chk = c.get("speed_check") or {}
        rests = (
            ", ".join(f"{a:.1f}–{e:.1f}" for a, e in c.get("stationary_intervals_s", [])) or "none"
        )
        values = (
            c["run"],
            c.get("bias_method"),
            fmt(bz, "{:.4f}"),
            fmt(c.get("bias_sigma_rad_s"), "{:.4f}"),
            rests,
            fmt(chk.get("speed_while_reference_and_imu_stand_s"), "{:.1f}"),
            fmt(chk.get("scale_reference_over_speed"), "{:.3f}"),
        )
        out.append([str(v) for v in values])
    return out


#: Calibrated quantities (issue #27) in the order the table lists them, with their print format.
CALIBRATED = (
    ("speed_scale", "speed scale", "{:.4f}"),
    ("gyro_bias_rad_s", "yaw-gyro bias [rad/s]", "{:.5f}"),
    ("gyro_scale", "yaw-gyro scale", "{:.4f}"),
    ("lambda", "λ", "{:.3f}"),
    ("fused_crossover_hz", "fused roll crossover [Hz]", "{:.3g}"),
    ("fused_kf_crossover_hz", "fused (Kalman) roll crossover [Hz]", "{:.3g}"),
)


def calibration_rows(runs: list[dict[str, Any]]) -> list[list[str]]:
    """Per run and calibrated quantity: value ± σ, whether it was applied (a correction within
    2σ of none is recorded, not applied) and its source (split and runs). Runs without a
    calibration have no rows; no run with one, no section."""
    out = []
    for r in runs:
        cal = r.get("calibration")
        if not isinstance(cal, dict):
            continue
        run = r.get("run") or cal.get("run", "")
        for key, name, f in CALIBRATED:
            fit = cal.get(key)
            if not isinstance(fit, dict):
                continue
            sigma = fit.get("sigma")
            value = fmt(fit.get("value"), f) + ("" if sigma is None else " ± " + fmt(sigma, f))
            applied = "yes" if fit.get("applied", True) and cal.get("applied") else "no"
            if fit.get("reason") and applied == "no":
                applied += f" ({fit['reason']})"
            source = f"{fit.get('source', cal.get('split', ''))}; {fit.get('samples', '')} samples"
            out.append([str(run), name, value, applied, source])
        if cal.get("not_fitted"):
            out.append([str(run), "not fitted", ", ".join(map(str, cal["not_fitted"])), "", ""])
    return out


def figures_model(
    figures: list[str],
    out: Path,
    *,
    has_survey: bool,
    ref_name: str,
    montage: str | None,
    gis: list[str],
    foxglove: list[str],
    by_name: dict[str, list[str]],
) -> Figures:
    """The montage and, per run (in the order of ``figures``), its paths figure and extras."""
    per_run = []
    for fpath in figures:
        run = Path(fpath).parent.name
        per_run.append(
            RunFigures(
                run=run,
                gis=[
                    (os.path.relpath(g, out), Path(g).name)
                    for g in gis
                    if Path(g).parent.name == run
                ],
                foxglove=[
                    (os.path.relpath(g, out), Path(g).name)
                    for g in foxglove
                    if Path(g).parent.name == run
                ],
                paths=_figure(fpath, out, f"paths of run {run}"),
                extras=[
                    (name, _figure(extra, out, f"{name} of run {run}"))
                    for name in ("signals.png", "algorithms.png")
                    for extra in by_name.get(name, [])
                    if Path(extra).parent.name == run
                ],
            )
        )
    return Figures(
        has_survey=has_survey,
        ref_name=ref_name,
        montage=_figure(montage, out, "all runs over the survey") if montage else None,
        runs=per_run,
    )


def basic_sweep(sweep: dict[str, list]) -> dict[str, list]:
    """The sweep's rows of the Basic Algorithm with the pendulum roll (eq. 2): λ's own grid."""
    keep = [
        i
        for i, (a, m) in enumerate(zip(sweep["algorithm"], sweep["roll_model"], strict=True))
        if (a, m) == ("basic", "pendulum")
    ]
    return {k: [v[i] for i in keep] for k, v in sweep.items()}


def best_lambda_model(
    basic: dict[str, list],
    objective: str,
    params: dict[str, Any],
    figure: Figure,
    direction_study: bool,
) -> BestLambda:
    """Best λ per run, per direction and overall, and leave-one-run-out, on ``objective``."""
    key, label = OBJECTIVES[objective]
    if key not in basic:
        basic = basic | {key: [float("nan")] * len(basic["lambda"])}
    best = best_lambda(basic, key)
    cv = best_lambda_cv(basic, key)
    tl = params.get("tyre_lambda")
    rows = [
        [
            b["scope"],
            f"{b['best_lambda']:.2f}" + (" (grid edge!)" if b["on_grid_edge"] else ""),
            f"{b['objective']:.2f}",
        ]
        for b in best
    ]
    if tl:
        rows.append(["tyre geometry (simulator, steady turn)", f"{tl:.3f}", "–"])
    g = params["sweep"]["lambda"]
    return BestLambda(
        grid=(g["start"], g["stop"], g["step"]),
        objective=objective,
        label=label,
        tyre_lambda=tl,
        best=Table(["scope", "best λ", f"{label} at best λ"], rows),
        on_grid_edge=any(b["on_grid_edge"] for b in best),
        direction_study=direction_study,
        cv=Table(
            ["held-out run", "λ from the others", f"{label}, held out", f"{label}, own best"],
            [
                [
                    c["held_out"],
                    f"{c['lambda_from_others']:.2f}",
                    f"{c['objective_held_out']:.2f}",
                    f"{c['objective_own_best']:.2f}",
                ]
                for c in cv
            ],
        )
        if cv
        else None,
        figure=figure,
    )


def _pendulum_best(sweep: dict[str, list], key: str) -> tuple[str, str]:
    """Best constant λ of the pendulum roll (eq. 2) on the mean over runs, and the mean there."""
    g_lam = np.array(sweep["lambda"], dtype=float)
    m = np.array(
        [
            a == "basic" and rm == "pendulum"
            for a, rm in zip(sweep["algorithm"], sweep["roll_model"], strict=True)
        ]
    )
    val = np.array(sweep[key], dtype=float)
    grid = np.unique(g_lam[m])
    mv = [np.nanmean(val[m & (g_lam == x)]) for x in grid]
    if not np.isfinite(mv).any():
        return "–", "–"
    return f"{grid[int(np.nanargmin(mv))]:.2f}", f"{np.nanmin(mv):.2f}"


def roll_model(
    rows: list[dict], sweep: dict[str, list], key: str, label: str, tyre_lambda: float | None
) -> Roll | None:
    """Roll estimates side by side: roll error against the truth, XTE, ATE, best λ."""
    present = [v for v in ROLL_VARIANTS if any(r["algorithm"] == v for r in rows)]
    if len(present) < 2:
        return None
    body, per_run, cvs = [], [], []
    fcs = [c for c in sweep.get("crossover_hz", []) if np.isfinite(c)]
    for v in present:
        sel = [r for r in rows if r["algorithm"] == v]
        best, at_best = "–", "–"
        model = {"basic": "pendulum", "basic-fused": "fused", "basic-fused_kf": "fused_kf"}.get(v)
        if model == "pendulum" and key in sweep:
            best, at_best = _pendulum_best(sweep, key)
        elif model:
            per, pair = best_pair(sweep, model, key)
            if pair:
                edge = pair["crossover_hz"] in (min(fcs), max(fcs)) if fcs else False
                best = f"{pair['lambda']:.2f} (crossover {pair['crossover_hz']:g} Hz" + (
                    ", grid edge!)" if edge else ")"
                )
                at_best = f"{pair['objective']:.2f}"
                if per:
                    txt = ", ".join(
                        f"{p['run']}: λ {p['lambda']:.2f}, {p['crossover_hz']:g} Hz" for p in per
                    )
                    per_run.append((ROLL_VARIANTS[v], txt))
                if cv := pair_cv(sweep, model, key):
                    held = float(np.mean([c["held_out"] for c in cv]))
                    cvs.append((ROLL_VARIANTS[v], held, float(np.mean([c["own"] for c in cv]))))
        body.append(
            [
                ROLL_VARIANTS[v],
                _mean_cell(sel, "roll_error_rms_deg", "{:.2f}"),
                _mean_cell(sel, "xte_rms_m", "{:.2f}"),
                _mean_cell(sel, "position_error_rms_m", "{:.2f}"),
                best,
                at_best,
            ]
        )
    header = ["roll estimate", "roll error RMS [°]", "XTE RMS [m]", "ATE RMS [m]", "best λ"]
    return Roll(label, tyre_lambda, Table([*header, f"{label} at best"], body), per_run, cvs)


def lambda_table_model(lt: dict[str, Any], figures: list[Figure]) -> dict[str, Any]:
    """The λ(u, ω) table's cross-validation against constants fitted on the same target."""
    names = [
        ("constant_yaw", "constant, yaw rate"),
        ("table_yaw", "λ(u,ω), yaw rate"),
        ("constant_xte", "constant, XTE"),
        ("table_xte", "λ(u,ω) × scale, XTE"),
    ]
    rows = [
        [r["held_out"]] + [f"{r[f'{k}_xte_rms_m']:.2f}" for k, _ in names]
        for r in lt["cross_validation"]
    ]
    rows.append(["mean"] + [f"{lt[f'mean_xte_rms_{k}_m']:.2f}" for k, _ in names])
    return {
        "lt": lt,
        "table": Table(["held-out run"] + [f"XTE RMS [m], {label}" for _, label in names], rows),
        "figures": figures,
    }


def lambda_study_model(ls: dict[str, Any], figures: list[Figure]) -> dict[str, Any]:
    """Where λ* comes from: effects switched off, parameter sensitivity, cw/ccw over seeds."""
    dec = ls["decomposition"]
    rows = dec["rows"]
    tl = dec["tyre_lambda_0p3g"]
    effects = [
        [
            r["switched_off"].replace("_", " "),
            f"{r['lambda_star']:.3f}",
            f"{r['delta_lambda_star']:+.3f}",
            f"{r['xte_rms_m']:.2f}",
        ]
        for r in rows
    ]
    effects.append(
        [
            "(tyre geometry, steady turn, 0.3 g)",
            f"{tl:.3f}",
            f"{tl - rows[0]['lambda_star']:+.3f}",
            "–",
        ]
    )
    sensitivity = [
        [
            r["parameter"],
            f"±{100 * r['relative_change']:g} %",
            f"{r['lambda_star_minus']:.3f}",
            f"{r['lambda_star_plus']:.3f}",
            f"{r['dlambda_star_per_unit_change']:+.2f}",
        ]
        for r in ls["sensitivity"]
    ]
    return {
        "ls": ls,
        "tyre_lambda": tl,
        "all_off_lambda_star": rows[-1]["lambda_star"],
        # the study's limits bit (lambda_study.max_runs, max_laps)
        "limited": bool(ls.get("runs_left_out") or ls.get("laps_cut_to")),
        "laps_cut_to": ls.get("laps_cut_to"),
        "n_runs": len(ls["runs"]),
        "runs_text": ", ".join(ls["runs"]),
        "effects": Table(
            ["effect switched off", "λ*", "Δλ* vs all on", "mean XTE RMS at λ* [m]"], effects
        ),
        "sensitivity": Table(
            ["parameter", "change", "λ* at −", "λ* at +", "dλ*/(relative change)"], sensitivity
        ),
        "direction": ls.get("direction"),
        "figures": figures,
    }


def tracking_model(mt: dict[str, Any], figures: list[Figure]) -> dict[str, Any]:
    """Tracking simulated motorcycles (thesis Section 4): speed, roll and Basic's worst error."""
    rows = []
    for d in mt.values():
        errs = ", ".join(f"λ = {lam}: {v:.2f} m" for lam, v in d["max_position_error_m"].items())
        lo, hi = d["speed_range_mps"]
        rows.append([d["description"], f"{lo:.1f}–{hi:.1f}", f"{d['max_roll_deg']:.1f}", errs])
    header = ["model", "speed [m/s]", "max roll [°]", "max position error of Basic"]
    return {"table": Table(header, rows), "figures": figures}


def error_analysis_model(ea: dict[str, Any], figures: list[Figure]) -> dict[str, Any]:
    """Appendix E: the gyro error budget of eq. E.17 and the Monte Carlo growth exponents."""
    rows = [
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
    header = ["e_y [m]", "D [m]", "v [m/s]", "|∫δω dt| [mrad]", "bias [°/s]", "bias [°/h]"]
    return {"table": Table(header, rows), "monte_carlo": ea["monte_carlo"], "figures": figures}


def _clock_text(q: dict[str, Any]) -> str:
    """The QA's clock column: per companion stream its offset (or why none), or the one offset."""
    clock = q.get("clock_offset")
    if isinstance(clock, dict) and "clock_offset_ns" not in clock:
        txt = "; ".join(
            f"{k}: {v['offset_s']:+.3f} s"
            + (f" (quality {v['quality']:.2f})" if "quality" in v else "")
            + ("" if v.get("applied") else " not applied")
            if "offset_s" in v
            else f"{k}: {v.get('reason', 'none')}"
            for k, v in sorted(clock.items())
        )
        m = q.get("mounting") or {}
        if m.get("method") == "estimate":
            txt += "; mounting " + (
                f"roll {m['roll_deg']:.1f}°, pitch {m['pitch_deg']:.1f}°"
                + (" (fallback: from rest)" if m.get("fallback") else "")
                if m.get("applied")
                else "not estimated"
            )
        return txt
    if isinstance(clock, dict):
        how = "estimated" if clock.get("estimated") else "configured"
        txt = f"offset {clock['clock_offset_ns'] * 1e-9:.3f} s ({how}"
        return txt + (
            f", quality {clock['estimate_quality']:.2f})"
            if clock.get("estimate_quality") is not None
            else ")"
        )
    return str(clock)


def _salvage_text(s: dict[str, Any]) -> str:
    if s.get("truncated"):
        return f"truncated; read to byte {s.get('salvaged_to_offset')}"
    if s.get("bytes_skipped"):
        return f"{s['bytes_skipped']} bytes skipped, {s.get('resyncs', 0)} resyncs"
    return "complete"


def qa_rows(qas: list[dict[str, Any]]) -> list[list[str]]:
    """Per run and stream: run, stream, the QA_COLUMNS cells, the clock column."""
    out = []
    for q in qas:
        clock = _clock_text(q)
        for stream in ("imu", "speed", "reference"):
            s = q.get(stream)
            if not s:
                continue
            row = dict(s)
            # MCAP counts dropped messages, Crossbow malformed packets; CRC (MCAP chunks) and
            # checksum (Crossbow packets) failures are one column too.
            row["dropped"] = s.get("dropped", s.get("malformed_lines", 0))
            row["invalid"] = s.get("checksum_failures", s.get("crc_failures", 0))
            row["salvage"] = _salvage_text(s)
            out.append([q["run"], stream, *(fmt(row.get(k), f) for k, _, f in QA_COLUMNS), clock])
    return out


def _read_json(p: str) -> Any:
    return json.loads(Path(p).read_text())


def campaign_page(
    metrics: list[str],
    figures: list[str],
    sweep: dict[str, list],
    sweep_figure: str,
    out: Path,
    params: dict[str, Any],
    *,
    qa: list[str] = (),
    conditions: list[str] = (),
    gis: list[str] = (),
    foxglove: list[str] = (),
    montage: str | None = None,
    extra_json: list[str] = (),
    extra_figures: list[str] = (),
    version: str = "",
) -> Page:
    """Every section's model from the stage outputs (paths as the Snakefile passes them)."""
    runs = [_read_json(m) for m in metrics]
    rows = [r for run in runs for r in run["metrics"]]
    extras = {Path(p).stem: _read_json(p) for p in extra_json}
    by_name: dict[str, list[str]] = {}
    for fpath in extra_figures:
        by_name.setdefault(Path(fpath).name, []).append(fpath)

    def figs(name: str, alt: str) -> list[Figure]:
        return [_figure(p, out, alt) for p in by_name.get(name, [])]

    qas = [_read_json(q) | {"run": Path(q).parent.name} for q in qa]
    gnss = any((q.get("reference") or {}).get("schema") == "sensor_msgs/msg/NavSatFix" for q in qas)
    ref_name = "the GNSS reference" if gnss else "the reference trajectory"
    header = header_model(runs, rows, params, ref_name)
    basic = basic_sweep(sweep)
    objective = sweep_objective(basic, params["sweep"].get("objective", "auto"))
    key, label = OBJECTIVES[objective]
    ls, lt = extras.get("lambda_study"), extras.get("lambda_table")
    mt, ea = extras.get("model_tracking"), extras.get("error_analysis")
    return Page(
        header=header,
        summary=summary_model(runs, rows),
        metrics=metrics_model(rows, params, ref_name),
        conditions=condition_rows(
            [_read_json(c) | {"run": Path(c).parent.name} for c in conditions]
        ),
        calibration=calibration_rows(runs),
        outages=next(
            iter(figs("outages.png", "GNSS-outage end error against outage length")), None
        ),
        figures=figures_model(
            figures,
            out,
            has_survey=header.has_survey,
            ref_name=ref_name,
            montage=montage,
            gis=gis,
            foxglove=foxglove,
            by_name=by_name,
        ),
        best_lambda=best_lambda_model(
            basic,
            objective,
            params,
            _figure(sweep_figure, out, "metrics against lambda"),
            direction_study=bool((ls or {}).get("direction")),
        ),
        roll=roll_model(rows, sweep, key, label, params.get("tyre_lambda")),
        lambda_table=lambda_table_model(lt, figs("lambda_table.png", "lambda table"))
        if lt and "cross_validation" in lt
        else None,
        lambda_study=lambda_study_model(ls, figs("lambda_study.png", "lambda decomposition"))
        if ls and "decomposition" in ls
        else None,
        tracking=tracking_model(mt, figs("model_tracking.png", "model tracking")) if mt else None,
        error_analysis=error_analysis_model(ea, figs("error_growth.png", "error growth"))
        if ea
        else None,
        qa=Table([t for _, t, _ in QA_COLUMNS], qa_rows(qas)) if qas else None,
        version=version,
    )
