"""The λ study's work without any job start-up: what the default campaign's study costs at least.

Issue #28 asks for the default campaign in ≤ 60 s on 2 cores with byte-identical outputs. The
λ study (``pipeline/stages/lambda_study.py``) re-simulates the campaign's runs once per case;
this script runs every case of the default campaign's study one after the other in one process,
after one warm-up case (imports, compiled kernels, the survey grid: what a job pays once), and
prints each case's time, their sum, and where one vibration-on case spends its time (cProfile,
by function, own time). The sum is the study's CPU time with no start-up at all, to set against
the 2 × 60 = 120 core-seconds the goal leaves for the whole campaign.

Usage: ``python benchmarks/bench_lambda_study.py [--cases N] [--profile-case off-lever_arm]``
(``--cases N``: the first N cases only).
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time
from pathlib import Path

from pipeline.config import load_config, stage_params
from pipeline.stages.lambda_study import Campaign, case_ids, run_case

REPO = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", type=int, default=0, help="only the first N cases (0: all)")
    ap.add_argument("--profile-case", default="off-lever_arm", help="the case to profile")
    args = ap.parse_args(argv)
    p = stage_params(load_config(REPO / "config" / "config.yaml"), "lambda-study", None)
    c = Campaign(p)
    ids = case_ids(p)
    if args.cases:
        ids = ids[: args.cases]
    print(f"{len(ids)} cases, {len(c.runs)} runs each (seed cases: their seed runs)", flush=True)
    t = time.perf_counter()
    run_case(c, "off-sensor_errors")  # warm-up: imports, kernels, the survey grid
    print(f"warm-up case (what a job pays once): {time.perf_counter() - t:.2f} s", flush=True)
    times = {}
    for k in ids:
        t = time.perf_counter()
        run_case(c, k)
        times[k] = time.perf_counter() - t
        print(f"  {k:44s} {times[k]:6.2f} s", flush=True)
    total = sum(times.values())
    print(
        f"sum of the cases: {total:.1f} s of one core ({total / len(ids):.2f} s a case); the goal "
        f"leaves 120 core-seconds for the whole campaign: the study alone is "
        f"{total / 120:.2f} of it",
        flush=True,
    )
    prof = cProfile.Profile()
    prof.enable()
    run_case(c, args.profile_case)
    prof.disable()
    st = pstats.Stats(prof, stream=sys.stdout)
    print(f"\nwhere case {args.profile_case} spends its time (own time, cProfile):")
    st.sort_stats("tottime").print_stats(10)
    return 0


if __name__ == "__main__":
    sys.exit(main())
