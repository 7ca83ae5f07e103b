"""Real logs end to end: ``motonav init`` → ``snakemake`` on a folder of MCAP logs, scored against GNSS.

    python benchmarks/bench_real_logs.py FOLDER [--workdir DIR] [--max-s 100]

For every ``*.mcap`` in FOLDER it writes a config with ``motonav init`` (untouched afterwards),
runs the workflow on it with Snakemake, and scores the Basic path it wrote
(``results/<run>/path_basic.parquet``) against the log's own GNSS fixes, read here again from the
raw log (times as logged, positions in local east/north metres of the first fix): the mean
distance over the first ``--max-s`` seconds of the path (it starts at the first moment of steady
motion, at the GNSS position and course there), ending at the last fix.

Beside it, the naive bar of the logs' README, computed here from the raw log in the same run:
a plain Basic Algorithm (λ = 1.1, no filtering, no bias removal, speed as logged), started at
the first moment the GNSS speed exceeds 1.5 m/s (plus 10 IMU samples), with position and heading
from GNSS there (heading from a 1 s central difference), scored the same way. It is printed over
its own window (the README's definition) and over ours (the same seconds as our path), and the
ratio naive / ours is over the same window. ``fused`` is the Basic path with the fused roll
(``path_basic-fused.parquet``), scored the same way. Nothing here reads the config's answers: the score
uses only the raw log and the path file.

``ours@imu`` is the same path scored against the fixes on its own clock: the run's
``reference.parquet``, the fixes shifted by the clock offset ingest measured between the IMU
and the GNSS (the yaw gyro against the course rate). The path runs on the IMU clock, so scored
against the fixes as logged it starts behind by speed × offset (on the development e-bike logs
0.22-0.34 s, 0.4-0.7 m); a path that runs long makes that lag up by accident
(``benchmarks/analyse_calibration_gap.py`` takes the two apart). The first column keeps the
README's definition; this one is what the pipeline's own ``metrics.json`` scores.
"""

from __future__ import annotations

import argparse
import glob
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import yaml

from pipeline.core.navigate import Pose2D, navigate_basic
from pipeline.io.geodesy import fixes_to_enu
from pipeline.io.mcap import TopicRequest, inspect, read_topics
from pipeline.io.tables import read_table


def raw_streams(path: str) -> dict[str, np.ndarray]:
    """IMU yaw rate (FLU z, as logged), speed and GNSS east/north from the raw log."""
    rows = inspect(path)
    by = {r["schema"]: r["topic"] for r in rows}
    reqs = [
        TopicRequest(by["sensor_msgs/msg/Imu"], None, "header", ["angular_velocity"]),
        TopicRequest(by["geometry_msgs/msg/TwistStamped"], None, "header", ["linear"]),
        TopicRequest(
            by["sensor_msgs/msg/NavSatFix"],
            None,
            "header",
            ["status", "latitude", "longitude", "altitude"],
        ),
    ]
    imu, spd, fix = read_topics(path, reqs)
    c = fix.columns
    enu, ok, _ = fixes_to_enu(c["latitude"], c["longitude"], c["altitude"], c["status"], None)
    return {
        "t_imu": imu.t_ns,
        # FLU z is positive turning left; the NED/FRD navigation wants right-positive.
        "w": -imu.columns["angular_velocity"][:, 2],
        "t_spd": spd.t_ns,
        "u": spd.columns["linear"][:, 0],
        "t_fix": fix.t_ns[ok],
        "north": enu[:, 1],
        "east": enu[:, 0],
    }


def mean_error(t: np.ndarray, x: np.ndarray, y: np.ndarray, s: dict, t0: int, max_s: float):
    """Mean and final distance to the GNSS fixes (interpolated to ``t``) from ``t0`` for ≤ max_s."""
    end = min(t0 + int(max_s * 1e9), int(s["t_fix"][-1]))
    m = (t >= t0) & (t <= end)
    gx = np.interp(t[m], s["t_fix"], s["north"])
    gy = np.interp(t[m], s["t_fix"], s["east"])
    e = np.hypot(x[m] - gx, y[m] - gy)
    return float(e.mean()), float(e[-1]), (end - t0) * 1e-9


def mean_error_on_imu_clock(c: dict, ref_path: Path, t0: int, end: int) -> float:
    """Mean distance from ``t0`` to ``end`` (the raw score's window) to the run's reference on
    the IMU clock (``reference.parquet``, local metres as the path's); NaN without one."""
    if not ref_path.is_file():
        return float("nan")
    r, _ = read_table(ref_path, "reference")
    if r["t_ns"].size < 2:
        return float("nan")
    t = c["t_ns"]
    m = (t >= t0) & (t <= end) & (t >= r["t_ns"][0]) & (t <= r["t_ns"][-1])
    if not m.any():
        return float("nan")
    gx = np.interp(t[m], r["t_ns"], r["x_m"])
    gy = np.interp(t[m], r["t_ns"], r["y_m"])
    return float(np.hypot(c["x_m"][m] - gx, c["y_m"][m] - gy).mean())


