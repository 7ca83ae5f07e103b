"""The Crossbow packet selection rule written out byte by byte: slow, and plain to read.

:func:`pipeline.io.crossbow.decode_crossbow` implements the rule of its module docstring with
vectorised checksums and a compiled greedy scan. This is the same rule as a direct transcription,
with no shared code: the oracle the tests compare the decoder with, and the pure-Python speed
baseline of ``benchmarks/bench_crossbow.py``. The pipeline never calls it, so it lives with the
tests.
"""

from __future__ import annotations

import statistics

__all__ = ["reference_parse", "timer_median"]


def _valid(data: bytes, i: int) -> bool:
    return (
        0 <= i
        and i + 18 <= len(data)
        and data[i] == 0xFF
        and (sum(data[i + 1 : i + 17]) & 0xFF) == data[i + 17]
    )


def _step(data: bytes, i: int) -> int:  # timer ticks from the packet at i to the one at i + 18
    return ((data[i + 15] << 8 | data[i + 16]) - (data[i + 33] << 8 | data[i + 34])) & 0xFFFF


def timer_median(data: bytes) -> float:
    """The median timer step over all pairs of valid candidates 18 bytes apart, or 0 when fewer
    than 90 % of the pairs lie within ±25 % of it (the timer check is then off: every pair is a
    link, and links alone decide)."""
    steps = [_step(data, i) for i in range(len(data)) if _valid(data, i) and _valid(data, i + 18)]
    med = float(statistics.median(steps)) if steps else 0.0
    if steps and sum(abs(x - med) <= 0.25 * med for x in steps) < 0.9 * len(steps):
        med = 0.0
    return med


def reference_parse(data: bytes, accept_isolated: bool = False) -> list[int]:
    """Offsets of the packets the selection rule accepts, found byte by byte (slow)."""
    n = len(data)
    med = timer_median(data)

    def valid(i: int) -> bool:
        return _valid(data, i)

    def step(i: int) -> int:
        return _step(data, i)

    def dev(i: int) -> float:  # how far the step from i to i + 18 is from the median
        return abs(step(i) - med) if med > 0 else 0.0

    def link_ok(i: int) -> bool:
        return med <= 0 or dev(i) <= 0.25 * med

    def after_dev(a: int, c: int) -> float:  # step a → c from the nearest j × median
        d = ((data[a + 15] << 8 | data[a + 16]) - (data[c + 15] << 8 | data[c + 16])) & 0xFFFF
        jmax = min(-(-(c - a - 18) // 18) + 1, 1 + 65536 // med)
        return min(abs((d - j * med + 32768) % 65536 - 32768) for j in range(1, int(jmax) + 1))

    def plausible_after(a: int, c: int) -> bool:
        if med <= 0:
            return True
        if a < 0:  # start of capture: test forwards against the next supported candidate
            nxt = next((k for k in range(c + 18, n - 17) if valid(k) and supported(k)), None)
            if nxt is None:
                return True
            a, c = c, nxt
        return after_dev(a, c) <= 0.25 * med

    def support_dev(i: int) -> float:  # the closest of the links that support i (none: inf)
        devs = [dev(i)] if valid(i + 18) and link_ok(i) else []
        devs += [dev(i - 18)] if valid(i - 18) and link_ok(i - 18) else []
        return min(devs) if devs else float("inf")

    def supported(i: int) -> bool:  # a link forward or backward, or the end of the buffer
        j = i + 18
        return support_dev(i) < float("inf") or j == n or (j < n and data[j] == 0xFF and j + 18 > n)

    out: list[int] = []
    pos = 0
    while pos + 18 <= n:
        # plausible continuation of the packet just accepted: always taken
        if out and pos == out[-1] + 18 and valid(pos) and link_ok(pos - 18):
            c = pos
            if not (valid(pos + 18) and link_ok(pos)):  # the chain ends: does an overlap go on?
                for c2 in range(pos + 1, min(pos + 18, n - 17)):
                    if valid(c2) and valid(c2 + 18) and link_ok(c2) and dev(c2) < dev(pos - 18):
                        c = c2
                        break
            out.append(c)
            pos = c + 18
            continue
        c = pos
        while c + 18 <= n and not valid(c):
            c += 1
        if c + 18 > n:
            break
        if not supported(c):
            for c2 in range(c + 1, min(c + 18, n - 17)):
                if valid(c2) and supported(c2):
                    if not (out and med > 0 and after_dev(out[-1], c) < support_dev(c2)):
                        c = c2
                    break
            else:
                if not accept_isolated and not plausible_after(out[-1] if out else -1, c):
                    pos = c + 1
                    continue
        out.append(c)
        pos = c + 18
    return out
