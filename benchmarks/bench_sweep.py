"""λ-sweep and polyline-XTE throughput on one core, today's code against the code it replaced.

Prints, on a simulated 1 kHz run around the block (6 laps, 81 λ):

* the rate of :func:`pipeline.core.sweep.sweep_lambda` in (sample × λ) pairs per second, scoring
  included, against the rounded block (closed-form distance) and against the block given as a
  surveyed polyline (364 vertices, 1° arcs), with the ratio to the 50 M pairs/s target;
* for the polyline, the same sweep by the code it replaced — ``pipeline/core/sweep.py`` and
  ``pipeline/core/geometry.py`` as of commit ``BASELINE`` (grid lists by a centre-distance
  slack; KD-tree cross-track error), loaded from git history into this process, never into the
  package — and the ratio new / old, plus the largest difference of their scores;
* for both geometries, the sweep as of commit ``PREVIOUS`` (a grid search for every pair, the
  95th percentile from a second pass) likewise, with the ratio new / previous and the largest
  difference of their scores;
* the single-λ signed cross-track error :meth:`Polyline.cross_track_error` on one path in
  samples per second, new against old, the ratio to the 10 M samples/s target, and the largest
  differences of XTE and along-track distance; the grid's one-off build is timed apart (it is
  cached per polyline, as the stages score many paths against one survey).

Repeats are interleaved (each round runs every case once) so that old and new sample the same
stretch of a shared host's speed; each figure is the best CPU time (single-threaded code: CPU
time is one core's work). The first, compiling calls are timed apart.

    python benchmarks/bench_sweep.py [--laps 6] [--lambdas 81] [--repeat 3]

Needs a git checkout holding ``BASELINE`` and ``PREVIOUS`` (the old code is read with
``git show`` and written to ``motonav-bench-sweep`` in the system's temporary directory, where
numba caches its kernels: run twice, the second run measures every version's code as loaded
from numba's cache, the way the pipeline's jobs run it).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline.core import segment_grid  # noqa: E402
from pipeline.core.geometry import Polyline, RoundedRectangle  # noqa: E402
from pipeline.core.metrics import distance_travelled, first_lap_index, xte_scores  # noqa: E402
from pipeline.core.navigate import Pose2D, navigate_basic  # noqa: E402
from pipeline.core.sweep import sweep_lambda  # noqa: E402
from pipeline.sim.route import block_route  # noqa: E402
from pipeline.sim.vehicle import RiderParams, VehicleParams, simulate_truth  # noqa: E402

TARGET_PAIRS = 50e6
TARGET_XTE = 10e6
#: The last commit before the candidate-grid rewrite (issue 19): the code measured as "old".
BASELINE = "87da46eb6355"
#: The sweep before its nearest-segment certificate and one-pass selection (issue 19, point 3),
#: grid search per pair and two passes: measured as "previous", both geometries.
PREVIOUS = "89b7d4f472ec"


def _write_if_changed(path: Path, src: str) -> None:
    """Write ``src`` unless the file holds it already: numba's cache of a module's kernels is
    valid only while its source file's modification time stays the same."""
    if not path.exists() or path.read_text() != src:
        path.write_text(src)


