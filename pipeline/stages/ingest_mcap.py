"""The MCAP reader of the ingest skeleton (:mod:`pipeline.stages.ingest`): a ROS 2 MCAP log.

open (:func:`open_mcap`: which topic is which stream, checked before reading) → read
(:func:`read_mcap`: every topic in one pass, the timing contract, non-finite samples, sensor
flags, the reference in the local frame) → align (:func:`align_mcap`: the mounting rotation,
the IMU into body FRD, stream clock offsets) → tables (:func:`mcap_tables`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.frames import (
    enu_to_ned_position,
    quat_enu_flu_to_euler_ned,
    sensor_to_body_frd_columns,
)
from pipeline.io.digest import source_hasher
from pipeline.io.mcap import (
    McapIngestError,
    TopicData,
    TopicRequest,
    inspect,
    read_topics,
)
from pipeline.io.tables import empty_columns, write_table
from pipeline.progress import HashProgress, Progress
from pipeline.stages.ingest_common import RunTables, stream_qa
from pipeline.stages.stream_sanity import check_stamps_increase, imu_sanity, mcap_timing
from pipeline.stages.units import apply_units, check_units, merged_units, up_sensor_axis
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
        # The module that read the log, from the function itself, so it stays true when the
        # code moves (it said "pipeline.io.mcap_ros2" long after that module was gone).
        "reader": f"{read_topics.__module__} ("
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


_IMU_FIELDS = ("angular_velocity", "linear_acceleration")


def imu_mcap_to_table(
    src: str, topic: str, out_path: str | Path, opts: dict[str, Any], rot: list
) -> TopicData:
    """The IMU topic of an MCAP file → the canonical ``imu`` table in the body frame (FRD).

    The stage's IMU work on its own (``benchmarks/bench_mcap_ingest.py`` times it):
    the MCAP reader reads every topic in one pass and builds the table with :func:`imu_table`.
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

    The vector columns are rotated in place and removed from ``imu`` (see :func:`imu_table`).
    Returns the body-FRD (gyro, accel) columns.
    """
    cols, prov, frd = imu_table(src, src_hash, imu, rot)
    write_table(out_path, "imu", cols, prov)
    return frd


def imu_table(
    src: str, src_hash: str, imu: TopicData, rot: list
) -> tuple[dict[str, np.ndarray], dict[str, Any], tuple[tuple[np.ndarray, ...], ...]]:
    """The decoded IMU topic as the ``imu`` table's (columns, provenance) in body FRD, and the
    (gyro, accel) columns.

    The vector columns are rotated in place and removed from ``imu`` (its counts and stats stay
    for the QA table): they are not used in the sensor frame afterwards.
    """
    if imu.schema_name != "sensor_msgs/msg/Imu":
        raise McapIngestError(
            f"{src}: topic {imu.topic!r} is {imu.schema_name}, expected sensor_msgs/msg/Imu"
        )
    gyro = sensor_to_body_frd_columns(imu.columns.pop("angular_velocity"), rot, overwrite=True)
    accel = sensor_to_body_frd_columns(imu.columns.pop("linear_acceleration"), rot, overwrite=True)
    cols = {
        "t_ns": imu.t_ns,
        **{f"gyro_{a}": gyro[i] for i, a in enumerate("xyz")},
        **{f"accel_{a}": accel[i] for i, a in enumerate("xyz")},
    }
    prov = _provenance(src, src_hash, imu, {"mounting_rotation_flu_from_sensor": rot})
    return cols, prov, (gyro, accel)


@dataclass
class McapRun:
    """One MCAP run as it goes through the steps (each step fills its part)."""

    src: str
    params: dict[str, Any]
    run: dict[str, Any]
    opts: dict[str, Any]
    rot: Any  # the mounting rotation (a 3×3 list) or "estimate"
    offsets_wanted: dict[str, Any]
    schemas: dict[str, str]
    speed_from_ref: bool
    topics: dict[str, Any]
    requests: dict[str, TopicRequest] = field(default_factory=dict)
    speed_key: str = ""  # the speed message's field, and its column (None: a scalar)
    speed_col: int | None = None
    ref_schema: str | None = None
    ref_fields: list[str] = field(default_factory=list)
    # read
    got: dict[str, TopicData] = field(default_factory=dict)
    src_hash: str = ""
    timing_qa: dict[str, Any] = field(default_factory=dict)
    dropped_nf: dict[str, Any] = field(default_factory=dict)
    sanity_qa: dict[str, Any] = field(default_factory=dict)
    ref_table: dict[str, np.ndarray] | None = None
    spd: TopicData | None = None  # the stream the speed came from (the reference's, if so)
    t_spd: np.ndarray | None = None
    u: np.ndarray | None = None
    units: dict[str, Any] = field(default_factory=dict)  # ingest.units with the run's
    units_qa: dict[str, Any] = field(default_factory=dict)
    # align
    units_check: dict[str, Any] = field(default_factory=dict)
    rot_used: Any = None  # the mounting rotation applied (given or estimated)
    mounting_qa: dict[str, Any] = field(default_factory=dict)
    imu_table: tuple[dict[str, np.ndarray], dict[str, Any]] | None = None
    offsets: dict[str, int] = field(default_factory=dict)
    offsets_qa: dict[str, Any] | str = ""


def open_mcap(src: str, params: dict[str, Any], run: dict[str, Any]) -> McapRun:
    """The log's topics, which is the IMU, the speed, the reference, each checked for its type.

    ``params`` is the ``ingest`` config section, ``run`` the run's section (its ``topics``,
    ``imu_mounting_rotation`` and ``stream_clock_offsets`` override the campaign's)."""
    schemas = {r["topic"]: r["schema"] for r in inspect(src)}
    if not schemas:
        raise McapIngestError(
            f"{src}: no readable channel in the log ({Path(src).stat().st_size} bytes): cut "
            "before its first chunk, or not an MCAP log"
        )
    topics = {**params["topics"], **(run.get("topics") or {})}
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
    s = McapRun(
        src=src,
        params=params,
        run=run,
        opts={"validate_crcs": params["validate_crcs"], "time_source": params["time_source"]},
        rot=run.get("imu_mounting_rotation", params["imu_mounting_rotation"]),
        offsets_wanted=run.get("stream_clock_offsets", params["stream_clock_offsets"]),
        schemas=schemas,
        speed_from_ref=speed_from_ref,
        topics=topics,
    )
    _topic_requests(s)
    return s


