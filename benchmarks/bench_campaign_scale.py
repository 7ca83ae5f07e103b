"""Campaigns at scale (#19): wall time, per-job overhead and peak memory against run count and length.

Builds simulated campaigns in a temporary folder (config/config.yaml with its ``runs`` replaced by
N simulated runs: cw and ccw alternating, seeds, start points and cruise speeds varied, laps chosen
for a run of about M minutes) and runs each with Snakemake on this machine::

    snakemake -s <repo>/Snakefile --cores 2 --configfile config.yaml

The peer, measured in the same invocation, is the default campaign itself (config/config.yaml:
6 runs of about 2.5 min). Cells: every size at the shortest duration, and every duration at the
smallest size (``--grid``: every size × every duration). Prints, per campaign:

- wall time, per run and per run-hour, and the ratio to the default campaign's time;
- the per-job overhead — the start-up of an empty job (``motonav --help``; and of a stage's
  imports) — against the mean per-job time from Snakemake's ``results/benchmarks/`` files;
- peak RSS per rule, MB: each job's kernel high-water mark, which ``motonav`` prints at exit
  under ``MOTONAV_PEAK_RSS`` (Snakemake's benchmark files sample RSS every 30 s once a job has
  run 15 s, so they miss short peaks of long jobs; their figure is printed beside it), against
  the rule's declared ``mem_mb`` (from ``snakemake -n``) and against 2000 MB, as ratios;
- a least-squares fit over all campaigns of total wall time = a·runs + b·(runs × minutes), with
  its residual; and the MB per million IMU samples of each rule's peak RSS (fit over the runs).

Then a dry run of a 200-run campaign with the SLURM profile (``snakemake -n --profile
config/profiles/slurm``; it needs no cluster): the job count, and jobs per rule.

    PYTHONPATH=. python benchmarks/bench_campaign_scale.py               # sizes 6, 24; 2.5, 10 min
    python benchmarks/bench_campaign_scale.py --runs 96 --minutes 40     # add a size and a length
    python benchmarks/bench_campaign_scale.py --sizes 2 --durations 2.5 20   # replace them
    python benchmarks/bench_campaign_scale.py --against REV --only-against --no-dry-run
        # the default campaign, then run cw1's per-run jobs timed with commit REV's code and this
        # tree's, alternately: what a start-up cut saves, measured in one invocation

The long-log check of issue #19 (one run of an hour at 1 kHz, every per-run rule; the peak RSS
table then has a column against the 2 GB budget)::

    python benchmarks/bench_campaign_scale.py --sizes 1 --durations 60 --imu-rate-hz 1000 \\
        --per-run-only --no-dry-run --sweep-lambda-step 0.1
"""

from __future__ import annotations

import argparse
import copy
import csv
import json
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml
from check_byte_identical import (  # a sibling script: benchmarks/ is sys.path[0]
    copy_source,
    motonav_bin,
)

REPO = Path(__file__).resolve().parents[1]
DEFAULT_SIZES = [6, 24]
DEFAULT_MINUTES = [2.5, 10.0]
DRY_RUN_RUNS = 200
#: Issue #19: every job of a 1-hour 1 kHz run within 2 GB of peak RSS, read as 2000 MB (MiB, as
#: the peaks are reported: on the safe side of 2 × 10⁹ B).
LONG_LOG_BUDGET_MB = 2000.0
#: Centreline perimeter of the default block (167 m × 124 m, 10 m corners) and the factor for
#: the time lost braking into and accelerating out of corners, fitted to the default runs.
PERIMETER_M = 2 * (167.0 + 124.0) - (8 - 2 * math.pi) * 10.0
CORNER_FACTOR = 1.15


def laps_for(minutes: float, speed: float, rest_s: float = 30.0) -> float:
    """Laps of the block that give a run of about ``minutes`` at ``speed``."""
    return round(max(0.2, (minutes * 60.0 - rest_s) * speed / (CORNER_FACTOR * PERIMETER_M)), 2)


