"""Packet selection (resynchronisation) in a raw Crossbow IMU300CC capture: which 0xFF bytes
start real packets. Used by the decoder, :mod:`pipeline.io.crossbow` (packet format there).

Packet selection rule (resynchronisation)
-----------------------------------------
A *candidate* is an offset ``i`` with ``buf[i] == 0xFF`` and at least 17 bytes after it; it is
*valid* when its checksum matches. 0xFF occurs inside data, so about 1 in 256 internal 0xFF
bytes is a valid-looking false positive. Two valid candidates ``c`` and ``c + 18`` form a
*link* when the timer step between them is within ±25 % of the median step over all such pairs
(the timer check is dropped when fewer than 90 % of pairs pass it, i.e. irregular spacing). A
valid candidate ``c`` is *supported* when any of:

* it has a link to ``c + 18`` (forward) or from ``c − 18`` (backward);
* the packet ends the buffer exactly (``c + 18 == len(buf)``);
* a truncated packet header (0xFF with fewer than 17 bytes after it) sits at ``c + 18``.

Greedy scan. After accepting ``a``, if ``a`` links to ``a + 18``, accept ``a + 18`` (a chain is
followed without further search) — unless ``a + 18`` has no forward link while a valid candidate
``c'`` overlapping it (``a + 18 < c' < a + 36``) links forward to ``c' + 18`` with a timer step
closer to the median than that of ``a → a + 18``: then accept the first such ``c'``. Otherwise
set ``pos = a + 18`` (``pos = 0`` at the start) and let ``c`` be the first valid candidate with
``c >= pos``: if ``c`` is supported, accept it; otherwise, if a supported valid candidate ``c'``
exists with ``c < c' < c + 18`` (overlapping ``c``), accept the first such ``c'`` — unless
``c``'s timer step from the previously accepted packet is closer to a multiple of the median
(the ``j`` of the isolated test below) than the steps of ``c'``'s links are to the median (a
``c'`` supported only by the end of the buffer has no timer evidence): then accept ``c``;
otherwise ``c`` is *isolated*. With ``accept_isolated=True`` accept it. With
``accept_isolated=False`` (default) accept it only if its timer step from the previously
accepted packet ``a`` is within ±25 % of ``j`` × median for some ``j`` in ``1 .. ceil(h / 18) +
1`` (``h`` = bytes between them, so ``j − 1`` packets may be missing), or if the timer check is
off; otherwise reject it and continue the scan at ``c + 1``. Before any accepted packet the same
test is made forwards, against the next *supported* valid candidate at or after ``c + 18`` (if
there is none, ``c`` is accepted).

Why the refinements over "chained beats isolated": (1) a false positive one byte into a real
packet is chained whenever a 1-byte ack follows that packet; its "timer" is shifted data, so the
timer check rejects the link. (1b) Junk after a packet can start a false positive (its checksum
matches once in 256) whose shifted-data "timer" passes the ±25 % check by chance (about 1 in
10): it chains back to the packet before the junk and would hide the real packet it overlaps,
which chains on forwards. The mirror case (junk *before* a packet, a false positive starting in
the packet before and chaining forwards into the real one), and a real packet isolated by
damage on both sides against an overlapping false positive with a chance link, look alike by
links alone; the timer tells them apart: a real unit's steps sit within a few ticks of the
median (or of a multiple of it across a hole), a chance link anywhere in ±25 %. (These cases
were found by the hypothesis fuzz test; on the 3 %-disturbed benchmark capture they cut the
intact packets missed from 16 to 6 and the false packets accepted from 19 to 9 in 1.97 M.)
(2) A damaged packet (one byte lost) still checksums once in 256 and would be accepted as an
isolated packet with wrong values; its "timer" is then usually implausible. The cost is an
occasional genuine packet lost when both neighbours are damaged and its timer step is irregular
— set ``accept_isolated=True`` to get the brief's plain rule. Known residual risk: a packet
that lost its *checksum or timer-low byte* can still pass (the next header 0xFF stands in for
the checksum, 1/256); its gyro/accel/temperature values are intact, but its timer low byte may
be wrong by < 256 ticks (0.2 ms). And a capture of only a few packets gives the timer no
median to trust: links alone then decide, and a false positive chained to a neighbour can
replace the real packet it overlaps.

Implementation: all checksums are computed at once (16-byte window sums by pairwise doubling in
uint8 arithmetic, which wraps mod 256 for free, processed in cache-sized chunks). The greedy scan
is sequential by nature, so it is compiled (numba): one mask look-up and one timer check per
packet on a chain, a search over the few valid candidates only at discontinuities.
"""

