"""Decoder (and test encoder) for raw serial captures of a Crossbow IMU300CC-100.

Protocol: the legacy Crossbow "0xFF" protocol, scaled-sensor (``c``) or voltage (``r``) mode,
as documented in Crossbow's IMU300CC and AHRS400 user's manuals (packet formats of the ``c`` and
``r`` commands). One packet is 18 bytes::

    0      header 0xFF
    1..12  gyro x, y, z; accel x, y, z  -- big-endian int16 (scaled) / uint16 (voltage)
    13..14 temperature sensor voltage    -- big-endian uint16
    15..16 timer, counts DOWN, 0.79 µs/tick, wraps every 65536 ticks (≈ 51.8 ms)
    17     checksum = (sum of bytes 1..16) mod 256

Values are returned in SI units in the **sensor** frame as the IMU labels its axes (rad/s, m/s²);
the mounting rotation into the body frame is applied elsewhere (see :mod:`pipeline.frames`).

Packet selection (resynchronisation): see :mod:`pipeline.io.crossbow_sync`, which
states the rule and implements it.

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

from pipeline.errors import LogError
from pipeline.io.crossbow_sync import (
    HEADER,
    PACKET_LEN,
    TIMER_MOD,
    _median_of_counts,
    _select_packets,
    _valid_mask,
)
from pipeline.jit import numba

__all__ = [
    "G0",
    "PACKET_LEN",
    "CrossbowCapture",
    "CrossbowError",
    "CrossbowStats",
    "check_timer_direction",
    "decode_crossbow",
    "encode_crossbow",
    "quantise_accel",
    "quantise_rates",
    "quantise_temperature",
    "read_crossbow",
    "timer_for_times",
]

G0 = 9.80665  # m/s² per g (standard gravity, as the brief specifies)
DEFAULT_TICK_S = 0.79e-6
_VALID_DIVISORS = (32768, 32767)  # the manuals and decoders disagree; nothing else is plausible


class CrossbowError(LogError):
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


@numba.njit(cache=True, nogil=True)
def _skipped_regions(b, vm, reg_s, reg_l, nc, min_len):
    """One pass over the skipped byte regions ``[reg_s[k], reg_s[k] + reg_l[k])``.

    Returns (bytes skipped, header candidates there with a valid checksum, with an invalid one,
    starts and lengths of printable ASCII runs (0x20..0x7E) of ≥ ``min_len`` bytes). A run never
    spans two regions: an accepted packet lies between them.
    """
    cap = 0
    for r in range(reg_l.size):
        cap += reg_l[r] // min_len  # at most this many runs fit
    starts = np.empty(cap, np.int64)
    lens = np.empty(cap, np.int64)
    k = 0
    total = 0
    n_valid = 0
    n_invalid = 0
    for r in range(reg_s.size):
        s0 = reg_s[r]
        e0 = s0 + reg_l[r]
        total += e0 - s0
        run = 0
        for i in range(s0, e0):
            x = b[i]
            if x == HEADER and i < nc:
                if vm[i]:
                    n_valid += 1
                else:
                    n_invalid += 1
            if 0x20 <= x <= 0x7E:
                run += 1
            else:
                if run >= min_len:
                    starts[k] = i - run
                    lens[k] = run
                    k += 1
                run = 0
        if run >= min_len:
            starts[k] = e0 - run
            lens[k] = run
            k += 1
    return total, n_valid, n_invalid, starts[:k], lens[:k]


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


@numba.njit(cache=True, nogil=True)
def _gather_fields(b, offs, scale, signed, out, temp, timer):
    """Data words 1–6 of every accepted packet times ``scale[k]`` into ``out`` (channel-major
    ``(6, m)`` float64; big-endian int16 if ``signed`` else uint16), and the temperature and
    timer words. Outputs are allocated by numpy, which asks for huge pages (half the cost of
    first touching the memory, the larger part of this copy)."""
    m = offs.size
    for p in range(m):
        o = offs[p] + 1
        for k in range(6):
            w = (np.int64(b[o + 2 * k]) << 8) | np.int64(b[o + 2 * k + 1])
            if signed and w >= 32768:
                w -= 65536
            out[k, p] = w * scale[k]
        temp[p] = (np.uint16(b[o + 12]) << 8) | np.uint16(b[o + 13])
        timer[p] = (np.uint16(b[o + 14]) << 8) | np.uint16(b[o + 15])


@numba.njit(cache=True, nogil=True)
def _time_base(timer, offs, tick_ns, t_ns):
    """The time base of the module docstring: (t_ns, median step, gap indices, missing counts).

    Δticks between accepted packets mod 65536; the median over byte-contiguous positive steps
    (all positive steps if there are none) by counting; wraps added across holes so that Δ is
    closest to (round(hole / 18) + 1) × median; gaps where Δ > 1.5 × median. ``t_ns`` (length
    of ``timer``) is filled.
    """
    m = timer.size
    d = np.empty(max(m - 1, 0), np.int64)
    counts = np.zeros(TIMER_MOD, np.int64)
    counts_any = np.zeros(TIMER_MOD, np.int64)
    n_cont = 0
    n_any = 0
    for p in range(m - 1):
        x = (np.int64(timer[p]) - np.int64(timer[p + 1])) & (TIMER_MOD - 1)
        d[p] = x
        if x > 0:
            counts_any[x] += 1
            n_any += 1
            if offs[p + 1] - offs[p] == PACKET_LEN:
                counts[x] += 1
                n_cont += 1
    if n_cont == 0:
        counts, n_cont = counts_any, n_any
    med = _median_of_counts(counts, n_cont) if n_cont else 0.0
    n_gap = 0
    if med > 0:
        for p in range(m - 1):
            hole = offs[p + 1] - offs[p] - PACKET_LEN
            if hole > 0:
                expected = (np.rint(hole / PACKET_LEN) + 1.0) * med
                wraps = max(0.0, np.rint((expected - d[p]) / TIMER_MOD))
                d[p] += np.int64(wraps) * TIMER_MOD
            if d[p] > 1.5 * med:
                n_gap += 1
    gi = np.empty(n_gap, np.int64)
    miss = np.empty(n_gap, np.int64)
    cum = 0
    g = 0
    if m:
        t_ns[0] = 0
    for p in range(m - 1):
        cum += d[p]
        t_ns[p + 1] = np.int64(np.rint(cum * tick_ns))
        if med > 0 and d[p] > 1.5 * med:
            gi[g] = p
            miss[g] = np.int64(np.rint(d[p] / med)) - 1
            g += 1
    return med, gi, miss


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
    offs = _select_packets(b, vm, valid_offs, accept_isolated)
    m = int(offs.size)
    stats.packets_ok = m

    # ---- bookkeeping over the skipped bytes: the regions between packets, one compiled pass ----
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
        reg_s = np.zeros(1, np.int64)
        reg_l = np.array([n - trailing], np.int64)
    total, n_valid, n_invalid, a_st, a_len = _skipped_regions(
        b, vm, reg_s.astype(np.int64), reg_l.astype(np.int64), n - (PACKET_LEN - 1), 3
    )
    stats.bytes_skipped = int(total)
    stats.false_positives_rejected = int(n_valid)
    stats.checksum_failures = int(n_invalid)
    stats.ascii_runs = [
        (o, b[o : o + k].tobytes().decode("ascii"))
        for o, k in zip(a_st.tolist(), a_len.tolist(), strict=True)
    ]

    if m == 0:
        return _empty_capture(source, mode, stats)

    # ---- fields: channel-major (6, m) so each channel's time series is contiguous; the
    # (m, 3) outputs are its transposes (F-ordered) ----
    if mode == "scaled":
        rate_scale = np.deg2rad(gyro_range_dps * 1.5 / divisor)
        acc_scale = accel_range_g * 1.5 / divisor * G0
        scale = np.array([rate_scale] * 3 + [acc_scale] * 3)
    else:
        scale = np.full(6, 5.0 / 4096.0)
    fields = np.empty((6, m))
    temp_w = np.empty(m, np.uint16)
    timer = np.empty(m, np.uint16)
    _gather_fields(b, offs, scale, mode == "scaled", fields, temp_w, timer)
    temperature_c = (temp_w * (5.0 / 4096.0) - 1.375) * 44.44
    if mode == "scaled":
        gyro, accel, volts = fields[0:3].T, fields[3:6].T, None
    else:
        gyro = accel = None
        volts = fields.T

    # ---- time base ----
    t_ns = np.empty(m, np.int64)
    med, gi, miss = _time_base(timer, offs, tick_s * 1e9, t_ns)
    if med > 0:
        stats.gaps = list(zip(t_ns[gi + 1].tolist(), miss.tolist(), strict=True))
        stats.median_dt_ns = round(med * tick_s * 1e9)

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


#: Byte-contiguous packet pairs needed before the timer's direction is judged.
MIN_DIRECTION_PAIRS = 8


def check_timer_direction(cap: CrossbowCapture, tick_s: float = DEFAULT_TICK_S) -> dict:
    """Check that the capture's timer counts down; returns the QA entry, raises otherwise.

    The signed step (current − previous, wrapped into −32768..32767 ticks) between packets that
    follow each other without a byte lost is negative for the count-down timer of the protocol;
    its median decides. A timer that counts up is decoded by the count-down rule as a step of
    65536 − s instead of s ticks (23.9 Hz for 100 Hz: every distance and rate wrong), so it is
    refused, naming the file, the byte offset and the steps seen. It is *not* decoded as counting
    up, because from the timer alone that is never unambiguous: a count-up timer at f Hz and a
    count-down one at 1 / (51.8 ms − 1/f) Hz write identical words, and a unit that counts up is
    not the documented IMU300CC (its scale factors are then in doubt too). A timer that does not
    move (median step 0) is refused alike. Fewer than :data:`MIN_DIRECTION_PAIRS` contiguous
    pairs: nothing to judge, reported as ``unchecked``.
    """
    offs = np.asarray(cap.byte_offset, dtype=np.int64)
    tm = np.asarray(cap.timer_raw, dtype=np.int64)
    pair = np.flatnonzero(np.diff(offs) == PACKET_LEN)
    if pair.size < MIN_DIRECTION_PAIRS:
        return {"direction": "unchecked", "contiguous_pairs": int(pair.size)}
    step = (tm[pair + 1] - tm[pair] + TIMER_MOD // 2) % TIMER_MOD - TIMER_MOD // 2
    med = float(np.median(step))
    qa = {"direction": "down", "median_step_ticks": med, "contiguous_pairs": int(pair.size)}
    if med < 0:
        return qa
    at = int(offs[pair[0]])
    if med == 0:
        raise CrossbowError(
            f"{cap.source}: the timer (bytes 15-16) does not advance: median step 0 ticks over "
            f"{pair.size} byte-contiguous packet pairs from byte offset {at}; no time base"
        )
    rate_down = 1.0 / ((TIMER_MOD - med) * tick_s)
    rate_up = 1.0 / (med * tick_s)
    raise CrossbowError(
        f"{cap.source}: the timer (bytes 15-16) counts UP: median step +{med:g} ticks over "
        f"{pair.size} byte-contiguous packet pairs from byte offset {at} (the IMU300CC timer "
        f"counts down, steps < 0). Read as counting down that is {rate_down:.1f} Hz, as counting "
        f"up {rate_up:.1f} Hz; the timer cannot tell which, so the capture is not decoded: check "
        "the unit model and its firmware (and the timer's byte order)"
    )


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