def campaign_config(
    n_runs: int,
    minutes: float,
    imu_rate_hz: float | None = None,
    sweep_lambda_step: float | None = None,
) -> dict:
    """config/config.yaml with ``n_runs`` simulated runs of about ``minutes`` each (at
    ``imu_rate_hz``, default the config's; the sweep's λ grid at ``sweep_lambda_step``)."""
    cfg = yaml.safe_load((REPO / "config" / "config.yaml").read_text())
    if imu_rate_hz is not None:
        cfg["simulation"]["imu_rate_hz"] = float(imu_rate_hz)
    if sweep_lambda_step is not None:
        cfg["sweep"]["lambda"]["step"] = float(sweep_lambda_step)
    base = list(cfg["runs"].values())
    runs = {}
    for i in range(n_runs):
        r = copy.deepcopy(base[i % len(base)])
        direction = "cw" if i % 2 == 0 else "ccw"
        speed = round(7.5 + 0.7 * ((i * 37) % 10) / 9, 2)
        r["direction"] = direction
        r["start"] = {"along_m": 40.0 + 5.0 * (i % 5)}
        r["simulate"] = {
            "seed": 5000 + i,
            "laps": laps_for(minutes, speed),
            "cruise_speed_mps": speed,
        }
        runs[f"{direction}{i:03d}"] = r
    cfg["runs"] = runs
    cfg["campaign"]["name"] = f"scale-{n_runs}x{minutes:g}min"
    return cfg


def env() -> dict[str, str]:
    e = dict(os.environ)
    e["MOTONAV_PEAK_RSS"] = "1"  # each job's log ends with its exact peak RSS (pipeline.cli)
    e["PYTHONPATH"] = os.pathsep.join([str(REPO), *filter(None, [e.get("PYTHONPATH")])])
    return e


def snakemake(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "snakemake", "-s", str(REPO / "Snakefile"), *args]
    return subprocess.run(cmd, cwd=cwd, env=env(), capture_output=True, text=True)


def dry_run(cwd: Path, *args: str) -> tuple[dict[str, int], dict[str, int]]:
    """Jobs per rule (``all`` excluded) and each rule's declared mem_mb (max over its jobs); the
    number of group jobs (the SLURM profile's one per run) under the key ``"(group jobs)"``."""
    p = snakemake(cwd, "-n", "--configfile", "config.yaml", *args)
    if p.returncode:
        raise RuntimeError(f"dry run failed:\n{p.stdout[-3000:]}\n{p.stderr[-3000:]}")
    out = p.stdout + p.stderr
    jobs: dict[str, int] = {}
    stats = out.split("Job stats:", 1)[1]
    for m in re.finditer(r"^(\w+)\s+(\d+)$", stats, re.M):
        if m.group(1) not in ("total", "all"):
            jobs[m.group(1)] = int(m.group(2))
    mem: dict[str, int] = {}
    # A group job (the SLURM profile) lists its rules indented under "Group job run": the
    # leading blanks are optional here, or grouped rules would show no mem_mb.
    for m in re.finditer(r"^\s*(?:local)?rule (\w+):\n(.*?)(?=^\s*\[|\Z)", out, re.M | re.S):
        r = re.search(r"mem_mb=(\d+)", m.group(2))
        if r:
            mem[m.group(1)] = max(mem.get(m.group(1), 0), int(r.group(1)))
    groups = len(re.findall(r"Group job \w+ \(jobs in", out))
    if groups:
        mem["(group jobs)"] = groups
    return jobs, mem


def benchmarks(cwd: Path) -> dict[str, list[dict[str, float]]]:
    """Rows of results/benchmarks/<rule>/<run>.tsv and results/benchmarks/<rule>.tsv."""
    rows: dict[str, list[dict[str, float]]] = {}
    root = cwd / "results" / "benchmarks"
    for f in sorted(root.glob("*/*.tsv")) + sorted(root.glob("*.tsv")):
        rule = f.parent.name if f.parent != root else f.stem
        with open(f) as fh:
            for row in csv.DictReader(fh, delimiter="\t"):
                rows.setdefault(rule, []).append(
                    {
                        "run": f.stem if f.parent != root else "",
                        "s": float(row["s"]),
                        "max_rss": float(row["max_rss"]) if row["max_rss"] != "-" else 0.0,
                        "cpu_time": float(row["cpu_time"]),
                    }
                )
    return rows


