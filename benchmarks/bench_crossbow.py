"""Throughput of :func:`pipeline.io.crossbow.decode_crossbow` on a noisy synthetic capture.

Run: ``python benchmarks/bench_crossbow.py [n_packets]`` (default 2,000,000).

The capture mimics a 100 Hz IMU at rest-ish (gyro noise around zero, so many 0xFF high bytes
inside the data) with ~3 % of packets disturbed: ASCII acks / version strings inserted, bytes
deleted, bytes flipped, random garbage. It is compared with a straightforward pure-Python
byte-by-byte parser implementing the same selection rule, run on a slice and scaled.
"""

from __future__ import annotations

import statistics
import sys
import time

import numpy as np

from pipeline.io.crossbow import decode_crossbow, encode_crossbow, timer_for_times

TARGET_PPS = 10_000_000


def make_capture(n: int, noise_frac: float = 0.03, seed: int = 1) -> tuple[bytes, int]:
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
    prev = 0
    junk = [b"C", b"H", b"R", b"DMU-6X Version 2.0$"]
    for k in hit.tolist():
        o = k * 18
        pieces.append(clean[prev:o].tobytes())
        pkt = bytearray(clean[o : o + 18].tobytes())
        kind = rng.integers(4)
        if kind == 0:  # insertion before the packet
            pieces.append(junk[rng.integers(len(junk))])
            pieces.append(bytes(pkt))
        elif kind == 1:  # delete a byte (packet lost)
            del pkt[rng.integers(18)]
            pieces.append(bytes(pkt))
        elif kind == 2:  # flip a byte (packet lost)
            pkt[rng.integers(18)] ^= 1 << int(rng.integers(8))
            pieces.append(bytes(pkt))
        else:  # random garbage
            pieces.append(rng.integers(0, 256, rng.integers(1, 40), dtype=np.uint8).tobytes())
            pieces.append(bytes(pkt))
        prev = o + 18
    pieces.append(clean[prev:].tobytes())
    return b"".join(pieces), n


def reference_parse(data: bytes, accept_isolated: bool = False) -> list[int]:
    """Slow byte-by-byte implementation of the documented selection rule (the speed baseline)."""
    n = len(data)

    def valid(i: int) -> bool:
        return (
            0 <= i
            and i + 18 <= n
            and data[i] == 0xFF
            and (sum(data[i + 1 : i + 17]) & 0xFF) == data[i + 17]
        )

    def step(i: int) -> int:  # timer ticks from the packet at i to the one at i + 18
        return ((data[i + 15] << 8 | data[i + 16]) - (data[i + 33] << 8 | data[i + 34])) & 0xFFFF

    steps = [step(i) for i in range(n) if valid(i) and valid(i + 18)]
    med = float(statistics.median(steps)) if steps else 0.0
    if steps and sum(abs(x - med) <= 0.25 * med for x in steps) < 0.9 * len(steps):
        med = 0.0

    def link_ok(i: int) -> bool:
        return med <= 0 or abs(step(i) - med) <= 0.25 * med

    def plausible_after(a: int, c: int) -> bool:
        if med <= 0:
            return True
        if a < 0:  # start of capture: test forwards against the next valid candidate
            nxt = next((k for k in range(c + 18, n - 17) if valid(k)), None)
            if nxt is None:
                return True
            a, c = c, nxt
        d = ((data[a + 15] << 8 | data[a + 16]) - (data[c + 15] << 8 | data[c + 16])) & 0xFFFF
        jmax = min(-(-(c - a - 18) // 18) + 1, 1 + 65536 // med)
        return any(
            abs((d - j * med + 32768) % 65536 - 32768) <= 0.25 * med
            for j in range(1, int(jmax) + 1)
        )

    def supported(i: int) -> bool:
        j = i + 18
        return (
            (valid(j) and link_ok(i))
            or (valid(i - 18) and link_ok(i - 18))
            or j == n
            or (j < n and data[j] == 0xFF and j + 18 > n)
        )

    out: list[int] = []
    pos = 0
    while pos + 18 <= n:
        # plausible continuation of the packet just accepted: always taken
        if out and pos == out[-1] + 18 and valid(pos) and link_ok(pos - 18):
            out.append(pos)
            pos += 18
            continue
        c = pos
        while c + 18 <= n and not valid(c):
            c += 1
        if c + 18 > n:
            break
        if not supported(c):
            for c2 in range(c + 1, min(c + 18, n - 17)):
                if valid(c2) and supported(c2):
                    c = c2
                    break
            else:
                if not accept_isolated and not plausible_after(out[-1] if out else -1, c):
                    pos = c + 1
                    continue
        out.append(c)
        pos = c + 18
    return out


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
        data, _ = make_capture(n, noise_frac=frac)
        print(f"capture: {n:,} packets, {frac:.1%} of them disturbed, {len(data):,} bytes")
        best, med, cpu, cap = _time(data)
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
