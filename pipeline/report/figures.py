"""Figures: paths over the surveyed road (thesis Figs. 1, 15) and metrics against λ."""

from __future__ import annotations

import textwrap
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
from pipeline.io.tables import read_columns, read_sweep_table, read_table, write_sweep_table

#: PNG metadata without the matplotlib version or a date, so figures are byte-reproducible.
PNG_META = {"Software": None}

STYLE = {
    "reference": {"color": "0.15", "lw": 1.0, "label": "truth (reference)"},
    "basic": {"color": "#1f5fbf", "lw": 1.6, "label": "Basic (roll from eq. 2)"},
    "noroll": {"color": "#d62728", "lw": 1.3, "label": "No-roll (ψ̇ = ω)"},
}


#: Most points a line of a figure draws: longer series are drawn every k-th sample (k the
#: smallest stride that fits), so that a 1-hour 1 kHz log's figures cost what a short run's do.
#: Only the drawing is thinned: every number in the tables and metrics uses all samples, and
#: series derived from the data (integrals, unwrapped angles) are computed before thinning.
DRAW_MAX_POINTS = 50_000


def _thin(args: tuple[Any, ...], kw: dict[str, Any]) -> tuple[tuple[Any, ...], dict[str, Any]]:
    """The arrays among ``args`` and ``kw`` (those of the longest length n), every k-th sample."""
    lens = [np.size(a) for a in (*args, *kw.values()) if isinstance(a, np.ndarray) and a.ndim == 1]
    n = max(lens, default=0)
    if n <= DRAW_MAX_POINTS:
        return args, kw
    k = -(-n // DRAW_MAX_POINTS)

    def f(a: Any) -> Any:
        return a[::k] if isinstance(a, np.ndarray) and a.ndim == 1 and a.size == n else a

    return tuple(f(a) for a in args), {key: f(v) for key, v in kw.items()}


def _plot(ax: plt.Axes, *args: Any, **kw: Any) -> Any:
    """``ax.plot`` of a series thinned for drawing (:data:`DRAW_MAX_POINTS`)."""
    a, k = _thin(args, kw)
    return ax.plot(*a, **k)


def _fill_between(ax: plt.Axes, *args: Any, **kw: Any) -> Any:
    a, k = _thin(args, kw)
    return ax.fill_between(*a, **k)


def _save(fig: plt.Figure, out: str | Path) -> None:
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=130, metadata=PNG_META)
    plt.close(fig)


def reference_label(meta: dict[str, Any] | None) -> str:
    """What the reference is, from its provenance: GNSS fixes are a reference, not the truth."""
    schema = ((meta or {}).get("provenance") or {}).get("schema", "")
    if schema == "sensor_msgs/msg/NavSatFix":
        return "reference (GNSS)"
    return "truth (reference)"


