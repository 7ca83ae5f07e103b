"""The Crossbow reader of the ingest skeleton (:mod:`pipeline.stages.ingest`): an IMU300CC
serial capture with its companion speed / wheel-tick log on the host clock.

open (:func:`open_crossbow`: the capture's packets, its timer's direction, the companion log's
speed) → read (:func:`read_crossbow_streams`: timer wraps lost with dropped packets restored,
the timing contract, sensor flags) → align (:func:`align_crossbow`: the IMU into body FRD and
onto the host clock, t_host = t_imu + offset) → tables (:func:`crossbow_tables`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import LogError
from pipeline.frames import sensor_to_body_frd_columns
from pipeline.io.digest import source_hash_file
from pipeline.io.tables import empty_columns
from pipeline.stages.ingest_common import RunTables, stream_qa
from pipeline.stages.stream_sanity import imu_sanity
from pipeline.stages.units import is_default, merged_units


def companion_reader(log: Any) -> Callable[..., Any]:
    """The function that read a companion log (``read_any_companion`` picks it by content)."""
    from pipeline.io.companion_csv import read_companion_csv
    from pipeline.io.companion_log import read_companion_log

    return read_companion_csv if log.meta.get("format") == "csv" else read_companion_log


def _companion_speed(log: Any, wheel_radius_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(t_ns, speed) of a companion log on its own clock; a tick log through eq. E.2."""
    if log.kind == "speed":
        return log.t_ns, log.values.astype(np.float64)
    from pipeline.core.velocity import speed_from_ticks

    t_speed, speed = speed_from_ticks(log.t_ns, log.increment_rad, wheel_radius_m, formula="E.2")
    # The wheel stood still before its first tick and after its last: the speed is 0 there
    # (one second either side, on the log's clock), not the first or last tick's speed.
    t_speed = np.concatenate(
        [
            [log.t_ns[0] - 1_000_000_000, log.t_ns[0]],
            t_speed,
            [log.t_ns[-1] + 1, log.t_ns[-1] + 1_000_000_000],
        ]
    )
    return t_speed, np.concatenate([[0.0, 0.0], speed, [0.0, 0.0]])


def _forward_velocity(cap: Any, rot: list) -> np.ndarray:
    """The integrated forward specific force (its first 3 s taken as rest): a velocity-like
    signal that rises at every pull-away and falls at every braking, as the speed log does,
    whereas |ω| stays flat until the first corner."""
    fx = sensor_to_body_frd_columns(cap.accel, rot)[0]
    t_s = cap.t_ns * 1e-9
    if t_s.size < 2:
        return np.zeros(t_s.size)
    fx = fx - np.median(fx[t_s - t_s[0] < 3.0])
    return np.concatenate([[0.0], np.cumsum(0.5 * (fx[1:] + fx[:-1]) * np.diff(t_s))])


def _crossbow_clock_offset(
    cap: Any, rot: list, t_speed: np.ndarray, speed: np.ndarray, capture: Any, companion: Any
) -> tuple[int, float]:
    """Host − IMU clock offset of a capture, aligning speed with the forward velocity."""
    from pipeline.io.companion_log import ClockOffsetError, estimate_clock_offset

    try:
        return estimate_clock_offset(cap.t_ns, _forward_velocity(cap, rot), t_speed, speed)
    except ClockOffsetError as e:
        raise ClockOffsetError(f"{capture} with {companion}: {e}") from None


@dataclass
class CrossbowRun:
    """One capture and its companion log as they go through the steps."""

    capture: str | Path
    companion: str | Path
    params: dict[str, Any]
    run: dict[str, Any]
    cap: Any  # pipeline.io.crossbow's decoded capture
    timer_qa: dict[str, Any]
    log: Any  # the companion log
    t_speed: np.ndarray
    speed: np.ndarray
    rot: list
    offset: Any  # clock_offset_ns: an int, or "estimate" until align_crossbow
    # read
    keep: np.ndarray | None = None  # the IMU samples the timing contract kept (None: all)
    wraps_qa: dict[str, Any] = field(default_factory=dict)
    timing_qa: dict[str, Any] = field(default_factory=dict)
    sanity_qa: dict[str, Any] = field(default_factory=dict)
    # align
    gyro: tuple[np.ndarray, ...] = ()
    accel: tuple[np.ndarray, ...] = ()
    quality: float | None = None
    t_imu: np.ndarray | None = None


