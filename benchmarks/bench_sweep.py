"""λ-sweep throughput: (sample × λ) pairs per second on one core, scoring included.

Prints the rate of :func:`pipeline.core.sweep.sweep_lambda` on a simulated 1 kHz block run (the
first, compiling call timed apart), the ratio to the 50 M pairs/s target, and the cost of one single-λ Basic run plus its scoring beside
it (the peer: what a loop over λ values would cost per λ).

    python benchmarks/bench_sweep.py [--minutes 10] [--lambdas 81]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from pipeline.core.geometry import RoundedRectangle
from pipeline.core.metrics import distance_travelled, first_lap_index, xte_scores
from pipeline.core.navigate import Pose2D, navigate_basic
from pipeline.core.sweep import sweep_lambda
from pipeline.sim.route import block_route
from pipeline.sim.vehicle import RiderParams, VehicleParams, simulate_truth

TARGET = 50e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--laps", type=float, default=6.0, help="laps of the block (≈ 80 s each)")
    ap.add_argument("--rate", type=float, default=1000.0, help="sample rate [Hz]")
    ap.add_argument("--lambdas", type=int, default=81)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    survey = RoundedRectangle(167, 124, 7.3, 10.0)
    route = block_route(
        survey,
        "cw",
        laps=a.laps,
        start_along_m=40,
        lane_offset_m=0.5,
        corner_radius_m=10,
        transition_m=4,
    )
    truth = simulate_truth(route, VehicleParams(), RiderParams(), fs_hz=a.rate)
    t, u, w = truth.t_ns, truth.speed, truth.gyro[:, 2]
    pose0 = Pose2D(truth.x[0], truth.y[0], truth.psi[0])
    lambdas = np.linspace(0.8, 1.6, a.lambdas)
    dist = distance_travelled(t, u)
    lap = first_lap_index(dist, survey.perimeter_m)
    c0 = time.process_time()  # the first call compiles the kernel (or loads numba's cache)
    sweep_lambda(
        t[:100], u[:100], w[:100], pose0, lambdas[:2], survey, "cw", dist[:100], None, max_roll=1.0
    )
    warm = time.process_time() - c0
    best = _best_cpu(
        lambda: sweep_lambda(
            t, u, w, pose0, lambdas, survey, "cw", dist, lap, max_roll=np.deg2rad(60)
        ),
        a.repeat,
    )
    pairs = t.size * lambdas.size

    def single_run() -> None:
        nav = navigate_basic(t, u, w, pose0, lam=1.1)
        xte_scores(t, survey.cross_track_error(nav.x, nav.y, "cw"), dist, survey.half_width_m, lap)

    single = _best_cpu(single_run, a.repeat)
    rate = pairs / best
    print(f"samples {t.size:,} x lambdas {lambdas.size} = {pairs:,} pairs")
    print(f"first call (numba compile or cache load, not in the rate): {warm:.2f} s")
    print(
        f"compiled sweep   : {best * 1e3:8.1f} ms CPU  -> {rate / 1e6:7.1f} M pairs/s  ({rate / TARGET:.2f}x the 50 M/s target)"
    )
    print(
        f"single-λ run     : {single * 1e3:8.1f} ms CPU  -> {t.size / single / 1e6:7.1f} M pairs/s"
    )
    print(f"sweep vs a loop of single-λ runs: {single * lambdas.size / best:.2f}x faster")

    # The same run scored against the block given as a surveyed polyline (1° arcs).
    line = survey.centreline("cw")
    poly = _LineSurvey(line, survey.half_width_m)
    c0 = time.process_time()
    sweep_lambda(t, u, w, pose0, lambdas[:1], poly, "cw", dist, lap, max_roll=1.0)
    warm = time.process_time() - c0
    best_p = _best_cpu(
        lambda: sweep_lambda(
            t, u, w, pose0, lambdas, poly, "cw", dist, lap, max_roll=np.deg2rad(60)
        ),
        a.repeat,
    )
    c0 = time.process_time()
    nav = navigate_basic(t, u, w, pose0, lam=1.1)
    xte_scores(t, line.cross_track_error(nav.x, nav.y)[0], dist, survey.half_width_m, lap)
    single_p = time.process_time() - c0
    rate_p = pairs / best_p
    print(f"polyline survey ({len(line.points)} vertices; first call incl. grid {warm:.2f} s):")
    print(
        f"compiled sweep   : {best_p * 1e3:8.1f} ms CPU  -> {rate_p / 1e6:7.1f} M pairs/s  ({rate_p / TARGET:.2f}x the 50 M/s target)"
    )
    print(
        f"single-λ run     : {single_p * 1e3:8.1f} ms CPU  -> {t.size / single_p / 1e6:7.1f} M pairs/s (KD-tree XTE)"
    )


def _best_cpu(fn, repeat: int) -> float:
    """Best CPU seconds of ``repeat`` calls of ``fn``."""
    best = np.inf
    for _ in range(repeat):
        c0 = time.process_time()
        fn()
        best = min(best, time.process_time() - c0)
    return best


class _LineSurvey:
    """The block as a surveyed centreline only (what a GeoJSON/CSV survey provides)."""

    def __init__(self, line, half_width_m: float) -> None:
        self._line, self.half_width_m = line, half_width_m

    def centreline(self, direction: str):
        return self._line


if __name__ == "__main__":
    main()