def draw_survey(ax: plt.Axes, survey: RoundedRectangle | None, direction: str = "cw") -> None:
    """The road as a grey band (centreline ± half width) with a dashed centreline; east right, north up.

    Without a survey only the axes: metres east and north of the local origin (the GNSS origin
    for a NavSatFix reference)."""
    ax.set_aspect("equal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    if survey is None:
        return
    line = survey.centreline(direction).points
    closed = np.vstack([line, line[:1]])
    d = np.diff(closed, axis=0)
    d = np.vstack([d, d[:1]])
    d /= np.hypot(d[:, 0], d[:, 1])[:, None]
    right = np.column_stack([-d[:, 1], d[:, 0]])
    for sgn in (-1, 1):
        edge = closed + sgn * survey.half_width_m * right
        _plot(ax, edge[:, 1], edge[:, 0], color="0.55", lw=0.8)
    outer = closed + survey.half_width_m * right
    inner = closed - survey.half_width_m * right
    ring = np.vstack([outer, inner[::-1]])
    ax.fill(ring[:, 1], ring[:, 0], color="0.88", lw=0, zorder=0)
    _plot(ax, closed[:, 1], closed[:, 0], color="0.6", lw=0.6, ls=(0, (4, 4)))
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
    ref, ref_meta = read_table(reference, "reference")
    ref_style = {**STYLE["reference"], "label": reference_label(ref_meta)}
    fig = plt.figure(figsize=(12, 6.2), layout="constrained")
    gs = fig.add_gridspec(2, 2, width_ratios=[1.25, 1])
    ax = fig.add_subplot(gs[:, 0])
    ax_x = fig.add_subplot(gs[0, 1])
    ax_r = fig.add_subplot(gs[1, 1], sharex=ax_x)
    draw_survey(ax, survey, run["direction"])
    t0 = None
    pose = None
    if ref["t_ns"].size:
        _plot(ax, ref["y_m"], ref["x_m"], **ref_style)
        t0 = int(ref["t_ns"][0])
        if np.isfinite(ref["roll_rad"]).any():
            _plot(ax_r, (ref["t_ns"] - t0) * 1e-9, np.rad2deg(ref["roll_rad"]), **ref_style)
    for algo, p in paths.items():
        cols, meta = read_table(p, "path")
        if not cols["t_ns"].size:  # a skipped variant (its reason is in metrics.json)
            continue
        t0 = int(cols["t_ns"][0]) if t0 is None else t0
        st = dict(STYLE.get(algo, {"label": algo}))
        lam = meta["provenance"].get("lambda")
        if algo == "basic" and lam is not None:
            st["label"] = f"Basic, λ = {lam:g}"
        _plot(ax, cols["y_m"], cols["x_m"], **st)
        ts = (cols["t_ns"] - t0) * 1e-9
        if survey is not None:
            xte = survey.cross_track_error(cols["x_m"], cols["y_m"], run["direction"])
            _plot(ax_x, ts, xte, **st)
        elif ref["t_ns"].size:
            err = np.hypot(
                cols["x_m"] - np.interp(cols["t_ns"], ref["t_ns"], ref["x_m"]),
                cols["y_m"] - np.interp(cols["t_ns"], ref["t_ns"], ref["y_m"]),
            )
            _plot(ax_x, ts, err, **st)
        if algo != "noroll":
            _plot(ax_r, ts, np.rad2deg(cols["roll_rad"]), **st)
        pose = meta["provenance"].get("initial_pose")
    if pose:
        _plot(
            ax,
            pose["y_m"],
            pose["x_m"],
            marker="o",
            ms=6,
            mfc="white",
            mec="k",
            ls="",
            label="start (survey)"
            if meta["provenance"].get("initial_pose_policy") != "reference"
            else "start (reference, first steady motion)",
        )
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), ncol=2, frameon=False, fontsize=9)
    ax.set_title(
        f"Run {run_id} ({'clockwise' if run['direction'] == 'cw' else 'counter-clockwise'})"
    )
    if survey is not None:
        hw = survey.half_width_m
        ax_x.axhspan(-hw, hw, color="0.9", zorder=0)
        ax_x.set_ylim(-4 * hw, 4 * hw)
        ax_x.set_ylabel("cross-track error [m]\n(+ right of travel)")
        ax_x.set_title(f"road edge at ±{hw:g} m (grey band)", fontsize=9)
    else:
        ax_x.set_ylabel(f"distance to the {reference_label(ref_meta)} [m]")
        ax_x.set_title("no survey: position error against the reference", fontsize=9)
    ax_r.set_ylabel("roll φ [deg] (+ right side down)")
    ax_r.set_xlabel("time [s]")
    for a in (ax_x, ax_r):
        a.grid(alpha=0.3)
    _save(fig, out)


