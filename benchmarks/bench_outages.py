"""GNSS outages on a folder of real logs: ``motonav init`` → ``snakemake`` → the outage table.

    python benchmarks/bench_outages.py FOLDER [--workdir DIR] [--cores 2] [--lengths 10 30 60]

For every ``*.mcap`` in FOLDER, ``motonav init`` writes the config (untouched afterwards) and
Snakemake runs the workflow on it. The table is read back from each run's
``results/<run>/outages.parquet`` (rule outages, issue #27): every variant dead-reckoned from
the GNSS position and course at each outage's start, its error at the end against GNSS, over
the scored windows only (none overlaps a sample its calibration used). Printed per log and for
all logs pooled: the median and p95 at each outage length for Basic, the fused roll, constant-
velocity extrapolation and the naive Basic path, and Basic uncalibrated on the same windows;
then how often Basic beats both baselines and calibrated beats uncalibrated (p95 at 30 s), and
each run's calibration with its ±.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from pipeline.io.tables import read_table

VARIANTS = ["basic", "basic-fused", "basic-uncalibrated", "constant_velocity", "naive"]
SHORT = {
    "basic": "Basic",
    "basic-fused": "fused",
    "basic-uncalibrated": "uncal.",
    "constant_velocity": "CV",
    "naive": "naive",
}


def stats(cols: dict, variant: str, length: float) -> tuple[float, float, int]:
    sel = (
        np.asarray(cols["scored"], bool)
        & (np.asarray(cols["variant"]) == variant)
        & (cols["outage_s"] == length)
    )
    e = cols["error_m"][sel]
    e = e[np.isfinite(e)]
    if not e.size:
        return float("nan"), float("nan"), 0
    return float(np.median(e)), float(np.percentile(e, 95)), int(e.size)


def run_campaign(folder: str, work: Path, cores: int) -> tuple[list[str], int]:
    logs = sorted(str(Path(p).resolve()) for p in glob.glob(os.path.join(folder, "*.mcap")))
    if not logs:
        raise SystemExit(f"{folder}: no .mcap files")
    snakefile = Path(__file__).resolve().parent.parent / "Snakefile"
    work.mkdir(parents=True, exist_ok=True)
    subprocess.run(["motonav", "init", *logs, "-o", "campaign.yaml"], cwd=work, check=True)
    cmd = ["snakemake", "-s", str(snakefile), "--cores", str(cores)]
    run = subprocess.run([*cmd, "--configfile", "campaign.yaml", "-k", "-q"], cwd=work)
    return logs, run.returncode


def print_table(tables: dict[str, dict], lengths: list[float]) -> None:
    head = f"{'log':<22} {'L':>4} {'win':>4} " + " ".join(
        f"{SHORT[v] + ' med/p95':>17}" for v in VARIANTS
    )
    print(head)
    print("-" * len(head))
    for rid, cols in tables.items():
        for L in lengths:
            cells, n = [], 0
            for v in VARIANTS:
                med, p95, n_v = stats(cols, v, L)
                n = max(n, n_v)
                cells.append(f"{med:>7.2f} / {p95:>6.2f}" if n_v else f"{'-':>17}")
            print(f"{rid:<22} {L:>3g}s {n:>4} " + " ".join(cells))


def verdicts(tables: dict[str, dict], length: float) -> None:
    """Per log, the p95 at ``length``; a log with no outage window of that length is not counted."""
    beat, windowed, cal_better, have_cal = 0, 0, 0, 0
    for rid, cols in tables.items():
        p = {v: stats(cols, v, length)[1] for v in VARIANTS}
        if not np.isfinite(p["basic"]):
            print(f"{rid:<22} p95 at {length:g} s: no window of {length:g} s")
            continue
        windowed += 1
        beat += p["basic"] < min(p["constant_velocity"], p["naive"])
        if np.isfinite(p["basic-uncalibrated"]):
            have_cal += 1
            cal_better += p["basic"] < p["basic-uncalibrated"]
        print(
            f"{rid:<22} p95 at {length:g} s: Basic {p['basic']:.2f} m, fused {p['basic-fused']:.2f} m, "
            f"CV {p['constant_velocity']:.2f} m, naive {p['naive']:.2f} m, "
            f"uncalibrated {p['basic-uncalibrated']:.2f} m"
        )
    print(
        f"Basic beats both baselines (p95 at {length:g} s) on {beat} of {windowed} logs with such a "
        f"window ({len(tables)} logs); calibrated beats uncalibrated on {cal_better} of {have_cal}\n"
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("folder")
    ap.add_argument("--workdir", help="where the campaign runs (default: a temporary folder)")
    ap.add_argument("--cores", type=int, default=2)
    ap.add_argument("--lengths", type=float, nargs="+", default=[10.0, 30.0, 60.0])
    a = ap.parse_args()
    work = Path(a.workdir or tempfile.mkdtemp(prefix="motonav-outages-"))
    logs, rc = run_campaign(a.folder, work, a.cores)
    print(f"\nsnakemake exit {rc} in {work}\n")
    tables = {}
    for log in logs:
        rid = Path(log).stem
        p = work / "results" / rid / "outages.parquet"
        if not p.is_file():
            print(f"{rid:<22} no outage table (see {work}/results/logs)")
            continue
        tables[rid] = read_table(p, "outages")[0]
    if not tables:
        print("no outage table written", file=sys.stderr)
        return 1
    pooled = {
        k: np.concatenate([c[k] for c in tables.values()]) for k in next(iter(tables.values()))
    }
    print_table({**tables, "all logs": pooled}, a.lengths)
    print()
    for length in (10.0, 30.0):
        verdicts(tables, length)
    print("\ncalibration (value ± σ, source):")
    for rid in tables:
        cp = work / "results" / rid / "calibration.json"
        if not cp.is_file():
            print(f"  {rid}: none")
            continue
        cal = json.loads(cp.read_text())
        fits = [
            f"{k} {cal[k]['value']:.4f} ± {cal[k]['sigma'] if cal[k]['sigma'] is None else round(cal[k]['sigma'], 4)}"
            for k in ("speed_scale", "gyro_bias_rad_s", "gyro_scale", "lambda")
            if cal.get(k)
        ]
        print(
            f"  {rid}: {', '.join(fits) or cal.get('reason')} ({cal['split']}: {', '.join(cal['source_runs'])})"
        )
    return 0 if rc == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