def _topic_requests(s: McapRun) -> None:
    """What to decode from each topic, after checking what each topic is: all are then read in
    one pass (they share chunks, which would otherwise be read and decompressed per topic)."""
    src, schemas, topics, time_source = s.src, s.schemas, s.topics, s.opts["time_source"]
    s.requests["imu"] = TopicRequest(topics["imu"], None, time_source, list(_IMU_FIELDS))
    if not s.speed_from_ref:
        speed_schema = schemas.get(topics["speed"])
        if speed_schema is None:
            raise McapIngestError(
                f"{src}: speed topic {topics['speed']!r} not present; topics: {sorted(schemas)}"
            )
        if speed_schema not in _SPEED_FIELDS:
            raise McapIngestError(
                f"{src}: topic {topics['speed']!r} is {speed_schema}; speed must be one of {sorted(_SPEED_FIELDS)}"
            )
        s.speed_key, s.speed_col = _SPEED_FIELDS[speed_schema]
        # std_msgs/Float64 has no header: only the log time exists.
        speed_time = "log" if speed_schema == "std_msgs/msg/Float64" else time_source
        s.requests["speed"] = TopicRequest(topics["speed"], None, speed_time, [s.speed_key])
    if topics.get("reference"):
        s.ref_schema = schemas.get(topics["reference"])
        if s.ref_schema == "sensor_msgs/msg/NavSatFix":
            s.ref_fields = ["status", "latitude", "longitude", "altitude"]
        elif s.ref_schema == "nav_msgs/msg/Odometry":
            s.ref_fields = ["position", "orientation"]
        else:
            raise McapIngestError(
                f"{src}: reference topic {topics['reference']!r} is {s.ref_schema}, expected "
                "nav_msgs/msg/Odometry or sensor_msgs/msg/NavSatFix"
            )
        s.requests["reference"] = TopicRequest(topics["reference"], None, time_source, s.ref_fields)
    if topics.get("wheel_ticks"):
        s.requests["wheel_ticks"] = TopicRequest(
            topics["wheel_ticks"], None, time_source, ["count", "increment_rad"]
        )