def sweep_table_and_figure(
    sweeps: list[str], out_table: str, out_figure: str, params: dict[str, Any]
) -> None:
    """Concatenate per-run sweep tables into one tidy table and plot metrics against λ."""
    tables = [read_sweep_table(s) for s in sweeps]
    table = pa.concat_tables([t.replace_schema_metadata(None) for t in tables])
    meta = {
        "table": "sweep",
        "tyre_lambda": params.get("tyre_lambda"),
        "configured_lambda": params["navigate"]["lambda"],
    }
    write_sweep_table(table, out_table, meta)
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
            _plot(ax, lam, y, color=color, lw=1.4, label=f"{r} ({direction})")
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
    run_surveys: dict[str, dict[str, Any]] | None = None,
) -> None:
    """Thesis Fig. 15: every run's paths over the survey, clockwise runs left, counter-clockwise right.

    ``run_surveys`` gives each run's own survey (default: the campaign's)."""
    run_surveys = run_surveys or {}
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
            survey = survey_from_config(run_surveys.get(run, survey_cfg))
            draw_survey(ax, survey, runs[run]["direction"])
            for algo, p in paths[run].items():
                cols, meta = read_table(p, "path" if algo != "reference" else "reference")
                if cols["t_ns"].size:
                    st = dict(STYLE.get(algo, {"label": algo}))
                    if algo == "reference":
                        st["label"] = reference_label(meta)
                    _plot(ax, cols["y_m"], cols["x_m"], **st)
            ax.set_title(f"{run} ({'clockwise' if col == 0 else 'counter-clockwise'})", fontsize=10)
    h, lab = axes[0, 0].get_legend_handles_labels()
    fig.legend(h, lab, loc="outside lower center", ncol=3, frameon=False)
    _save(fig, out)


