"""Decoder (and test encoder) for raw serial captures of a Crossbow IMU300CC-100.

Protocol: the legacy Crossbow "0xFF" protocol, scaled-sensor (``c``) or voltage (``r``) mode, as
summarised in ``/work/shared/reference/crossbow-imu300cc.md`` §2–§4a/4b. One packet is 18 bytes::

    0      header 0xFF
    1..12  gyro x, y, z; accel x, y, z  -- big-endian int16 (scaled) / uint16 (voltage)
    13..14 temperature sensor voltage    -- big-endian uint16
    15..16 timer, counts DOWN, 0.79 µs/tick, wraps every 65536 ticks (≈ 51.8 ms)
    17     checksum = (sum of bytes 1..16) mod 256

Values are returned in SI units in the **sensor** frame as the IMU labels its axes (rad/s, m/s²);
the mounting rotation into the body frame is applied elsewhere (see :mod:`pipeline.frames`).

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
followed without further search). Otherwise set ``pos = a + 18`` (``pos = 0`` at the start) and
let ``c`` be the first valid candidate with ``c >= pos``: if ``c`` is supported, accept it;
otherwise, if a supported valid candidate ``c'`` exists with ``c < c' < c + 18`` (overlapping
``c``), accept the first such ``c'``; otherwise ``c`` is *isolated*. With
``accept_isolated=True`` accept it. With ``accept_isolated=False`` (default) accept it only if
its timer step from the previously accepted packet ``a`` is within ±25 % of ``j`` × median for
some ``j`` in ``1 .. ceil(h / 18) + 1`` (``h`` = bytes between them, so ``j − 1`` packets may
be missing), or if the timer check is off; otherwise reject it and continue the scan at
``c + 1``. Before any accepted packet the same test is made forwards, against the next valid
candidate at or after ``c + 18`` (if there is none, ``c`` is accepted).

Why the two refinements over "chained beats isolated": (1) a false positive one byte into a
real packet is chained whenever a 1-byte ack follows that packet; its "timer" is shifted data,
so the timer check rejects the link. (2) A damaged packet (one byte lost) still checksums once
in 256 and would be accepted as an isolated packet with wrong values; its "timer" is then
usually implausible. The cost is an occasional genuine packet lost when both neighbours are
damaged and its timer step is irregular — set ``accept_isolated=True`` to get the brief's
plain rule. Known residual
risk: a packet that lost its *checksum or timer-low byte* can still pass (the next header 0xFF
stands in for the checksum, 1/256); its gyro/accel/temperature values are intact, but its timer
low byte may be wrong by < 256 ticks (0.2 ms).

Implementation: all checksums are computed at once (16-byte window sums by pairwise doubling in
uint8 arithmetic, which wraps mod 256 for free, processed in cache-sized chunks). A *run* is a
maximal chain of links; once entered it is accepted to its end as one block. Only run-to-run
transitions are resolved per run, with vectorised look-ups; the remaining sequential walk is a
plain Python loop over run indices, i.e. over discontinuities, not packets.

Time base
---------
Δticks = (timer_prev − timer_cur) mod 65536; ``t_ns`` = cumulative ticks × ``tick_s``, from the
first accepted packet (t = 0). The timer cannot tell how many 51.8 ms wraps happened between two
packets. When bytes were skipped between two accepted packets (a hole of ``h`` bytes), we take
``k = round(h / 18)`` as the number of missing packets and expect Δ ≈ (k + 1) × median spacing;
the number of wraps added is the one that makes the (exact, mod-wrap) timer Δ closest to that
expectation. With an exact sample period this equals "k × median spacing" plus the timer's own
sub-sample information, and it still recovers the right answer when the hole was not lost
packets at all (e.g. an ASCII acknowledgement: ``k = 0``, no wrap added). Without a hole in the
byte stream (bytes dropped by the host at exact packet boundaries) nothing but the wrapped timer
is available, so dropouts longer than one wrap are under-estimated; this cannot be fixed from the
capture alone. A gap is reported whenever the resolved Δ exceeds 1.5 × the median spacing
(median over byte-contiguous pairs), with ``n_missing = round(Δ / median) − 1``.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "G0",
    "PACKET_LEN",
    "CrossbowCapture",
    "CrossbowError",
    "CrossbowStats",
    "decode_crossbow",
    "encode_crossbow",
    "quantise_accel",
    "quantise_rates",
    "quantise_temperature",
    "read_crossbow",
    "timer_for_times",
]

PACKET_LEN = 18
HEADER = 0xFF
G0 = 9.80665  # m/s² per g (standard gravity, as the brief specifies)
TIMER_MOD = 65536
DEFAULT_TICK_S = 0.79e-6
_CHUNK = 1 << 16  # bytes per chunk in the checksum pass; ~64 KiB keeps all temporaries in L2
_MEDIAN_SAMPLE = 100_000  # chained pairs used for the median timer step (stride sample above)
_LINK_TOL = 0.25  # a chain link supports a candidate if its timer step is within ±25 % of median
_VALID_DIVISORS = (32768, 32767)  # sources disagree (reference doc §3); nothing else is plausible


class CrossbowError(ValueError):
    """A capture that cannot be decoded at all (empty, or no valid packet)."""


@dataclass
class CrossbowStats:
    """Bookkeeping for one decode.

    ``bytes_total``
        Length of the input.
    ``packets_ok``
        Accepted packets (see the selection rule in the module docstring).
    ``checksum_failures``
        Header candidates (0xFF with ≥ 17 bytes after it) that lie **outside** every accepted
        packet and whose checksum does not match. 0xFF bytes inside accepted packets are data and
        are not counted.
    ``false_positives_rejected``
        Checksum-valid candidates outside every accepted packet (dropped by the preference rule).
    ``bytes_skipped``
        Bytes not in any accepted packet, excluding ``trailing_partial_bytes``.
    ``resyncs``
        Times the parser lost and regained lock: holes between consecutive accepted packets.
        Leading bytes before the first packet are initial acquisition, not a resync.
    ``holes``
        ``(byte_offset, n_bytes)`` of each such hole.
    ``ascii_runs``
        ``(byte_offset, text)`` of printable ASCII runs of ≥ 3 characters in skipped bytes
        (version strings, e.g. ``'DMU-6X Version 2.0$'``). Single-byte acks are not listed.
    ``gaps``
        ``(t_ns, n_missing_estimate)``; ``t_ns`` is the time of the first packet after the gap.
    ``trailing_partial_bytes``
        Length of a truncated packet at the end: from the first 0xFF in the last 17 bytes (and
        after the last accepted packet) to the end of the buffer; 0 if there is none.
    ``median_dt_ns``
        Median packet spacing used for gap detection (0 if undefined).
    """

    bytes_total: int = 0
    packets_ok: int = 0
    checksum_failures: int = 0
    false_positives_rejected: int = 0
    bytes_skipped: int = 0
    resyncs: int = 0
    holes: list[tuple[int, int]] = field(default_factory=list)
    ascii_runs: list[tuple[int, str]] = field(default_factory=list)
    gaps: list[tuple[int, int]] = field(default_factory=list)
    trailing_partial_bytes: int = 0
    median_dt_ns: int = 0


@dataclass
class CrossbowCapture:
    """Decoded capture; one row per accepted packet, in byte-stream order.

    ``gyro`` (rad/s) and ``accel`` (m/s²) are ``(n, 3)`` in the sensor frame; in voltage mode they
    are ``None`` (volts are not SI rates) and ``volts`` holds the six channels ``(n, 6)`` in V.
    """

    source: str
    mode: str
    t_ns: np.ndarray  # int64, from the first accepted packet
    gyro: np.ndarray | None
    accel: np.ndarray | None
    volts: np.ndarray | None
    temperature_c: np.ndarray  # float64
    timer_raw: np.ndarray  # uint16
    byte_offset: np.ndarray  # int64, offset of each packet's 0xFF header in the input
    stats: CrossbowStats

    def __len__(self) -> int:
        return int(self.t_ns.size)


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


def _timer_step(tv: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Count-down timer ticks from the packet at offset x to the one at y (mod 65536).

    ``tv`` is :func:`_timer_view` of the buffer.
    """
    return (tv[x].astype(np.int32) - tv[y]) & (TIMER_MOD - 1)