def _git_module(tmp: Path, rev: str, name: str, module: str, edit=lambda src: src):
    """``pipeline/core/<name>.py`` of commit ``rev`` (after ``edit``) imported as ``module``,
    from a file under ``tmp`` so that numba can cache its kernels."""
    src = subprocess.run(
        ["git", "-C", str(ROOT), "show", f"{rev}:pipeline/core/{name}.py"],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    path = tmp / f"{module}.py"
    _write_if_changed(path, edit(src))
    spec = importlib.util.spec_from_file_location(module, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def _load_old(tmp: Path):
    """``sweep`` and ``geometry`` of BASELINE as modules ``_old_sweep`` / ``_old_geometry``."""
    geometry = _git_module(tmp, BASELINE, "geometry", "_old_geometry")
    # The old sweep imports helpers of its own geometry (since renamed in the package).
    sweep = _git_module(
        tmp,
        BASELINE,
        "sweep",
        "_old_sweep",
        lambda src: src.replace("from pipeline.core.geometry import", "from _old_geometry import"),
    )
    return sweep, geometry


def _load_previous(tmp: Path):
    """``sweep`` of PREVIOUS as module ``_prev_sweep`` (its helpers, unchanged since, from the
    package)."""
    return _git_module(tmp, PREVIOUS, "sweep", "_prev_sweep")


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
    pairs = t.size * lambdas.size
    roll = np.deg2rad(60)
    line = survey.centreline("cw")
    poly = _LineSurvey(line, survey.half_width_m)
    nav = navigate_basic(t, u, w, pose0, lam=1.1, max_roll=roll)

    # The code from git history is written to files in one directory kept across runs, so that
    # from the second run on numba loads its kernels from its cache, as it does the package's:
    # the previous sweep measured 1.5x slower in a process that had just compiled it.
    tmp = Path(tempfile.gettempdir()) / "motonav-bench-sweep"
    tmp.mkdir(exist_ok=True)
    old_sweep, old_geometry = _load_old(tmp)
    prev_sweep = _load_previous(tmp)
    old_line = old_geometry.Polyline(line.points, closed=line.closed)

    # First calls: numba compiles the kernels (or loads its cache); the new grid is built.
    def first(fn) -> float:
        c0 = time.process_time()
        fn()
        return time.process_time() - c0

    n = 100
    short = (t[:n], u[:n], w[:n], pose0, lambdas[:2])
    warm = {
        "block": first(lambda: sweep_lambda(*short, survey, "cw", dist[:n], None, max_roll=1)),
        "poly new": first(lambda: sweep_lambda(*short, poly, "cw", dist[:n], None, max_roll=1)),
        "previous": first(
            lambda: prev_sweep.sweep_lambda(*short, poly, "cw", dist[:n], None, max_roll=1)
        ),
        "poly old": first(
            lambda: old_sweep.sweep_lambda(*short, poly, "cw", dist[:n], None, max_roll=1)
        ),
    }
    segment_grid._cached_index.cache_clear()
    a_seg, b_seg = line.segments()
    build = first(lambda: segment_grid.polyline_index(a_seg, b_seg))
    old_build = first(lambda: old_sweep.polyline_grid(a_seg, b_seg))
    first(lambda: old_line.cross_track_error(nav.x[:n], nav.y[:n]))

    res: dict[str, object] = {}
    cases = {
        "sweep block": lambda: sweep_lambda(
            t, u, w, pose0, lambdas, survey, "cw", dist, lap, max_roll=roll
        ),
        "sweep block previous": lambda: prev_sweep.sweep_lambda(
            t, u, w, pose0, lambdas, survey, "cw", dist, lap, max_roll=roll
        ),
        "sweep poly previous": lambda: prev_sweep.sweep_lambda(
            t, u, w, pose0, lambdas, poly, "cw", dist, lap, max_roll=roll
        ),
        "sweep poly new": lambda: sweep_lambda(
            t, u, w, pose0, lambdas, poly, "cw", dist, lap, max_roll=roll
        ),
        "sweep poly old": lambda: old_sweep.sweep_lambda(
            t, u, w, pose0, lambdas, poly, "cw", dist, lap, max_roll=roll
        ),
        "xte new": lambda: line.cross_track_error(nav.x, nav.y),
        "xte old": lambda: old_line.cross_track_error(nav.x, nav.y),
    }
    best = dict.fromkeys(cases, np.inf)
    for _ in range(a.repeat):  # interleaved rounds
        for name, fn in cases.items():
            c0 = time.process_time()
            res[name] = fn()
            best[name] = min(best[name], time.process_time() - c0)

    def single_run() -> None:
        nv = navigate_basic(t, u, w, pose0, lam=1.1)
        xte_scores(t, survey.cross_track_error(nv.x, nv.y, "cw"), dist, survey.half_width_m, lap)

    single = min(_cpu(single_run) for _ in range(a.repeat))

    print(
        f"samples {t.size:,} x lambdas {lambdas.size} = {pairs:,} pairs (CPU time, best of {a.repeat})"
    )
    print(
        "first calls (numba compile or cache load, not in the rates): "
        + ", ".join(f"{k} {v:.2f} s" for k, v in warm.items())
    )
    rb = pairs / best["sweep block"]
    rbp = pairs / best["sweep block previous"]
    print("rounded block, closed-form distance:")
    print(
        f"  sweep          : {best['sweep block'] * 1e3:8.1f} ms -> {rb / 1e6:7.1f} M pairs/s  ({rb / TARGET_PAIRS:.2f}x the 50 M/s target)"
    )
    print(
        f"  sweep previous : {best['sweep block previous'] * 1e3:8.1f} ms -> {rbp / 1e6:7.1f} M pairs/s; new / previous {rb / rbp:.2f}x, "
        f"scores' largest relative difference {_score_diff(res['sweep block'], res['sweep block previous'])[0]:.1e}"
    )
    print(
        f"  single-λ run   : {single * 1e3:8.1f} ms -> {t.size / single / 1e6:7.1f} M pairs/s; sweep vs a loop of single-λ runs {single * lambdas.size / best['sweep block']:.2f}x"
    )
    rn = pairs / best["sweep poly new"]
    ro = pairs / best["sweep poly old"]
    grid = segment_grid.polyline_index(a_seg, b_seg)
    n_cells = grid[2].size - 1
    print(
        f"surveyed polyline ({len(line.points)} vertices; grid {int(grid[1][3])}x{int(grid[1][4])} cells of {grid[1][2]:.2f} m, "
        f"{grid[3].size / n_cells:.1f} candidates per cell, built in {build:.2f} s CPU, once per polyline):"
    )
    print(
        f"  sweep new      : {best['sweep poly new'] * 1e3:8.1f} ms -> {rn / 1e6:7.1f} M pairs/s  ({rn / TARGET_PAIRS:.2f}x the 50 M/s target)"
    )
    print(
        f"  sweep old      : {best['sweep poly old'] * 1e3:8.1f} ms -> {ro / 1e6:7.1f} M pairs/s  (its grid, {old_build:.2f} s, rebuilt in every call)"
    )
    rp = pairs / best["sweep poly previous"]
    print(
        f"  sweep previous : {best['sweep poly previous'] * 1e3:8.1f} ms -> {rp / 1e6:7.1f} M pairs/s  (grid search per pair, two passes)"
    )
    print(f"  new / old      : {rn / ro:.2f}x;  new / previous: {rn / rp:.2f}x")
    for ref in ("old", "previous"):
        diff, same_leave = _score_diff(res["sweep poly new"], res[f"sweep poly {ref}"])
        print(
            f"  scores new vs {ref}: largest relative difference {diff:.1e}; time to leave the road identical: {same_leave}"
        )
    xn = t.size / best["xte new"]
    xo = t.size / best["xte old"]
    (xte_n, al_n), (xte_o, al_o) = res["xte new"], res["xte old"]
    print(f"single-λ signed XTE + along-track on the polyline ({t.size:,} samples, λ = 1.1):")
    print(
        f"  new (grid)     : {best['xte new'] * 1e3:8.1f} ms -> {xn / 1e6:7.2f} M samples/s  ({xn / TARGET_XTE:.2f}x the 10 M/s target)"
    )
    print(f"  old (KD-tree)  : {best['xte old'] * 1e3:8.1f} ms -> {xo / 1e6:7.2f} M samples/s")
    print(
        f"  new / old      : {xn / xo:.1f}x (with the one-off grid build: {t.size / (best['xte new'] + build) / 1e6:.2f} M samples/s)"
    )
    print(
        f"  new vs old: max |dXTE| {np.max(np.abs(xte_n - xte_o)):.1e} m, max |d along| {np.max(np.abs(al_n - al_o)):.1e} m"
    )


def _score_diff(new_s: dict, old_s: dict) -> tuple[float, bool]:
    """Largest relative difference of the |XTE| scores, and whether the exits are identical."""
    diffs = []
    for key in ("xte_rms_m", "xte_p95_m", "xte_max_m", "on_road_fraction"):
        diffs.append(
            np.max(np.abs(new_s[key] - old_s[key]) / np.maximum(np.abs(old_s[key]), 1e-300))
        )
    same_leave = np.array_equal(
        np.nan_to_num(new_s["time_to_leave_road_s"], nan=-1.0),
        np.nan_to_num(old_s["time_to_leave_road_s"], nan=-1.0),
    )
    return float(max(diffs)), same_leave


def _cpu(fn) -> float:
    c0 = time.process_time()
    fn()
    return time.process_time() - c0


class _LineSurvey:
    """The block as a surveyed centreline only (what a GeoJSON/CSV survey provides)."""

    def __init__(self, line: Polyline, half_width_m: float) -> None:
        self._line, self.half_width_m = line, half_width_m

    def centreline(self, direction: str) -> Polyline:
        return self._line


if __name__ == "__main__":
    main()
