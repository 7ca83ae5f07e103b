"""Whole timer wraps lost between two Crossbow packets, found and restored from the host clock.

The IMU300CC's time tag is a 16-bit count-down timer of 0.79 µs ticks (Crossbow IMU300CC user's
manual, packet format; the AHRS400 manual gives the same tick), so it wraps every 65 536 ticks ≈
51.8 ms, about five packets at 100 Hz. When the host drops packets without losing bytes in the
middle of one (a serial buffer overrun between reads, a logger that skipped a read), the step
between the packets either side is the true step modulo 65 536 ticks: the decoder, which
cannot see a byte hole, takes the smallest step and every later sample runs early by whole wraps
(100 packets lost at 100 Hz: 19 wraps, 0.98 s).

Such a step is still recognisable when the unit samples periodically: the true step is a whole
number of sample periods P, so a step ``d`` that is not within jitter of a multiple of P is a
*suspect*. The true step is ``d + j·65536`` for some ``j ≥ 0``; the candidates ``j`` are those
for which that is again within jitter of a multiple of P. The companion log's host clock decides
between them: the clock offset (host − IMU) estimated on the samples after the suspect, minus the
one before, is ``j`` wraps. When the estimate is good enough
(``ingest.clock_offset_min_quality`` on both sides) and agrees with a candidate, the later samples
are shifted by ``j`` wraps; otherwise the suspect is reported uncorrected. Either way ``qa.json``
lists every suspect, so a run's timing is never silently wrong.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline.io.companion_log import ClockOffsetError, estimate_clock_offset
from pipeline.io.crossbow import PACKET_LEN, TIMER_MOD

#: At most this many suspects are examined (each costs two cross-correlations); a timer this
#: irregular is not periodic and the check does not apply.
MAX_SUSPECTS = 50
#: Samples either side of a suspect that the two offset estimates use.
WINDOW_S = 120.0
#: Shortest window either side: fewer seconds hold too little motion to align.
MIN_WINDOW_S = 8.0
#: Alignment quality (peak correlation) each window needs to pick among the timer's candidates;
#: lower than ``ingest.clock_offset_min_quality`` because a window holds a few pull-aways, not
#: a ride, and because the candidates it chooses between are seconds apart.
WINDOW_MIN_QUALITY = 0.3
#: Largest loss restored: the offset search reaches this far beyond the earlier segment's.
MAX_LOSS_S = 5.0


def _steps(timer: np.ndarray) -> np.ndarray:
    """Count-down steps between consecutive packets, in ticks, modulo the timer's wrap."""
    t = timer.astype(np.int64)
    return (t[:-1] - t[1:]) % TIMER_MOD


def sample_period(timer: np.ndarray, offsets: np.ndarray) -> tuple[float, float]:
    """(period P, jitter σ) in ticks from byte-contiguous steps near the median step."""
    d = _steps(timer)
    contiguous = np.diff(offsets) == PACKET_LEN
    dc = d[contiguous & (d > 0)]
    if dc.size < 10:
        return 0.0, 0.0
    med = float(np.median(dc))
    regular = dc[np.abs(dc - med) < 0.05 * med]
    period = float(regular.mean())
    jitter = float(1.4826 * np.median(np.abs(regular - period)))
    return period, jitter


def find_suspects(
    timer: np.ndarray, offsets: np.ndarray, period: float, tol_ticks: float
) -> np.ndarray:
    """Indices p (the step from packet p to p + 1) of byte-contiguous steps that are not a whole
    number of sample periods: where whole wraps may be missing."""
    d = _steps(timer).astype(np.float64)
    contiguous = np.diff(offsets) == PACKET_LEN
    off_multiple = np.abs(d - np.maximum(np.rint(d / period), 1.0) * period)
    return np.flatnonzero(contiguous & (off_multiple > tol_ticks))


