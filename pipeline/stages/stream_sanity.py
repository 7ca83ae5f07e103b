"""Stream contracts of stage ``ingest``: timing sanity (a refusal or a salvage) and sensor flags.

Timing (config ``ingest.timing``)
---------------------------------
The reader sorts every stream by time, which hides a clock that jumps back (two stretches of the
run merged into one: 13.6 m cross-track error from a 20 s jump) and a gap (dead reckoning bridges
30 s of IMU silence as if the vehicle had gone straight). So the stamps are checked *in file
order*: a step back by more than ``max_backward_jump_s`` or forward by more than ``max_gap_s``
between consecutive messages is a *break*. A single stamp that breaks from both neighbours while
they agree with each other is an *outlier stamp* (one corrupted time field): it is dropped and
counted rather than splitting the stream in three.

``on_violation: refuse`` raises :class:`TimingError` naming the file, the stream, the message
index, the time of the first break and its size. ``truncate`` (default) keeps the **longest
consistent segment** of the IMU stream, the run of messages between breaks with the most samples
(the navigation is only as good as its one continuous IMU record; splicing segments would need
the offsets that the break destroyed), and clips the other streams to that segment's span (plus
:data:`CLIP_MARGIN_NS`, so that interpolation at the ends has neighbours). The other streams are
checked for backward jumps only (GNSS holes in tunnels and wheel ticks at rest are gaps by
nature) and keep their own longest segment. Every stream gets a ``timing`` entry in ``qa.json``.

Sensor flags (config ``ingest.sanity``)
---------------------------------------
Flagged, not dropped (a real ride can touch full scale briefly; only the user knows whether the
interval matters): runs of at least ``stuck_min_s`` where an axis sits at that axis' own extreme
|value| (a saturated or clipped sensor: the true rate lies beyond it), and runs of exactly
identical consecutive 3-axis samples (a frozen sensor: real noise never repeats three floats).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline.errors import LogError
from pipeline.io.mcap import TopicData

DEFAULT_TIMING: dict[str, Any] = {
    "max_backward_jump_s": 1.0,
    "max_gap_s": 5.0,
    "on_violation": "truncate",
}
DEFAULT_SANITY: dict[str, Any] = {"stuck_min_s": 0.5}
#: Margin kept around the IMU segment when the other streams are clipped to it.
CLIP_MARGIN_NS = 1_000_000_000
_LISTED = 20  # breaks / intervals listed per stream in qa.json (all are counted)


class TimingError(LogError):
    """A stream's time stamps break ``ingest.timing`` and ``on_violation`` is ``refuse``."""


def _steps_ok(t: np.ndarray, back_ns: int, gap_ns: int | None, cut: np.ndarray) -> np.ndarray:
    """ok[i] for the step from message i to i + 1 (``cut``: steps across channel blocks, not
    checked: file order is only known within a channel)."""
    d = np.diff(t)
    ok = d >= -back_ns
    if gap_ns is not None:
        ok &= d <= gap_ns
    return ok | cut