def _timer_view(b: np.ndarray) -> np.ndarray:
    """``tv[i]`` = the timer word of a packet starting at byte i (zero-copy, unaligned view)."""
    m = max(b.size - 16, 0)
    return np.ndarray(shape=(m,), dtype=">u2", buffer=b, offset=15 if m else 0, strides=(1,))


def _select_packets(
    b: np.ndarray, vm: np.ndarray, V: np.ndarray, accept_isolated: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Accepted packets under the module's selection rule.

    Returns ``(offsets, block_start, block_count)``: all accepted offsets (int64, increasing) and
    the same set as blocks of back-to-back packets.
    """
    n = b.size
    if V.size == 0:
        z = np.zeros(0, np.int64)
        return z, z, z
    has_next = vm[V + PACKET_LEN]
    # End-of-buffer support only concerns the last couple of packets; check those explicitly.
    end_sup = np.zeros(V.size, bool)
    for k in np.flatnonzero(V + 2 * PACKET_LEN > n).tolist():
        nxt = int(V[k]) + PACKET_LEN
        end_sup[k] = nxt == n or (nxt < n and b[nxt] == HEADER)

    # Median timer step over chained pairs: a chain link only counts as support when its timer
    # step is plausible. Without this, a false positive one byte into a real packet is
    # "chained" whenever a 1-byte ack follows that packet, and would beat the real packet.
    bi = _timer_view(b)
    chained = V[has_next]
    if chained.size > _MEDIAN_SAMPLE:
        chained = chained[:: chained.size // _MEDIAN_SAMPLE]
    med = 0.0
    if chained.size:
        steps = _timer_step(bi, chained, chained + PACKET_LEN)
        med = _median_u16(steps)
        # Fallback: if the unit's packet spacing is irregular (fewer than 90 % of chained steps
        # within tolerance) the timer is no evidence at all; links then need only checksums.
        if np.mean(np.abs(steps - med) <= _LINK_TOL * med) < 0.9:
            med = 0.0

    # A link joins consecutive packets of a run only if its timer step is plausible too: a
    # packet that lost a byte still checksums 1 time in 256, but then its "timer" field is
    # shifted data and the link fails, so the damaged packet does not extend the run.
    # One timer read for all candidates, reused for every link. The successor c + 18 of a
    # linked candidate is almost always the next valid candidate (index + 1), so links are
    # evaluated on neighbouring pairs with contiguous array operations; the few with a false
    # positive in between are located by search.
    nv = V.size
    adj = np.zeros(nv, bool)  # adj[i]: V[i + 1] == V[i] + 18
    np.equal(np.diff(V), PACKET_LEN, out=adj[:-1])
    far = np.flatnonzero(has_next & ~adj)
    far_succ = np.searchsorted(V, V[far] + PACKET_LEN)
    link = has_next.copy()
    if med > 0:
        # timer word of every candidate: two uint8 gathers beat one unaligned big-endian gather
        tv = b[V + 15].astype(np.int32)
        tv <<= 8
        tv |= b[V + 16]
        step = np.empty(nv, np.int32)
        np.subtract(tv[:-1], tv[1:], out=step[:-1])
        step[:-1] &= TIMER_MOD - 1
        if far.size:
            step[far] = (tv[far] - tv[far_succ]) & (TIMER_MOD - 1)
        step[-1] = 0
        ok = np.abs(step - med) <= _LINK_TOL * med
        link &= ok
    # link_from[j]: the candidate 18 bytes before V[j] exists and links to it (backward support;
    # identical to checking the timer of c - 18 → c again).
    link_from = np.zeros(nv, bool)
    link_from[1:] = link[:-1] & adj[:-1]
    link_from[far_succ] = link[far]

    def supported(ci: np.ndarray) -> np.ndarray:
        return link[ci] | link_from[ci] | end_sup[ci]

    # Runs: maximal chains of valid candidates spaced exactly 18 apart (same residue mod 18)
    # joined by plausible links.
    ends = V[~link]
    key_scale = np.int64(n + 1)
    ke = (ends % PACKET_LEN) * key_scale + ends
    ke.sort()
    # Each residue class alternates start ≤ end < start ≤ end ..., so the first end at or after
    # a candidate in its own residue class is the end of its run.
    run_end = ke % key_scale

    def plausible_pair(a: np.ndarray, c: np.ndarray) -> np.ndarray:
        """Timer step a → c ≈ j × median for some j in 1..ceil(hole / 18) + 1 (mod wrap)."""
        d = _timer_step(bi, a, c).astype(np.float64)
        jmax = np.minimum(-(-(c - a - PACKET_LEN) // PACKET_LEN) + 1, 1 + TIMER_MOD // med)
        hit = np.zeros(c.size, bool)
        for j in range(1, int(jmax.max(initial=0)) + 1):
            r = np.abs((d - j * med + TIMER_MOD / 2) % TIMER_MOD - TIMER_MOD / 2)
            hit |= (j <= jmax) & (r <= _LINK_TOL * med)
        return hit

    def plausible_after(prev: np.ndarray, c: np.ndarray) -> np.ndarray:
        """Is the isolated candidate c consistent with its neighbour's timer?

        The neighbour is the previous accepted packet, or at the start of the capture the next
        valid candidate at or after c + 18 (none: accept).
        """
        if med <= 0:
            return np.ones(c.size, bool)
        ok = np.ones(c.size, bool)
        has = prev >= 0
        ok[has] = plausible_pair(prev[has], c[has])
        st = np.flatnonzero(~has)
        if st.size:
            k = np.searchsorted(V, c[st] + PACKET_LEN)
            inb = k < V.size
            ok[st[inb]] = plausible_pair(c[st[inb]], V[k[inb]])
        return ok

    def choose(idx: np.ndarray, prev: np.ndarray) -> np.ndarray:
        """Greedy pick from 'first valid ≥ pos' indices, applying the support preference.

        ``prev`` is the offset of the previously accepted packet (−1 at the start). Returns
        indices into V; ``V.size`` means "no packet further on".
        """
        res = idx.copy()
        pending = np.flatnonzero(res < V.size)
        while pending.size:
            cur = res[pending]
            un = pending[~supported(cur)]
            if un.size == 0:
                break
            i0 = res[un]
            c0 = V[i0]
            best = np.full(un.size, -1, np.int64)
            for k in range(1, PACKET_LEN):
                jj = i0 + k
                cand = np.flatnonzero((best < 0) & (jj < V.size))
                if cand.size == 0:
                    break
                cand = cand[V[jj[cand]] < c0[cand] + PACKET_LEN]
                if cand.size == 0:
                    continue
                hit = cand[supported(jj[cand])]
                best[hit] = jj[hit]
            found = best >= 0
            res[un[found]] = best[found]
            if accept_isolated:
                break
            # An isolated candidate is kept only if its timer fits the previous packet's;
            # otherwise advance one byte (to the next valid candidate) and apply the rule again.
            iso = un[~found]
            keep = plausible_after(prev[iso], V[res[iso]])
            again = iso[~keep]
            res[again] = res[again] + 1
            pending = again[res[again] < V.size]
        return res

    def run_of(cidx: np.ndarray) -> np.ndarray:
        c = V[cidx]
        return np.searchsorted(ke, (c % PACKET_LEN) * key_scale + c)

    # Successor of every run: where the greedy scan goes after accepting the run's last packet.
    nxt_idx = choose(np.searchsorted(V, run_end + PACKET_LEN), run_end)
    live = nxt_idx < V.size
    nxt_run = np.full(run_end.size, -1, np.int64)
    nxt_entry = np.full(run_end.size, -1, np.int64)
    nxt_run[live] = run_of(nxt_idx[live])
    nxt_entry[live] = V[nxt_idx[live]]
    first = int(choose(np.zeros(1, np.int64), np.full(1, -1, np.int64))[0])
    if first >= V.size:
        z = np.zeros(0, np.int64)
        return z, z, z
    r = int(run_of(np.array([first]))[0])
    e = int(V[first])

    # The only sequential part: walk the run graph (one step per discontinuity).
    nr = nxt_run.tolist()
    ne = nxt_entry.tolist()
    path_r: list[int] = []
    path_e: list[int] = []
    while r >= 0:
        path_r.append(r)
        path_e.append(e)
        e = ne[r]
        r = nr[r]
    pe = np.asarray(path_e, np.int64)
    pend = run_end[np.asarray(path_r, np.int64)]
    counts = (pend - pe) // PACKET_LEN + 1
    first_of = np.cumsum(counts) - counts
    offs = np.repeat(pe - first_of * PACKET_LEN, counts)
    offs += np.arange(offs.size, dtype=np.int64) * PACKET_LEN
    return offs, pe, counts


# --------------------------------------------------------------------------------------------
# Decoding
# --------------------------------------------------------------------------------------------


def _as_bytes(buf: bytes | bytearray | memoryview | np.ndarray) -> np.ndarray:
    if isinstance(buf, np.ndarray):
        if buf.dtype != np.uint8 or buf.ndim != 1:
            raise TypeError("buffer array must be 1-D uint8")
        return np.ascontiguousarray(buf)
    return np.frombuffer(buf, dtype=np.uint8)


def _check_params(mode: str, divisor: int, tick_s: float) -> None:
    if mode not in ("scaled", "voltage"):
        raise ValueError(f"mode must be 'scaled' or 'voltage', not {mode!r}")
    if divisor not in _VALID_DIVISORS:
        raise ValueError(f"divisor must be 32768 or 32767, not {divisor!r}")
    if not tick_s > 0:
        raise ValueError("tick_s must be positive")


def _runs_from_regions(starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Concatenated byte indices of the regions ``[starts[k], starts[k] + lengths[k])``."""
    keep = lengths > 0
    starts, lengths = starts[keep], lengths[keep]
    total = int(lengths.sum())
    if total == 0:
        return np.zeros(0, np.int64)
    first_of = np.cumsum(lengths) - lengths
    idx = np.repeat(starts - first_of, lengths)
    idx += np.arange(total, dtype=np.int64)
    return idx


def _ascii_runs(b: np.ndarray, idx: np.ndarray, min_len: int = 3) -> list[tuple[int, str]]:
    """Printable runs (0x20..0x7E) of ≥ ``min_len`` bytes among the skipped bytes ``idx``."""
    if idx.size == 0:
        return []
    x = b[idx]
    pr = (x >= 0x20) & (x <= 0x7E)
    # A run starts at a printable byte whose predecessor is unprintable or not adjacent in the
    # buffer (a run never spans an accepted packet).
    adj = np.zeros(idx.size, bool)
    adj[1:] = (np.diff(idx) == 1) & pr[:-1]
    start = pr & ~adj
    sid = np.cumsum(start) - 1  # run id of every byte (meaningful where pr)
    st = np.flatnonzero(start)
    lens = np.bincount(sid[pr], minlength=st.size)
    keep = np.flatnonzero(lens >= min_len)
    xb = x.tobytes()  # one copy; slicing Python bytes is far cheaper than one array per run
    starts = st[keep].tolist()
    return [
        (o, xb[a : a + k].decode("ascii"))
        for o, a, k in zip(idx[st[keep]].tolist(), starts, lens[keep].tolist(), strict=True)
    ]


def _median_u16(x: np.ndarray) -> float:
    """``float(np.median(x))`` for integers in [0, 65536), exactly, by counting (O(n), no sort)."""
    counts = np.bincount(x, minlength=TIMER_MOD)
    cum = np.cumsum(counts)
    n = int(cum[-1])
    lo = int(np.searchsorted(cum, (n - 1) // 2, side="right"))  # value of rank (n-1)//2
    hi = int(np.searchsorted(cum, n // 2, side="right"))  # value of rank n//2
    return (lo + hi) / 2.0


def _empty_capture(source: str, mode: str, stats: CrossbowStats) -> CrossbowCapture:
    z3 = np.zeros((0, 3))
    return CrossbowCapture(
        source=source,
        mode=mode,
        t_ns=np.zeros(0, np.int64),
        gyro=z3 if mode == "scaled" else None,
        accel=z3.copy() if mode == "scaled" else None,
        volts=None if mode == "scaled" else np.zeros((0, 6)),
        temperature_c=np.zeros(0),
        timer_raw=np.zeros(0, np.uint16),
        byte_offset=np.zeros(0, np.int64),
        stats=stats,
    )


def _gather_words(
    b: np.ndarray, offs: np.ndarray, blk_start: np.ndarray, blk_count: np.ndarray
) -> np.ndarray:
    """The 8 data words of every accepted packet as a channel-major ``(8, m)`` int16 array.

    Values are the raw 16-bit patterns; view as uint16 for unsigned fields.
    """
    m = offs.size
    n = b.size
    # Every window's 8 big-endian words, without copying: byte stride 1 between windows.
    wview = np.ndarray(
        shape=(n - PACKET_LEN + 1, 8), dtype=">i2", buffer=b, offset=1, strides=(1, 2)
    )
    out = np.empty((8, m), np.int16)
    if blk_start.size * 256 < m:
        # Few long blocks (clean data): copy each block straight from the buffer; the copy
        # does the byte swap and transpose in one pass and avoids a fancy-index gather.
        pos = 0
        for s0, k in zip(blk_start.tolist(), blk_count.tolist(), strict=True):
            np.copyto(out[:, pos : pos + k].T, wview[s0 : s0 + PACKET_LEN * k : PACKET_LEN])
            pos += k
    else:
        np.copyto(out.T, wview[offs])
    return out


def decode_crossbow(
    buf: bytes | bytearray | memoryview | np.ndarray,
    *,
    mode: str = "scaled",
    gyro_range_dps: float = 100.0,
    accel_range_g: float = 2.0,
    divisor: int = 32768,
    tick_s: float = DEFAULT_TICK_S,
    source: str = "<buffer>",
    accept_isolated: bool = False,
) -> CrossbowCapture:
    """Decode a raw IMU300CC serial capture; never raises on bad data (see module docstring).

    ``mode`` is ``"scaled"`` (signed words, SI output) or ``"voltage"`` (unsigned words, volts).
    Rate °/s = counts·RR·1.5/divisor; accel g = counts·GR·1.5/divisor; temperature °C =
    (counts·5/4096 − 1.375)·44.44.
    """
    _check_params(mode, divisor, tick_s)
    b = _as_bytes(buf)
    n = int(b.size)
    stats = CrossbowStats(bytes_total=n)
    vm, valid_offs = _valid_mask(b)
    offs, blk_start, blk_count = _select_packets(b, vm, valid_offs, accept_isolated)
    m = int(offs.size)
    stats.packets_ok = m

    # ---- bookkeeping over the skipped bytes (few, so gathering them is cheap) ----
    last_end = int(offs[-1]) + PACKET_LEN if m else 0
    tail_from = max(last_end, n - (PACKET_LEN - 1))
    ff_tail = np.flatnonzero(b[tail_from:] == HEADER)
    trailing = n - (tail_from + int(ff_tail[0])) if ff_tail.size else 0
    stats.trailing_partial_bytes = trailing
    if m:
        hole = np.diff(offs) - PACKET_LEN
        hk = np.flatnonzero(hole > 0)
        reg_s = np.concatenate(([0], offs[:-1][hk] + PACKET_LEN, [last_end]))
        reg_l = np.concatenate(([offs[0]], hole[hk], [n - trailing - last_end]))
        stats.resyncs = int(hk.size)
        stats.holes = list(
            zip((offs[:-1][hk] + PACKET_LEN).tolist(), hole[hk].tolist(), strict=True)
        )
    else:
        hole = np.zeros(0, np.int64)
        reg_s = np.zeros(1, np.int64)
        reg_l = np.array([n - trailing], np.int64)
    skipped = _runs_from_regions(reg_s.astype(np.int64), reg_l.astype(np.int64))
    stats.bytes_skipped = int(skipped.size)
    cand = skipped[(b[skipped] == HEADER) & (skipped < n - (PACKET_LEN - 1))]
    good = vm[cand]
    stats.false_positives_rejected = int(good.sum())
    stats.checksum_failures = int(cand.size - stats.false_positives_rejected)
    stats.ascii_runs = _ascii_runs(b, skipped)

    if m == 0:
        return _empty_capture(source, mode, stats)

    # ---- fields ----
    words = _gather_words(b, offs, blk_start, blk_count)  # (8, m) native int16, channel-major
    temperature_c = (words[6].view(np.uint16) * (5.0 / 4096.0) - 1.375) * 44.44
    timer = words[7].view(np.uint16).copy()

    # Channel-major (F-ordered) (m, 3) outputs: numpy converts long contiguous rows much faster
    # than many 3-element rows, and each channel's time series is contiguous for later filters.
    if mode == "scaled":
        rate_scale = np.deg2rad(gyro_range_dps * 1.5 / divisor)
        acc_scale = accel_range_g * 1.5 / divisor * G0
        gyro = np.multiply(words[0:3], rate_scale).T
        accel = np.multiply(words[3:6], acc_scale).T
        volts = None
    else:
        gyro = accel = None
        volts = np.multiply(words[0:6].view(np.uint16), 5.0 / 4096.0).T

    # ---- time base ----
    d = np.subtract(timer[:-1], timer[1:], dtype=np.int64)
    d &= TIMER_MOD - 1
    contiguous = hole == 0
    pool = d[contiguous & (d > 0)]
    if pool.size == 0:
        pool = d[d > 0]
    med = _median_u16(pool) if pool.size else 0.0
    if med > 0:
        hk = np.flatnonzero(hole > 0)
        if hk.size:
            k_est = np.rint(hole[hk] / PACKET_LEN)
            expected = (k_est + 1.0) * med
            wraps = np.maximum(0.0, np.rint((expected - d[hk]) / TIMER_MOD)).astype(np.int64)
            d[hk] += wraps * TIMER_MOD
    tick_ns = tick_s * 1e9
    cum = np.zeros(m, np.int64)
    np.cumsum(d, out=cum[1:])
    t_ns = np.rint(cum * tick_ns).astype(np.int64)
    if med > 0:
        gi = np.flatnonzero(d > 1.5 * med)
        miss = np.rint(d[gi] / med).astype(np.int64) - 1
        stats.gaps = list(zip(t_ns[gi + 1].tolist(), miss.tolist(), strict=True))
        stats.median_dt_ns = round(med * tick_ns)

    return CrossbowCapture(
        source=source,
        mode=mode,
        t_ns=t_ns,
        gyro=gyro,
        accel=accel,
        volts=volts,
        temperature_c=temperature_c,
        timer_raw=timer,
        byte_offset=offs,
        stats=stats,
    )


def read_crossbow(path: str | os.PathLike[str], **kw: object) -> CrossbowCapture:
    """Read and decode a capture file; raises :class:`CrossbowError` if nothing decodes."""
    p = os.fspath(path)
    with open(p, "rb") as fh:
        data = fh.read()
    if not data:
        raise CrossbowError(f"{p}: empty Crossbow capture (byte offset 0)")
    cap = decode_crossbow(data, source=p, **kw)  # type: ignore[arg-type]
    if len(cap) == 0:
        raise CrossbowError(
            f"{p}: no valid 18-byte Crossbow packet in bytes 0..{len(data)} "
            f"({cap.stats.checksum_failures} header candidates failed the checksum)"
        )
    return cap


# --------------------------------------------------------------------------------------------
# Encoding (simulator and tests)
# --------------------------------------------------------------------------------------------


def encode_crossbow(
    gyro_counts: np.ndarray,
    accel_counts: np.ndarray,
    temp_counts: np.ndarray,
    timer: np.ndarray,
    *,
    mode: str = "scaled",
) -> bytes:
    """Serialise packets; counts are int16 (scaled mode) or uint16 (voltage mode)."""
    if mode not in ("scaled", "voltage"):
        raise ValueError(f"mode must be 'scaled' or 'voltage', not {mode!r}")
    g = np.asarray(gyro_counts)
    a = np.asarray(accel_counts)
    tc = np.asarray(temp_counts)
    tm = np.asarray(timer)
    n = g.shape[0]
    if g.shape != (n, 3) or a.shape != (n, 3) or tc.shape != (n,) or tm.shape != (n,):
        raise ValueError("expected gyro (n,3), accel (n,3), temp (n,), timer (n,)")
    lo, hi = (-32768, 32767) if mode == "scaled" else (0, 65535)
    for name, arr, (vlo, vhi) in (
        ("gyro_counts", g, (lo, hi)),
        ("accel_counts", a, (lo, hi)),
        ("temp_counts", tc, (0, 65535)),
        ("timer", tm, (0, 65535)),
    ):
        if arr.size and (arr.min() < vlo or arr.max() > vhi):
            raise ValueError(f"{name} out of range [{vlo}, {vhi}]")
    w = np.empty((n, 8), dtype=">u2")
    # Reinterpret signed counts as their two's-complement bit patterns.
    w[:, 0:3] = g.astype(np.int64) & 0xFFFF
    w[:, 3:6] = a.astype(np.int64) & 0xFFFF
    w[:, 6] = tc
    w[:, 7] = tm
    pk = np.empty((n, PACKET_LEN), np.uint8)
    pk[:, 0] = HEADER
    pk[:, 1:17] = w.view(np.uint8).reshape(n, 16)
    pk[:, 17] = (pk[:, 1:17].sum(axis=1, dtype=np.uint32) & 0xFF).astype(np.uint8)
    return pk.tobytes()


def _quantise(x: np.ndarray) -> np.ndarray:
    # Round to nearest, then saturate like the A/D path would rather than wrapping around.
    q = np.rint(np.asarray(x, dtype=np.float64))
    return np.clip(q, -32768, 32767).astype(np.int16)


def quantise_rates(
    rad_s: np.ndarray, *, gyro_range_dps: float = 100.0, divisor: int = 32768
) -> np.ndarray:
    """rad/s → int16 counts (nearest, saturating)."""
    return _quantise(np.rad2deg(rad_s) * divisor / (gyro_range_dps * 1.5))


def quantise_accel(
    m_s2: np.ndarray, *, accel_range_g: float = 2.0, divisor: int = 32768
) -> np.ndarray:
    """m/s² → int16 counts (nearest, saturating)."""
    return _quantise(np.asarray(m_s2, dtype=np.float64) / G0 * divisor / (accel_range_g * 1.5))


def quantise_temperature(temp_c: np.ndarray) -> np.ndarray:
    """°C → uint16 temperature-sensor counts (inverse of the 44.44 °C/V formula)."""
    v = (np.asarray(temp_c, dtype=np.float64) / 44.44 + 1.375) * 4096.0 / 5.0
    return np.clip(np.rint(v), 0, 65535).astype(np.uint16)


def timer_for_times(
    t_s: np.ndarray, tick_s: float = DEFAULT_TICK_S, start: int = 65535
) -> np.ndarray:
    """Count-down uint16 timer values for sample times ``t_s`` (s, from ``start`` at t = 0)."""
    ticks = np.rint(np.asarray(t_s, dtype=np.float64) / tick_s).astype(np.int64)
    return ((start - ticks) % TIMER_MOD).astype(np.uint16)
