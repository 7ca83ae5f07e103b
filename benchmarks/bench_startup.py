"""Per-job start-up of every ``motonav`` stage: the interpreter, the stage's imports, its parameters.

Issue #28 asks for ≤ 0.3 s per job. A workflow job is one ``motonav <stage>`` process, so what
it pays before any work is the interpreter's start, the imports of :mod:`pipeline.cli` and of the
stage's module (:data:`pipeline.stages.registry.STAGE_MODULES`), and the parse of its options.
Measured two ways, both printed per stage (median of ``--repeat``):

- ``python -X importtime``: the sum of the top-level imports' cumulative times (what the
  imports cost, the interpreter's own start-up left out);
- wall time of ``motonav <stage> --help`` (interpreter, imports, the stage's parser), against
  the peer ``python -c pass`` (the interpreter alone) in the same run, as a ratio.

With ``--campaign DIR`` (a folder where the campaign has run, e.g. a clone after README
command 1) it measures what the jobs really import, the lazy imports inside the work included:
one job of every rule, its shell command from ``snakemake -n -p -F``, run again in a copy of
the folder under ``python -X importtime`` (the folder itself is not touched). Printed per rule:
the sum of the top-level imports, the job's wall time, the largest imports.

Usage: ``python benchmarks/bench_startup.py [--repeat 5] [--stage NAME ...] [--campaign DIR]``
"""

from __future__ import annotations

import argparse
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pipeline.stages.registry import STAGE_MODULES

_TOP = re.compile(r"import time:\s+\d+ \|\s+(\d+) \| (\S.*)$")


def import_s(stage: str) -> tuple[float, list[tuple[float, str]]]:
    """Seconds of top-level imports for ``stage`` and the three largest of them."""
    code = f"import pipeline.cli\nfrom pipeline.stages.registry import stage\nstage({stage!r})\n"
    err = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", code], capture_output=True, text=True, check=True
    ).stderr
    return _top_imports(err)


def _top_imports(err: str) -> tuple[float, list[tuple[float, str]]]:
    top = []
    for line in err.splitlines():
        m = _TOP.match(line)
        if m and not m.group(2).startswith(" "):  # an import at nesting level 0
            top.append((int(m.group(1)) * 1e-6, m.group(2).strip()))
    return sum(t for t, _ in top), sorted(top, reverse=True)[:3]


def wall_s(cmd: list[str]) -> float:
    t = time.perf_counter()
    subprocess.run(cmd, capture_output=True, check=True)
    return time.perf_counter() - t


def campaign_jobs(folder: Path) -> dict[str, str]:
    """One shell command per rule of the campaign in ``folder`` (the first job of each)."""
    out = subprocess.run(
        ["snakemake", "-n", "-p", "-F", "--cores", "1"],
        cwd=folder,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    jobs: dict[str, str] = {}
    rule = None
    for line in out.splitlines():
        m = re.match(r"(?:local)?rule (\w+):", line)
        if m:
            rule = m.group(1)
        elif line.startswith("Shell command: ") and rule and rule not in jobs:
            jobs[rule] = line.removeprefix("Shell command: ")
    return jobs


def measure_campaign(folder: Path, peer: float) -> None:
    """Each rule's first job, rerun under ``python -X importtime`` in a copy of ``folder``."""
    with tempfile.TemporaryDirectory(prefix="motonav-startup-") as tmp:
        work = Path(tmp) / "campaign"
        shutil.copytree(folder, work, ignore=shutil.ignore_patterns(".snakemake", ".git"))
        jobs = campaign_jobs(work)
        print(f"{len(jobs)} rules; peer: python -c pass {peer * 1e3:.0f} ms")
        print(f"{'rule':<22} {'imports':>8} {'job':>7}  largest imports")
        worst = ("", 0.0)
        for rule, cmd in jobs.items():
            if not cmd.startswith("motonav "):
                continue
            # stderr to us, not to the job's log: that is where -X importtime writes
            cmd = re.sub(r"\s+2>\s*\S+\s*$", "", cmd)
            cmd = f"{sys.executable} -X importtime -m pipeline.cli " + cmd.removeprefix("motonav ")
            t = time.perf_counter()
            res = subprocess.run(["bash", "-c", cmd], cwd=work, capture_output=True, text=True)
            wall = time.perf_counter() - t
            if res.returncode != 0:
                print(f"{rule:<22} failed: {res.stderr.strip().splitlines()[-1:]}")
                continue
            total, big = _top_imports(res.stderr)
            worst = max(worst, (rule, total), key=lambda w: w[1])
            names = ", ".join(f"{n} {s * 1e3:.0f} ms" for s, n in big)
            print(f"{rule:<22} {total:>7.2f}s {wall:>6.2f}s  {names}")
        print(f"largest job imports: {worst[1]:.2f} s ({worst[0]}; target 0.3 s start-up)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--stage", action="append", help="only these stages (default: all)")
    ap.add_argument("--campaign", type=Path, help="a folder where the campaign has run")
    args = ap.parse_args()
    if args.campaign is not None:
        peer = statistics.median(wall_s([sys.executable, "-c", "pass"]) for _ in range(3))
        measure_campaign(args.campaign.resolve(), peer)
        return
    stages = args.stage or list(STAGE_MODULES)
    peer = statistics.median(wall_s([sys.executable, "-c", "pass"]) for _ in range(args.repeat))
    print(f"peer: python -c pass {peer * 1e3:.0f} ms (median of {args.repeat})")
    print(f"{'stage':<20} {'imports':>8} {'--help':>8} {'÷ peer':>7}  largest imports")
    worst = 0.0
    for s in stages:
        imp = [import_s(s) for _ in range(args.repeat)]
        t_imp = statistics.median(i[0] for i in imp)
        exe = [sys.executable, "-m", "pipeline.cli", s, "--help"]
        t_wall = statistics.median(wall_s(exe) for _ in range(args.repeat))
        worst = max(worst, t_wall)
        big = ", ".join(f"{n} {t * 1e3:.0f} ms" for t, n in imp[0][1])
        print(f"{s:<20} {t_imp:>7.2f}s {t_wall:>7.2f}s {t_wall / peer:>7.1f}  {big}")
    print(f"slowest job start-up: {worst:.2f} s (target 0.3 s)")


if __name__ == "__main__":
    main()
