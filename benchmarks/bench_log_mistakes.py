"""Logger mistakes on real logs: does ``motonav init`` name, fix or refuse each one?

    python benchmarks/bench_log_mistakes.py FOLDER [--logs N | --logs NAME,NAME] [--workdir DIR]
        [--mistakes gyro_deg_s,speed_km_h,...] [--max-s 100] [--cores 2]

For each chosen ``*.mcap`` in FOLDER it writes, into a temporary folder (the originals are only
read), one copy per mistake of :data:`pipeline.sim.log_mistakes.MISTAKES` (IMU in deg/s, speed in
km/h, speed reversed, yaw gyro mirrored, all IMU stamps alike), then runs ``motonav init`` on the
originals and the copies together (one campaign; the config is not touched afterwards) and
``snakemake`` up to every run's ``metrics.json``. Each Basic path
(``results/<run>/path_basic.parquet``) is scored as :mod:`bench_real_logs` scores it: the mean
distance to the original log's own GNSS fixes over the first ``--max-s`` seconds of the path.

It prints, per log and mistake, what ``init`` said (the ``units:`` lines it wrote, or why it
left the log out), the mean error, the clean log's, and their ratio. ``--unfixed`` drops the
fixes init wrote before running, to show what each mistake costs without them. The goal (issue #26): fixed
copies within 10 % of the clean log's error, refused ones named in one line.
"""

from __future__ import annotations

import argparse
import glob
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_real_logs import mean_error, raw_streams

from pipeline.io.tables import read_table
from pipeline.sim.log_mistakes import MISTAKES, write_with_mistake


def pick_logs(folder: str, logs: str | None) -> list[str]:
    """The ``*.mcap`` files of ``folder``: all, the first N (``--logs 2``) or by stem."""
    found = sorted(str(Path(p).resolve()) for p in glob.glob(os.path.join(folder, "*.mcap")))
    if not logs:
        return found
    if logs.isdigit():
        return found[: int(logs)]
    want = [w.strip().removesuffix(".mcap") for w in logs.split(",") if w.strip()]
    missing = [w for w in want if w not in {Path(p).stem for p in found}]
    if missing:
        raise SystemExit(f"{folder}: no log named {', '.join(missing)}")
    return [p for p in found if Path(p).stem in want]


def init_said(out: str, run_ids: list[str]) -> dict[str, list[str]]:
    """Per run, init's ``units:`` lines and its ``left out`` line (from its printed summary)."""
    said: dict[str, list[str]] = {r: [] for r in run_ids}
    current = None
    for line in out.splitlines():
        m = re.match(r"^([A-Za-z0-9_-]+): (.*)$", line)
        if m and m.group(1) in said:
            current = m.group(1)
            if m.group(2).startswith("left out:"):
                said[current].append(m.group(2))
            continue
        if current and line.strip().startswith("units:"):
            said[current].append(line.strip())
    return said


