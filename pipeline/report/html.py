"""The campaign HTML page: metrics table, best-λ table and every figure, with provenance."""

from __future__ import annotations

import csv
import html
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.parquet as pq

from pipeline import __version__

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
    ("position_error_rms_m", "pos. error RMS [m]", "{:.2f}"),
    ("position_error_final_m", "final pos. error [m]", "{:.2f}"),
    ("roll_error_rms_deg", "roll error RMS [°]", "{:.2f}"),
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


def best_lambda(sweep: dict[str, list]) -> list[dict[str, Any]]:
    """Best λ (smallest XTE RMS) per run, per direction (mean RMS over its runs) and overall."""
    lam = np.array(sweep["lambda"])
    rms = np.array(sweep["xte_rms_m"], dtype=float)
    runs = np.array(sweep["run"])
    dirs = np.array(sweep["direction"])
    grid = np.unique(lam)
    rows = []
    for r in dict.fromkeys(sweep["run"]):
        m = runs == r
        i = int(np.argmin(rms[m]))
        rows.append(
            {"scope": f"run {r}", "best_lambda": float(lam[m][i]), "xte_rms_m": float(rms[m][i])}
        )
    for label, mask in [
        ("clockwise runs", dirs == "cw"),
        ("counter-clockwise runs", dirs == "ccw"),
        ("all runs", np.ones_like(dirs, bool)),
    ]:
        if not mask.any():
            continue
        mean = np.array([rms[mask & (lam == g)].mean() for g in grid])
        i = int(np.nanargmin(mean))
        rows.append({"scope": label, "best_lambda": float(grid[i]), "xte_rms_m": float(mean[i])})
    return rows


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
    montage: str | None = None,
) -> None:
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
    sweep = pq.read_table(sweep_table).to_pydict()
    best = best_lambda(sweep)
    camp = params["campaign"]
    policy = runs[0]["initial_pose_policy_text"] if runs else ""
    h = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>motonav — {html.escape(camp['name'])}</title><style>{CSS}</style></head><body>",
        f"<h1>Campaign {html.escape(camp['name'])}</h1>",
        f"<p>{html.escape(camp.get('description', ''))}</p>",
        "<h2>Metrics</h2>",
        "<p class='note'>Signed cross-track error (XTE) to the surveyed centreline, positive to the right of travel; "
        f"on road = |XTE| ≤ half the road width ({params['survey']['road_width_m'] / 2:g} m). Statistics over the whole run, "
        f"rest included. Initial pose: {html.escape(policy)}. Position and roll errors are against the reference "
        "trajectory at the path's time stamps, without alignment. The <em>reference</em> rows score the truth itself.</p>",
        "<table><tr>"
        + "".join(f"<th>{html.escape(t)}</th>" for _, t, _ in METRIC_COLUMNS)
        + "</tr>",
    ]
    for r in rows:
        cells = []
        for k, _, f in METRIC_COLUMNS:
            cls = " class='l'" if f is None else ""
            cells.append(f"<td{cls}>{html.escape(_fmt(r.get(k), f))}</td>")
        h.append(f"<tr class='{html.escape(r['algorithm'])}'>" + "".join(cells) + "</tr>")
    h.append("</table>")
    h.append("<h2>Paths over the survey</h2>")
    if montage:
        rel = os.path.relpath(montage, out)
        h.append(
            f"<figure><img src='{html.escape(rel)}' alt='all runs over the survey'><figcaption>Every run "
            "over the surveyed road, clockwise runs left and counter-clockwise right (thesis Fig. 15): "
            "truth (black), Basic (blue), No-roll (red).</figcaption></figure>"
        )
    for fpath in figures:
        rel = os.path.relpath(fpath, out)
        run = Path(fpath).parent.name
        h.append(
            f"<figure><img src='{html.escape(rel)}' alt='paths of run {html.escape(run)}'>"
            f"<figcaption>Run {html.escape(run)}: truth, Basic and No-roll paths over the road (left); "
            "cross-track error and roll against time (right).</figcaption></figure>"
        )
    h.append("<h2>λ sweep</h2>")
    tl = params.get("tyre_lambda")
    h.append(
        "<p class='note'>Basic Algorithm evaluated over the λ grid "
        f"{params['sweep']['lambda']['start']:g}…{params['sweep']['lambda']['stop']:g} step "
        f"{params['sweep']['lambda']['step']:g}; best = smallest XTE RMS (mean over runs for a direction). "
        + (
            f"The simulated machine's toroidal tyres imply λ = tan φ / tan φ₀ = {tl:.3f} at 0.3 g."
            if tl
            else ""
        )
        + "</p>"
    )
    h.append("<table><tr><th>scope</th><th>best λ</th><th>XTE RMS at best λ [m]</th></tr>")
    for b in best:
        h.append(
            f"<tr><td class='l'>{html.escape(b['scope'])}</td><td>{b['best_lambda']:.2f}</td><td>{b['xte_rms_m']:.2f}</td></tr>"
        )
    if tl:
        h.append(
            f"<tr><td class='l'>tyre geometry (simulator)</td><td>{tl:.3f}</td><td>–</td></tr>"
        )
    h.append("</table>")
    rel = os.path.relpath(sweep_figure, out)
    h.append(
        f"<figure><img src='{html.escape(rel)}' alt='metrics against lambda'><figcaption>Metrics of the Basic "
        "Algorithm against λ, per run (blue: clockwise, orange: counter-clockwise).</figcaption></figure>"
    )
    h.append(
        f"<p class='note'>Generated by motonav {__version__}. Tables: <code>results/</code>.</p></body></html>"
    )
    (out / "index.html").write_text("\n".join(h) + "\n")


QA_COLUMNS = [
    ("samples", "samples", "{:d}"),
    ("rate_hz", "rate [Hz]", "{:.2f}"),
    ("span_s", "span [s]", "{:.1f}"),
    ("gaps", "gaps", "{:d}"),
    ("largest_gap_s", "largest gap [s]", "{:.3f}"),
    ("dropped", "dropped", "{}"),
    ("invalid", "invalid / checksum failures", "{}"),
    ("salvage", "salvage", "{}"),
]


def qa_table(qas: list[dict[str, Any]]) -> list[str]:
    """Per-run, per-stream ingest QA: rates, gaps, dropped or invalid data, salvage, clock offset."""
    h = ["<h2>Ingest QA</h2>", "<table><tr><th>run</th><th>stream</th>"]
    h[-1] += "".join(f"<th>{html.escape(t)}</th>" for _, t, _ in QA_COLUMNS) + "<th>clock</th></tr>"
    for q in qas:
        clock = q.get("clock_offset")
        if isinstance(clock, dict):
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