def wrap_candidates(d_ticks: int, period: float, tol_ticks: float, j_max: int) -> list[int]:
    """The j in 0..j_max for which d + j·65536 ticks is a whole number (≥ 1) of periods."""
    j = np.arange(j_max + 1)
    full = d_ticks + j * float(TIMER_MOD)
    k = np.maximum(np.rint(full / period), 1.0)
    return [int(x) for x in j[np.abs(full - k * period) <= tol_ticks]]


def restore_lost_wraps(
    t_ns: np.ndarray,
    timer: np.ndarray,
    offsets: np.ndarray,
    v_imu: np.ndarray,
    t_speed: np.ndarray,
    speed: np.ndarray,
    *,
    tick_s: float,
    min_quality: float,
    approx_offset_ns: int,
) -> tuple[np.ndarray, dict[str, Any]]:
    """Times with lost wraps restored, and the QA entry (every suspect and what was done).

    ``t_ns``: the decoder's times; ``v_imu``: a motion signal on them (the integrated forward
    specific force); ``t_speed``, ``speed``: the companion log on the host clock.
    ``approx_offset_ns``: the host − IMU offset known so far (configured, or estimated on the
    whole capture); each window's estimate is searched within a few seconds of it.
    """
    period, jitter = sample_period(timer, offsets)
    qa: dict[str, Any] = {"method": "timer periodicity + host clock", "suspects": 0}
    if period <= 0 or t_ns.size < 3:
        qa["skipped"] = "too few regular timer steps to know the sample period"
        return t_ns, qa
    tol = 2.0 + 4.0 * jitter
    qa.update(period_ticks=round(period, 3), jitter_ticks=round(jitter, 3), tolerance_ticks=tol)
    if jitter > 0.01 * period:
        qa["skipped"] = f"timer jitter {jitter:.1f} ticks is over 1 % of the period: not periodic"
        return t_ns, qa
    sus = find_suspects(timer, offsets, period, tol)
    qa["suspects"] = int(sus.size)
    if sus.size == 0:
        return t_ns, qa
    if sus.size > MAX_SUSPECTS:
        qa["skipped"] = f"{sus.size} suspects (> {MAX_SUSPECTS}): timer too irregular to check"
        return t_ns, qa
    wrap_ns = TIMER_MOD * tick_s * 1e9
    j_max = int(MAX_LOSS_S * 1e9 / wrap_ns) + 1
    d = _steps(timer)
    out = t_ns.astype(np.int64).copy()
    bounds = np.concatenate([[0], sus + 1, [t_ns.size]])
    rows = []
    corrected = 0
    for k, p in enumerate(sus):
        row: dict[str, Any] = {"after_packet": int(p), "byte_offset": int(offsets[p + 1])}
        row["t_s"] = round(float(out[p + 1] - out[0]) * 1e-9, 3)
        cands = wrap_candidates(int(d[p]), period, tol, j_max)
        row["candidates"] = cands[:8]
        a, b = _windows(out, int(bounds[k]), int(p), int(bounds[k + 2]))
        if a is None:
            row["status"] = "uncorrected: too little data either side to align with the host"
            rows.append(row)
            continue
        try:
            off_a, q_a = _offset(
                out[a], v_imu[a], t_speed, speed, approx_offset_ns, MAX_LOSS_S + 1.0
            )
            off_b, q_b = _offset(out[b], v_imu[b], t_speed, speed, off_a, MAX_LOSS_S + 1.0)
        except ClockOffsetError as e:
            row["status"] = f"uncorrected: {e}"
            rows.append(row)
            continue
        row.update(quality_before=round(q_a, 3), quality_after=round(q_b, 3))
        shift = off_b - off_a  # later samples run early by this much on the decoder's clock
        row["host_offset_step_s"] = round(shift * 1e-9, 4)
        j, why = _wraps_lost(cands, shift, wrap_ns, min(q_a, q_b), min_quality)
        if j is None:
            row["status"] = f"uncorrected: {why}"
            rows.append(row)
            continue
        row["wraps_restored"] = int(j)
        row["status"] = "corrected" if j else "no wrap lost"
        if j:
            out[p + 1 :] += np.int64(round(j * wrap_ns))
            corrected += 1
            lost = round((int(d[p]) + j * TIMER_MOD) / period) - 1
            row["packets_lost"] = lost
            # the decoder already counted a step over 1.5 periods as a gap of this many
            seen = max(round(int(d[p]) / period) - 1, 0) if d[p] > 1.5 * period else 0
            row["packets_lost_beyond_decoder"] = lost - seen
        rows.append(row)
    qa["corrected"] = corrected
    qa["uncorrected"] = sum(r["status"].startswith("uncorrected") for r in rows)
    qa["steps"] = rows
    return out, qa