def read_mcap(s: McapRun) -> None:
    """Every requested topic in one pass, hashed by the same reads; then the timing contract,
    non-finite samples dropped, the sensor flags, the reference table and the speed."""
    src, params = s.src, s.params
    # The provenance hash is fed by the reads that decode: the file is read once, not twice.
    mb = Path(src).stat().st_size / 1e6
    h = HashProgress(source_hasher(), Progress(f"ingest {Path(src).name}: MB read", mb, every=8))
    results = read_topics(
        src, list(s.requests.values()), validate_crcs=s.opts["validate_crcs"], digest=h
    )
    got = s.got = dict(zip(s.requests, results, strict=True))
    s.src_hash = h.hexdigest()
    imu = got["imu"]
    # ingest.timing on the stamps as written (a jump or gap refused, or the longest consistent
    # IMU segment kept), before anything uses them; then the sensor flags (sensor frame).
    s.timing_qa = mcap_timing(src, got, params.get("timing"))
    for name, n in check_stamps_increase(src, got).items():
        s.timing_qa[name]["repeated_stamps_dropped"] = n
    # Non-finite samples are dropped and counted here, once, so no later stage spreads them.
    s.dropped_nf = {"imu": drop_non_finite(imu, list(_IMU_FIELDS))}
    s.sanity_qa = (
        imu_sanity(imu.t_ns, *(imu.columns[f] for f in _IMU_FIELDS), params.get("sanity"))
        if all(f in imu.columns for f in _IMU_FIELDS)
        else {}
    )
    if "speed" in got:
        s.dropped_nf["speed"] = drop_non_finite(got["speed"], [s.speed_key])
    if "reference" in got:
        s.dropped_nf["reference"] = drop_non_finite(
            got["reference"], [f for f in s.ref_fields if f not in ("status", "altitude")]
        )
    # The log's units and signs (ingest.units, runs.<run>.units) to SI, before anything uses
    # the values (the mounting estimate levels on g, the rest detection thresholds in rad/s).
    s.units = merged_units(params, s.run)
    s.units_qa = apply_units(
        imu.columns.get("angular_velocity"), imu.columns.get("linear_acceleration"), None, s.units
    )
    if "reference" in got and s.ref_schema == "sensor_msgs/msg/NavSatFix":
        s.ref_table = gnss_reference(got["reference"], params.get("gnss_origin"))
    elif "reference" in got:
        s.ref_table = odometry_reference(got["reference"])
    if s.speed_from_ref:
        s.spd = got["reference"]
        s.t_spd, s.u = reference_speed(s.ref_table)
    else:
        s.spd = got["speed"]
        s.t_spd = s.spd.t_ns
        col = s.spd.columns[s.speed_key]
        s.u = col if s.speed_col is None else col[:, s.speed_col]
        factor = s.units_qa["speed_factor"]
        s.u = s.u * factor if factor != 1.0 else s.u


def align_mcap(s: McapRun) -> None:
    """The mounting rotation (given, or estimated from the log), the IMU table in body FRD,
    then the speed's and the reference's clock offsets to the IMU (given or estimated)."""
    imu, params = s.got["imu"], s.params
    rot = s.rot
    s.mounting_qa = {"method": "given", "rotation_flu_from_sensor": rot}
    if rot == "estimate":
        rot = _estimate_mounting(s, imu)
    s.rot_used = rot
    s.units_check = check_units(
        imu.t_ns,
        imu.columns["angular_velocity"],
        imu.columns["linear_acceleration"],
        rot,
        s.t_spd,
        s.u,
        s.ref_table,
        max_lag_s=params["clock_offset_max_s"],
        speed_from_reference=s.speed_from_ref,
    )
    cols, prov, frd = imu_table(s.src, s.src_hash, imu, rot)
    s.imu_table = (cols, prov)
    s.offsets = {"speed": 0, "reference": 0}
    s.offsets_qa = "single clock (MCAP): no offsets configured"
    offsets_wanted = s.offsets_wanted
    if any(v != 0 for v in offsets_wanted.values()):
        from pipeline.stages.alignment import estimate_clock_offsets

        if s.speed_from_ref:  # the speed is the reference's: it moves with the reference's clock
            offsets_wanted = {**offsets_wanted, "speed": 0}
        s.offsets, s.offsets_qa = estimate_clock_offsets(
            offsets_wanted,
            {"t_ns": imu.t_ns, "gyro_z": frd[0][2], "accel_x": frd[1][0]},
            {"t_ns": s.t_spd, "speed_mps": s.u},
            s.ref_table,
            max_lag_s=params["clock_offset_max_s"],
            min_quality=params["clock_offset_min_quality"],
            forward_known=s.rot != "estimate" or bool(s.mounting_qa.get("applied")),
        )


