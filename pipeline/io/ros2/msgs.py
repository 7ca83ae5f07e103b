"""ROS 2 message definitions in the concatenated ``ros2msg`` schema format.

Why this exists: an MCAP file is self-describing only if every channel's Schema record carries the
*complete* message definition (the type itself plus every nested type), so that tools without a ROS
install (``mcap_ros2``, Foxglove, rosbags) can build a decoder at run time. rosbag2 writes that text
as the top-level ``.msg`` body followed, for each dependency, by a line of exactly 80 ``=`` and a
``MSG: pkg/Type`` line (``ros2/rosbag2`` ``docs/message_definition_encoding.md``). We reproduce that
layout for the handful of types motonav reads and writes, so our synthetic logs look like real ones.

Comments of the upstream ``.msg`` files are left out (they carry no semantics). Dependencies are
listed depth-first in order of first use, each once, and ``builtin_interfaces/Time`` is spelled out
(``int32 sec``): ``mcap_ros2`` otherwise falls back to a built-in definition with an *unsigned* sec.
"""

from __future__ import annotations

import re

SEPARATOR = "=" * 80

# Bodies of the individual .msg files (field lines only, constants kept where upstream has them).
MSG_BODIES: dict[str, str] = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "std_msgs/Float64": "float64 data\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    "geometry_msgs/Pose": "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n",
    "geometry_msgs/PoseWithCovariance": "geometry_msgs/Pose pose\nfloat64[36] covariance\n",
    "geometry_msgs/Twist": "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n",
    "geometry_msgs/TwistWithCovariance": "geometry_msgs/Twist twist\nfloat64[36] covariance\n",
    "geometry_msgs/TwistStamped": "std_msgs/Header header\ngeometry_msgs/Twist twist\n",
    "geometry_msgs/TwistWithCovarianceStamped": (
        "std_msgs/Header header\ngeometry_msgs/TwistWithCovariance twist\n"
    ),
    "nav_msgs/Odometry": (
        "std_msgs/Header header\n"
        "string child_frame_id\n"
        "geometry_msgs/PoseWithCovariance pose\n"
        "geometry_msgs/TwistWithCovariance twist\n"
    ),
    "sensor_msgs/Imu": (
        "std_msgs/Header header\n"
        "geometry_msgs/Quaternion orientation\n"
        "float64[9] orientation_covariance\n"
        "geometry_msgs/Vector3 angular_velocity\n"
        "float64[9] angular_velocity_covariance\n"
        "geometry_msgs/Vector3 linear_acceleration\n"
        "float64[9] linear_acceleration_covariance\n"
    ),
    "sensor_msgs/NavSatStatus": (
        "int8 STATUS_NO_FIX=-1\n"
        "int8 STATUS_FIX=0\n"
        "int8 STATUS_SBAS_FIX=1\n"
        "int8 STATUS_GBAS_FIX=2\n"
        "int8 status\n"
        "uint16 SERVICE_GPS=1\n"
        "uint16 SERVICE_GLONASS=2\n"
        "uint16 SERVICE_COMPASS=4\n"
        "uint16 SERVICE_GALILEO=8\n"
        "uint16 service\n"
    ),
    "sensor_msgs/NavSatFix": (
        "uint8 COVARIANCE_TYPE_UNKNOWN=0\n"
        "uint8 COVARIANCE_TYPE_APPROXIMATED=1\n"
        "uint8 COVARIANCE_TYPE_DIAGONAL_KNOWN=2\n"
        "uint8 COVARIANCE_TYPE_KNOWN=3\n"
        "std_msgs/Header header\n"
        "sensor_msgs/NavSatStatus status\n"
        "float64 latitude\n"
        "float64 longitude\n"
        "float64 altitude\n"
        "float64[9] position_covariance\n"
        "uint8 position_covariance_type\n"
    ),
    # Project message: a cumulative wheel-tick counter. Speed is increment_rad * Δcount / Δt * r.
    "motonav_msgs/WheelTicks": (
        "std_msgs/Header header\n"
        "# cumulative tick counter (wraps at 2^32)\n"
        "uint32 count\n"
        "# fixed wheel angle Φ per tick [rad]\n"
        "float64 increment_rad\n"
    ),
}

_FIELD_TYPE = re.compile(r"^\s*([A-Za-z0-9_]+/[A-Za-z0-9_]+)(?:\[[0-9]*\])?\s+\w+", re.MULTILINE)


def _short(name: str) -> str:
    """``pkg/msg/Type`` → ``pkg/Type`` (the key rosbag2 uses in ``MSG:`` lines)."""
    parts = name.split("/")
    return f"{parts[0]}/{parts[-1]}"


def _dependencies(short_name: str) -> list[str]:
    """Nested types of ``short_name``, depth-first in order of first use, each listed once."""
    seen: list[str] = []

    def visit(name: str) -> None:
        for dep in _FIELD_TYPE.findall(MSG_BODIES[name]):
            if dep not in seen:
                seen.append(dep)
                visit(dep)

    visit(short_name)
    return seen


def concatenated_definition(schema_name: str) -> str:
    """The complete ``ros2msg`` text for ``schema_name`` (``pkg/msg/Type`` or ``pkg/Type``)."""
    short = _short(schema_name)
    parts = [MSG_BODIES[short]]
    for dep in _dependencies(short):
        parts.append(f"{SEPARATOR}\nMSG: {dep}\n{MSG_BODIES[dep]}")
    return "".join(parts)


SCHEMA_NAMES: tuple[str, ...] = (
    "sensor_msgs/msg/Imu",
    "geometry_msgs/msg/TwistStamped",
    "geometry_msgs/msg/TwistWithCovarianceStamped",
    "nav_msgs/msg/Odometry",
    "std_msgs/msg/Float64",
    "sensor_msgs/msg/NavSatFix",
    "motonav_msgs/msg/WheelTicks",
)

#: schema name (as written in MCAP Schema records) → complete ros2msg definition text.
SCHEMAS: dict[str, str] = {name: concatenated_definition(name) for name in SCHEMA_NAMES}

__all__ = ["MSG_BODIES", "SCHEMAS", "SCHEMA_NAMES", "SEPARATOR", "concatenated_definition"]