def score(work: Path, rid: str, streams: dict, max_s: float) -> tuple[float | None, str]:
    """Mean error of run ``rid``'s Basic path against the clean log's GNSS, or why none."""
    p = work / "results" / rid / "path_basic.parquet"
    if not p.is_file():
        return None, "no path"
    c, meta = read_table(p, "path")
    if not c["t_ns"].size:
        return None, f"Basic skipped: {meta['provenance'].get('skipped')}"
    err, _, _ = mean_error(c["t_ns"], c["x_m"], c["y_m"], streams, int(c["t_ns"][0]), max_s)
    return err, ""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("folder")
    ap.add_argument("--logs", help="how many logs (the first N by name), or their names")
    ap.add_argument("--mistakes", default=",".join(MISTAKES))
    ap.add_argument("--workdir", help="where the campaign runs (default: a temporary folder)")
    ap.add_argument("--max-s", type=float, default=100.0)
    ap.add_argument("--cores", type=int, default=2)
    ap.add_argument(
        "--unfixed",
        action="store_true",
        help="contrast: drop the runs' units fixes from init's config before snakemake (what the "
        "mistakes cost without them)",
    )
    a = ap.parse_args()
    logs = pick_logs(a.folder, a.logs)
    if not logs:
        print(f"{a.folder}: no .mcap files", file=sys.stderr)
        return 2
    mistakes = [m for m in a.mistakes.split(",") if m]
    work = Path(a.workdir or tempfile.mkdtemp(prefix="motonav-mistakes-"))
    (work / "logs").mkdir(parents=True, exist_ok=True)
    inputs: list[str] = []
    cases: list[tuple[str, str, str]] = []  # (log stem, mistake, run id)
    for log in logs:
        stem = Path(log).stem
        inputs.append(log)
        cases.append((stem, "clean", stem))
        for m in mistakes:
            dst = work / "logs" / f"{stem}__{m}.mcap"
            write_with_mistake(log, dst, m)
            inputs.append(str(dst))
            cases.append((stem, m, f"{stem}__{m}"))
    init = subprocess.run(
        ["motonav", "init", *inputs, "-o", "campaign.yaml"],
        cwd=work,
        capture_output=True,
        text=True,
    )
    said = init_said(init.stdout + init.stderr, [c[2] for c in cases])
    if init.returncode != 0:
        print(init.stdout + init.stderr)
        return 1
    import yaml

    cfg = yaml.safe_load((work / "campaign.yaml").read_text())
    mistake_of = {rid: m for _, m, rid in cases}
    for rid, r in cfg["runs"].items():
        # init counts every log of one call as one vehicle, so the clean log's speed scale
        # would be fitted on its own copies (and, unfixed, on their broken units). Each
        # mistake's copies are a vehicle of their own: every run is calibrated on the other
        # logs with the same mistake, never on a copy of itself.
        r["vehicle"] = mistake_of.get(rid, rid)
        if a.unfixed:
            r.pop("units", None)
    if a.unfixed:
        # Without the fixes, also without the speed scale fitted on the reference (which
        # would absorb a km/h speed): what each mistake costs as logged.
        cfg.pop("calibration", None)
    (work / "campaign.yaml").write_text(yaml.safe_dump(cfg, sort_keys=False))
    snakefile = Path(__file__).resolve().parent.parent / "Snakefile"
    targets = [f"results/{rid}/metrics.json" for *_, rid in cases if not _left_out(said[rid])]
    run = subprocess.run(
        [
            # The targets before -q, which takes every word after it as a value.
            *("snakemake", *targets, "-s", str(snakefile), "--cores", str(a.cores)),
            *("--configfile", "campaign.yaml", "-k", "-q"),
        ],
        cwd=work,
        capture_output=True,
        text=True,
    )
    if run.returncode != 0:  # -k: the other runs went on; say what stopped
        print("\n".join((run.stdout + run.stderr).strip().splitlines()[-15:]))
    print(f"snakemake exit {run.returncode} in {work}\n")
    head = (
        f"{'log':<16} {'mistake':<18} {'error':>8} {'clean':>8} {'ratio':>6} {'goal':<5} init said"
    )
    print(head)
    print("-" * len(head))
    clean: dict[str, float | None] = {}
    ok = 0
    for stem, m, rid in cases:
        streams = raw_streams(next(p for p in logs if Path(p).stem == stem))
        words = "; ".join(said[rid]) or "(nothing)"
        if _left_out(said[rid]):
            err, why = None, ""
        else:
            err, why = score(work, rid, streams, a.max_s)
        if m == "clean":
            clean[stem] = err
        base = clean.get(stem)
        if m == "clean":
            goal = "-"
        elif _left_out(said[rid]):
            goal = "ok" if len(said[rid]) == 1 and "\n" not in said[rid][0] else "FAIL"
        elif err is not None and base is not None and said[rid] and not a.unfixed:
            goal = "ok" if err <= 1.10 * base else "FAIL"
        else:
            goal = "FAIL"
        ok += goal == "ok"
        e = f"{err:7.2f}m" if err is not None else f"{'-':>8}"
        b = f"{base:7.2f}m" if base is not None else f"{'-':>8}"
        r = f"{err / base:5.2f}x" if err is not None and base else f"{'-':>6}"
        print(f"{stem:<16} {m:<18} {e} {b} {r} {goal:<5} {why or words}")
    n = sum(m != "clean" for _, m, _ in cases)
    print(f"\n{ok} of {n} mistaken copies meet the goal (fixed within 10 % or refused in one line)")
    return 0 if ok == n else 1


def _left_out(lines: list[str]) -> bool:
    return any(ln.startswith("left out:") for ln in lines)


if __name__ == "__main__":
    sys.exit(main())
