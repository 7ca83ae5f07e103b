"""Throughput of :func:`pipeline.io.crossbow.decode_crossbow` on a noisy synthetic capture.

Run: ``python benchmarks/bench_crossbow.py [n_packets]`` (default 2,000,000).

The capture mimics a 100 Hz IMU at rest-ish (gyro noise around zero, so many 0xFF high bytes
inside the data) with ~3 % of packets disturbed: ASCII acks / version strings inserted, bytes
deleted, bytes flipped, random garbage. It is compared with a straightforward pure-Python
byte-by-byte parser implementing the same selection rule, run on a slice and scaled.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from pipeline.io.crossbow import decode_crossbow, encode_crossbow, timer_for_times

# The pure-Python oracle lives with the tests (the pipeline never calls it).
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from _crossbow_reference import reference_parse

TARGET_PPS = 10_000_000


def make_capture(n: int, noise_frac: float = 0.03, seed: int = 1) -> tuple[bytes, np.ndarray]:
    """A capture of ``n`` packets with ``noise_frac`` of them disturbed, and the byte offsets of
    the packets that came through intact (the ones a decoder must find)."""
    rng = np.random.default_rng(seed)
    g = rng.normal(0, 30, (n, 3)).astype(np.int16)
    a = np.column_stack(
        [rng.normal(0, 50, n), rng.normal(0, 50, n), rng.normal(-10923, 50, n)]
    ).astype(np.int16)
    temp = np.full(n, 2048, np.uint16)
    timer = timer_for_times(np.arange(n) * 0.01)
    clean = np.frombuffer(encode_crossbow(g, a, temp, timer), np.uint8)
    # Disturb a random ~noise_frac of packets; build the output as a list of slices (fast).
    hit = np.sort(rng.choice(n, size=int(n * noise_frac), replace=False))
    pieces: list[bytes] = []
    ins = np.zeros(n, np.int64)  # junk bytes inserted just before packet k
    dels = np.zeros(n, np.int64)  # bytes deleted from packet k (it is lost)
    lost = np.zeros(n, bool)
    prev = 0
    junk = [b"C", b"H", b"R", b"DMU-6X Version 2.0$"]
    for k in hit.tolist():
        o = k * 18
        pieces.append(clean[prev:o].tobytes())
        pkt = bytearray(clean[o : o + 18].tobytes())
        kind = rng.integers(4)
        if kind == 0:  # insertion before the packet
            j = junk[rng.integers(len(junk))]
            pieces.append(j)
            ins[k] = len(j)
        elif kind == 1:  # delete a byte (packet lost)
            del pkt[rng.integers(18)]
            dels[k] = 1
            lost[k] = True
        elif kind == 2:  # flip a byte (packet lost)
            pkt[rng.integers(18)] ^= 1 << int(rng.integers(8))
            lost[k] = True
        else:  # random garbage
            g_ = rng.integers(0, 256, rng.integers(1, 40), dtype=np.uint8).tobytes()
            pieces.append(g_)
            ins[k] = len(g_)
        pieces.append(bytes(pkt))
        prev = o + 18
    pieces.append(clean[prev:].tobytes())
    # Junk before packet k moves k itself; a byte deleted from an earlier packet moves it back.
    offsets = np.arange(n, dtype=np.int64) * 18 + np.cumsum(ins) - (np.cumsum(dels) - dels)
    return b"".join(pieces), offsets[~lost]


def _time(data: bytes, repeats: int = 7) -> tuple[float, float, float, object]:
    """(best wall s, median wall s, best CPU s, capture). CPU time is the one-core figure on a
    shared machine (wall time there includes waiting for a core)."""
    decode_crossbow(data[: 18 * 1000])  # warm-up (imports, allocator)
    times, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        cap = decode_crossbow(data)
        times.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return min(times), float(np.median(times)), min(cpu), cap


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 2_000_000
    for frac in (0.03, 0.001):
        data, intact = make_capture(n, noise_frac=frac)
        print(f"capture: {n:,} packets, {frac:.1%} of them disturbed, {len(data):,} bytes")
        best, med, cpu, cap = _time(data)
        found = np.isin(intact, cap.byte_offset).sum()
        false = len(cap) - np.isin(cap.byte_offset, intact).sum()
        print(
            f"  selection: {found:,} of the {len(intact):,} intact packets found "
            f"({len(intact) - found:,} missed); {false:,} accepted packets are not intact ones"
        )
        pps = len(cap) / best
        pps_cpu = len(cap) / cpu
        st = cap.stats
        print(
            f"  decoded {len(cap):,} packets; resyncs {st.resyncs:,}, checksum failures "
            f"{st.checksum_failures:,}, bytes skipped {st.bytes_skipped:,}, gaps {len(st.gaps):,}"
        )
        print(f"  numpy decoder: best {best * 1e3:.1f} ms, median {med * 1e3:.1f} ms")
        print(
            f"  wall: {pps / 1e6:.2f} M packets/s = {pps / TARGET_PPS:.2f} x the 10 M packets/s target"
        )
        print(
            f"  CPU:  {pps_cpu / 1e6:.2f} M packets/s = {pps_cpu / TARGET_PPS:.2f} x the target "
            f"(best {cpu * 1e3:.1f} ms CPU)"
        )
        sl = data[: 18 * 20_000]
        t0 = time.perf_counter()
        ref = reference_parse(sl)
        ref_pps = len(ref) / (time.perf_counter() - t0)
        same = decode_crossbow(sl).byte_offset.tolist() == ref
        print(f"  pure-Python reference (first {len(sl):,} bytes): {ref_pps / 1e3:.1f} k packets/s")
        print(f"  speed-up {pps / ref_pps:.0f}x; identical packets on the slice: {same}")


if __name__ == "__main__":
    main()
