"""Issue #27: why the speed calibration helps the outage score but hurts ``bench_real_logs``.

    python benchmarks/analyse_calibration_gap.py FOLDER [--workdir DIR] [--cores 1] [--max-s 100]

For every ``*.mcap`` in FOLDER it runs the workflow twice with the config ``motonav init``
writes: as written (``calibration.fit: [speed_scale]``) and with ``calibration.fit: []``
(``DIR/cal`` and ``DIR/uncal``; a finished run is reused). Then, per log and per variant, it
decomposes the Basic path's error into along-track (positive: the path is ahead) and cross-
track (positive: to the right of the direction of travel) parts against the GNSS fixes, over
the ``bench_real_logs`` window (the path's first ``--max-s`` seconds, ending at the last fix),
three ways:

* ``raw``: against the fixes at their times as logged (what ``bench_real_logs`` scores);
* ``ref``: against the run's ``reference.parquet`` (the fixes on the IMU clock, shifted by the
  clock offset ingest estimated: what the path was started from, and what the pipeline's own
  ``metrics.json`` ``position_error_mean_m`` scores);
* ``rs0``: against the fixes as logged, the path moved (translated) to start at the fix at its
  first time as logged: the raw score without the start lag the clock offset gives.

Columns: the mean distance, the mean along-track and mean |cross-track| error, the along-track
error at the start (``a@0``), its mean over the first 5 s and at the end, and the time shift τ
of the fixes that minimises the mean distance (the path against the fixes at t − τ: at ``raw``,
τ near the clock offset says the offset explains the lag). Per log, then: the clock offset of
the fixes, the lag of the logged speed behind the fixes' 1 s ground speed (both as logged), and
the distance the logged speed integrates to against the fixes' over the window.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_real_logs import mcap_logs, raw_streams, run_workflow

from pipeline.io.tables import read_table


def track(t_fix: np.ndarray, n: np.ndarray, e: np.ndarray, t: np.ndarray, h_s: float = 0.5):
    """Fix positions at ``t`` and the unit tangent of the track there (central difference)."""
    tf = (t_fix - t_fix[0]).astype(np.float64)
    tt = (t - t_fix[0]).astype(np.float64)
    h = h_s * 1e9
    gx, gy = np.interp(tt, tf, n), np.interp(tt, tf, e)
    dx = np.interp(tt + h, tf, n) - np.interp(tt - h, tf, n)
    dy = np.interp(tt + h, tf, e) - np.interp(tt - h, tf, e)
    norm = np.maximum(np.hypot(dx, dy), 1e-9)
    return gx, gy, dx / norm, dy / norm


def decompose(t, x, y, t_fix, n, e, t0, end, shift_ns=0):
    """Distance, along-track and cross-track error of (x, y) against the fixes at t − shift."""
    m = (t >= t0) & (t <= end)
    gx, gy, tx, ty = track(t_fix + shift_ns, n, e, t[m])
    dx, dy = x[m] - gx, y[m] - gy
    along = dx * tx + dy * ty
    cross = -dx * ty + dy * tx  # right of the direction of travel (x north, y east)
    return (t[m] - t0) * 1e-9, np.hypot(dx, dy), along, cross


def best_shift(t, x, y, t_fix, n, e, t0, end) -> float:
    """The shift τ [s] of the fixes' times (−1..+1 s, 10 ms) minimising the mean distance."""
    taus = np.arange(-1.0, 1.0001, 0.01)
    errs = [decompose(t, x, y, t_fix, n, e, t0, end, round(tau * 1e9))[1].mean() for tau in taus]
    return float(taus[int(np.argmin(errs))])