def figure_model_tracking(weave: dict, city: dict, out: str) -> None:
    """Thesis Figs. 5 and 7: true against estimated paths, and position error against time."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 8), layout="constrained")
    colors = {1.0: "#1f5fbf", 1.1: "#e08214"}
    for row, (name, d, xk, yk) in enumerate(
        [
            ("CDLF weave (Fig. 5)", weave, "x_true", "y_true"),
            ("city block (Fig. 7)", city, "x_true", "y_true"),
        ]
    ):
        ax, ax_e = axes[row]
        if "block" in d:
            draw_survey(ax, d["block"])
        _plot(ax, d[yk], d[xk], color="0.1", lw=2.2, label="model (truth)")
        for lam, e in d["est"].items():
            _plot(
                ax,
                e["y"],
                e["x"],
                ls="--",
                lw=1.3,
                color=colors.get(lam),
                label=f"Basic, λ = {lam:g}",
            )
            _plot(
                ax_e,
                d["t"],
                e["pos_err"],
                color=colors.get(lam),
                label=f"λ = {lam:g} (max {e['max_pos_err']:.2f} m)",
            )
        ax.set_aspect("equal")
        ax.set_xlabel("east [m]")
        ax.set_ylabel("north [m]")
        ax.set_title(name)
        ax.legend(fontsize=8)
        ax_e.set_xlabel("time [s]")
        ax_e.set_ylabel("position error [m]")
        ax_e.grid(alpha=0.3)
        ax_e.legend(fontsize=8)
    _save(fig, out)


def figure_lambda_table(table: Any, cv: list[dict], out: str, folds: int | None = None) -> None:
    """The fitted λ(u, |ω|) table and its cross-validated effect on XTE RMS (leave-one-run-out,
    or ``folds`` folds of consecutive runs)."""
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.6), layout="constrained")
    if table is None:
        for a in (ax, ax2):
            a.text(
                0.5,
                0.5,
                "no reference roll: no λ(u, ω) table",
                ha="center",
                va="center",
                transform=a.transAxes,
            )
            a.set_axis_off()
        _save(fig, out)
        return
    im = ax.pcolormesh(table.w_edges, table.u_edges, table.values, cmap="viridis", shading="flat")
    for i in range(table.values.shape[0]):
        for j in range(table.values.shape[1]):
            v = table.values[i, j]
            if np.isfinite(v):
                ax.text(
                    0.5 * (table.w_edges[j] + table.w_edges[j + 1]),
                    0.5 * (table.u_edges[i] + table.u_edges[i + 1]),
                    f"{v:.2f}\n({table.counts[i, j]})",
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="w",
                )
    fig.colorbar(im, ax=ax, label="λ fitted to the yaw rate")
    ax.set_xlabel("|ω| [rad/s]")
    ax.set_ylabel("u [m/s]")
    ax.set_title(f"λ(u, ω) matching the true yaw rate (empty bins: {table.fallback:.3f})")
    runs = [r["held_out"] for r in cv]
    xx = np.arange(len(runs))
    bars = [
        ("constant_yaw_xte_rms_m", "constant λ, fitted to the yaw rate", "0.75"),
        ("table_yaw_xte_rms_m", "λ(u, ω), fitted to the yaw rate", "#7fa7df"),
        ("constant_xte_xte_rms_m", "constant λ, fitted to the XTE", "0.35"),
        ("table_xte_xte_rms_m", "λ(u, ω) shape, scale fitted to the XTE", "#1f5fbf"),
    ]
    if len(runs) > 12:  # a big campaign: four bars per run would be a comb; the spread instead
        vals = [[r[key] for r in cv] for key, _, _ in bars]
        ax2.boxplot(vals, showmeans=True, showfliers=False, widths=0.5)  # points drawn below
        jitter = np.linspace(-0.18, 0.18, len(runs))
        for i, (v, (_, _, color)) in enumerate(zip(vals, bars, strict=True)):
            ax2.scatter(i + 1 + jitter, v, s=7, color=color, alpha=0.7, zorder=3)
        ax2.set_xticks(
            np.arange(1, len(bars) + 1),
            [textwrap.fill(label, 20) for _, label, _ in bars],
            fontsize=7,
        )
        ax2.set_ylabel(f"XTE RMS on the held-out run [m], {len(runs)} runs (▲ mean)")
    else:
        for off, (key, label, color) in zip((-0.3, -0.1, 0.1, 0.3), bars, strict=True):
            ax2.bar(xx + off, [r[key] for r in cv], 0.2, label=label, color=color)
        ax2.set_xticks(xx, runs)
        ax2.legend(fontsize=8)
        ax2.set_ylabel("XTE RMS on the held-out run [m]")
    ax2.set_title(
        f"cross-validation, {folds} folds of consecutive runs"
        if folds
        else "leave-one-run-out cross-validation"
    )
    ax2.grid(alpha=0.3, axis="y")
    _save(fig, out)


def figure_run_signals(
    imu_path: str,
    signals_path: str,
    speed_path: str,
    wheel_ticks_path: str,
    out: str,
    run_id: str,
    wheel_radius_m: float,
) -> None:
    """Thesis Figs. 9, 10, 11 and 16 for one run: raw against filtered accelerometer and gyro
    signals, the integrated forward accelerometer before and after the rest adjustment, and the
    speed sources side by side."""
    imu, _ = read_table(imu_path, "imu")
    sig, meta = read_table(signals_path, "signals")
    spd, _ = read_table(speed_path, "speed")
    wt, _ = read_table(wheel_ticks_path, "wheel_ticks")
    t0 = int(imu["t_ns"][0])
    ti = (imu["t_ns"] - t0) * 1e-9
    ts = (sig["t_ns"] - t0) * 1e-9
    fig, axes = plt.subplots(4, 1, figsize=(11, 12), layout="constrained", sharex=True)
    ax = axes[0]
    for a, c in zip("xyz", ("#1f77b4", "#2ca02c", "#d62728"), strict=True):
        _plot(ax, ti, imu[f"accel_{a}"], color=c, lw=0.4, alpha=0.35)
        _plot(ax, ts, sig[f"accel_{a}"], color=c, lw=1.2, label=f"f_{a}")
    ax.set_ylabel("specific force [m/s²]\n(body FRD)")
    ax.set_title(
        f"Run {run_id} — Fig. 9: accelerometers, raw (faint) and Butterworth-filtered", fontsize=10
    )
    ax.legend(ncol=3, fontsize=8)
    ax = axes[1]
    bias = meta["provenance"].get("gyro_bias_rad_s")
    for a, c in zip("xyz", ("#1f77b4", "#2ca02c", "#d62728"), strict=True):
        _plot(ax, ti, imu[f"gyro_{a}"], color=c, lw=0.4, alpha=0.35)
        _plot(ax, ts, sig[f"gyro_{a}"], color=c, lw=1.2, label=f"ω_{a}")
    ax.set_ylabel("angular rate [rad/s]")
    ax.set_title(
        "Fig. 10: gyros, raw (faint) and filtered with the rest-interval bias removed", fontsize=10
    )
    ax.legend(ncol=3, fontsize=8)
    _fig11_accelerometer_speed(axes[2], ts, sig)
    _fig16_speed_sources(axes[3], t0, ts, sig, spd, wt, wheel_radius_m, bias)
    for a in axes:
        a.grid(alpha=0.3)
    _save(fig, out)


def _fig11_accelerometer_speed(ax: Any, ts: np.ndarray, sig: dict[str, np.ndarray]) -> None:
    """Fig. 11: the integrated forward accelerometer (D.26), then after the linear adjustment
    that zeroes it at every detected rest."""
    dt = np.diff(sig["t_ns"]) * 1e-9
    raw_int = np.concatenate(
        [[0.0], np.cumsum(0.5 * (sig["accel_x"][1:] + sig["accel_x"][:-1]) * dt)]
    )
    rest = sig["stationary"]
    _fill_between(
        ax,
        ts,
        0,
        1,
        where=rest,
        transform=ax.get_xaxis_transform(),
        color="0.9",
        label="detected rest",
    )
    _plot(ax, ts, raw_int, color="0.5", ls=":", lw=1.2, label="∫ forward accelerometer (D.26)")
    _plot(
        ax, ts, sig["speed_accel_mps"], color="#1f5fbf", lw=1.4, label="after the linear adjustment"
    )
    ax.set_ylabel("speed [m/s]")
    ax.set_title("Fig. 11: velocity from the forward accelerometer", fontsize=10)
    ax.legend(fontsize=8)


def _fig16_speed_sources(
    ax: Any,
    t0: int,
    ts: np.ndarray,
    sig: dict[str, np.ndarray],
    spd: dict[str, np.ndarray],
    wt: dict[str, np.ndarray],
    wheel_radius_m: float,
    bias: Any,
) -> None:
    """Fig. 16: the speed sources side by side: speed circuit, accelerometer, wheel ticks (E.3)."""
    from pipeline.core.velocity import speed_from_ticks

    _plot(
        ax,
        (spd["t_ns"] - t0) * 1e-9,
        spd["speed_mps"],
        color="0.2",
        lw=1.0,
        label="speed circuit (logged)",
    )
    _plot(
        ax,
        ts,
        sig["speed_accel_mps"],
        color="#1f5fbf",
        ls=":",
        lw=1.2,
        label="accelerometer, adjusted",
    )
    if wt["t_ns"].size > 3:
        tt, v = speed_from_ticks(
            wt["t_ns"], float(wt["increment_rad"][0]), wheel_radius_m, formula="E.3"
        )
        _plot(
            ax, (tt - t0) * 1e-9, v, color="#e08214", lw=0.8, alpha=0.8, label="wheel ticks (E.3)"
        )
    ax.set_ylabel("speed [m/s]")
    ax.set_xlabel("time [s]")
    ax.set_title(
        "Fig. 16: speed sources"
        + (
            f" (gyro bias removed: {np.round(bias, 5)} rad/s)"
            if isinstance(bias, list) and bias and not isinstance(bias[0], list)
            else ""
        ),
        fontsize=10,
    )
    ax.legend(fontsize=8)


#: Colours of the algorithms drawn in :func:`figure_run_algorithms` (roll models: matplotlib's).
ALGORITHM_PALETTE = {
    "basic": "#1f5fbf",
    "simplified": "#2ca02c",
    "complete": "#9467bd",
    "refined": "#e08214",
    "noroll": "#d62728",
}
#: The paths drawn over the survey in Fig. 14 (the others only against time).
_ALGORITHM_MAP = ("basic", "simplified")


def _first_stamp(paths: dict[str, str]) -> tuple[int, list[str]]:
    """(The first stamp of the first non-empty path table, the non-empty variants in order).
    Skipped variants (empty tables) are drawn nowhere."""
    drawn = [k for k, p in paths.items() if pq.read_metadata(p).num_rows]
    if not drawn:
        return 0, drawn
    t_ns, _ = read_columns(paths[drawn[0]], "path", ("t_ns",))
    return int(t_ns["t_ns"][0]), drawn


def figure_run_algorithms(
    paths: dict[str, str],
    reference: str,
    out: str,
    run_id: str,
    run: dict[str, Any],
    survey_cfg: dict[str, Any],
) -> None:
    """Thesis Figs. 12, 13 and 14 for one run: Euler angles from the gyros, roll of every
    algorithm against the truth, and Basic against Simplified over the survey.

    One path table at a time, and only the columns drawn: a 1-hour 1 kHz run has a dozen
    tables of 3.6 M rows, which together would take gigabytes. Each axes gets its lines in the
    same order as when every table was held (reference first, then the variants), so the
    figure is the same."""
    survey = survey_from_config(survey_cfg)
    t0, drawn = _first_stamp(paths)
    fig = plt.figure(figsize=(12, 9), layout="constrained")
    gs = fig.add_gridspec(2, 2)
    ax_psi = fig.add_subplot(gs[0, 0])
    ax_phi = fig.add_subplot(gs[1, 0], sharex=ax_psi)
    ax_map = fig.add_subplot(gs[:, 1])
    draw_survey(ax_map, survey, run["direction"])
    _draw_algorithm_reference(ax_psi, ax_phi, ax_map, reference, t0)
    for name in drawn:
        _draw_algorithm(ax_psi, ax_phi, name, paths[name], t0)
    for name in _ALGORITHM_MAP:  # read again, two columns: not held through the loop
        if name in drawn:
            c, _ = read_columns(paths[name], "path", ("x_m", "y_m"))
            _plot(ax_map, c["y_m"], c["x_m"], color=ALGORITHM_PALETTE[name], lw=1.4, label=name)
    ax_psi.set_ylabel("yaw ψ [deg]")
    ax_psi.set_title(f"Run {run_id} — Fig. 12: Euler angles (yaw) of every algorithm", fontsize=10)
    ax_phi.set_ylabel("roll φ [deg]")
    ax_phi.set_xlabel("time [s]")
    ax_phi.set_title(
        "Fig. 13: roll — integrated roll gyro (Simplified, Complete) and φ(u, ω) models",
        fontsize=10,
    )
    ax_phi.set_ylim(-35, 35)
    ax_psi.legend(fontsize=7, ncol=2)
    ax_map.legend(fontsize=8)
    ax_map.set_title("Fig. 14: Basic against Simplified", fontsize=10)
    for a in (ax_psi, ax_phi):
        a.grid(alpha=0.3)
    _save(fig, out)


def _draw_algorithm_reference(
    ax_psi: plt.Axes, ax_phi: plt.Axes, ax_map: plt.Axes, reference: str, t0: int
) -> None:
    """The reference's yaw, roll and track."""
    ref, meta = read_columns(reference, "reference", ("t_ns", "x_m", "y_m", "yaw_rad", "roll_rad"))
    name = reference_label(meta)
    if not ref["t_ns"].size:
        return
    tr = (ref["t_ns"] - t0) * 1e-9
    _plot(ax_psi, tr, np.rad2deg(np.unwrap(ref["yaw_rad"])), color="0.1", lw=2, label=name)
    if np.isfinite(ref["roll_rad"]).any():
        _plot(ax_phi, tr, np.rad2deg(ref["roll_rad"]), color="0.1", lw=2, label=name)
    _plot(ax_map, ref["y_m"], ref["x_m"], color="0.1", lw=1, label=name)


