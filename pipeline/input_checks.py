"""Start-up checks of a run's raw inputs: each file the config names is opened and its head parsed
before any job runs, so a wrong file, a missing topic or a garbled header stops the campaign with
the config key, the file and the problem, instead of an ingest job minutes later.

Only what ingest would certainly refuse is refused here; damage that ingest salvages (a cut MCAP
without summary, corrupt chunks, bad rows of a companion log) is left to it, where it is counted.
The checks read a bounded prefix (or, for MCAP, the summary section at the end) of each file, so
they cost milliseconds whatever the log's size.
"""

from __future__ import annotations

import os
import tempfile
import warnings
from typing import Any

#: How much of a Crossbow capture or companion log the start-up check parses.
PREFIX_BYTES = 1 << 20

#: Schemas ingest accepts per role (pipeline.stages.ingest reads the same ones).
IMU_SCHEMAS = ("sensor_msgs/msg/Imu",)
SPEED_SCHEMAS = (
    "geometry_msgs/msg/TwistStamped",
    "geometry_msgs/msg/TwistWithCovarianceStamped",
    "nav_msgs/msg/Odometry",
    "std_msgs/msg/Float64",
)


class InputCheckError(ValueError):
    """A raw input that cannot be ingested; the message names the config key and the file."""


def check_mcap_input(
    key: str, path: str, topics: dict[str, Any], topics_key: str, speed_from_reference: bool
) -> None:
    """The MCAP's magic and, when its summary is intact, the IMU and speed topics ingest needs."""
    from pipeline.io.mcap_ros2 import McapIngestError, summary_topics

    try:
        found = summary_topics(path)
    except McapIngestError as e:
        raise InputCheckError(f"config key {key}: {e}") from None
    if os.path.getsize(path) < 8 + 9:
        raise InputCheckError(
            f"config key {key}: {path}: {os.path.getsize(path)} bytes, no record after the MCAP "
            "magic (cut before its header)"
        )
    if found is None:  # no usable summary: ingest scans and salvages
        return
    roles = [("imu", IMU_SCHEMAS)] + ([] if speed_from_reference else [("speed", SPEED_SCHEMAS)])
    listing = ", ".join(f"{t} [{s}]" for t, s in sorted(found.items(), key=lambda x: x[0]))
    for role, schemas in roles:
        want = topics.get(role)
        if want:
            if want not in found:
                raise InputCheckError(
                    f"config key {topics_key}.{role}: topic {want!r} is not in {path}; its "
                    f"topics: {listing}"
                )
            if found[want] not in schemas:
                raise InputCheckError(
                    f"config key {topics_key}.{role}: topic {want!r} of {path} is "
                    f"{found[want]}; {role} must be one of {', '.join(schemas)}"
                )
        elif sum(s in schemas for s in found.values()) != 1:
            n = sum(s in schemas for s in found.values())
            raise InputCheckError(
                f"config key {topics_key}.{role}: not set, and {n} topics of {path} carry "
                f"{' or '.join(schemas)} (topics: {listing}); name the {role} topic"
            )


def check_crossbow_input(key: str, path: str, crossbow: dict[str, Any]) -> None:
    """At least one valid IMU300CC packet in the capture's first :data:`PREFIX_BYTES`."""
    from pipeline.io.crossbow import decode_crossbow

    size = os.path.getsize(path)
    if size == 0:
        raise InputCheckError(f"config key {key}: {path}: empty file (0 bytes)")
    with open(path, "rb") as fh:
        head = fh.read(PREFIX_BYTES)
    cap = decode_crossbow(
        head,
        mode="scaled",
        gyro_range_dps=crossbow["gyro_range_dps"],
        accel_range_g=crossbow["accel_range_g"],
        divisor=crossbow["divisor"],
        tick_s=crossbow["tick_s"],
        source=path,
    )
    if cap.stats.packets_ok == 0:
        raise InputCheckError(
            f"config key {key}: {path}: no valid 18-byte IMU300CC scaled-mode packet (header "
            f"0xFF, checksum) in its first {len(head)} bytes of {size}: not a Crossbow capture, "
            "or one in another mode"
        )


def check_companion_input(key: str, path: str, mapping: dict[str, Any] | None) -> None:
    """The companion log's header (format line, kind, CSV columns), parsed from its first bytes."""
    from pipeline.io.companion_csv import read_any_companion

    size = os.path.getsize(path)
    if size == 0:
        raise InputCheckError(f"config key {key}: {path}: empty file (0 bytes)")
    with open(path, "rb") as fh:
        head = fh.read(PREFIX_BYTES)
    if len(head) < size:  # whole lines only
        head = head[: head.rfind(b"\n") + 1] or head
    fd, tmp = tempfile.mkstemp(suffix=".csv", prefix="motonav-probe-")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(head)
        with warnings.catch_warnings():  # bad rows are ingest's to count and report
            warnings.simplefilter("ignore")
            read_any_companion(tmp, mapping)
    except ValueError as e:
        raise InputCheckError(f"config key {key}: {str(e).replace(tmp, path)}") from None
    finally:
        os.unlink(tmp)