from __future__ import annotations

import numpy as np

from pipeline.jit import numba

PACKET_LEN = 18
HEADER = 0xFF
TIMER_MOD = 65536  # the timer counts down and wraps every 65536 ticks (≈ 51.8 ms)
_CHUNK = 1 << 16  # bytes per chunk in the checksum pass; ~64 KiB keeps all temporaries in L2
_LINK_TOL = 0.25  # a chain link supports a candidate if its timer step is within ±25 % of median


# --------------------------------------------------------------------------------------------
# Checksums and packet selection
# --------------------------------------------------------------------------------------------


def _valid_mask(b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mask and sorted offsets of *valid* candidates (header 0xFF and matching checksum).

    The mask has length ``len(b) - 17 + 18``: the last 18 entries are False padding so that
    ``mask[i ± 18]`` look-ups need no bounds checks (negative indices land in the padding too).
    """
    n = b.size
    nc = n - (PACKET_LEN - 1)
    out = np.zeros(max(nc, 0) + PACKET_LEN, dtype=bool)
    if nc <= 0:
        return out, np.zeros(0, np.int64)
    found: list[np.ndarray] = []
    ch = _CHUNK
    s2 = np.empty(ch + 16, np.uint8)
    s4 = np.empty(ch + 16, np.uint8)
    s8 = np.empty(ch + 16, np.uint8)
    s16 = np.empty(ch, np.uint8)
    ok = np.empty(ch, bool)
    for s in range(0, nc, ch):
        e = min(s + ch, nc)
        m = e - s
        x = b[s + 1 : e + 16]  # bytes 1..16 of every candidate in this chunk
        # Window sums by doubling; uint8 overflow is exactly the mod-256 the checksum wants.
        np.add(x[: m + 14], x[1 : m + 15], out=s2[: m + 14])
        np.add(s2[: m + 12], s2[2 : m + 14], out=s4[: m + 12])
        np.add(s4[: m + 8], s4[4 : m + 12], out=s8[: m + 8])
        np.add(s8[:m], s8[8 : m + 8], out=s16[:m])
        np.equal(s16[:m], b[s + 17 : e + 17], out=ok[:m])
        seg = out[s:e]
        np.equal(b[s:e], HEADER, out=seg)
        np.logical_and(seg, ok[:m], out=seg)
        # flatnonzero while the chunk is still in cache is ~2x faster than one pass at the end
        found.append(np.flatnonzero(seg) + s)
    return out, np.concatenate(found)


@numba.njit(cache=True, nogil=True)
def _link_dev(b: np.ndarray, i: int, med: float) -> float:
    """Distance in ticks of the timer step from the packet at i to the one at i + 18 from the
    median (0 when the timer check is off)."""
    if med <= 0.0:
        return 0.0
    t0 = (np.int64(b[i + 15]) << 8) | np.int64(b[i + 16])
    t1 = (np.int64(b[i + 33]) << 8) | np.int64(b[i + 34])
    return abs(((t0 - t1) & (TIMER_MOD - 1)) - med)


@numba.njit(cache=True, nogil=True)
def _link_ok(b: np.ndarray, i: int, med: float) -> bool:
    """Timer step from the packet at i to the one at i + 18 within ±25 % of the median."""
    return med <= 0.0 or _link_dev(b, i, med) <= _LINK_TOL * med


@numba.njit(cache=True, nogil=True)
def _support_dev(b: np.ndarray, vm: np.ndarray, c: int, med: float) -> float:
    """How close the timer evidence of candidate c's links is: the smallest distance from the
    median of their steps; inf without a link (then only the end of the buffer can support c:
    no timer evidence, so any plausible timer step of a rival is closer)."""
    best = np.inf
    if vm[c + PACKET_LEN] and _link_ok(b, c, med):  # vm is False-padded past the last candidate
        best = _link_dev(b, c, med)
    if c >= PACKET_LEN and vm[c - PACKET_LEN] and _link_ok(b, c - PACKET_LEN, med):
        best = min(best, _link_dev(b, c - PACKET_LEN, med))
    return best


@numba.njit(cache=True, nogil=True)
def _supported(b: np.ndarray, vm: np.ndarray, c: int, med: float) -> bool:
    """The support rule of the module docstring for the valid candidate at c."""
    if _support_dev(b, vm, c, med) < np.inf:  # a link forward or backward
        return True
    n = b.size
    j = c + PACKET_LEN
    return j == n or (j < n and b[j] == HEADER and j + PACKET_LEN > n)


@numba.njit(cache=True, nogil=True)
def _after_dev(b: np.ndarray, a: int, c: int, med: float) -> float:
    """Distance in ticks of the timer step from packet a to candidate c from the nearest j ×
    median, over the j that fit the bytes between them (med > 0)."""
    ta = (np.int64(b[a + 15]) << 8) | np.int64(b[a + 16])
    tc = (np.int64(b[c + 15]) << 8) | np.int64(b[c + 16])
    d = float((ta - tc) & (TIMER_MOD - 1))
    # j − 1 packets may be missing in a hole of c − a − 18 bytes; beyond one wrap j is moot.
    jmax = min(-(-(c - a - PACKET_LEN) // PACKET_LEN) + 1, 1 + int(TIMER_MOD // med))
    best = np.inf
    for j in range(1, jmax + 1):
        # distance of the step from j × median, modulo one wrap (numba's % is Python's)
        best = min(best, abs((d - j * med + TIMER_MOD / 2) % TIMER_MOD - TIMER_MOD / 2))
    return best


@numba.njit(cache=True, nogil=True)
def _plausible_after(
    b: np.ndarray, vm: np.ndarray, V: np.ndarray, a: int, c: int, med: float
) -> bool:
    """Is the isolated candidate c consistent with the timer of the previous accepted packet a
    (or, before any, of the next supported valid candidate at or after c + 18; none: accept)?"""
    if med <= 0.0:
        return True
    if a < 0:
        # Not merely the next valid candidate: junk after the first packet may hold a false one.
        k = np.searchsorted(V, c + PACKET_LEN)
        while k < V.size and not _supported(b, vm, V[k], med):
            k += 1
        if k >= V.size:
            return True
        a, c = c, V[k]
    return _after_dev(b, a, c, med) <= _LINK_TOL * med


@numba.njit(cache=True, nogil=True)
def _median_of_counts(counts: np.ndarray, n: int) -> float:
    """``float(np.median(x))`` of the n values whose histogram over 0 … 65535 is ``counts``:
    the mean of the values of rank (n − 1) // 2 and n // 2, found by counting (no sort)."""
    r_lo, r_hi = (n - 1) // 2, n // 2
    lo = -1
    cum = 0
    for v in range(counts.size):
        cum += counts[v]
        if lo < 0 and cum > r_lo:
            lo = v
        if cum > r_hi:
            return (lo + v) / 2.0
    return float(lo)


@numba.njit(cache=True, nogil=True)
def _link_median(b: np.ndarray, vm: np.ndarray, V: np.ndarray) -> float:
    """Median timer step over all chained pairs (valid candidates c and c + 18), by counting;
    0 when there are none, or when fewer than 90 % of them lie within ±25 % of it: the unit's
    spacing is then irregular, the timer no evidence, and links need only checksums."""
    counts = np.zeros(TIMER_MOD, np.int64)
    n = 0
    for i in range(V.size):
        c = V[i]
        if vm[c + PACKET_LEN]:
            t0 = (np.int64(b[c + 15]) << 8) | np.int64(b[c + 16])
            t1 = (np.int64(b[c + 33]) << 8) | np.int64(b[c + 34])
            counts[(t0 - t1) & (TIMER_MOD - 1)] += 1
            n += 1
    if n == 0:
        return 0.0
    med = _median_of_counts(counts, n)
    inside = 0
    for v in range(TIMER_MOD):
        if abs(v - med) <= _LINK_TOL * med:
            inside += counts[v]
    return med if inside >= 0.9 * n else 0.0


@numba.njit(cache=True, nogil=True)
def _greedy_scan(
    b: np.ndarray, vm: np.ndarray, V: np.ndarray, med: float, accept_isolated: bool, out: np.ndarray
) -> int:
    """The greedy scan of the module docstring: the accepted offsets into ``out[:count]``.

    One step per accepted packet on a chain (a mask look-up and a timer check), a search over
    the valid candidates only at discontinuities. ``tests/test_crossbow.py`` holds the same rule
    as a byte-by-byte oracle.
    """
    n = b.size
    nv = V.size
    m = 0
    pos = 0
    vi = 0
    last = -1
    # The packet accepted last links to pos (18 bytes past it). Carried from step to step, so a
    # chain costs one mask look-up and one timer check per packet.
    linked = False
    while pos + PACKET_LEN <= n:
        if linked:
            c = pos
            linked = vm[pos + PACKET_LEN] and _link_ok(b, pos, med)
            if not linked:
                # The chain ends at pos: an overlapping candidate that goes on, by a closer timer
                # step than the one into pos, is the real packet.
                dev = _link_dev(b, pos - PACKET_LEN, med)
                k = np.searchsorted(V, pos + 1)
                while k < nv and V[k] < pos + PACKET_LEN:
                    q = V[k]
                    if vm[q + PACKET_LEN] and _link_ok(b, q, med) and _link_dev(b, q, med) < dev:
                        c = q
                        linked = True
                        break
                    k += 1
            out[m] = c
            m += 1
            last = c
            pos = c + PACKET_LEN
            continue
        while vi < nv and V[vi] < pos:
            vi += 1
        if vi >= nv:
            break
        c = V[vi]
        if not _supported(b, vm, c, med):
            alt = -1
            k = vi + 1
            while k < nv and V[k] < c + PACKET_LEN:  # an overlapping supported candidate wins
                if _supported(b, vm, V[k], med):
                    alt = V[k]
                    break
                k += 1
            if alt >= 0:
                # ... unless c follows the last packet's timer more closely than alt's link.
                keep = last >= 0 and med > 0.0
                if not (keep and _after_dev(b, last, c, med) < _support_dev(b, vm, alt, med)):
                    c = alt
            elif not accept_isolated and not _plausible_after(b, vm, V, last, c, med):
                pos = c + 1
                continue
        out[m] = c
        m += 1
        last = c
        pos = c + PACKET_LEN
        linked = vm[pos] and _link_ok(b, c, med)
    return m


def _select_packets(
    b: np.ndarray, vm: np.ndarray, V: np.ndarray, accept_isolated: bool = False
) -> np.ndarray:
    """Offsets (int64, increasing) of the packets accepted under the module's selection rule."""
    if V.size == 0:
        return np.zeros(0, np.int64)
    # Median timer step over chained pairs: a chain link only counts as support when its timer
    # step is plausible. Without this, a false positive one byte into a real packet is
    # "chained" whenever a 1-byte ack follows that packet, and would beat the real packet.
    med = _link_median(b, vm, V)
    out = np.empty(V.size, np.int64)
    return out[: _greedy_scan(b, vm, V, med, accept_isolated, out)]