def open_crossbow(capture: str | Path, params: dict[str, Any], run: dict[str, Any]) -> CrossbowRun:
    """The capture's packets (scaled mode, the configured ranges) and its timer's direction,
    and the companion log (``run['companion_log']``) as a speed on the host clock."""
    from pipeline.io.companion_csv import read_any_companion
    from pipeline.io.crossbow import check_timer_direction, read_crossbow

    if not is_default(merged_units(params, run)):
        raise LogError(
            f"{capture}: ingest.units applies to MCAP logs; a Crossbow capture's scales are "
            "ingest.crossbow.* and its companion log's runs.<run>.companion_csv.speed_unit",
            file=str(capture),
            place="ingest.units",
        )
    xb = params["crossbow"]
    cap = read_crossbow(
        capture,
        mode="scaled",
        gyro_range_dps=xb["gyro_range_dps"],
        accel_range_g=xb["accel_range_g"],
        divisor=xb["divisor"],
        tick_s=xb["tick_s"],
    )
    timer_qa = check_timer_direction(cap, xb["tick_s"])  # a count-up timer: refused
    companion = run["companion_log"]
    # motonav's v1 log, or a logger's plain CSV (columns by name or by runs.<run>.companion_csv).
    log = read_any_companion(companion, run.get("companion_csv"))
    t_speed, speed = _companion_speed(log, params["wheel_radius_m"])
    return CrossbowRun(
        capture=capture,
        companion=companion,
        params=params,
        run=run,
        cap=cap,
        timer_qa=timer_qa,
        log=log,
        t_speed=t_speed,
        speed=speed,
        rot=xb["mounting_rotation"],
        offset=run.get("clock_offset_ns", "estimate"),
    )


def read_crossbow_streams(s: CrossbowRun) -> None:
    """Timer wraps hidden by dropped packets restored from the host clock, then the timing
    contract (the longest consistent segment kept, if so configured) and the sensor flags."""
    from pipeline.io.companion_log import ClockOffsetError
    from pipeline.stages.crossbow_wraps import restore_lost_wraps
    from pipeline.stages.stream_sanity import timing_verdict

    cap, params = s.cap, s.params
    xb = params["crossbow"]
    # Packets the host dropped between two reads hide whole timer wraps: restored from the
    # host clock (pipeline.stages.crossbow_wraps), before the timing contract looks at them.
    approx = None if s.offset == "estimate" else int(s.offset)
    if approx is None:
        try:
            approx = _crossbow_clock_offset(cap, s.rot, s.t_speed, s.speed, s.capture, s.companion)[
                0
            ]
        except ClockOffsetError:
            pass  # refused below, on the segment that is kept, as without lost wraps
    if approx is not None:
        cap.t_ns, s.wraps_qa = restore_lost_wraps(
            cap.t_ns,
            cap.timer_raw,
            cap.byte_offset,
            _forward_velocity(cap, s.rot),
            s.t_speed,
            s.speed,
            tick_s=xb["tick_s"],
            min_quality=params["clock_offset_min_quality"],
            approx_offset_ns=approx,
        )
    else:
        s.wraps_qa = {"skipped": "no clock offset to align the companion log with"}
    s.keep, s.timing_qa = timing_verdict(
        str(s.capture), "imu", "crossbow timer", cap.t_ns, params.get("timing"), gaps=True
    )
    if s.keep is not None:  # the longest consistent segment (ingest.timing.on_violation)
        for f in ("t_ns", "gyro", "accel", "temperature_c", "timer_raw", "byte_offset"):
            setattr(cap, f, getattr(cap, f)[s.keep])
    s.sanity_qa = imu_sanity(cap.t_ns, cap.gyro, cap.accel, params.get("sanity"))


def align_crossbow(s: CrossbowRun) -> None:
    """The IMU in body FRD and on the host clock: the configured offset, or one estimated
    from motion onset (refused below ``ingest.clock_offset_min_quality``)."""
    from pipeline.io.companion_log import ClockOffsetError
    from pipeline.stages.stream_sanity import CLIP_MARGIN_NS

    cap = s.cap
    s.gyro = sensor_to_body_frd_columns(cap.gyro, s.rot)
    s.accel = sensor_to_body_frd_columns(cap.accel, s.rot)
    if s.offset == "estimate":
        min_q = s.params["clock_offset_min_quality"]
        s.offset, s.quality = _crossbow_clock_offset(
            cap, s.rot, s.t_speed, s.speed, s.capture, s.companion
        )
        # The user asked for an estimate: one that is not trustworthy is an error, not a guess.
        if not s.quality >= min_q:
            raise ClockOffsetError(
                f"{s.capture} with {s.companion}: the estimated clock offset {s.offset * 1e-9:.3f} s "
                f"has quality {s.quality:.3f}, below ingest.clock_offset_min_quality = {min_q}: "
                "not trustworthy; give runs.<run>.clock_offset_ns (host time of the first packet)"
            )
    s.t_imu = t_imu = cap.t_ns + int(s.offset)
    if s.keep is not None:  # the speed log clipped to the kept IMU segment
        inside = (s.t_speed >= t_imu[0] - CLIP_MARGIN_NS) & (
            s.t_speed <= t_imu[-1] + CLIP_MARGIN_NS
        )
        s.t_speed, s.speed = s.t_speed[inside], s.speed[inside]
        s.timing_qa["speed_clipped_to_imu_segment"] = int((~inside).sum())


