"""Print every number the README quotes about the default campaign, from a finished run of it.

    snakemake --cores 2 && python benchmarks/readme_numbers.py [--results results]

Reads ``results/metrics.csv`` (per run and path variant), ``results/sweep_lambda.parquet`` (the
λ, crossover and roll-model sweep), ``results/lambda_table.json`` and ``results/lambda_study.json``
with the same selection functions the HTML report uses (:mod:`pipeline.report.html`), so the
README, the report and this script cannot disagree. Nothing here is computed anew.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from pipeline.report.lambda_optima import best_lambda, best_lambda_cv, best_pair, pair_cv


def _f(x: str | None) -> float:
    return float(x) if x not in (None, "") else math.nan


def algorithms(rows: list[dict[str, str]]) -> None:
    print(
        "== Path variants (metrics.csv): on the road through lap 1, mean XTE RMS, leaves the road"
    )
    variants = list(dict.fromkeys(r["algorithm"] for r in rows))
    for v in variants:
        sel = [r for r in rows if r["algorithm"] == v]
        on = sum(r["on_road_first_lap"] == "True" for r in sel)
        xte = [_f(r["xte_rms_m"]) for r in sel]
        leave = [_f(r["time_to_leave_road_s"]) for r in sel]
        left = [x for x in leave if math.isfinite(x)]
        span = f"{min(left):.1f}-{max(left):.1f} s" if left else "never"
        roll = [_f(r.get("roll_error_rms_deg")) for r in sel]
        roll_txt = f", roll error RMS {np.nanmean(roll):.2f} deg" if np.isfinite(roll).any() else ""
        print(
            f"  {v:<18} {on} of {len(sel)} on road through lap 1; mean XTE RMS "
            f"{np.nanmean(xte):.2f} m; leaves the road after {span}{roll_txt}"
        )
        if v in ("basic", "refined"):
            for r in sel:
                if r["on_road_first_lap"] != "True":
                    print(
                        f"      {r['run']} leaves the road at {_f(r['time_to_leave_road_s']):.1f} s"
                    )


def sweep(path: Path) -> None:
    sw = pq.read_table(path).to_pydict()
    idx = [
        i
        for i, (a, m) in enumerate(zip(sw["algorithm"], sw["roll_model"], strict=True))
        if (a, m) == ("basic", "pendulum")
    ]
    basic = {k: [v[i] for i in idx] for k, v in sw.items()}
    print("== Best constant λ of Basic (sweep_lambda.parquet, XTE RMS, grid step as configured)")
    for b in best_lambda(basic, "xte_rms_m"):
        if not b["scope"].startswith("run "):
            edge = " (grid edge)" if b["on_grid_edge"] else ""
            print(
                f"  {b['scope']:<24} λ = {b['best_lambda']:.2f}, XTE RMS {b['objective']:.2f} m{edge}"
            )
    cv = best_lambda_cv(basic, "xte_rms_m")
    if cv:
        held = np.mean([c["objective_held_out"] for c in cv])
        print(f"  leave-one-run-out: mean held-out XTE RMS {held:.2f} m")
    print("== Fused roll models (best (λ, crossover) over all runs; leave-one-run-out)")
    for model in ("fused", "fused_kf"):
        _, best = best_pair(sw, model, "xte_rms_m")
        if best is None:
            continue
        cvp = pair_cv(sw, model, "xte_rms_m")
        loo = np.mean([c["held_out"] for c in cvp]) if cvp else math.nan
        print(
            f"  {model:<9} best λ = {best['lambda']:.2f}, crossover {best['crossover_hz']:g} Hz: "
            f"XTE RMS {best['objective']:.2f} m; leave-one-run-out {loo:.2f} m"
        )


def lambda_table(path: Path) -> None:
    if not path.exists():
        return
    t = json.loads(path.read_text())
    print(f"== λ(u, ω) table ({path.name}): held-out mean XTE RMS, leave-one-run-out")
    for target in ("yaw", "xte"):
        print(
            f"  fitted on {target:<4}: constant {t[f'mean_xte_rms_constant_{target}_m']:.2f} m "
            f"(λ = {t[f'constant_{target}_lambda']:.3f} on all runs), table "
            f"{t[f'mean_xte_rms_table_{target}_m']:.2f} m"
        )
    print(f"  table's XTE scale {t['table_xte_scale']:g}; {t['turning_samples']} turning samples")


def lambda_study(path: Path) -> None:
    if not path.exists():
        return
    s = json.loads(path.read_text())
    print(f"== λ study ({path.name})")
    dec = s.get("decomposition", {})
    for r in dec.get("rows", []):
        print(
            f"  off: {r['switched_off']:<24} λ* = {r['lambda_star']:.3f} "
            f"(Δ {r['delta_lambda_star']:+.3f}), XTE RMS {r['xte_rms_m']:.2f} m"
        )
    print(f"  tyre λ at 0.3 g: {dec['tyre_lambda_0p3g']:.3f}")
    for k, v in (dec.get("tyre_lambda_at_max_lateral_accel") or {}).items():
        print(f"  tyre λ at {k} g: {v:.3f}")
    for r in s.get("sensitivity", []):
        print(
            f"  sensitivity {r['parameter']:<32} ±{100 * r['relative_change']:g} %: "
            f"λ* {r['lambda_star_minus']:.3f} / {r['lambda_star_plus']:.3f}"
        )
    d = s.get("direction", {})
    if d:
        lo, hi = d["bootstrap_95ci"]
        print(
            f"  cw/ccw over {d['seeds_per_direction']} seeds each: λ* {d['mean_cw']:.3f} ± "
            f"{d['sd_cw']:.3f} (cw) vs {d['mean_ccw']:.3f} ± {d['sd_ccw']:.3f} (ccw); difference "
            f"{d['difference_cw_minus_ccw']:+.3f}, 95 % CI [{lo:+.3f}, {hi:+.3f}], Welch "
            f"p = {d['welch']['p']:.2f}; beyond the seed spread: {d['exceeds_seed_spread']}"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--results", type=Path, default=Path("results"))
    a = ap.parse_args()
    with open(a.results / "metrics.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    algorithms(rows)
    sweep(a.results / "sweep_lambda.parquet")
    lambda_table(a.results / "lambda_table.json")
    lambda_study(a.results / "lambda_study.json")


if __name__ == "__main__":
    main()
