"""Stage ``ingest``: a raw log → canonical ``imu``, ``speed`` and ``reference`` tables + QA.

Two kinds of raw log: a ROS 2 MCAP (:func:`ingest_mcap`), or a Crossbow IMU300CC serial capture
with its companion speed / wheel-tick log (:func:`ingest_crossbow`). IMU vectors are rotated by
the configured mounting rotation (sensor frame → vehicle FLU) and then into body FRD; reference
poses go from ENU to NED (:mod:`pipeline.frames`). Both write ``qa.json``: sample rates, gaps,
dropped or invalid packets and messages, salvage, time span and clock offset, per stream.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.errors import LogError
from pipeline.frames import (
    enu_to_ned_position,
    quat_enu_flu_to_euler_ned,
    sensor_to_body_frd_columns,
)
from pipeline.io.digest import source_hash_file, source_hasher
from pipeline.io.mcap import (
    McapIngestError,
    TopicData,
    TopicRequest,
    inspect,
    read_topics,
)
from pipeline.io.tables import empty_columns, write_table
from pipeline.progress import HashProgress, Progress
from pipeline.stages.registry import Arg, Param, Stage
from pipeline.stages.stream_sanity import check_stamps_increase, imu_sanity, mcap_timing
from pipeline.stages.units import (
    apply_units,
    check_units,
    is_default,
    merged_units,
    up_sensor_axis,
)
from pipeline.stages.units import problems as unit_problems

#: Where the forward speed sits in each supported speed message type.
_SPEED_FIELDS = {
    "geometry_msgs/msg/TwistStamped": ("linear", 0),
    "geometry_msgs/msg/TwistWithCovarianceStamped": ("linear", 0),
    "nav_msgs/msg/Odometry": ("linear", 0),
    "std_msgs/msg/Float64": ("data", None),
}


def _provenance(
    src: str, src_hash: str, data: TopicData, extra: dict[str, Any] | None = None
) -> dict[str, Any]:
    s = data.stats
    prov = {
        "source_path": src,
        "source_blake3": src_hash,
        # The reader's name as recorded since the first release (the code now lives in
        # pipeline.io.mcap): kept, so tables made before and after the move compare equal.
        "reader": "pipeline.io.mcap_ros2 ("
        + ("vectorised CDR fast path" if s.fast_path else "generic decoder")
        + ")",
        "topic": data.topic,
        "schema": data.schema_name,
        "messages_read": s.messages_read,
        "messages_dropped": s.messages_dropped,
        "chunks_dropped": s.chunks_dropped,
        "out_of_order_sorted": s.out_of_order,
        "duplicate_stamps": s.duplicates,
        "gaps": [list(g) for g in s.gaps],
        "truncated": s.truncated,
        "stopped_at_offset": s.stopped_at_offset,
        "crc_checked": s.crc_checked,
        "crc_failures": s.crc_failures,
    }
    prov.update(extra or {})
    return prov


def drop_non_finite(data: TopicData, fields: list[str]) -> dict[str, Any]:
    """Drop, in place, the messages of ``data`` whose ``fields`` hold a NaN or an infinity.

    One NaN sample would otherwise spread: the zero-phase filter turns thousands of its
    neighbours into NaN, and the rest detection finds no rest. Returns the QA entry: how many
    were dropped, and the times of the first few (seconds from the stream's first message).
    """
    keep = np.ones(data.t_ns.size, bool)
    for f in fields:
        v = data.columns.get(f)
        if v is not None and np.issubdtype(v.dtype, np.floating):
            keep &= np.isfinite(v.reshape(v.shape[0], -1)).all(axis=1)
    n = int((~keep).sum())
    if n == 0:
        return {"non_finite_dropped": 0}
    t0 = int(data.t_ns[0])
    where = [(int(t) - t0) * 1e-9 for t in data.t_ns[~keep][:5]]
    data.t_ns = data.t_ns[keep]
    for k, v in list(data.columns.items()):
        if isinstance(v, np.ndarray) and v.shape[:1] == keep.shape:
            data.columns[k] = (
                np.ascontiguousarray(v[keep]) if v.ndim == 1 else np.asfortranarray(v[keep])
            )
    return {"non_finite_dropped": n, "non_finite_first_s": where}


def stream_qa(t_ns: np.ndarray, **extra: Any) -> dict[str, Any]:
    """Rate (median and mean), span and gaps (spacing > 5× the median, > 0.5 s, > 2 s) of one
    time-stamped stream."""
    t = np.asarray(t_ns, dtype=np.int64)
    qa: dict[str, Any] = {"samples": int(t.size)}
    if t.size >= 2:
        dt = np.diff(t)
        med = float(np.median(dt))
        big = dt > 5 * med
        qa.update(
            rate_hz=1e9 / med if med > 0 else None,
            span_s=(int(t[-1]) - int(t[0])) * 1e-9,
            gaps=int(big.sum()),
            gap_total_s=float(dt[big].sum() * 1e-9),
            largest_gap_s=float(dt.max() * 1e-9) if big.any() else 0.0,
            non_increasing_stamps=int((dt <= 0).sum()),
            # The median spacing hides an irregular stream (a phone's 42 Hz IMU reads 50 Hz
            # by its median): the mean rate and gaps by absolute thresholds say what it is.
            rate_mean_hz=(t.size - 1) / ((int(t[-1]) - int(t[0])) * 1e-9) if t[-1] > t[0] else None,
            gaps_over_0_5s=int((dt > 500_000_000).sum()),
            gaps_over_2s=int((dt > 2_000_000_000).sum()),
        )
    qa.update(extra)
    return qa


def _write_qa(path: Path, qa: dict[str, Any]) -> None:
    path.write_text(json.dumps(qa, indent=1, sort_keys=True, default=float) + "\n")


def _find_topic(src: str, schemas: dict[str, str], wanted: list[str], role: str) -> str:
    """The one topic carrying one of ``wanted`` schemas (config ``ingest.topics.<role>: null``)."""
    found = sorted(t for t, sch in schemas.items() if sch in wanted)
    if len(found) == 1:
        return found[0]
    listing = ", ".join(f"{t} [{schemas[t]}]" for t in found) or "none"
    raise McapIngestError(
        f"{src}: ingest.topics.{role} is not set and {'several topics' if found else 'no topic'} "
        f"carry {' or '.join(wanted)}: {listing}; set ingest.topics.{role}"
    )


def gnss_origin_used(ref: TopicData, origin: list[float] | None) -> list[float]:
    """The geodetic origin (lat °, lon °, alt m) :func:`gnss_reference` puts at local (0, 0): the
    configured one, else the first valid fix. Recorded in the reference table's provenance
    (``gnss_origin``) so that later stages (the GIS export) can return to WGS-84."""
    from pipeline.io.geodesy import fixes_to_enu

    if origin:
        return [float(v) for v in origin]
    c = ref.columns
    # The origin fixes_to_enu takes (the first valid fix, its altitude filled if unknown).
    _, _, org = fixes_to_enu(c["latitude"], c["longitude"], c["altitude"], c["status"], None)
    return [float(v) for v in org]


def gnss_reference(ref: TopicData, origin: list[float] | None) -> dict[str, np.ndarray]:
    """GNSS fixes → reference table in the survey's local frame (roll and pitch unknown: NaN).

    ``origin`` (lat °, lon °, alt m) is the geodetic position of the survey's local (0, 0); without
    it the first valid fix is the origin, which suits ATE against the reference but not survey
    scores. Fixes with status < 0 are dropped. Yaw is the direction of travel between fixes.
    """
    from pipeline.core.trajectory_metrics import heading_from_path
    from pipeline.io.geodesy import fixes_to_enu

    c = ref.columns
    org = tuple(origin) if origin else None
    enu, ok, _ = fixes_to_enu(c["latitude"], c["longitude"], c["altitude"], c["status"], org)
    x, y = enu[:, 1], enu[:, 0]  # NED: north, east
    yaw = heading_from_path(np.column_stack([x, y])) if x.size >= 2 else np.zeros(x.size)
    nan = np.full(x.size, np.nan)
    return {
        "t_ns": ref.t_ns[ok],
        "x_m": x,
        "y_m": y,
        "yaw_rad": yaw,
        "roll_rad": nan,
        "pitch_rad": nan,
    }


def reference_speed(ref: dict[str, np.ndarray] | None) -> tuple[np.ndarray, np.ndarray]:
    """A 50 Hz forward speed from a reference track's ground speed (0 across its holes)."""
    from pipeline.core.motion import reference_velocity

    if ref is None or ref["t_ns"].size < 2:
        raise McapIngestError("ingest.speed_from_reference: the reference has fewer than 2 fixes")
    t = np.arange(int(ref["t_ns"][0]), int(ref["t_ns"][-1]) + 1, 20_000_000, dtype=np.int64)
    sp, _, ok = reference_velocity(ref["t_ns"], ref["x_m"], ref["y_m"], t, 1.0)
    return t, np.where(ok, sp, 0.0)


def odometry_reference(ref: TopicData) -> dict[str, np.ndarray]:
    """``nav_msgs/Odometry`` poses (ENU, FLU) → reference table (NED position, Euler angles)."""
    pos = ref.columns["position"]
    x, y = enu_to_ned_position(pos[:, 0], pos[:, 1])
    psi, phi, theta = quat_enu_flu_to_euler_ned(ref.columns["orientation"])
    return {
        "t_ns": ref.t_ns,
        "x_m": x,
        "y_m": y,
        "yaw_rad": psi,
        "roll_rad": phi,
        "pitch_rad": theta,
    }


def ingest(
    src: str | Path, out_dir: str | Path, params: dict[str, Any], run: dict[str, Any]
) -> None:
    """Ingest one run's raw log, dispatching on ``run['format']`` (``mcap`` or ``crossbow``)."""
    if run.get("format", "mcap") == "crossbow":
        ingest_crossbow(src, run["companion_log"], out_dir, params, run)
    else:
        ingest_mcap(src, out_dir, params, run)


_IMU_FIELDS = ("angular_velocity", "linear_acceleration")


def imu_mcap_to_table(
    src: str, topic: str, out_path: str | Path, opts: dict[str, Any], rot: list
) -> TopicData:
    """The IMU topic of an MCAP file → the canonical ``imu`` table in the body frame (FRD).

    The stage's IMU work on its own (``benchmarks/bench_mcap_ingest.py`` times it):
    :func:`ingest_mcap` reads every topic in one pass and writes with :func:`write_imu_table`.
    ``opts`` are the :class:`TopicRequest` options (``time_source``) and ``validate_crcs``, ``rot``
    the sensor's mounting rotation. Returns the decoded topic, as :func:`write_imu_table` left it.
    """
    # Decode only the columns the canonical tables need: memory then follows the output.
    req = TopicRequest(topic, None, opts["time_source"], list(_IMU_FIELDS))
    h = source_hasher()  # the provenance hash, fed by the same reads as the decoder
    (imu,) = read_topics(src, [req], validate_crcs=opts["validate_crcs"], digest=h)
    write_imu_table(src, h.hexdigest(), imu, out_path, rot)
    return imu


def write_imu_table(
    src: str, src_hash: str, imu: TopicData, out_path: str | Path, rot: list
) -> tuple[tuple[np.ndarray, ...], tuple[np.ndarray, ...]]:
    """Write the decoded IMU topic as the canonical ``imu`` table in the body frame (FRD).

    The vector columns are rotated in place and removed from ``imu`` (its counts and stats stay
    for the QA table): they are not used in the sensor frame afterwards. Returns the body-FRD
    (gyro, accel) columns.
    """
    if imu.schema_name != "sensor_msgs/msg/Imu":
        raise McapIngestError(
            f"{src}: topic {imu.topic!r} is {imu.schema_name}, expected sensor_msgs/msg/Imu"
        )
    gyro = sensor_to_body_frd_columns(imu.columns.pop("angular_velocity"), rot, overwrite=True)
    accel = sensor_to_body_frd_columns(imu.columns.pop("linear_acceleration"), rot, overwrite=True)
    write_table(
        out_path,
        "imu",
        {
            "t_ns": imu.t_ns,
            **{f"gyro_{a}": gyro[i] for i, a in enumerate("xyz")},
            **{f"accel_{a}": accel[i] for i, a in enumerate("xyz")},
        },
        _provenance(src, src_hash, imu, {"mounting_rotation_flu_from_sensor": rot}),
    )
    return gyro, accel


def ingest_mcap(
    src: str | Path,
    out_dir: str | Path,
    params: dict[str, Any],
    run: dict[str, Any] | None = None,
) -> None:
    """Write ``imu.parquet``, ``speed.parquet`` and ``reference.parquet`` for one run.

    ``params`` is the ``ingest`` config section, ``run`` the run's section (its
    ``imu_mounting_rotation`` and ``stream_clock_offsets`` override the campaign's). The
    reference table is empty (with its provenance saying why) when no reference topic is
    configured. A mounting or clock offset of ``estimate`` is found from the log itself
    (:mod:`pipeline.stages.alignment`) and reported in ``qa.json``.
    """
    src = str(src)
    out = Path(out_dir)
    run = run or {}
    topics = {**params["topics"], **(run.get("topics") or {})}
    opts = {"validate_crcs": params["validate_crcs"], "time_source": params["time_source"]}
    rot = run.get("imu_mounting_rotation", params["imu_mounting_rotation"])
    offsets_wanted = run.get("stream_clock_offsets", params["stream_clock_offsets"])

    schemas = {r["topic"]: r["schema"] for r in inspect(src)}
    if not schemas:
        raise McapIngestError(
            f"{src}: no readable channel in the log ({Path(src).stat().st_size} bytes): cut "
            "before its first chunk, or not an MCAP log"
        )
    # No speed stream (a phone log): the forward speed is the reference's ground speed.
    speed_from_ref = bool(run.get("speed_from_reference", params.get("speed_from_reference")))
    topics = {
        **topics,
        "imu": topics["imu"] or _find_topic(src, schemas, ["sensor_msgs/msg/Imu"], "imu"),
        "speed": None
        if speed_from_ref
        else topics["speed"] or _find_topic(src, schemas, list(_SPEED_FIELDS), "speed"),
    }
    if speed_from_ref and not topics.get("reference"):
        raise McapIngestError(
            f"{src}: ingest.speed_from_reference needs a reference topic (ingest.topics.reference)"
        )

    # Check what each topic is before reading, then read them all in one pass: they share
    # chunks, which would otherwise be read and decompressed once per topic.
    requests = {
        "imu": TopicRequest(topics["imu"], None, opts["time_source"], list(_IMU_FIELDS)),
    }
    key, col = "", None
    if not speed_from_ref:
        speed_schema = schemas.get(topics["speed"])
        if speed_schema is None:
            raise McapIngestError(
                f"{src}: speed topic {topics['speed']!r} not present; topics: {sorted(schemas)}"
            )
        if speed_schema not in _SPEED_FIELDS:
            raise McapIngestError(
                f"{src}: topic {topics['speed']!r} is {speed_schema}; speed must be one of {sorted(_SPEED_FIELDS)}"
            )
        key, col = _SPEED_FIELDS[speed_schema]
        # std_msgs/Float64 has no header: only the log time exists.
        speed_time = "log" if speed_schema == "std_msgs/msg/Float64" else opts["time_source"]
        requests["speed"] = TopicRequest(topics["speed"], None, speed_time, [key])
    ref_schema = None
    if topics.get("reference"):
        ref_schema = schemas.get(topics["reference"])
        if ref_schema == "sensor_msgs/msg/NavSatFix":
            ref_fields = ["status", "latitude", "longitude", "altitude"]
        elif ref_schema == "nav_msgs/msg/Odometry":
            ref_fields = ["position", "orientation"]
        else:
            raise McapIngestError(
                f"{src}: reference topic {topics['reference']!r} is {ref_schema}, expected "
                "nav_msgs/msg/Odometry or sensor_msgs/msg/NavSatFix"
            )
        requests["reference"] = TopicRequest(
            topics["reference"], None, opts["time_source"], ref_fields
        )
    if topics.get("wheel_ticks"):
        requests["wheel_ticks"] = TopicRequest(
            topics["wheel_ticks"], None, opts["time_source"], ["count", "increment_rad"]
        )
    # The provenance hash is fed by the reads that decode: the file is read once, not twice.
    mb = Path(src).stat().st_size / 1e6
    h = HashProgress(source_hasher(), Progress(f"ingest {Path(src).name}: MB read", mb, every=8))
    results = read_topics(
        src, list(requests.values()), validate_crcs=opts["validate_crcs"], digest=h
    )
    got = dict(zip(requests, results, strict=True))
    src_hash = h.hexdigest()

    imu = got["imu"]
    # ingest.timing on the stamps as written (a jump or gap refused, or the longest consistent
    # IMU segment kept), before anything uses them; then the sensor flags (sensor frame).
    timing_qa = mcap_timing(src, got, params.get("timing"))
    repeats_dropped = check_stamps_increase(src, got)
    for name, n in repeats_dropped.items():
        timing_qa[name]["repeated_stamps_dropped"] = n
    # Non-finite samples are dropped and counted here, once, so no later stage spreads them.
    dropped_nf = {"imu": drop_non_finite(imu, list(_IMU_FIELDS))}
    sanity_qa = (
        imu_sanity(imu.t_ns, *(imu.columns[f] for f in _IMU_FIELDS), params.get("sanity"))
        if all(f in imu.columns for f in _IMU_FIELDS)
        else {}
    )
    if "speed" in got:
        dropped_nf["speed"] = drop_non_finite(got["speed"], [key])
    if "reference" in got:
        dropped_nf["reference"] = drop_non_finite(
            got["reference"], [f for f in ref_fields if f not in ("status", "altitude")]
        )
    # The log's units and signs (ingest.units, runs.<run>.units) to SI, before anything uses
    # the values (the mounting estimate levels on g, the rest detection thresholds in rad/s).
    units = merged_units(params, run)
    units_qa = apply_units(
        imu.columns.get("angular_velocity"),
        imu.columns.get("linear_acceleration"),
        None,
        units,
    )
    ref_table = None
    if "reference" in got and ref_schema == "sensor_msgs/msg/NavSatFix":
        ref_table = gnss_reference(got["reference"], params.get("gnss_origin"))
    elif "reference" in got:
        ref_table = odometry_reference(got["reference"])
    if speed_from_ref:
        spd = got["reference"]
        t_spd, u = reference_speed(ref_table)
    else:
        spd = got["speed"]
        t_spd = spd.t_ns
        u = spd.columns[key] if col is None else spd.columns[key][:, col]
        u = u * units_qa["speed_factor"] if units_qa["speed_factor"] != 1.0 else u
    mounting_qa: dict[str, Any] = {"method": "given", "rotation_flu_from_sensor": rot}
    if rot == "estimate":
        from pipeline.stages.alignment import estimate_mounting

        if imu.schema_name != "sensor_msgs/msg/Imu":
            raise McapIngestError(
                f"{src}: topic {imu.topic!r} is {imu.schema_name}, expected sensor_msgs/msg/Imu"
            )
        rot, mounting_qa = estimate_mounting(
            imu.t_ns,
            imu.columns["linear_acceleration"],
            imu.columns["angular_velocity"],
            t_spd,
            u,
        )
        rot = rot or [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
        if mounting_qa.get("applied"):
            from pipeline.stages.alignment import check_up_axis

            rot, up_qa = check_up_axis(
                imu.t_ns,
                imu.columns["angular_velocity"],
                rot,
                ref_table,
                max_lag_s=params["clock_offset_max_s"],
                min_quality=params["clock_offset_min_quality"],
            )
            mounting_qa = {**mounting_qa, **up_qa, "rotation_flu_from_sensor": rot}
    units_check = check_units(
        imu.t_ns,
        imu.columns["angular_velocity"],
        imu.columns["linear_acceleration"],
        rot,
        t_spd,
        u,
        ref_table,
        max_lag_s=params["clock_offset_max_s"],
        speed_from_reference=speed_from_ref,
    )
    frd = write_imu_table(src, src_hash, imu, out / "imu.parquet", rot)

    offsets = {"speed": 0, "reference": 0}
    offsets_qa: dict[str, Any] | str = "single clock (MCAP): no offsets configured"
    if any(v != 0 for v in offsets_wanted.values()):
        from pipeline.stages.alignment import estimate_clock_offsets

        if speed_from_ref:  # the speed is the reference's: it moves with the reference's clock
            offsets_wanted = {**offsets_wanted, "speed": 0}
        offsets, offsets_qa = estimate_clock_offsets(
            offsets_wanted,
            {"t_ns": imu.t_ns, "gyro_z": frd[0][2], "accel_x": frd[1][0]},
            {"t_ns": t_spd, "speed_mps": u},
            ref_table,
            max_lag_s=params["clock_offset_max_s"],
            min_quality=params["clock_offset_min_quality"],
        )
    shift = offsets["reference"] if speed_from_ref else offsets["speed"]
    spd_t = t_spd + np.int64(shift) if shift else t_spd
    spd_extra: dict[str, Any] = {"clock_offset_ns": shift}
    if speed_from_ref:
        spd_extra["speed"] = (
            "the reference's ground speed (ingest.speed_from_reference: the log has no speed "
            "stream; scores against that reference are then not independent of it)"
        )
    write_table(
        out / "speed.parquet",
        "speed",
        {"t_ns": spd_t, "speed_mps": u},
        _provenance(src, src_hash, spd, spd_extra),
    )

    ref_cols = empty_columns("reference")
    ref_prov: dict[str, Any] = {
        "source_path": src,
        "source_blake3": src_hash,
        "reference": "none configured",
    }
    if ref_table is not None:
        ref_cols = ref_table
        if offsets["reference"]:
            ref_cols = {**ref_cols, "t_ns": ref_cols["t_ns"] + np.int64(offsets["reference"])}
        extra: dict[str, Any] = {"clock_offset_ns": offsets["reference"]}
        if ref_schema == "sensor_msgs/msg/NavSatFix":
            extra["gnss_origin"] = gnss_origin_used(got["reference"], params.get("gnss_origin"))
        ref_prov = _provenance(src, src_hash, got["reference"], extra)
    write_table(out / "reference.parquet", "reference", ref_cols, ref_prov)

    wt_cols = empty_columns("wheel_ticks")
    wt_prov: dict[str, Any] = {
        "source_path": src,
        "source_blake3": src_hash,
        "wheel_ticks": "none configured",
    }
    wt = got.get("wheel_ticks")
    if wt is not None:
        if wt.schema_name != "motonav_msgs/msg/WheelTicks":
            raise McapIngestError(
                f"{src}: wheel-tick topic {topics['wheel_ticks']!r} is {wt.schema_name}, expected motonav_msgs/msg/WheelTicks"
            )
        wt_cols = {
            "t_ns": wt.t_ns,
            "count": wt.columns["count"].astype(np.int64),
            "increment_rad": wt.columns["increment_rad"],
        }
        wt_prov = _provenance(src, src_hash, wt)
    write_table(out / "wheel_ticks.parquet", "wheel_ticks", wt_cols, wt_prov)

    def qa_of(d: TopicData) -> dict[str, Any]:
        s = d.stats
        return stream_qa(
            d.t_ns,
            topic=d.topic,
            schema=d.schema_name,
            dropped=s.messages_dropped,
            chunks_dropped=s.chunks_dropped,
            crc_failures=s.crc_failures,
            crc_checked=s.crc_checked,
            out_of_order_sorted=s.out_of_order,
            truncated=s.truncated,
            salvaged_to_offset=s.stopped_at_offset,
        )

    qa = {
        "source": src,
        "format": "mcap",
        "imu": qa_of(imu) | dropped_nf["imu"] | {"timing": timing_qa["imu"], "sanity": sanity_qa},
        "speed": qa_of(spd) | dropped_nf["speed"] | {"timing": timing_qa["speed"]}
        if not speed_from_ref
        else stream_qa(spd_t, source="reference"),
        "clock_offset": offsets_qa,
        "mounting": mounting_qa,
        "units": {
            **units_qa,
            "speed_units": "not applied: the speed is the reference's (SI)"
            if speed_from_ref
            else "applied",
            "check": units_check,
            # Named here too, so a config written by hand shows them (motonav init fixes them).
            "problems": unit_problems(units_check, units, up_sensor_axis(rot)),
        },
    }
    if topics.get("reference"):
        qa["reference"] = qa_of(got["reference"]) | dropped_nf["reference"]
        qa["reference"]["timing"] = timing_qa["reference"]
    if wt is not None:
        qa["wheel_ticks"] = qa_of(wt) | {"timing": timing_qa["wheel_ticks"]}
    _write_qa(out / "qa.json", qa)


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


def ingest_crossbow(
    capture: str | Path,
    companion: str | Path,
    out_dir: str | Path,
    params: dict[str, Any],
    run: dict[str, Any],
) -> None:
    """A Crossbow serial capture plus its companion log → ``imu`` and ``speed`` tables.

    The capture's own time base (the unwrapped count-down timer) starts at 0 at its first packet;
    IMU times are put on the companion log's host clock as t_host = t_imu + offset, with the offset
    from ``run['clock_offset_ns']`` or, when that is ``"estimate"``, by cross-correlating motion
    onset in |ω| and speed (:func:`pipeline.io.companion_log.estimate_clock_offset`).
    """
    from pipeline.io.companion_csv import read_any_companion
    from pipeline.io.companion_log import ClockOffsetError
    from pipeline.io.crossbow import check_timer_direction, read_crossbow
    from pipeline.stages.crossbow_wraps import restore_lost_wraps
    from pipeline.stages.stream_sanity import CLIP_MARGIN_NS, timing_verdict

    out = Path(out_dir)
    xb = params["crossbow"]
    if not is_default(merged_units(params, run)):
        raise LogError(
            f"{capture}: ingest.units applies to MCAP logs; a Crossbow capture's scales are "
            "ingest.crossbow.* and its companion log's runs.<run>.companion_csv.speed_unit",
            file=str(capture),
            place="ingest.units",
        )
    cap = read_crossbow(
        capture,
        mode="scaled",
        gyro_range_dps=xb["gyro_range_dps"],
        accel_range_g=xb["accel_range_g"],
        divisor=xb["divisor"],
        tick_s=xb["tick_s"],
    )
    timer_qa = check_timer_direction(cap, xb["tick_s"])  # a count-up timer: refused
    # motonav's v1 log, or a logger's plain CSV (columns by name or by runs.<run>.companion_csv).
    log = read_any_companion(companion, run.get("companion_csv"))
    t_speed, speed = _companion_speed(log, params["wheel_radius_m"])
    rot = xb["mounting_rotation"]
    offset = run.get("clock_offset_ns", "estimate")
    min_q = params["clock_offset_min_quality"]
    # Packets the host dropped between two reads hide whole timer wraps: restored from the
    # host clock (pipeline.stages.crossbow_wraps), before the timing contract looks at them.
    approx = None if offset == "estimate" else int(offset)
    if approx is None:
        try:
            approx = _crossbow_clock_offset(cap, rot, t_speed, speed, capture, companion)[0]
        except ClockOffsetError:
            pass  # refused below, on the segment that is kept, as without lost wraps
    if approx is not None:
        cap.t_ns, wraps_qa = restore_lost_wraps(
            cap.t_ns,
            cap.timer_raw,
            cap.byte_offset,
            _forward_velocity(cap, rot),
            t_speed,
            speed,
            tick_s=xb["tick_s"],
            min_quality=min_q,
            approx_offset_ns=approx,
        )
    else:
        wraps_qa = {"skipped": "no clock offset to align the companion log with"}
    keep, timing_qa = timing_verdict(
        str(capture), "imu", "crossbow timer", cap.t_ns, params.get("timing"), gaps=True
    )
    if keep is not None:  # the longest consistent segment (ingest.timing.on_violation)
        for f in ("t_ns", "gyro", "accel", "temperature_c", "timer_raw", "byte_offset"):
            setattr(cap, f, getattr(cap, f)[keep])
    sanity_qa = imu_sanity(cap.t_ns, cap.gyro, cap.accel, params.get("sanity"))
    gyro = sensor_to_body_frd_columns(cap.gyro, rot)
    accel = sensor_to_body_frd_columns(cap.accel, rot)
    quality = None
    if offset == "estimate":
        offset, quality = _crossbow_clock_offset(cap, rot, t_speed, speed, capture, companion)
        # The user asked for an estimate: one that is not trustworthy is an error, not a guess.
        if not quality >= min_q:
            raise ClockOffsetError(
                f"{capture} with {companion}: the estimated clock offset {offset * 1e-9:.3f} s "
                f"has quality {quality:.3f}, below ingest.clock_offset_min_quality = {min_q}: "
                "not trustworthy; give runs.<run>.clock_offset_ns (host time of the first packet)"
            )
    t_imu = cap.t_ns + int(offset)
    if keep is not None:  # the speed log clipped to the kept IMU segment
        inside = (t_speed >= t_imu[0] - CLIP_MARGIN_NS) & (t_speed <= t_imu[-1] + CLIP_MARGIN_NS)
        t_speed, speed = t_speed[inside], speed[inside]
        timing_qa["speed_clipped_to_imu_segment"] = int((~inside).sum())
    st = cap.stats
    # Losses in packets, from the timer gaps: a 0xFF byte inside damaged data that fails its
    # checksum is a candidate header, not a lost packet (it stays counted as checksum_failures).
    packets_lost = int(sum(n for _, n in st.gaps))
    packets_lost += sum(r.get("packets_lost_beyond_decoder", 0) for r in wraps_qa.get("steps", []))
    cap_hash, log_hash = source_hash_file(capture), source_hash_file(companion)
    clock = {
        "clock_offset_ns": int(offset),
        "estimated": quality is not None,
        "estimate_quality": quality,
    }
    prov = {
        "source_path": str(capture),
        "source_blake3": cap_hash,
        "reader": "pipeline.io.crossbow (18-byte scaled-mode packets)",
        "messages_read": st.packets_ok,
        "messages_dropped": packets_lost,
        "checksum_failures": st.checksum_failures,
        "bytes_skipped": st.bytes_skipped,
        "resyncs": st.resyncs,
        "gaps": [list(g) for g in st.gaps],
        "trailing_partial_bytes": st.trailing_partial_bytes,
        "scale": {k: xb[k] for k in ("gyro_range_dps", "accel_range_g", "divisor", "tick_s")},
        "mounting_rotation_flu_from_sensor": rot,
        "clock": clock,
    }
    write_table(
        out / "imu.parquet",
        "imu",
        {
            "t_ns": t_imu,
            **{f"gyro_{a}": gyro[i] for i, a in enumerate("xyz")},
            **{f"accel_{a}": accel[i] for i, a in enumerate("xyz")},
        },
        prov,
    )
    sprov = {
        "source_path": str(companion),
        "source_blake3": log_hash,
        "reader": f"pipeline.io.companion_{'csv' if log.meta.get('format') == 'csv' else 'log'} ({log.kind})",
        "messages_read": int(log.t_ns.size),
        "messages_dropped": log.n_malformed,
        "malformed_lines": [list(m) for m in log.malformed],
    }
    write_table(out / "speed.parquet", "speed", {"t_ns": t_speed, "speed_mps": speed}, sprov)
    ref_cols = empty_columns("reference")
    write_table(
        out / "reference.parquet",
        "reference",
        ref_cols,
        {
            "source_path": str(capture),
            "source_blake3": cap_hash,
            "reference": "none in a Crossbow capture",
        },
    )
    if log.kind == "wheel_ticks":
        wt_cols = {
            "t_ns": log.t_ns,
            "count": log.values.astype(np.int64),
            "increment_rad": np.full(log.t_ns.size, float(log.increment_rad)),
        }
    else:
        wt_cols = empty_columns("wheel_ticks")
    write_table(out / "wheel_ticks.parquet", "wheel_ticks", wt_cols, sprov)
    qa = {
        "source": str(capture),
        "format": "crossbow",
        "imu": stream_qa(
            t_imu,
            packets=st.packets_ok,
            packets_lost=packets_lost,
            dropped=packets_lost,
            checksum_failures=st.checksum_failures,
            bytes_skipped=st.bytes_skipped,
            resyncs=st.resyncs,
            packet_gaps=len(st.gaps),
            trailing_partial_bytes=st.trailing_partial_bytes,
            ascii_runs=len(st.ascii_runs),
            timer=timer_qa,
            timer_wraps=wraps_qa,
            timing=timing_qa,
            sanity=sanity_qa,
        ),
        "speed": stream_qa(
            t_speed, source=str(companion), kind=log.kind, malformed_lines=log.n_malformed
        ),
        "clock_offset": clock,
    }
    # The decoder's timer gaps are the packet gaps: the spacing rule of stream_qa (5x the
    # median) misses the one- and two-packet losses that make most of them.
    qa["imu"]["gaps"] = max(qa["imu"].get("gaps", 0), len(st.gaps))
    _write_qa(out / "qa.json", qa)


# --------------------------------------------------------------------------------------------
# Stage contract (pipeline.stages.registry)
# --------------------------------------------------------------------------------------------
def _ingest_run(cfg: dict[str, Any], run_id: str | None) -> dict[str, Any]:
    """The run's config with its format, and the companion log of a capture, filled in."""
    from pipeline.runs import companion_log, run_format

    run = {**cfg["runs"][run_id], "format": run_format(cfg["runs"][run_id])}
    if run["format"] == "crossbow":
        run["companion_log"] = companion_log(cfg, run_id)
    return run


STAGES = (
    Stage(
        name="ingest",
        help="MCAP log -> imu, speed, reference tables",
        inputs=(Arg("--input"),),
        outputs=(Arg("--out-dir"),),
        params=(Param("ingest", dict, "ingest"), Param("run", dict, _ingest_run, per_run=True)),
        call=lambda a, p: ingest(a.input, a.out_dir, p["ingest"], p["run"]),
    ),
)