def naive_bar(s: dict, t_start: int | None, max_s: float):
    """The README's naive Basic path; from its own start (``t_start`` None) or from ``t_start``."""
    t = s["t_imu"]
    tf = t.astype(np.float64)
    tr = s["t_fix"].astype(np.float64)
    h = 0.5e9
    xp, xm = np.interp(tf + h, tr, s["north"]), np.interp(tf - h, tr, s["north"])
    yp, ym = np.interp(tf + h, tr, s["east"]), np.interp(tf - h, tr, s["east"])
    if t_start is None:
        i0 = int(np.flatnonzero(np.hypot(xp - xm, yp - ym) > 1.5)[0]) + 10
    else:
        i0 = int(np.searchsorted(t, t_start))
    u = np.interp(tf, s["t_spd"].astype(np.float64), s["u"])
    pose = Pose2D(
        float(np.interp(tf[i0], tr, s["north"])),
        float(np.interp(tf[i0], tr, s["east"])),
        float(np.arctan2(yp[i0] - ym[i0], xp[i0] - xm[i0])),
    )
    nav = navigate_basic(t[i0:], u[i0:], s["w"][i0:], pose, lam=1.1, max_roll=np.deg2rad(60))
    return mean_error(nav.t_ns, nav.x, nav.y, s, int(t[i0]), max_s)


def mcap_logs(folder: str) -> list[str]:
    """The ``*.mcap`` files of ``folder``, as absolute paths, sorted."""
    return sorted(str(Path(p).resolve()) for p in glob.glob(os.path.join(folder, "*.mcap")))


def run_workflow(logs: list[str], work: Path, cores: int, fit: list[str] | None = None) -> int:
    """``motonav init`` on ``logs`` then Snakemake in ``work`` (``-k``: the other logs' jobs go
    on past a failed one); ``fit``, if given, replaces the config's ``calibration.fit``, which
    is otherwise as ``init`` wrote it. Snakemake's exit status."""
    work.mkdir(parents=True, exist_ok=True)
    subprocess.run(["motonav", "init", *logs, "-o", "campaign.yaml"], cwd=work, check=True)
    if fit is not None:
        cfg = work / "campaign.yaml"
        doc = yaml.safe_load(cfg.read_text())
        doc.setdefault("calibration", {})["fit"] = fit
        cfg.write_text(yaml.safe_dump(doc, sort_keys=False))
    snakefile = Path(__file__).resolve().parent.parent / "Snakefile"
    cmd = ["snakemake", "-s", str(snakefile), "--cores", str(cores), "--configfile"]
    return subprocess.run([*cmd, "campaign.yaml", "-k", "-q"], cwd=work).returncode


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("folder")
    ap.add_argument("--workdir", help="where the campaign runs (default: a temporary folder)")
    ap.add_argument("--max-s", type=float, default=100.0)
    ap.add_argument("--cores", type=int, default=2)
    a = ap.parse_args()
    logs = mcap_logs(a.folder)
    if not logs:
        print(f"{a.folder}: no .mcap files", file=sys.stderr)
        return 2
    work = Path(a.workdir or tempfile.mkdtemp(prefix="motonav-real-"))
    rc = run_workflow(logs, work, a.cores)
    print(f"\nsnakemake exit {rc} in {work}\n")
    head = (
        f"{'log':<22} {'window':>7} {'ours':>7} {'final':>7} {'fused':>7} {'naive':>7} {'ratio':>6}"
        f" {'naive(README window)':>22} {'ours@imu':>9}"
    )
    print(head)
    print("-" * len(head))
    wins = 0
    ours_all = []
    imu_all = []
    for log in logs:
        rid = Path(log).stem
        s = raw_streams(log)
        p = work / "results" / rid / "path_basic.parquet"
        if not p.is_file():
            print(f"{rid:<22} no path written (see {work}/results/logs)")
            continue
        c, meta = read_table(p, "path")
        if not c["t_ns"].size:
            print(f"{rid:<22} Basic skipped: {meta['provenance'].get('skipped')}")
            continue
        t0 = int(c["t_ns"][0])
        ours, fin, win = mean_error(c["t_ns"], c["x_m"], c["y_m"], s, t0, a.max_s)
        pf = work / "results" / rid / "path_basic-fused.parquet"
        fused = float("nan")
        if pf.is_file():
            cf, _ = read_table(pf, "path")
            if cf["t_ns"].size:
                fused = mean_error(cf["t_ns"], cf["x_m"], cf["y_m"], s, t0, a.max_s)[0]
        end = min(t0 + int(a.max_s * 1e9), int(s["t_fix"][-1]))
        on_imu = mean_error_on_imu_clock(c, work / "results" / rid / "reference.parquet", t0, end)
        imu_all.append(on_imu)
        nv_same, _, _ = naive_bar(s, t0, a.max_s)
        nv, _, nv_win = naive_bar(s, None, a.max_s)
        wins += ours < nv_same
        ours_all.append(ours)
        print(
            f"{rid:<22} {win:>6.1f}s {ours:>6.2f}m {fin:>6.2f}m {fused:>6.2f}m {nv_same:>6.2f}m"
            f" {nv_same / ours:>5.1f}x {nv:>9.2f}m over {nv_win:5.1f}s {on_imu:>8.2f}m"
        )
    print(
        f"\nours below the naive bar (same window) on {wins} of {len(logs)} logs; "
        f"median of our mean errors {np.median(ours_all):.2f} m "
        f"(on the IMU clock, against reference.parquet: {np.nanmedian(imu_all):.2f} m)"
        if ours_all
        else "\nno path scored"
    )
    return 0 if rc == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
