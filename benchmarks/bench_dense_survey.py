"""A finely drawn survey: the segment grid's size and build time, and the cross-track error's rate.

A surveyed centreline from a GIS file may draw its curves far more finely than the 1° arcs of
the default block, and the grid's candidate lists grow with the segments per arc: far outside a
fillet every segment of its arc is nearly equidistant. The grid therefore holds at most
``segment_grid.MAX_CANDIDATES`` candidates and narrows its margin until they fit (a point
outside the grid measures every segment; the answers are the same).

For the default block drawn with arcs of 1°, 0.25°, 0.05° and 0.01° it prints, today's grid
against the peer, the same grid with the full 100 m margin whatever it holds (the build before
the budget): candidates, their memory, the build's CPU time, and the rate of
:meth:`Polyline.cross_track_error` on two paths — Basic at λ = 1.1 and the roll-blind No-roll,
which drifts far off the road — with the ratio today / peer and whether the answers are the
same doubles. The peer is not built where it would hold more than ``--peer-max`` M candidates.

    python benchmarks/bench_dense_survey.py [--repeat 3] [--peer-max 60]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline.core import segment_grid  # noqa: E402
from pipeline.core.geometry import RoundedRectangle  # noqa: E402
from pipeline.core.navigate import Pose2D, navigate_basic  # noqa: E402
from pipeline.sim.route import block_route  # noqa: E402
from pipeline.sim.vehicle import RiderParams, VehicleParams, simulate_truth  # noqa: E402

STEPS_DEG = (1.0, 0.25, 0.05, 0.01)
BYTES_PER_CANDIDATE = 12  # an int32 segment index and a float64 distance


def _cpu(fn, *args, **kwargs):
    c0 = time.process_time()
    out = fn(*args, **kwargs)
    return time.process_time() - c0, out


def _best(repeat, fn, *args, **kwargs):
    """(least CPU time, result) of ``repeat`` calls."""
    return min((_cpu(fn, *args, **kwargs) for _ in range(repeat)), key=lambda r: r[0])


def _xte(index, x, y):
    seg, grid, start, cand, cand_d = index
    s0 = np.zeros(seg.shape[0])  # along-track is not what is compared here
    xte, along = np.empty(x.size), np.empty(x.size)
    segment_grid.signed_xte(x, y, seg, grid, start, cand, cand_d, s0, xte, along)
    return xte


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--peer-max", type=float, default=60.0, help="M candidates")
    a = ap.parse_args()

    survey = RoundedRectangle(167.0, 124.0, 7.3, 10.0)
    route = block_route(
        survey, "cw", laps=2.0, start_along_m=40, lane_offset_m=0.5, corner_radius_m=10,
        transition_m=4,
    )  # fmt: skip
    truth = simulate_truth(route, VehicleParams(), RiderParams(), fs_hz=1000.0)
    pose0 = Pose2D(float(truth.x[0]), float(truth.y[0]), float(truth.psi[0]))
    paths = {}
    for name, lam in (("basic", 1.1), ("noroll", 0.0)):
        nav = navigate_basic(truth.t_ns, truth.speed, truth.gyro[:, 2], pose0, lam=lam)
        paths[name] = (np.ascontiguousarray(nav.x), np.ascontiguousarray(nav.y))
    far = {k: float(np.max(np.abs(survey.cross_track_error(*p, "cw")))) for k, p in paths.items()}
    n = paths["basic"][0].size
    print(
        f"paths: {n:,} samples each; largest |XTE| Basic {far['basic']:.1f} m, "
        f"No-roll {far['noroll']:.1f} m (CPU time, best of {a.repeat})"
    )
    # compile (or load from numba's cache) once, outside the timings
    tiny = survey.centreline("cw", max_step_deg=30.0).points
    _xte(segment_grid.build_grid(tiny, np.roll(tiny, -1, axis=0)), *paths["basic"])

    for step in STEPS_DEG:
        pts = survey.centreline("cw", max_step_deg=step).points
        a_seg, b_seg = pts, np.roll(pts, -1, axis=0)
        t_new, new = _best(a.repeat, segment_grid.build_grid, a_seg, b_seg)
        margin = float(pts[:, 0].min() - new[1][0])
        print(
            f"{step:g}° arcs, {len(pts):,} vertices: grid {new[3].size / 1e6:.2f} M candidates "
            f"({new[3].size * BYTES_PER_CANDIDATE / 1e6:.0f} MB), margin {margin:g} m, "
            f"built in {t_new:.2f} s"
        )
        peer = None
        if step >= 0.05:  # the full margin's lists grow as the segments per arc
            budget = int(a.peer_max * 1e6)
            t_peer, peer = _cpu(segment_grid.build_grid, a_seg, b_seg, max_candidates=budget)
            if float(pts[:, 0].min() - peer[1][0]) != 100.0:
                peer = None  # over --peer-max even so
        if peer is None:
            print(f"  peer (100 m margin): not built (over {a.peer_max:g} M candidates)")
        else:
            print(
                f"  peer (100 m margin): {peer[3].size / 1e6:.2f} M candidates "
                f"({peer[3].size * BYTES_PER_CANDIDATE / 1e6:.0f} MB), built in {t_peer:.2f} s;"
                f" memory today / peer {new[3].size / peer[3].size:.2f}, "
                f"build time today / peer {t_new / t_peer:.2f}"
            )
        for name, (x, y) in paths.items():
            t_q, xte = _best(a.repeat, _xte, new, x, y)
            line = f"  XTE {name:<6}: {n / t_q / 1e6:7.2f} M samples/s"
            if peer is not None:
                t_p, xte_p = _best(a.repeat, _xte, peer, x, y)
                same = np.array_equal(xte, xte_p, equal_nan=True)
                line += (
                    f", peer {n / t_p / 1e6:7.2f} M samples/s; today / peer {t_p / t_q:.2f}x;"
                    f" same doubles: {same}"
                )
            print(line)


if __name__ == "__main__":
    main()