def speed_lag(s: dict) -> tuple[float, float, float]:
    """Lag τ [s] of the logged speed behind the fixes' 1 s ground speed, both as logged: the τ
    (−0.8..+0.8 s) minimising the rms of V(t) − k·ū(t − τ) while moving (ū the speed's 1 s mean,
    k fitted at each τ); and the rms there and at τ = 0."""
    from pipeline.core.motion import reference_velocity

    tf = s["t_fix"]
    g = np.arange(int(tf[0]), int(tf[-1]), 10_000_000, dtype=np.int64)
    v, _, ok = reference_velocity(tf, s["north"], s["east"], g, 1.0)
    ok &= (v > 1.0) & (np.arange(g.size) >= 100) & (np.arange(g.size) < g.size - 100)
    ts = (s["t_spd"] - g[0]).astype(np.float64)
    out = []
    for tau in np.arange(-0.8, 0.801, 0.02):
        u = np.interp((g - g[0]).astype(np.float64) - tau * 1e9, ts, s["u"])
        ub = np.convolve(u, np.ones(100) / 100, mode="same")
        m = ok & (ub > 1.0)
        k = v[m].sum() / ub[m].sum()
        out.append((float(np.sqrt(np.mean((v[m] - k * ub[m]) ** 2))), float(tau)))
    rms, tau = min(out)
    return tau, rms, min(out, key=lambda r: abs(r[1]))[0]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("folder")
    ap.add_argument("--workdir", default="calgap-work")
    ap.add_argument("--cores", type=int, default=1)
    ap.add_argument("--max-s", type=float, default=100.0)
    a = ap.parse_args()
    logs = mcap_logs(a.folder)
    if not logs:
        print(f"{a.folder}: no .mcap files", file=sys.stderr)
        return 2
    work = Path(a.workdir).resolve()
    variants = {"cal": None, "uncal": []}
    for name, fit in variants.items():
        done = all(
            (work / name / "results" / Path(p).stem / "metrics.json").is_file() for p in logs
        )
        if not done:
            run_workflow(logs, work / name, a.cores, fit)
    head = (
        f"{'log':<16} {'var':<5} {'vs':<3} {'k_u':>6} {'win':>5} {'mean':>6} {'along':>6}"
        f" {'|xte|':>6} {'a@0':>6} {'a0-5s':>6} {'a@end':>6} {'tau':>6}"
    )
    print(head)
    print("-" * len(head))
    summary: dict[tuple[str, str], list[float]] = {}
    for log in logs:
        rid = Path(log).stem
        s = raw_streams(log)
        for name in variants:
            res = work / name / "results" / rid
            c, meta = read_table(res / "path_basic.parquet", "path")
            ref, rmeta = read_table(res / "reference.parquet", "reference")
            cal = meta["provenance"].get("calibration") or {}
            k_u = (cal.get("speed_scale") or {}).get("value", 1.0) if cal.get("applied") else 1.0
            t, x, y = c["t_ns"], c["x_m"], c["y_m"]
            t0 = int(t[0])
            streams = {
                "raw": (s["t_fix"], s["north"], s["east"]),
                "ref": (ref["t_ns"], ref["x_m"], ref["y_m"]),
            }
            for vs in ("raw", "ref", "rs0"):
                tf, nn, ee = streams["raw" if vs == "rs0" else vs]
                xs, ys = x, y
                if vs == "rs0":  # the path moved to start at the fix at t0 as logged
                    gx, gy, _, _ = track(tf, nn, ee, np.array([t0]))
                    xs, ys = x + gx[0] - x[0], y + gy[0] - y[0]
                end = min(t0 + int(a.max_s * 1e9), int(tf[-1]))
                tt, d, al, cr = decompose(t, xs, ys, tf, nn, ee, t0, end)
                first5 = tt <= 5.0
                tau = best_shift(t, xs, ys, tf, nn, ee, t0, end)
                summary.setdefault((name, vs), []).append(float(d.mean()))
                print(
                    f"{rid[6:]:<16} {name:<5} {vs:<3} {k_u:>6.3f} {tt[-1]:>4.0f}s {d.mean():>6.2f}"
                    f" {al.mean():>+6.2f} {np.abs(cr).mean():>6.2f} {al[0]:>+6.2f}"
                    f" {al[first5].mean():>+6.2f} {al[-1]:>+6.2f} {tau:>+6.2f}"
                )
        # The logged speed against the fixes, both at their times as logged.
        offset = int(rmeta["provenance"].get("clock_offset_ns", 0))
        tf = s["t_fix"]
        end = min(t0 + int(a.max_s * 1e9), int(tf[-1]))
        ts = s["t_spd"]
        m = (ts >= t0) & (ts <= end)
        dist_u = float(np.trapezoid(s["u"][m], ts[m] * 1e-9))
        g = (tf >= t0) & (tf <= end)
        dist_g = float(np.hypot(np.diff(s["north"][g]), np.diff(s["east"][g])).sum())
        tau_u, rms_u, rms0 = speed_lag(s)
        print(
            f"{rid[6:]:<16} clock offset of the fixes to the IMU {offset * 1e-9:+.3f} s;"
            f" the logged speed against the fixes' ground speed, both as logged: best at"
            f" u(t {-tau_u:+.2f} s) (rms {rms_u:.3f} m/s, {rms0:.3f} at 0 s);"
            f" GNSS / logged-speed distance over the window {dist_g:.1f} / {dist_u:.1f} m"
            f" = {dist_g / dist_u:.3f}\n"
        )
    for (name, vs), v in summary.items():
        print(f"median mean error, {name:<5} against {vs}: {np.median(v):.2f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