def timing_segments(
    t_file: np.ndarray,
    max_backward_jump_s: float,
    max_gap_s: float | None,
    blocks: list[int] | None = None,
) -> tuple[list[dict[str, Any]], np.ndarray, np.ndarray]:
    """Breaks of a file-order stamp sequence, its outlier stamps and its longest segment.

    Returns (breaks, outlier mask, keep mask), masks in file order; ``keep`` marks the longest
    consistent segment without its outlier stamps. Each break: ``kind`` (``backward_jump`` or
    ``gap``), ``message_index`` (file order, 0-based, the message after the break), ``t_ns`` (its
    stamp), ``t_s`` (seconds from the stream's first message), ``size_s`` (signed step).
    """
    t = np.asarray(t_file, dtype=np.int64)
    n = t.size
    back_ns = round(max_backward_jump_s * 1e9)
    gap_ns = None if max_gap_s is None else round(max_gap_s * 1e9)
    cut = np.zeros(max(n - 1, 0), bool)
    if blocks and len(blocks) > 1:
        ends = np.cumsum(blocks)[:-1] - 1
        cut[ends[(ends >= 0) & (ends < n - 1)]] = True
    ok = _steps_ok(t, back_ns, gap_ns, cut)
    outlier = np.zeros(n, bool)
    if n >= 3:
        skip = t[2:] - t[:-2]  # the step over message i, from i - 1 to i + 1
        skip_ok = (skip >= -back_ns) & (True if gap_ns is None else skip <= gap_ns)
        outlier[1:-1] = ~ok[:-1] & ~ok[1:] & skip_ok & ~cut[:-1] & ~cut[1:]
    idx = np.flatnonzero(~outlier)
    tk = t[idx]
    cut_k = np.zeros(max(idx.size - 1, 0), bool)
    # A step between two kept messages crosses a block end when one lies between them.
    if blocks and len(blocks) > 1 and idx.size > 1:
        starts = np.concatenate([[0], np.cumsum(blocks)[:-1]])
        blk = np.searchsorted(starts, idx, side="right")
        cut_k = blk[1:] != blk[:-1]
    ok_k = _steps_ok(tk, back_ns, gap_ns, cut_k)
    brk = np.flatnonzero(~ok_k)  # break between kept message brk and brk + 1
    t0 = int(t[0]) if n else 0
    breaks = []
    for b in brk:
        step = int(tk[b + 1]) - int(tk[b])
        breaks.append(
            {
                "kind": "backward_jump" if step < 0 else "gap",
                "message_index": int(idx[b + 1]),
                "t_ns": int(tk[b + 1]),
                "t_s": (int(tk[b]) - t0) * 1e-9,
                "size_s": step * 1e-9,
            }
        )
    keep = np.zeros(n, bool)
    if idx.size:
        bounds = np.concatenate([[0], brk + 1, [idx.size]])
        k = int(np.argmax(np.diff(bounds)))  # the first of equally long segments
        keep[idx[bounds[k] : bounds[k + 1]]] = True
    return breaks, outlier, keep


def keep_rows(data: TopicData, keep: np.ndarray) -> None:
    """Keep, in place, the rows of ``data`` (time-sorted) where ``keep`` is True."""
    data.t_ns = np.ascontiguousarray(data.t_ns[keep])
    for k, v in list(data.columns.items()):
        if isinstance(v, np.ndarray) and v.shape[:1] == keep.shape:
            data.columns[k] = (
                np.ascontiguousarray(v[keep]) if v.ndim == 1 else np.asfortranarray(v[keep])
            )
    data.stats.file_order = None  # consumed: the rows no longer match it


def _file_order_stamps(data: TopicData) -> np.ndarray:
    perm = data.stats.file_order
    if perm is None:
        return data.t_ns
    t = np.empty_like(data.t_ns)
    t[perm] = data.t_ns
    return t


def timing_verdict(
    src: str,
    name: str,
    topic: str,
    t_file: np.ndarray,
    limits: dict[str, Any] | None,
    *,
    gaps: bool,
    blocks: list[int] | None = None,
) -> tuple[np.ndarray | None, dict[str, Any]]:
    """``ingest.timing`` on one stream's stamps in file order: (rows to keep in file order, or
    None when all are kept; its ``timing`` QA entry). ``gaps=False`` checks backward jumps only.
    Raises :class:`TimingError` under ``on_violation: refuse``."""
    lim = {**DEFAULT_TIMING, **(limits or {})}
    max_gap = float(lim["max_gap_s"]) if gaps else None
    breaks, outlier, keep = timing_segments(
        t_file, float(lim["max_backward_jump_s"]), max_gap, blocks
    )
    n_out = int(outlier.sum())
    qa: dict[str, Any] = {
        "max_backward_jump_s": float(lim["max_backward_jump_s"]),
        "max_gap_s": max_gap,
        "backward_jumps": sum(b["kind"] == "backward_jump" for b in breaks),
        "gaps_over_limit": sum(b["kind"] == "gap" for b in breaks),
        "outlier_stamps": n_out,
        "breaks": [{k: v for k, v in b.items() if k != "t_ns"} for b in breaks[:_LISTED]],
        "action": "none",
        "samples_kept": int(t_file.size),
        "samples_dropped": 0,
    }
    if not breaks and not n_out:
        return None, qa
    if lim["on_violation"] == "refuse":
        if breaks:
            b = breaks[0]
            what = (
                f"jump back by {-b['size_s']:.3f} s (limit ingest.timing.max_backward_jump_s = "
                f"{lim['max_backward_jump_s']} s)"
                if b["kind"] == "backward_jump"
                else f"gap of {b['size_s']:.3f} s (limit ingest.timing.max_gap_s = {max_gap} s)"
            )
            where = f"message {b['message_index']} (file order), {b['t_s']:.3f} s after the first"
        else:
            i = int(np.flatnonzero(outlier)[0])
            what = "stamp inconsistent with both its neighbours (a corrupted time field)"
            where = f"message {i} (file order), {(int(t_file[i]) - int(t_file[0])) * 1e-9:.3f} s"
        raise TimingError(
            f"{src}: stream {name} (topic {topic!r}): time stamps {what} at {where}; "
            f"{len(breaks)} break(s) and {n_out} outlier stamp(s) in all. Set "
            "ingest.timing.on_violation: truncate to keep the longest consistent segment"
        )
    kept = t_file[keep]
    qa.update(
        action="kept the longest consistent segment" if breaks else "dropped the outlier stamps",
        samples_kept=int(keep.sum()),
        samples_dropped=int(t_file.size - keep.sum()),
        kept_span_s=[
            (int(kept.min()) - int(t_file[0])) * 1e-9 if kept.size else None,
            (int(kept.max()) - int(t_file[0])) * 1e-9 if kept.size else None,
        ],
    )
    return keep, qa


