"""Stage ``ingest``: a ROS 2 MCAP log → canonical ``imu``, ``speed`` and ``reference`` tables.

IMU vectors are rotated by the configured mounting rotation (message frame → vehicle FLU) and
then into body FRD; the truth/reference pose goes from ENU to NED (:mod:`pipeline.frames`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pipeline.frames import enu_to_ned_position, quat_enu_flu_to_euler_ned, sensor_to_body_frd
from pipeline.io.mcap_ros2 import McapIngestError, TopicData, read_topic
from pipeline.io.tables import sha256_file, write_table

#: Where the forward speed sits in each supported speed message type.
_SPEED_FIELDS = {
    "geometry_msgs/msg/TwistStamped": ("linear", 0),
    "geometry_msgs/msg/TwistWithCovarianceStamped": ("linear", 0),
    "nav_msgs/msg/Odometry": ("linear", 0),
    "std_msgs/msg/Float64": ("data", None),
}


def _provenance(
    src: str, sha: str, data: TopicData, extra: dict[str, Any] | None = None
) -> dict[str, Any]:
    s = data.stats
    prov = {
        "source_path": src,
        "source_sha256": sha,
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


def ingest_mcap(src: str | Path, out_dir: str | Path, params: dict[str, Any]) -> None:
    """Write ``imu.parquet``, ``speed.parquet`` and ``reference.parquet`` for one run.

    ``params`` is the ``ingest`` config section. The reference table is empty (with its
    provenance saying why) when no reference topic is configured.
    """
    src = str(src)
    out = Path(out_dir)
    sha = sha256_file(src)
    topics = params["topics"]
    opts = {"validate_crcs": params["validate_crcs"], "time_source": params["time_source"]}
    rot = params["imu_mounting_rotation"]

    imu = read_topic(src, topics["imu"], **opts)
    if imu.schema_name != "sensor_msgs/msg/Imu":
        raise McapIngestError(
            f"{src}: topic {topics['imu']!r} is {imu.schema_name}, expected sensor_msgs/msg/Imu"
        )
    gyro = sensor_to_body_frd(imu.columns["angular_velocity"], rot)
    accel = sensor_to_body_frd(imu.columns["linear_acceleration"], rot)
    write_table(
        out / "imu.parquet",
        "imu",
        {
            "t_ns": imu.t_ns,
            **{f"gyro_{a}": gyro[:, i] for i, a in enumerate("xyz")},
            **{f"accel_{a}": accel[:, i] for i, a in enumerate("xyz")},
        },
        _provenance(src, sha, imu, {"mounting_rotation_flu_from_sensor": rot}),
    )

    speed_opts = dict(opts)
    spd = read_topic(src, topics["speed"], **speed_opts)
    if spd.schema_name not in _SPEED_FIELDS:
        raise McapIngestError(
            f"{src}: topic {topics['speed']!r} is {spd.schema_name}; speed must be one of {sorted(_SPEED_FIELDS)}"
        )
    if spd.schema_name == "std_msgs/msg/Float64" and opts["time_source"] == "header":
        spd = read_topic(
            src, topics["speed"], validate_crcs=opts["validate_crcs"], time_source="log"
        )
    key, col = _SPEED_FIELDS[spd.schema_name]
    u = spd.columns[key] if col is None else spd.columns[key][:, col]
    write_table(
        out / "speed.parquet",
        "speed",
        {"t_ns": spd.t_ns, "speed_mps": u},
        _provenance(src, sha, spd),
    )

    ref_cols = {k: np.zeros(0) for k in ("x_m", "y_m", "yaw_rad", "roll_rad", "pitch_rad")}
    ref_cols["t_ns"] = np.zeros(0, np.int64)
    ref_prov: dict[str, Any] = {
        "source_path": src,
        "source_sha256": sha,
        "reference": "none configured",
    }
    if topics.get("reference"):
        ref = read_topic(src, topics["reference"], **opts)
        if ref.schema_name != "nav_msgs/msg/Odometry":
            raise McapIngestError(
                f"{src}: reference topic {topics['reference']!r} is {ref.schema_name}, expected nav_msgs/msg/Odometry"
            )
        pos = ref.columns["position"]
        x, y = enu_to_ned_position(pos[:, 0], pos[:, 1])
        psi, phi, theta = quat_enu_flu_to_euler_ned(ref.columns["orientation"])
        ref_cols = {
            "t_ns": ref.t_ns,
            "x_m": x,
            "y_m": y,
            "yaw_rad": psi,
            "roll_rad": phi,
            "pitch_rad": theta,
        }
        ref_prov = _provenance(src, sha, ref)
    write_table(out / "reference.parquet", "reference", ref_cols, ref_prov)