_PEAK_RE = re.compile(r"^motonav [\w-]+: peak RSS ([0-9.]+) MB$", re.M)


def kernel_peaks(cwd: Path) -> dict[tuple[str, str], float]:
    """(rule, run) → the job's peak RSS [MB] from the last line of its log (the kernel's
    high-water mark that ``motonav`` prints under MOTONAV_PEAK_RSS; run "" for a campaign
    rule). Snakemake's benchmark files sample RSS every 30 s once a job has run 15 s, so for
    long jobs they can miss the peak; this cannot."""
    out = {}
    root = cwd / "results" / "logs"
    for f in sorted(root.glob("*/*.log")) + sorted(root.glob("*.log")):
        hits = _PEAK_RE.findall(f.read_text(errors="replace"))
        if hits:
            rule = f.parent.name if f.parent != root else f.stem
            out[(rule, f.stem if f.parent != root else "")] = float(hits[-1])
    return out


def imu_samples(cwd: Path) -> dict[str, tuple[int, float]]:
    """IMU samples and span [s] of each run, from its qa.json."""
    out = {}
    for q in (cwd / "results").glob("*/qa.json"):
        imu = json.loads(q.read_text())["imu"]
        out[q.parent.name] = (int(imu["samples"]), float(imu["span_s"]))
    return out


def startup_s(cmd: list[str], repeat: int = 5) -> float:
    """Median wall time of ``cmd`` (an empty job: the interpreter and imports only)."""
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        subprocess.run(cmd, env=env(), capture_output=True, check=True)
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


#: The per-run rules (and everything they need) of ``--per-run-only``: the campaign-level
#: studies of the simulator (λ study, model tracking, error analysis, λ table) are left out.
PER_RUN_RULES = (
    "score",
    "export_gis",
    "export_foxglove",
    "sweep_run",
    "report_run",
    "report_signals",
    "report_algorithms",
)


def _with_kernel_peaks(
    bench: dict[str, list[dict[str, float]]], peaks: dict[tuple[str, str], float]
) -> dict[str, list[dict[str, float]]]:
    """Each benchmark row's ``max_rss`` replaced by its job's exact peak where the log has it
    (``sampled_rss`` keeps Snakemake's figure)."""
    for rule, rows in bench.items():
        for r in rows:
            r["sampled_rss"] = r["max_rss"]
            r["max_rss"] = peaks.get((rule, r["run"]), r["max_rss"])
    return bench


