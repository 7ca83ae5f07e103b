"""Do motonav's ± hold? The Monte-Carlo check of issue #26 (item 3) on many simulated logs.

    python benchmarks/bench_coverage.py [--cases 300] [--seed 0] [--write-readme]

Every case is a short simulated ride with drawn truths (:mod:`pipeline.coverage`: route one
way or two ways on toroidal tyres, mounting incl. a phone flat at any yaw, a side-stand lean at
the rests, speed and GNSS clock offsets of 0-1.5 s, 1 or 10 Hz GNSS, gyro bias with and without
rest, speed scale). The estimators run on it as ``motonav init`` runs them. Printed: the table
of every estimate that carries a ±: the cases it was given with one, the cases without (refused
or no ±, with the reasons), the share of cases whose truth lies within 2σ (85-99 % asked), the
mean error over the cases and the median σ (|mean error| < median σ / 2 asked).
``--write-readme`` replaces the block between ``<!-- coverage:begin -->`` and
``<!-- coverage:end -->`` in README.md with the table and the command line that made it.
Progress (cases done) goes to stderr. The same ``--cases`` and ``--seed`` give the same table.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

from pipeline.config import load_config
from pipeline.coverage import COVERAGE_RANGE, coverage_table, monte_carlo

ROOT = Path(__file__).resolve().parent.parent
BEGIN, END = "<!-- coverage:begin -->", "<!-- coverage:end -->"


def markdown(rows: list[dict[str, Any]], cases: int, command: str, wall_s: float) -> str:
    """The README block: one row per estimate, then the reasons an estimate was missing."""
    lo, hi = (round(100 * c) for c in COVERAGE_RANGE)
    out = [
        f"`{command}` ({cases} cases, {wall_s:.0f} s on one core):",
        "",
        "| estimate | unit | cases with ± | refused / no ± | within 2σ | mean error | median σ "
        "| verdict |",
        "|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        without = sum(r["without"].values())
        if r["n"] == 0:
            out.append(f"| {r['estimate']} | {r['unit']} | 0 | {without} | – | – | – | no cases |")
            continue
        bad = [w for w, ok in (("coverage", r["coverage_ok"]), ("bias", r["bias_ok"])) if not ok]
        verdict = "holds" if not bad else " and ".join(bad) + " fail"
        out.append(
            f"| {r['estimate']} | {r['unit']} | {r['n']} | {without} | "
            f"{100 * r['coverage']:.0f} % | {r['mean_error']:+.3g} | {r['median_sigma']:.3g} "
            f"| {verdict} |"
        )
    out += [
        "",
        f"Asked: the truth within 2σ in {lo}-{hi} % of the cases, and |mean error| below half "
        "the median σ. The gyro bias is either from the rests or, without one, from the "
        "reference's course (one of the two per case). Without a ±:",
        "",
    ]
    for r in rows:
        if r["without"]:
            reasons = "; ".join(f"{n}× {w}" for w, n in r["without"].most_common())
            out.append(f"- {r['estimate']}: {reasons}")
    return "\n".join(out)


def write_readme(block: str, path: Path = ROOT / "README.md") -> None:
    """Replace the text between the coverage markers in ``path`` with ``block``."""
    text = path.read_text(encoding="utf-8")
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{path}: no {BEGIN} … {END} block to replace")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    path.write_text(f"{head}{BEGIN}\n{block}\n{END}{tail}", encoding="utf-8")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", type=int, default=300, help="simulated logs (default 300)")
    ap.add_argument("--seed", type=int, default=0, help="the check's seed (default 0)")
    ap.add_argument(
        "--config", type=Path, default=ROOT / "config" / "config.yaml", help="base config"
    )
    ap.add_argument("--write-readme", action="store_true", help="write the table into README.md")
    a = ap.parse_args(argv)
    cfg = load_config(a.config)

    def progress(done: int, total: int, _res: dict[str, Any]) -> None:
        if done % 10 == 0 or done == total:
            print(f"{done}/{total} cases", file=sys.stderr, flush=True)

    t0 = time.perf_counter()
    results = monte_carlo(cfg, a.cases, a.seed, progress=progress)
    wall = time.perf_counter() - t0
    rows = coverage_table(results)
    command = f"python benchmarks/bench_coverage.py --cases {a.cases} --seed {a.seed}"
    block = markdown(rows, a.cases, command, wall)
    print(block)
    if a.write_readme:
        write_readme(block)
        print("README.md: coverage block written", file=sys.stderr)
    return 0 if all(r["n"] and r["coverage_ok"] and r["bias_ok"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