def _estimate_mounting(s: McapRun, imu: TopicData) -> list:
    """The mounting rotation from the log (gravity and the pull-aways), its up axis checked
    against the reference's turns; the QA entry in ``s.mounting_qa``."""
    from pipeline.stages.alignment import estimate_mounting

    if imu.schema_name != "sensor_msgs/msg/Imu":
        raise McapIngestError(
            f"{s.src}: topic {imu.topic!r} is {imu.schema_name}, expected sensor_msgs/msg/Imu"
        )
    rot, s.mounting_qa = estimate_mounting(
        imu.t_ns,
        imu.columns["linear_acceleration"],
        imu.columns["angular_velocity"],
        s.t_spd,
        s.u,
    )
    rot = rot or [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    if s.mounting_qa.get("applied"):
        from pipeline.stages.alignment import check_up_axis

        rot, up_qa = check_up_axis(
            imu.t_ns,
            imu.columns["angular_velocity"],
            rot,
            s.ref_table,
            max_lag_s=s.params["clock_offset_max_s"],
            min_quality=s.params["clock_offset_min_quality"],
        )
        s.mounting_qa = {**s.mounting_qa, **up_qa, "rotation_flu_from_sensor": rot}
    return rot


def mcap_tables(s: McapRun) -> RunTables:
    """The canonical tables (speed and reference shifted by their clock offsets) and QA."""
    assert s.imu_table is not None
    shift = s.offsets["reference"] if s.speed_from_ref else s.offsets["speed"]
    spd_t = s.t_spd + np.int64(shift) if shift else s.t_spd
    spd_extra: dict[str, Any] = {"clock_offset_ns": shift}
    if s.speed_from_ref:
        spd_extra["speed"] = (
            "the reference's ground speed (ingest.speed_from_reference: the log has no speed "
            "stream; scores against that reference are then not independent of it)"
        )
    speed = {"t_ns": spd_t, "speed_mps": s.u}, _provenance(s.src, s.src_hash, s.spd, spd_extra)
    tables = {
        "imu": s.imu_table,
        "speed": speed,
        "reference": _reference_table(s),
        "wheel_ticks": _wheel_ticks_table(s),
    }
    return RunTables(tables, _mcap_qa(s, spd_t))


def _reference_table(s: McapRun) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    if s.ref_table is None:
        prov = {"source_path": s.src, "source_blake3": s.src_hash, "reference": "none configured"}
        return empty_columns("reference"), prov
    ref_cols = s.ref_table
    if s.offsets["reference"]:
        ref_cols = {**ref_cols, "t_ns": ref_cols["t_ns"] + np.int64(s.offsets["reference"])}
    extra: dict[str, Any] = {"clock_offset_ns": s.offsets["reference"]}
    if s.ref_schema == "sensor_msgs/msg/NavSatFix":
        extra["gnss_origin"] = gnss_origin_used(s.got["reference"], s.params.get("gnss_origin"))
    return ref_cols, _provenance(s.src, s.src_hash, s.got["reference"], extra)


def _wheel_ticks_table(s: McapRun) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    wt = s.got.get("wheel_ticks")
    if wt is None:
        prov = {"source_path": s.src, "source_blake3": s.src_hash, "wheel_ticks": "none configured"}
        return empty_columns("wheel_ticks"), prov
    if wt.schema_name != "motonav_msgs/msg/WheelTicks":
        raise McapIngestError(
            f"{s.src}: wheel-tick topic {s.topics['wheel_ticks']!r} is {wt.schema_name}, expected motonav_msgs/msg/WheelTicks"
        )
    cols = {
        "t_ns": wt.t_ns,
        "count": wt.columns["count"].astype(np.int64),
        "increment_rad": wt.columns["increment_rad"],
    }
    return cols, _provenance(s.src, s.src_hash, wt)


def _topic_qa(d: TopicData) -> dict[str, Any]:
    st = d.stats
    return stream_qa(
        d.t_ns,
        topic=d.topic,
        schema=d.schema_name,
        dropped=st.messages_dropped,
        chunks_dropped=st.chunks_dropped,
        crc_failures=st.crc_failures,
        crc_checked=st.crc_checked,
        out_of_order_sorted=st.out_of_order,
        truncated=st.truncated,
        salvaged_to_offset=st.stopped_at_offset,
    )


def _mcap_qa(s: McapRun, spd_t: np.ndarray) -> dict[str, Any]:
    got, timing = s.got, s.timing_qa
    imu_qa = _topic_qa(got["imu"]) | s.dropped_nf["imu"]
    qa = {
        "source": s.src,
        "format": "mcap",
        "imu": imu_qa | {"timing": timing["imu"], "sanity": s.sanity_qa},
        "speed": _topic_qa(s.spd) | s.dropped_nf["speed"] | {"timing": timing["speed"]}
        if not s.speed_from_ref
        else stream_qa(spd_t, source="reference"),
        "clock_offset": s.offsets_qa,
        "mounting": s.mounting_qa,
        "units": {
            **s.units_qa,
            "speed_units": "not applied: the speed is the reference's (SI)"
            if s.speed_from_ref
            else "applied",
            "check": s.units_check,
            # Named here too, so a config written by hand shows them (motonav init fixes them).
            "problems": unit_problems(s.units_check, s.units, up_sensor_axis(s.rot_used)),
        },
    }
    if s.topics.get("reference"):
        qa["reference"] = _topic_qa(got["reference"]) | s.dropped_nf["reference"]
        qa["reference"]["timing"] = timing["reference"]
    if (wt := got.get("wheel_ticks")) is not None:
        qa["wheel_ticks"] = _topic_qa(wt) | {"timing": timing["wheel_ticks"]}
    return qa