def crossbow_tables(s: CrossbowRun) -> RunTables:
    """The ``imu`` table from the capture, ``speed`` (and ``wheel_ticks``) from the companion
    log, an empty ``reference`` (a capture has none), and QA."""
    assert s.t_imu is not None
    st, xb, log = s.cap.stats, s.params["crossbow"], s.log
    # Losses in packets, from the timer gaps: a 0xFF byte inside damaged data that fails its
    # checksum is a candidate header, not a lost packet (it stays counted as checksum_failures).
    packets_lost = int(sum(n for _, n in st.gaps))
    packets_lost += sum(
        r.get("packets_lost_beyond_decoder", 0) for r in s.wraps_qa.get("steps", [])
    )
    cap_hash, log_hash = source_hash_file(s.capture), source_hash_file(s.companion)
    clock = {
        "clock_offset_ns": int(s.offset),
        "estimated": s.quality is not None,
        "estimate_quality": s.quality,
    }
    prov = {
        "source_path": str(s.capture),
        "source_blake3": cap_hash,
        "reader": f"{_capture_reader().__module__} (18-byte scaled-mode packets)",
        "messages_read": st.packets_ok,
        "messages_dropped": packets_lost,
        "checksum_failures": st.checksum_failures,
        "bytes_skipped": st.bytes_skipped,
        "resyncs": st.resyncs,
        "gaps": [list(g) for g in st.gaps],
        "trailing_partial_bytes": st.trailing_partial_bytes,
        "scale": {k: xb[k] for k in ("gyro_range_dps", "accel_range_g", "divisor", "tick_s")},
        "mounting_rotation_flu_from_sensor": s.rot,
        "clock": clock,
    }
    imu = {
        "t_ns": s.t_imu,
        **{f"gyro_{a}": s.gyro[i] for i, a in enumerate("xyz")},
        **{f"accel_{a}": s.accel[i] for i, a in enumerate("xyz")},
    }
    sprov = {
        "source_path": str(s.companion),
        "source_blake3": log_hash,
        "reader": f"{companion_reader(log).__module__} ({log.kind})",
        "messages_read": int(log.t_ns.size),
        "messages_dropped": log.n_malformed,
        "malformed_lines": [list(m) for m in log.malformed],
    }
    ref_prov = {
        "source_path": str(s.capture),
        "source_blake3": cap_hash,
        "reference": "none in a Crossbow capture",
    }
    if log.kind == "wheel_ticks":
        wt_cols = {
            "t_ns": log.t_ns,
            "count": log.values.astype(np.int64),
            "increment_rad": np.full(log.t_ns.size, float(log.increment_rad)),
        }
    else:
        wt_cols = empty_columns("wheel_ticks")
    tables = {
        "imu": (imu, prov),
        "speed": ({"t_ns": s.t_speed, "speed_mps": s.speed}, sprov),
        "reference": (empty_columns("reference"), ref_prov),
        "wheel_ticks": (wt_cols, sprov),
    }
    return RunTables(tables, _crossbow_qa(s, packets_lost, clock))


def _capture_reader() -> Callable[..., Any]:
    from pipeline.io.crossbow import read_crossbow

    return read_crossbow


def _crossbow_qa(s: CrossbowRun, packets_lost: int, clock: dict[str, Any]) -> dict[str, Any]:
    st = s.cap.stats
    qa = {
        "source": str(s.capture),
        "format": "crossbow",
        "imu": stream_qa(
            s.t_imu,
            packets=st.packets_ok,
            packets_lost=packets_lost,
            dropped=packets_lost,
            checksum_failures=st.checksum_failures,
            bytes_skipped=st.bytes_skipped,
            resyncs=st.resyncs,
            packet_gaps=len(st.gaps),
            trailing_partial_bytes=st.trailing_partial_bytes,
            ascii_runs=len(st.ascii_runs),
            timer=s.timer_qa,
            timer_wraps=s.wraps_qa,
            timing=s.timing_qa,
            sanity=s.sanity_qa,
        ),
        "speed": stream_qa(
            s.t_speed, source=str(s.companion), kind=s.log.kind, malformed_lines=s.log.n_malformed
        ),
        "clock_offset": clock,
    }
    # The decoder's timer gaps are the packet gaps: the spacing rule of stream_qa (5x the
    # median) misses the one- and two-packet losses that make most of them.
    qa["imu"]["gaps"] = max(qa["imu"].get("gaps", 0), len(st.gaps))
    return qa
