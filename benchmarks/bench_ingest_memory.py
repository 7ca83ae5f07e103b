"""Benchmark: peak memory of ingesting a long 1 kHz ``sensor_msgs/Imu`` MCAP (reader and stage).

Target (issue 4): a one-hour 1 kHz Imu log (3.6 M messages, zstd chunks, noisy values) read into
the columns ``stamp_ns``, ``angular_velocity``, ``linear_acceleration`` peaks under 1 GB RSS, and
the peak grows linearly with duration.

Method: two files (default 30 and 60 min) are written *streaming*, one block of messages at a
time (``cdr.encode`` per block → ``mcap.writer.Writer.add_message``), so the generator never
holds more than one block. Each file is then read by a fresh subprocess that imports motonav,
calls :func:`pipeline.io.mcap.read_topic` with ``fields`` — and once more a fresh one that
runs the whole IMU stage, :func:`pipeline.stages.ingest.imu_mcap_to_table` (read, BLAKE3,
rotation, canonical Parquet write) — and reports its own peak RSS
(``/proc/self/status`` VmHWM, cross-checked with ``getrusage(RUSAGE_SELF).ru_maxrss``) and the
RSS right after the imports (the interpreter + numpy baseline). The output columns themselves are
56 B/message (int64 stamp + 2 × 3 float64).

Usage: ``python benchmarks/bench_ingest_memory.py [--minutes 30 60] [--rate 1000] [--keep DIR]``
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pipeline import __version__  # noqa: E402
from pipeline.io.ros2 import cdr  # noqa: E402
from pipeline.io.ros2.msgs import SCHEMAS  # noqa: E402

TOPIC = "/imu/data"
SCHEMA = "sensor_msgs/msg/Imu"
FIELDS = ("stamp_ns", "angular_velocity", "linear_acceleration")
LIMIT_MB = 1000.0
BLOCK = 20_000

_CHILD = r"""
import json, resource, sys, time
def status(key):
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(key + ":"):
                return int(line.split()[1]) / 1024.0
    return float("nan")
sys.path.insert(0, sys.argv[1])
import numpy as np
from pipeline.io.mcap import read_topic
if sys.argv[5] == "stage":
    import tempfile
    from pathlib import Path
    from pipeline.stages.ingest import imu_mcap_to_table
base = status("VmRSS")
t = time.perf_counter()
if sys.argv[5] == "stage":  # the whole IMU stage: also rotation and the Parquet write
    with tempfile.TemporaryDirectory() as tmp:
        opts = {"validate_crcs": True, "time_source": "header"}
        rot = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
        d = imu_mcap_to_table(sys.argv[2], sys.argv[3], Path(tmp) / "imu.parquet", opts, rot)
        out_mb = (d.t_ns.nbytes + 6 * 8 * len(d.t_ns)) / 2**20
else:
    d = read_topic(sys.argv[2], sys.argv[3], fields=json.loads(sys.argv[4]))
    out_mb = sum(v.nbytes for v in d.columns.values()) / 2**20