def _windows(
    out: np.ndarray, lo: int, p: int, hi: int
) -> tuple[np.ndarray, np.ndarray] | tuple[None, None]:
    """The samples within ``WINDOW_S`` before and after the suspect step after packet ``p``
    (bounded by the neighbouring suspects ``lo``, ``hi``), or (None, None) when either side has
    under ``MIN_WINDOW_S`` of data to align with the host clock."""
    a = np.arange(lo, p + 1)
    b = np.arange(p + 1, hi)
    win = int(WINDOW_S * 1e9)
    a = a[out[a] >= out[p] - win]
    b = b[out[b] <= out[p + 1] + win]
    if (
        a.size < 2
        or b.size < 2
        or min(out[a[-1]] - out[a[0]], out[b[-1]] - out[b[0]]) < int(MIN_WINDOW_S * 1e9)
    ):
        return None, None
    return a, b


def _wraps_lost(
    cands: list[int], shift: float, wrap_ns: float, quality: float, min_quality: float
) -> tuple[int | None, str]:
    """How many whole timer wraps the step hides, from the host clock's offset ``shift``
    across it (the poorer side's ``quality``); None, and why, when it cannot be told."""
    near = [j for j in cands if abs(j * wrap_ns - shift) <= 0.5 * wrap_ns]
    if near and quality >= WINDOW_MIN_QUALITY:
        # the timer's periodicity is the evidence; the host clock picks the candidate
        return min(near, key=lambda j: abs(j * wrap_ns - shift)), ""
    if (
        not cands
        and quality >= min_quality
        and abs(shift - round(shift / wrap_ns) * wrap_ns) < 0.25 * wrap_ns
    ):
        return max(round(shift / wrap_ns), 0), ""  # a unit that does not sample periodically
    if quality < WINDOW_MIN_QUALITY:
        return None, "host-clock alignment too weak either side"
    return None, "the host clock agrees with no candidate number of wraps"


def _offset(
    t_imu: np.ndarray,
    v_imu: np.ndarray,
    t_speed: np.ndarray,
    speed: np.ndarray,
    around_ns: int,
    reach_s: float,
) -> tuple[int, float]:
    """Host − IMU offset of one window, within ``reach_s`` of ``around_ns``: the companion rows
    that window can overlap, cross-correlated with it."""
    reach_ns = int(reach_s * 1e9)
    sel = (t_speed >= t_imu[0] + around_ns - reach_ns) & (
        t_speed <= t_imu[-1] + around_ns + reach_ns
    )
    ts, vs = t_speed[sel], speed[sel]
    if ts.size < 2:
        raise ClockOffsetError("no companion rows overlap this stretch of the capture")
    # The integrated specific force drifts with the accelerometer bias: the line through the
    # window's ends is taken out so that the drift does not swamp the onsets.
    v_imu = v_imu - np.linspace(v_imu[0], v_imu[-1], v_imu.size)
    # The search is centred on "starts coincide" (pipeline.io.companion_log): the expected
    # offset lies up to 2·reach from it.
    return estimate_clock_offset(t_imu, v_imu, ts, vs, max_offset_s=2.0 * reach_s + 1.0)