def run_campaign(root: Path, name: str, cfg: dict, per_run_only: bool = False) -> dict:
    cwd = root / name
    cwd.mkdir(parents=True)
    (cwd / "config.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    until = ("--until", *PER_RUN_RULES) if per_run_only else ()
    jobs, mem = dry_run(cwd, *until)
    t = time.perf_counter()
    p = snakemake(cwd, "--cores", "2", "--configfile", "config.yaml", *until)
    wall = time.perf_counter() - t
    if p.returncode:
        raise RuntimeError(f"{name}: snakemake failed:\n{p.stderr[-4000:]}")
    samples = imu_samples(cwd)
    return {
        "name": name,
        "runs": len(cfg["runs"]),
        "wall_s": wall,
        "jobs": sum(jobs.values()),
        "jobs_per_rule": jobs,
        "mem_mb": mem,
        "bench": _with_kernel_peaks(benchmarks(cwd), kernel_peaks(cwd)),
        "samples": samples,
        "run_hours": sum(s for _, s in samples.values()) / 3600.0,
        "minutes": float(np.mean([s for _, s in samples.values()])) / 60.0,
    }


def run_commands(cwd: Path, run: str) -> list[tuple[str, str]]:
    """(rule, shell command) of every per-run job of ``run``, from a dry run of the finished
    campaign in ``cwd`` (``-p --forceall``): its log is ``results/logs/<rule>/<run>.log``."""
    p = snakemake(cwd, "-n", "-p", "--forceall", "--configfile", "config.yaml")
    out = []
    for line in (p.stdout + p.stderr).splitlines():
        if line.startswith("Shell command: "):
            m = re.search(rf"results/logs/(\w+)/{re.escape(run)}\.log", line)
            if m:
                out.append((m.group(1), line.removeprefix("Shell command: ")))
    return out


def against(cwd: Path, rev: str, root: Path, run: str = "cw1", repeat: int = 3) -> None:
    """Each per-run job of ``run`` in the finished campaign ``cwd`` timed with commit ``rev``'s
    code and with this tree's, alternately (best of ``repeat``), in this invocation: what the
    per-job start-up cuts save. The jobs rewrite their outputs in place (the same bytes either
    way: results are byte-identical, benchmarks/check_byte_identical.py)."""
    old = root / f"tree-{rev}"
    copy_source(rev, old)  # git archive of rev: a PYTHONPATH that runs that commit's stages
    trees = {"old": old, "new": REPO}
    bindir = motonav_bin(root / "against-bin")
    best: dict[tuple[str, str], float] = {}
    cmds = run_commands(cwd, run)
    for _ in range(repeat):
        for rule, cmd in cmds:
            for name, tree in trees.items():
                e = env()
                e["PYTHONPATH"] = str(tree)
                e["PATH"] = os.pathsep.join([str(bindir), e["PATH"]])
                t = time.perf_counter()
                subprocess.run(cmd, shell=True, cwd=cwd, env=e, check=True)
                dt = time.perf_counter() - t
                best[rule, name] = min(best.get((rule, name), math.inf), dt)
    print(f"\n== run {run}'s per-run jobs, commit {rev} against this tree (best of {repeat}, s)")
    print(f"{'rule':18s} {rev[:10]:>10s} {'this tree':>10s} {'this / old':>10s}")
    for rule, _ in cmds:
        o, n = best[rule, "old"], best[rule, "new"]
        print(f"{rule:18s} {o:10.2f} {n:10.2f} {n / o:10.2f}")
    to = sum(best[r, "old"] for r, _ in cmds)
    tn = sum(best[r, "new"] for r, _ in cmds)
    print(f"{'all':18s} {to:10.2f} {tn:10.2f} {tn / to:10.2f}")


def report(res: dict, peer: dict, empty_s: float) -> None:
    b = res["bench"]
    total_job_s = sum(r["s"] for rows in b.values() for r in rows)
    n_bench = sum(len(rows) for rows in b.values())
    per_job = total_job_s / max(n_bench, 1)
    print(
        f"\n== {res['name']}: {res['runs']} runs of {res['minutes']:.1f} min "
        f"({res['run_hours']:.2f} run-hours), {res['jobs']} jobs"
    )
    print(
        f"wall {res['wall_s']:.0f} s; per run {res['wall_s'] / res['runs']:.1f} s; per run-hour "
        f"{res['wall_s'] / res['run_hours']:.0f} s; "
        f"this campaign's time / default campaign's time = {res['wall_s'] / peer['wall_s']:.2f} "
        f"(runs x{res['runs'] / peer['runs']:.2f}, run-hours x{res['run_hours'] / peer['run_hours']:.2f})"
    )
    gap = (2 * res["wall_s"] - total_job_s) / max(n_bench, 1)
    print(
        f"per job: mean {per_job:.2f} s (benchmark files, {n_bench} jobs); start-up of a job "
        f"(interpreter + a stage's imports) {empty_s:.2f} s; per-job overhead / per-job total = "
        f"{empty_s / per_job:.2f}; start-up x jobs = {empty_s * res['jobs']:.0f} s = "
        f"{empty_s * res['jobs'] / (2 * res['wall_s']):.0%} of 2 cores x wall; idle core-seconds "
        f"between jobs (Snakemake, DAG waits) {gap:.2f} s per job"
    )
    print(
        f"{'rule':18s} {'jobs':>4s} {'mean s':>7s} {'max s':>7s} {'peak RSS MB':>11s} "
        f"{'(sampled)':>9s} {'mem_mb':>7s} {'peak RSS / declared mem_mb':>27s} "
        f"{'peak RSS / 2000 MB':>18s}"
    )
    for rule in sorted(b, key=lambda r: -max(x["max_rss"] for x in b[r])):
        rows = b[rule]
        rss = max(x["max_rss"] for x in rows)
        sampled = max(x.get("sampled_rss", x["max_rss"]) for x in rows)
        declared = res["mem_mb"].get(rule)
        ratio = f"{rss / declared:.2f}" if declared else "-"
        print(
            f"{rule:18s} {len(rows):4d} {np.mean([x['s'] for x in rows]):7.2f} "
            f"{max(x['s'] for x in rows):7.2f} {rss:11.0f} {sampled:9.0f} {declared or 0:7d} "
            f"{ratio:>27s} {rss / LONG_LOG_BUDGET_MB:18.2f}"
        )


def fit(results: list[dict]) -> None:
    """total wall = a·runs + b·(runs × minutes), least squares; and MB per M samples per rule."""
    runs = np.array([r["runs"] for r in results], float)
    run_min = np.array([r["run_hours"] * 60.0 for r in results])
    wall = np.array([r["wall_s"] for r in results])
    A = np.column_stack([runs, run_min])
    (a, b), *_ = np.linalg.lstsq(A, wall, rcond=None)
    resid = wall - A @ [a, b]
    print(
        f"\n== fit over {len(results)} campaigns: total wall [s] = a·runs + b·(runs × minutes)\n"
        f"a = {a:.1f} s per run, b = {b:.2f} s per run-minute; residual RMS "
        f"{np.sqrt(np.mean(resid**2)):.1f} s (max |r| {np.max(np.abs(resid)):.1f} s, "
        f"{np.max(np.abs(resid) / wall):.0%} of that campaign's wall)"
    )
    print(
        f"   a run of 10 min costs a + 10 b = {a + 10 * b:.0f} s of wall; per-run share "
        f"a / (a + 10 b) = {a / (a + 10 * b):.2f}"
    )
    print("\n== peak RSS [MB] against IMU samples (per run; fit RSS = base + k · M samples)")
    print(f"{'rule':18s} {'base MB':>8s} {'MB per M':>9s} {'points':>6s} {'M range':>12s}")
    per_rule: dict[str, list[tuple[float, float]]] = {}
    for r in results:
        for rule, rows in r["bench"].items():
            for x in rows:
                if x["run"] in r["samples"]:
                    per_rule.setdefault(rule, []).append(
                        (r["samples"][x["run"]][0] / 1e6, x["max_rss"])
                    )
    for rule, pts in sorted(per_rule.items()):
        m, rss = np.array(pts).T
        if np.ptp(m) <= 0:
            continue
        k, base = np.polyfit(m, rss, 1)
        print(f"{rule:18s} {base:8.0f} {k:9.0f} {len(pts):6d} {m.min():5.3f}-{m.max():5.3f}")


def slurm_dry_run(root: Path) -> None:
    cwd = root / f"dry{DRY_RUN_RUNS}"
    cwd.mkdir()
    (cwd / "config.yaml").write_text(
        yaml.safe_dump(campaign_config(DRY_RUN_RUNS, 2.5), sort_keys=False)
    )
    t = time.perf_counter()
    try:
        jobs, mem = dry_run(cwd, "--profile", str(REPO / "config" / "profiles" / "slurm"))
        how = "--profile config/profiles/slurm"
    except RuntimeError as e:  # no plugin: count the same DAG locally
        print(f"(SLURM dry run failed, counting locally: {str(e).splitlines()[0]})")
        jobs, mem = dry_run(cwd)
        how = "local -n"
    dt = time.perf_counter() - t
    groups = mem.pop("(group jobs)", 0)
    per_run = {k: v for k, v in jobs.items() if v == DRY_RUN_RUNS}
    print(
        f"\n== dry run of a {DRY_RUN_RUNS}-run campaign ({how}, {dt:.0f} s to plan): "
        f"{sum(jobs.values())} jobs (+ the target rule all on the submit host); "
        f"{len(per_run)} per run x {DRY_RUN_RUNS} + {sum(jobs.values()) - len(per_run) * DRY_RUN_RUNS}"
    )
    if groups:
        grouped = sum(per_run.values())
        print(
            f"  SLURM submissions: {groups} group jobs (one per run: its {len(per_run)} rules in "
            f"series) + {sum(jobs.values()) - grouped} campaign jobs = "
            f"{groups + sum(jobs.values()) - grouped}, against {sum(jobs.values())} ungrouped "
            f"({sum(jobs.values()) / (groups + sum(jobs.values()) - grouped):.1f}x fewer); "
            f"each group job asks for the largest mem_mb of its rules, "
            f"{max(mem.get(r, 0) for r in per_run)} MB, on 1 CPU"
        )
    for rule, n in sorted(jobs.items(), key=lambda kv: (-kv[1], kv[0])):
        print(f"  {rule:18s} {n:5d}  mem_mb {mem.get(rule, 0)}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, nargs="*", default=[], help="add campaign sizes (e.g. 96)")
    ap.add_argument(
        "--minutes", type=float, nargs="*", default=[], help="add run lengths (e.g. 40)"
    )
    ap.add_argument("--sizes", type=int, nargs="+", default=DEFAULT_SIZES, help="replace the sizes")
    ap.add_argument(
        "--durations",
        type=float,
        nargs="+",
        default=DEFAULT_MINUTES,
        help="replace the run lengths [min]",
    )
    ap.add_argument("--grid", action="store_true", help="every size x every length")
    ap.add_argument(
        "--against",
        metavar="REV",
        help="also time one run's per-run jobs with commit REV's code and this tree's, in the "
        "default campaign (what per-job start-up cuts save)",
    )
    ap.add_argument(
        "--only-against",
        action="store_true",
        help="with --against: the default campaign and that comparison only",
    )
    ap.add_argument("--no-dry-run", action="store_true", help="skip the 200-run dry run")
    ap.add_argument("--keep", type=Path, help="run in this folder (kept) instead of a temp one")
    ap.add_argument(
        "--imu-rate-hz", type=float, help="IMU rate of the scaled campaigns (default: the config's)"
    )
    ap.add_argument(
        "--sweep-lambda-step",
        type=float,
        help="λ step of the scaled campaigns' sweep (default the config's 0.02); the grid sets "
        "the sweep's time, not its memory (one path at a time, a capped buffer)",
    )
    ap.add_argument(
        "--per-run-only",
        action="store_true",
        help="scaled campaigns run only the per-run rules (" + ", ".join(PER_RUN_RULES) + ")",
    )
    args = ap.parse_args()
    sizes = sorted(set(args.sizes + args.runs))
    minutes = sorted(set(args.durations + args.minutes))
    cells = (
        [(n, m) for n in sizes for m in minutes]
        if args.grid
        else sorted({(n, minutes[0]) for n in sizes} | {(sizes[0], m) for m in minutes})
    )
    cells = [c for c in cells if c != (6, 2.5)]  # the default campaign is the peer
    empty = startup_s(["motonav", "--help"])
    stage = startup_s([sys.executable, "-c", "import pipeline.cli, pipeline.stages.sweep"])
    print(
        f"empty job: `motonav --help` {empty:.2f} s; a stage's imports {stage:.2f} s (median of 5)"
    )
    with tempfile.TemporaryDirectory(prefix="motonav-scale-") as tmp:
        root = args.keep or Path(tmp)
        root.mkdir(parents=True, exist_ok=True)
        if not args.no_dry_run:
            slurm_dry_run(root)
        default_cfg = yaml.safe_load((REPO / "config" / "config.yaml").read_text())
        peer = run_campaign(root, "default", default_cfg)
        report(peer, peer, stage)
        if args.against:
            against(root / "default", args.against, root)
            if args.only_against:
                return
        results = [peer]
        for n, m in cells:
            res = run_campaign(
                root,
                f"n{n}_m{m:g}",
                campaign_config(n, m, args.imu_rate_hz, args.sweep_lambda_step),
                per_run_only=args.per_run_only,
            )
            report(res, peer, stage)
            results.append(res)
        if len(results) >= 3:
            fit(results)


if __name__ == "__main__":
    main()