secs = time.perf_counter() - t
print(json.dumps({
    "n": int(d.stats.messages_read), "secs": secs, "baseline_mb": base,
    "hwm_mb": status("VmHWM"), "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    "output_mb": out_mb, "crc_checked": d.stats.crc_checked, "fast_path": d.stats.fast_path,
}))
"""


def write_imu_mcap(path: Path, n: int, rate_hz: float, seed: int = 0) -> None:
    """Stream ``n`` noisy Imu messages at ``rate_hz`` into a zstd-chunked MCAP, block by block."""
    from mcap.writer import CompressionType, Writer

    rng = np.random.default_rng(seed)
    period = round(1e9 / rate_hz)
    t0 = 1_718_000_000_000_000_000
    cov = np.diag([1e-4, 1e-4, 1e-4]).ravel()
    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=1 << 20, compression=CompressionType.ZSTD)
        w.start(profile="ros2", library=f"motonav/{__version__} bench")
        sid = w.register_schema(SCHEMA, "ros2msg", SCHEMAS[SCHEMA].encode())
        cid = w.register_channel(TOPIC, "cdr", sid, metadata={})
        for a in range(0, n, BLOCK):
            k = min(BLOCK, n - a)
            i = np.arange(a, a + k, dtype=np.int64)
            stamp = t0 + i * period + rng.integers(-20_000, 20_000, k)
            tt = (stamp - t0) * 1e-9
            yaw = 0.3 * np.sin(2 * np.pi * 0.05 * tt)
            quat = np.stack([np.zeros(k), np.zeros(k), np.sin(yaw / 2), np.cos(yaw / 2)], axis=1)
            gyro = rng.normal(0, 0.01, (k, 3))
            gyro[:, 2] += 0.3 * 2 * np.pi * 0.05 * np.cos(2 * np.pi * 0.05 * tt)
            acc = rng.normal(0, 0.2, (k, 3))
            acc[:, 2] += 9.80665
            rows = cdr.encode(
                SCHEMA,
                frame_id="imu_link",
                stamp_ns=stamp,
                orientation=quat,
                orientation_covariance=np.tile(cov, (k, 1)),
                angular_velocity=gyro,
                angular_velocity_covariance=np.tile(cov, (k, 1)),
                linear_acceleration=acc,
                linear_acceleration_covariance=np.tile(cov, (k, 1)),
            )
            flat = rows.tobytes()
            width = rows.shape[1]
            log = (stamp + 150_000).tolist()
            for j in range(k):
                w.add_message(
                    cid,
                    log_time=log[j],
                    data=flat[j * width : (j + 1) * width],
                    publish_time=log[j],
                    sequence=(a + j) & 0xFFFFFFFF,
                )
        w.finish()


def measure(path: Path, mode: str, fields: tuple[str, ...] = FIELDS) -> dict:
    """Peak RSS of a fresh process that reads ``path`` (``mode="read"``: ``read_topic`` into the
    columns) or runs the IMU ingest stage on it (``"stage"``: also rotation + Parquet write)."""
    res = subprocess.run(
        [
            sys.executable,
            "-c",
            _CHILD,
            str(ROOT),
            str(path),
            TOPIC,
            json.dumps(list(fields)),
            mode,
        ],
        check=True,
        capture_output=True,
        text=True,
    )
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, nargs=2, default=(30.0, 60.0))
    ap.add_argument("--rate", type=float, default=1000.0, help="IMU rate [Hz]")
    ap.add_argument("--keep", type=Path, default=None, help="write the files here and keep them")
    args = ap.parse_args(argv)

    with tempfile.TemporaryDirectory() as tmp:
        d = args.keep or Path(tmp)
        d.mkdir(parents=True, exist_ok=True)
        results: dict[str, list[dict]] = {"read": [], "stage": []}
        for minutes in args.minutes:
            n = round(minutes * 60 * args.rate)
            path = d / f"imu_{minutes:g}min.mcap"
            t = time.perf_counter()
            if not path.exists():
                write_imu_mcap(path, n, args.rate)
            gen = time.perf_counter() - t
            for mode, label in (("read", "read_topic"), ("stage", "IMU stage → Parquet")):
                r = measure(path, mode)
                assert r["n"] == n and r["crc_checked"] and r["fast_path"], r
                r.update(minutes=minutes, file_mb=path.stat().st_size / 1e6, gen_s=gen)
                results[mode].append(r)
                print(
                    f"{minutes:>5g} min, {n / 1e6:.2f} M msgs, file {r['file_mb']:.0f} MB zstd "
                    f"(written in {gen:.0f} s), {label}: peak RSS {r['hwm_mb']:.0f} MB "
                    f"(ru_maxrss {r['maxrss_mb']:.0f} MB, baseline after imports "
                    f"{r['baseline_mb']:.0f} MB, output columns {r['output_mb']:.0f} MB), "
                    f"in {r['secs']:.1f} s = {n / r['secs'] / 1e6:.2f} M msg/s wall"
                )
                per_m = (r["hwm_mb"] - r["baseline_mb"]) / (n / 1e6)
                print(f"        {per_m:.1f} MB per million messages above the baseline")
        for mode in ("read", "stage"):
            _summarise(mode, results[mode])
    return 0


def _summarise(mode: str, results: list[dict]) -> None:
    """The linearity and the headroom of one mode's two sizes."""
    a, b = results
    ratio = b["hwm_mb"] / a["hwm_mb"]
    ratio_net = (b["hwm_mb"] - b["baseline_mb"]) / (a["hwm_mb"] - a["baseline_mb"])
    dur = b["minutes"] / a["minutes"]
    print(
        f"{mode}: peak ratio {b['minutes']:g}/{a['minutes']:g} min: {ratio:.2f} total, "
        f"{ratio_net:.2f} above baseline (duration ratio {dur:.2f}; equal means linear)"
    )
    longest = max(results, key=lambda r: r["minutes"])
    print(
        f"{mode}: headroom vs {LIMIT_MB:.0f} MB at {longest['minutes']:g} min: "
        f"{LIMIT_MB - longest['hwm_mb']:.0f} MB (peak is {longest['hwm_mb'] / LIMIT_MB:.0%} "
        "of the limit)"
    )


if __name__ == "__main__":
    raise SystemExit(main())
