"""Figure of the GNSS-outage score (issue #27): end error against outage length, per run and
for the campaign, for each variant beside the constant-velocity and naive baselines."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from pipeline.io.tables import read_table
from pipeline.report.figures import _save

#: Variant -> (colour, label); others get the cycle's colours and their own names.
STYLE = {
    "basic": ("#1f5fbf", "Basic"),
    "basic-uncalibrated": ("#8fb0e0", "Basic, uncalibrated"),
    "basic-fused": ("#2ca02c", "Basic, fused roll"),
    "basic-fused-uncalibrated": ("#98d898", "fused, uncalibrated"),
    "constant_velocity": ("#ff7f0e", "constant velocity"),
    "naive": ("#d62728", "naive Basic (raw)"),
}


def _panel(ax: plt.Axes, cols: dict[str, np.ndarray], title: str, ticks: list[float]) -> None:
    sc = np.asarray(cols["scored"], bool)
    var = np.asarray(cols["variant"])
    lengths = sorted(set(np.asarray(cols["outage_s"])[sc].tolist()))
    for i, v in enumerate(sorted(set(var[sc].tolist()), key=lambda v: (v not in STYLE, v))):
        colour, label = STYLE.get(v, (f"C{i % 10}", v))
        sel = sc & (var == v)
        L, e = cols["outage_s"][sel], cols["error_m"][sel]
        med = [np.median(e[L == x]) if (L == x).any() else np.nan for x in lengths]
        p95 = [np.percentile(e[L == x], 95) if (L == x).any() else np.nan for x in lengths]
        ax.plot(lengths, med, "-o", color=colour, lw=1.6, ms=4, label=f"{label} (median)")
        ax.plot(lengths, p95, "--", color=colour, lw=1.0, label="p95" if i == 0 else None)
    n = len(set(np.asarray(cols["t_start_ns"])[sc].tolist()))
    ax.set_title(f"{title}  ({n} outage starts)", fontsize=9)
    ax.set_xlabel("outage length [s]")
    # Every panel on the campaign's lengths: a short run's single point sits where it belongs.
    ax.set_xticks(ticks)
    ax.set_xlim(0.0, 1.05 * max(ticks))
    ax.set_ylabel("position error at the end [m]")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)


def outage_figure(tables: list[str], out: str | Path) -> None:
    """One panel for the campaign (every run's scored windows pooled), then one per run."""
    runs = []
    for p in tables:
        cols, _meta = read_table(p, "outages")
        runs.append((Path(p).parent.name, cols))
    have = [(r, c) for r, c in runs if np.asarray(c["scored"], bool).any()]
    n = 1 + len(have)
    ncol = min(n, 3)
    nrow = int(np.ceil(n / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(4.6 * ncol, 3.6 * nrow), squeeze=False)
    flat = axes.ravel()
    if have:
        pooled = {k: np.concatenate([c[k] for _, c in have]) for k in have[0][1]}
        ticks = sorted(set(np.asarray(pooled["outage_s"]).tolist()))
        _panel(flat[0], pooled, "campaign: all runs", ticks)
    else:
        flat[0].text(0.5, 0.5, "no run has a reference: no outage score", ha="center")
    for ax, (rid, c) in zip(flat[1:], have, strict=False):
        _panel(ax, c, rid, ticks)
    for ax in flat[n:]:
        ax.set_visible(False)
    fig.suptitle(
        "GNSS outages: dead-reckoned from the reference's pose at the outage's start "
        "(solid: median, dashed: p95)",
        fontsize=10,
    )
    if have:  # one legend for every panel, below them, where it hides no line
        handles, labels = flat[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=8, frameon=False)
        fig.tight_layout(rect=(0, 0.06 if nrow > 1 else 0.12, 1, 1))
    else:
        fig.tight_layout()
    _save(fig, out)
