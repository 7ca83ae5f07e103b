"""Per-job start-up of every ``motonav`` stage: the interpreter, the stage's imports, its parameters.

Issue #28 asks for ≤ 0.3 s per job. A workflow job is one ``motonav <stage>`` process, so what
it pays before any work is the interpreter's start, the imports of :mod:`pipeline.cli` and of the
stage's module (:data:`pipeline.stages.registry.STAGE_MODULES`), and the parse of its options.
Measured two ways, both printed per stage (median of ``--repeat``):

- ``python -X importtime``: the sum of the top-level imports' cumulative times (what the
  imports cost, the interpreter's own start-up left out);
- wall time of ``motonav <stage> --help`` (interpreter, imports, the stage's parser), against
  the peer ``python -c pass`` (the interpreter alone) in the same run, as a ratio.

Usage: ``python benchmarks/bench_startup.py [--repeat 5] [--stage NAME ...]``
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
import time

from pipeline.stages.registry import STAGE_MODULES

_TOP = re.compile(r"import time:\s+\d+ \|\s+(\d+) \| (\S.*)$")


def import_s(stage: str) -> tuple[float, list[tuple[float, str]]]:
    """Seconds of top-level imports for ``stage`` and the three largest of them."""
    code = f"import pipeline.cli\nfrom pipeline.stages.registry import stage\nstage({stage!r})\n"
    err = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", code], capture_output=True, text=True, check=True
    ).stderr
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--stage", action="append", help="only these stages (default: all)")
    args = ap.parse_args()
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