def check_stream_timing(
    src: str, name: str, data: TopicData, limits: dict[str, Any] | None, *, gaps: bool
) -> dict[str, Any]:
    """:func:`timing_verdict` on one decoded MCAP stream, its rows cut in place."""
    keep, qa = timing_verdict(
        src,
        name,
        data.topic,
        _file_order_stamps(data),
        limits,
        gaps=gaps,
        blocks=data.stats.file_blocks,
    )
    if keep is not None:
        perm = data.stats.file_order
        keep_rows(data, keep if perm is None else keep[perm])
    return qa


def _describe(b: dict[str, Any]) -> str:
    return f"{b['kind']} of {b['size_s']:.3f} s at message {b['message_index']}"


def clip_to_span(data: TopicData, t_lo: int, t_hi: int) -> int:
    """Drop, in place, the rows of ``data`` outside [t_lo, t_hi] ns; returns how many."""
    keep = (data.t_ns >= t_lo) & (data.t_ns <= t_hi)
    n = int((~keep).sum())
    if n:
        keep_rows(data, keep)
    return n


def mcap_timing(src: str, streams: dict[str, TopicData], limits: dict[str, Any] | None) -> dict:
    """``ingest.timing`` on every stream of an MCAP run (IMU: jumps and gaps; others: jumps),
    then the others clipped to a truncated IMU's span. Returns the ``timing`` QA entry."""
    qa = {"imu": check_stream_timing(src, "imu", streams["imu"], limits or {}, gaps=True)}
    for name, d in streams.items():
        if name != "imu":
            qa[name] = check_stream_timing(src, name, d, limits or {}, gaps=False)
    imu = streams["imu"]
    if qa["imu"]["samples_dropped"] and imu.t_ns.size:
        lo, hi = int(imu.t_ns[0]) - CLIP_MARGIN_NS, int(imu.t_ns[-1]) + CLIP_MARGIN_NS
        for name, d in streams.items():
            if name == "imu":
                continue
            span = (int(d.t_ns[0]), int(d.t_ns[-1])) if d.t_ns.size else None
            qa[name]["clipped_to_imu_segment"] = clip_to_span(d, lo, hi)
            if span and not d.t_ns.size:
                raise TimingError(
                    f"{src}: stream {name} (topic {d.topic!r}) has no sample within the kept "
                    f"IMU segment [{lo + CLIP_MARGIN_NS}, {hi - CLIP_MARGIN_NS}] ns (its own "
                    f"span: [{span[0]}, {span[1]}] ns); the IMU timing breaks are in qa of the "
                    "IMU: " + "; ".join(_describe(b) for b in qa["imu"]["breaks"][:3])
                )
    return qa


#: Repeated stamps up to this fraction of a stream are dropped (a driver that republishes a
#: message); more means the clock itself is broken, and the stream is refused.
MAX_REPEATED_FRACTION = 0.01