def _draw_algorithm(ax_psi: plt.Axes, ax_phi: plt.Axes, name: str, path: str, t0: int) -> None:
    """One variant's yaw (unwrapped on all samples) and roll (not No-roll's: it has none)."""
    c, _ = read_columns(path, "path", ("t_ns", "yaw_rad", "roll_rad"))
    color = ALGORITHM_PALETTE.get(name, None)
    lw = 1.3 if name in ALGORITHM_PALETTE else 0.8
    tt = (c["t_ns"] - t0) * 1e-9
    _plot(ax_psi, tt, np.rad2deg(np.unwrap(c["yaw_rad"])), color=color, lw=lw, label=name)
    if name != "noroll":
        _plot(ax_phi, tt, np.rad2deg(c["roll_rad"]), color=color, lw=lw, label=name)


def figure_error_growth(mc: dict, out: str) -> None:
    """Appendix E: lateral error on a straight line grows like t² (E.16), on a circle like t (E.22)."""
    fig, ax = plt.subplots(figsize=(7.5, 5), layout="constrained")
    t = mc["t"]
    m = t > 0
    ax.loglog(
        t[m],
        mc["rms_lateral_line_m"][m],
        color="#1f5fbf",
        lw=2,
        label=f"straight line: RMS lateral error (slope {mc['exponent_line']:.2f})",
    )
    ax.loglog(
        t[m],
        mc["rms_position_circle_m"][m],
        color="#e08214",
        lw=2,
        label=f"circle r = {mc['radius_m']:g} m: RMS position error (slope {mc['exponent_circle']:.2f})",
    )
    ref_t = t[m][len(t[m]) // 5]
    for slope, ls, series in (
        (2, ":", mc["rms_lateral_line_m"]),
        (1, "--", mc["rms_position_circle_m"]),
    ):
        y0 = np.interp(ref_t, t, series)
        ax.loglog(
            t[m], y0 * (t[m] / ref_t) ** slope, color="0.4", ls=ls, lw=1, label=f"∝ t^{slope}"
        )
    ax.set_xlabel("time [s]")
    ax.set_ylabel("error [m]")
    ax.set_title(
        f"Monte Carlo, {mc['runs']} runs, u = {mc['speed_mps']:g} m/s, IMU300CC gyro after rest-interval bias removal",
        fontsize=9,
    )
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    _save(fig, out)


def figure_lambda_study(study: dict | None, out: str) -> None:
    """Δλ* per effect switched off, λ* sensitivity to each parameter, and cw/ccw over seeds."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6), layout="constrained")
    if study is None:
        for a in axes:
            a.text(0.5, 0.5, "no λ study", ha="center", va="center", transform=a.transAxes)
            a.set_axis_off()
        _save(fig, out)
        return
    ax, ax2, ax3 = axes
    dec = study["decomposition"]
    rows = dec["rows"][1:]
    base = dec["rows"][0]["lambda_star"]
    yy = np.arange(len(rows))
    ax.barh(yy, [r["delta_lambda_star"] for r in rows], color="#1f5fbf")
    ax.set_yticks(yy, [r["switched_off"].replace("_", " ") for r in rows])
    ax.axvline(0.0, color="k", lw=0.8)
    tl = dec["tyre_lambda_0p3g"]
    ax.axvline(tl - base, color="#e08214", ls="--", label=f"tyre λ (0.3 g) − λ* = {tl - base:+.3f}")
    ax.set_xlabel(f"Δλ* against all effects on (λ* = {base:.3f})")
    ax.set_title("effect switched off")
    ax.legend(fontsize=8, loc="center right")
    ax.grid(alpha=0.3, axis="x")
    sens = study["sensitivity"]
    ys = np.arange(len(sens))
    for r, y in zip(sens, ys, strict=True):
        lo, hi = r["lambda_star_minus"] - base, r["lambda_star_plus"] - base
        ax2.plot([lo, hi], [y, y], color="0.6", lw=3)
        ax2.plot([lo], [y], "o", color="#1f5fbf", label="−" if y == 0 else None)
        ax2.plot([hi], [y], "o", color="#e08214", label="+" if y == 0 else None)
    ax2.set_yticks(
        ys, [f"{r['parameter']} ±{100 * r['relative_change']:g} %" for r in sens], fontsize=8
    )
    ax2.axvline(0.0, color="k", lw=0.8)
    ax2.set_xlabel("λ* − nominal λ*")
    ax2.set_title("sensitivity")
    ax2.legend(fontsize=8)
    ax2.grid(alpha=0.3, axis="x")
    d = study.get("direction")
    if d:
        for k, (name, color) in enumerate((("cw", "#1f5fbf"), ("ccw", "#e08214"))):
            v = np.asarray(d["lambda_star"][name])
            ax3.plot(np.full(v.size, k) + np.linspace(-0.1, 0.1, v.size), v, "o", color=color)
            ax3.errorbar([k + 0.25], [v.mean()], [v.std(ddof=1)], fmt="s", color="k", capsize=4)
        ax3.set_xticks([0, 1], [f"cw ({d['templates']['cw']})", f"ccw ({d['templates']['ccw']})"])
        lo, hi = d["bootstrap_95ci"]
        ax3.set_title(
            f"per-run λ* over {d['seeds_per_direction']} seeds; cw − ccw 95 % CI [{lo:+.3f}, {hi:+.3f}]",
            fontsize=9,
        )
        ax3.set_ylabel("λ* of one run")
        ax3.grid(alpha=0.3, axis="y")
    else:
        ax3.set_axis_off()
    _save(fig, out)
