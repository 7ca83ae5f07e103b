"""Benchmark: ingest of a zstd-chunked ROS 2 MCAP of noisy sensor_msgs/Imu, ours vs peers.

Why: ingest speed decides whether a campaign reprocesses in seconds or in tens of minutes
(mcap-ros2-support's own benchmark: ≈37 k msg/s with ``mcap_ros2``). All are timed in the same run on the
same file/payloads so the ratios are meaningful on any machine:

* ours, → canonical Parquet — what the ingest stage does for the IMU topic
  (:func:`pipeline.stages.ingest.imu_mcap_to_table`): BLAKE3 of the file (fed by the reader's
  own reads), decode, rotation into the body frame, Parquet write (the issue's "MCAP →
  canonical Parquet");
* ours   — :func:`pipeline.io.mcap.read_topic` end to end (open, index, decompress, CRC check,
  record walk, decode, sort) into numpy columns; once with all 37 Imu floats, once with
  ``fields=("stamp_ns", "angular_velocity", "linear_acceleration")`` (what ingest needs);
* mcap_ros2 — ``make_reader(...).iter_decoded_messages(log_time_order=False)`` with its
  ``DecoderFactory``, end to end, copying stamp + gyro + accel out of each message;
* rosbags — ``Typestore.deserialize_cdr`` on the already-extracted payloads (decode only; file
  reading not included, which flatters rosbags);
* bounds — zstd decompression alone, and decompression + the chunk CRC32, over the same chunks:
  no reader that decompresses and verifies can be faster than that on one core; plus the BLAKE3
  of the file, which the stage needs for provenance (and, for comparison, the SHA-256 it used
  before: see :mod:`pipeline.io.digest`).

Each is the best of several repeats, as many for the peers as for ours (a best of fewer runs
would be a slower best, flattering the ratios). The repeats are interleaved: each round runs
every case once, so ours and the peers sample the same stretch of the machine's speed. (Timed in
blocks, ours' seven runs fit in half a second and the peers' in tens of seconds: a slow phase of
a shared host could then hold all of ours and none of a peer's, and the ratio to rosbags spread
over ±8 % between runs.) Both wall time and process CPU time are measured; the ratios use CPU
time (single-threaded code, so CPU time = one core's work) because this machine is shared and
wall time includes waiting for a core. Targets (issue 4): ≥ 2 M msg/s, ≥ 50× mcap_ros2, ≥ 20×
rosbags.

Usage: ``python benchmarks/bench_mcap_ingest.py [--n 200000] [--repeat 7] [--peer-repeat 7]``
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

# One core, as Snakemake runs a one-thread job: an idle BLAS pool spinning after the frame
# rotation's matrix product would otherwise bill a second core to the process.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pipeline.io.digest import sha256_file, source_hash_file  # noqa: E402
from pipeline.io.mcap import Channel, read_topic, write_ros2_mcap  # noqa: E402
from pipeline.io.ros2 import cdr  # noqa: E402
from pipeline.io.tables import read_table  # noqa: E402
from pipeline.stages.ingest import imu_mcap_to_table  # noqa: E402

TOPIC = "/imu/data"
SCHEMA = "sensor_msgs/msg/Imu"


def make_imu(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """400 Hz IMU with clock jitter, a slowly weaving yaw, white noise on gyro and accel."""
    rng = np.random.default_rng(seed)
    t0 = 1_718_000_000_000_000_000
    stamp = t0 + np.arange(n, dtype=np.int64) * 2_500_000 + rng.integers(-20_000, 20_000, n)
    tt = (stamp - t0) * 1e-9
    yaw = 0.3 * np.sin(2 * np.pi * 0.05 * tt)
    quat = np.stack([np.zeros(n), np.zeros(n), np.sin(yaw / 2), np.cos(yaw / 2)], axis=1)
    gyro = np.stack(
        [
            rng.normal(0, 0.01, n),
            rng.normal(0, 0.01, n),
            0.3 * 2 * np.pi * 0.05 * np.cos(2 * np.pi * 0.05 * tt) + rng.normal(0, 0.005, n),
        ],
        axis=1,
    )
    acc = np.stack(
        [rng.normal(0, 0.2, n), rng.normal(0, 0.2, n), 9.80665 + rng.normal(0, 0.2, n)], axis=1
    )
    cov = np.tile(np.diag([1e-4, 1e-4, 1e-4]).ravel(), (n, 1))
    return {
        "stamp_ns": stamp,
        "orientation": quat,
        "orientation_covariance": cov,
        "angular_velocity": gyro,
        "angular_velocity_covariance": cov,
        "linear_acceleration": acc,
        "linear_acceleration_covariance": cov,
    }


def best_interleaved(cases: dict, rounds: dict[str, int]) -> dict[str, tuple[float, float]]:
    """(best wall seconds, best CPU seconds) of each case, over interleaved rounds.

    ``cases`` maps a name to ``fn`` or ``(fn, setup)`` (``setup`` runs untimed before each run);
    round ``r`` runs, in order, every case with ``rounds[name] > r``.
    """
    best = {name: (float("inf"), float("inf")) for name in cases}
    for r in range(max(rounds.values())):
        for name, case in cases.items():
            if rounds[name] <= r:
                continue
            fn, setup = case if isinstance(case, tuple) else (case, None)
            if setup is not None:
                setup()
            t, c = time.perf_counter(), time.process_time()
            fn()
            wall, cpu = time.perf_counter() - t, time.process_time() - c
            best[name] = (min(best[name][0], wall), min(best[name][1], cpu))
    return best


TARGET_RATE = 2_000_000
TARGET_VS_MCAP_ROS2 = 50.0
TARGET_VS_ROSBAGS = 20.0
FIELDS = ("stamp_ns", "angular_velocity", "linear_acceleration")


def _chunk_bounds(path: Path) -> tuple[Callable[[], None], Callable[[], None]]:
    """zstd alone and zstd + CRC32 over the file's chunks (same code path as ours), to time."""
    from pipeline.io.mcap.passes import _summary, crc32
    from pipeline.io.mcap.records import _Inflater, _parse_chunk

    summary = _summary(str(path), os.path.getsize(path))
    raws = []
    with open(path, "rb") as fh:
        for ci in summary.chunk_indexes:
            fh.seek(ci.chunk_start_offset)
            raws.append(fh.read(ci.chunk_length))
    parts = [_parse_chunk(memoryview(r)[9:]) for r in raws]
    inflate = _Inflater()

    def zstd_only() -> None:
        for comp, usize, _, rec in parts:
            inflate(comp, rec, usize)

    def zstd_crc() -> None:
        for comp, usize, _, rec in parts:
            crc32(inflate(comp, rec, usize))

    return zstd_only, zstd_crc


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=200_000, help="number of Imu messages")
    ap.add_argument("--repeat", type=int, default=7, help="best of this many runs (ours)")
    ap.add_argument("--peer-repeat", type=int, default=7, help="best of this many runs (peers)")
    args = ap.parse_args(argv)
    t_start = time.perf_counter()

    cols = make_imu(args.n)
    rows = cdr.encode(SCHEMA, frame_id="imu_link", **cols)
    log_time = cols["stamp_ns"] + 150_000  # recorder receives 150 µs later
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "imu.mcap"
        write_ros2_mcap(path, [Channel(TOPIC, SCHEMA, rows, log_time)], compression="zstd")
        size_mb = path.stat().st_size / 1e6
        print(f"file: {args.n} Imu msgs, {rows.shape[1]} B payloads, {size_mb:.1f} MB zstd")

        # ours
        res = read_topic(path, TOPIC)
        assert res.stats.messages_read == args.n and res.stats.fast_path and res.stats.crc_checked
        assert np.array_equal(res.columns["angular_velocity"], cols["angular_velocity"])
        sub = read_topic(path, TOPIC, fields=FIELDS)
        assert set(sub.columns) == set(FIELDS)
        assert np.array_equal(sub.columns["linear_acceleration"], cols["linear_acceleration"])
        del res, sub
        zstd_only, zstd_crc = _chunk_bounds(path)
        # What the ingest stage does for the IMU topic: hash the file (provenance, fed by the
        # same reads), decode the needed fields, rotate into the body frame, write the
        # canonical Parquet table. The previous repeat's output is removed untimed, as
        # Snakemake removes a job's outputs before running it.
        rot = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
        out_pq = Path(tmp) / "imu.parquet"
        opts = {"validate_crcs": True, "time_source": "header"}

        def ingest_to_parquet() -> None:
            imu_mcap_to_table(str(path), TOPIC, out_pq, opts, rot)

        ingest_to_parquet()
        got, meta = read_table(out_pq, "imu")
        assert np.array_equal(got["gyro_z"], -cols["angular_velocity"][:, 2])  # FLU → FRD
        assert meta["provenance"]["source_blake3"] == source_hash_file(path)

        # mcap_ros2, end to end
        from mcap.reader import make_reader
        from mcap_ros2.decoder import DecoderFactory

        def run_mcap_ros2() -> int:
            stamps, gyro, accel = [], [], []
            with open(path, "rb") as fh:
                reader = make_reader(fh, decoder_factories=[DecoderFactory()])
                for m in reader.iter_decoded_messages(topics=[TOPIC], log_time_order=False):
                    d = m.decoded_message
                    stamps.append(d.header.stamp.sec * 1_000_000_000 + d.header.stamp.nanosec)
                    w, a = d.angular_velocity, d.linear_acceleration
                    gyro.append((w.x, w.y, w.z))
                    accel.append((a.x, a.y, a.z))
            return len(stamps)

        # rosbags, decode only over the same payloads
        from rosbags.typesys import Stores, get_typestore

        store = get_typestore(Stores.ROS2_HUMBLE)
        payloads = cdr.rows_to_payloads(rows)

        def run_rosbags() -> int:
            out = []
            for p in payloads:
                m = store.deserialize_cdr(p, SCHEMA)
                out.append(m.angular_velocity.z)
            return len(out)

        cases = {
            "pq": (ingest_to_parquet, lambda: out_pq.unlink()),
            "all": lambda: read_topic(path, TOPIC),
            "sel": lambda: read_topic(path, TOPIC, fields=FIELDS),
            "zstd": zstd_only,
            "zcrc": zstd_crc,
            "b3": lambda: source_hash_file(path),
            "sha": lambda: sha256_file(path),
            "peer": run_mcap_ros2,
            "rb": run_rosbags,
        }
        rounds = {k: args.peer_repeat if k in ("peer", "rb") else args.repeat for k in cases}
        t = best_interleaved(cases, rounds)
        t_pq, t_all, t_sel, t_zstd, t_zcrc = (t[k] for k in ("pq", "all", "sel", "zstd", "zcrc"))
        t_b3, t_sha, t_peer, t_rb = (t[k] for k in ("b3", "sha", "peer", "rb"))

    n = args.n
    table = [
        ("ours, ingest → canonical imu.parquet", t_pq),
        ("ours, all columns (e2e)", t_all),
        ("ours, fields=stamp+gyro+accel (e2e)", t_sel),
        ("bound: zstd decompression only", t_zstd),
        ("bound: zstd + chunk CRC32", t_zcrc),
        ("mcap_ros2 iter_decoded_messages (e2e)", t_peer),
        ("rosbags deserialize_cdr (decode only)", t_rb),
    ]
    print(f"{'':<40} {'msg/s (CPU)':>14} {'msg/s (wall)':>14}")
    for label, (wall, cpu) in table:
        print(f"{label:<40} {n / cpu:>14,.0f} {n / wall:>14,.0f}")
    runs = (("→ canonical Parquet", t_pq), ("all columns", t_all), ("fields", t_sel))
    for label, (_, cpu) in runs:
        rate = n / cpu
        print(
            f"ours ({label}): {rate / TARGET_RATE:.2f}x the 2 M msg/s target; "
            f"{t_peer[1] / cpu:.1f}x mcap_ros2 (target {TARGET_VS_MCAP_ROS2:.0f}x → "
            f"{t_peer[1] / cpu / TARGET_VS_MCAP_ROS2:.2f}); "
            f"{t_rb[1] / cpu:.1f}x rosbags (target {TARGET_VS_ROSBAGS:.0f}x → "
            f"{t_rb[1] / cpu / TARGET_VS_ROSBAGS:.2f})"
        )
    share = t_zcrc[1] / t_sel[1]
    print(f"zstd + CRC are {share:.0%} of ours (fields); ceiling {n / t_zcrc[1]:,.0f} msg/s")
    # The stage cannot skip decompression, the CRC check or the provenance hash of its input:
    # their sum bounds it whatever the decoder and the Parquet writer cost.
    floor = t_zcrc[1] + t_b3[1]
    print(
        f"BLAKE3 of the file {t_b3[1] / n * 1e9:.0f} ns/msg (SHA-256: {t_sha[1] / n * 1e9:.0f}); "
        f"zstd + CRC + BLAKE3 alone {floor / n * 1e9:.0f} ns/msg, i.e. no stage can beat "
        f"{n / floor:,.0f} msg/s = {t_rb[1] / floor:.1f}x rosbags; ours (→ canonical Parquet) "
        f"spends {t_pq[1] / n * 1e9:.0f} ns/msg, {(t_pq[1] - floor) / n * 1e9:.0f} above that"
    )
    # What the hash choice is worth: the same stage with SHA-256 would pay the difference.
    with_sha = t_pq[1] + t_sha[1] - t_b3[1]
    print(
        f"with SHA-256 as the provenance hash the stage would spend ≈ {with_sha / n * 1e9:.0f} "
        f"ns/msg: ≈ {t_rb[1] / with_sha:.1f}x rosbags"
    )
    print(f"benchmark wall time {time.perf_counter() - t_start:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