def check_stamps_increase(src: str, streams: dict[str, TopicData]) -> dict[str, int]:
    """Make every stream's sorted stamps strictly increase, or refuse it in one line naming the
    stream, its topic and the message. Returns the repeats dropped per stream (for qa.json).

    The reader sorts by time, so a clock that stood still (every IMU message stamped alike, a
    logger that copied one header) reaches the stages as stamps that do not increase: rates
    divide by a zero spacing, filters get no sample rate. A few repeats (a driver republishing
    a GNSS fix) are dropped, the first of each stamp kept; beyond
    :data:`MAX_REPEATED_FRACTION` of the stream the stream is refused here, rather than as a
    ZeroDivisionError three calls later.
    """
    from pipeline.stages.units import first_repeated_stamp

    dropped: dict[str, int] = {}
    for name, d in streams.items():
        bad = first_repeated_stamp(d.t_ns, d.stats.file_order)
        if bad is None:
            continue
        if bad["repeats"] <= MAX_REPEATED_FRACTION * d.t_ns.size:
            keep = np.concatenate([[True], np.diff(d.t_ns) > 0])
            keep_rows(d, keep)
            dropped[name] = bad["repeats"]
            continue
        raise TimingError(
            f"{src}: stream {name} (topic {d.topic!r}): time stamps do not increase: message "
            f"{bad['message_index']} (file order) repeats the stamp before it "
            f"({bad['t_ns']} ns); {bad['repeats']} of {d.t_ns.size} messages do (more than "
            f"{MAX_REPEATED_FRACTION:.0%}). Check the logger's clock (ingest.time_source: log "
            "uses the MCAP log time instead)",
            file=src,
            place=f"{name} message {bad['message_index']}",
        )
    return dropped


def _runs(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(first, last) indices of the runs of True in ``mask``."""
    m = np.concatenate([[False], mask, [False]])
    d = np.diff(m.astype(np.int8))
    return np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1


def stuck_intervals(t_ns: np.ndarray, xyz: np.ndarray, stuck_min_s: float) -> dict[str, Any]:
    """Saturated and frozen intervals of one 3-axis sensor, ``xyz`` (n, 3) in the sensor frame.

    Saturated: an axis at its own extreme |value| (the largest over the stream, non-zero) for at
    least ``stuck_min_s``. Frozen: consecutive samples identical on all three axes for at least
    ``stuck_min_s``. Times in seconds from the first sample; intervals are [start, stop].
    """
    t = np.asarray(t_ns, dtype=np.int64)
    x = np.asarray(xyz, dtype=np.float64)
    min_ns = round(stuck_min_s * 1e9)
    out: dict[str, Any] = {"stuck_min_s": stuck_min_s, "saturated": [], "frozen": []}
    if t.size < 2:
        return out
    t0 = int(t[0])

    def interval(a: int, b: int) -> dict[str, Any]:
        return {"start_s": (int(t[a]) - t0) * 1e-9, "stop_s": (int(t[b]) - t0) * 1e-9}

    n_sat = 0
    for ax in range(3):
        v = np.abs(x[:, ax])
        top = float(v.max())
        if not top > 0:
            continue  # an all-zero axis is frozen, not saturated
        a, b = _runs(v == top)
        long = (t[b] - t[a]) >= min_ns
        n_sat += int(long.sum())
        for i, j in zip(a[long][:_LISTED].tolist(), b[long][:_LISTED].tolist(), strict=True):
            out["saturated"].append({"axis": "xyz"[ax], "value": float(x[i, ax]), **interval(i, j)})
    same = np.all(x[1:] == x[:-1], axis=1)
    a, b = _runs(same)  # run of equal steps k..m = samples k..m + 1
    b = b + 1
    long = (t[b] - t[a]) >= min_ns
    for i, j in zip(a[long][:_LISTED].tolist(), b[long][:_LISTED].tolist(), strict=True):
        out["frozen"].append({"axes": "xyz", "samples": j - i + 1, **interval(i, j)})
    out["saturated_intervals"] = n_sat
    out["frozen_intervals"] = int(long.sum())
    return out


def imu_sanity(
    t_ns: np.ndarray, gyro: np.ndarray, accel: np.ndarray, params: dict[str, Any] | None
) -> dict[str, Any]:
    """The ``sanity`` QA entry of an IMU stream (sensor frame, (n, 3) each): flags only."""
    p = {**DEFAULT_SANITY, **(params or {})}
    s = float(p["stuck_min_s"])
    return {
        "frame": "sensor",
        "gyro": stuck_intervals(t_ns, gyro, s),
        "accel": stuck_intervals(t_ns, accel, s),
    }
