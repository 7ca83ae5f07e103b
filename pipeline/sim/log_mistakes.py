"""A copy of an MCAP log with one of the mistakes real loggers make (for tests and benchmarks).

The mistakes ``motonav init`` must name, fix or refuse (pipeline/stages/units.py): an IMU in
deg/s, a speed in km/h, a speed with the wrong sign, a mirrored yaw gyro, and every IMU message
stamped alike. The IMU and speed topics are the ones ``motonav init`` would pick (by schema);
every topic is copied, decoded and re-encoded, with its log times as they were. The source is
only read.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

MISTAKES = ("gyro_deg_s", "speed_km_h", "speed_reversed", "yaw_gyro_mirrored", "imu_stamps_alike")
#: Further mistakes a log can carry (not in the issue's five): an accelerometer in g, a speed in
#: mph; and ``no_gnss``, the log without its NavSatFix topics (the plausibility checks then).
MORE_MISTAKES = ("accel_g", "speed_mph", "no_gnss")

#: The field holding the forward speed in each speed schema (its x column for vectors).
_SPEED_FIELD = {
    "geometry_msgs/msg/TwistStamped": "linear",
    "geometry_msgs/msg/TwistWithCovarianceStamped": "linear",
    "nav_msgs/msg/Odometry": "linear",
    "std_msgs/msg/Float64": "data",
}


#: Speed schemas in the order ``motonav init`` prefers them (pipeline/init_campaign.py).
_SPEED = (
    "geometry_msgs/msg/TwistStamped",
    "geometry_msgs/msg/TwistWithCovarianceStamped",
    "std_msgs/msg/Float64",
    "nav_msgs/msg/Odometry",
)


def _busiest(rows: list[dict], schemas: tuple[str, ...]) -> str | None:
    """The topic ``motonav init`` would take: of the first schema that has one, the busiest."""
    for sch in schemas:
        cand = [r for r in rows if r["schema"] == sch]
        if cand:
            return max(cand, key=lambda r: (r["message_count"], r["topic"]))["topic"]
    return None


def _apply(mistake: str, role: str, cols: dict[str, np.ndarray], schema: str) -> None:
    if role == "imu":
        w = cols["angular_velocity"]
        if mistake == "gyro_deg_s":
            w *= 180.0 / np.pi
        elif mistake == "yaw_gyro_mirrored":
            w[:, 2] *= -1.0  # the sensor's z (REP-103 FLU: up), the others as they were
        elif mistake == "imu_stamps_alike":
            cols["stamp_ns"][:] = cols["stamp_ns"][0]
        elif mistake == "accel_g":
            cols["linear_acceleration"] /= 9.80665
    elif role == "speed":
        v = cols[_SPEED_FIELD[schema]]
        col = v if v.ndim == 1 else v[:, 0]
        if mistake == "speed_km_h":
            col *= 3.6
        elif mistake == "speed_reversed":
            col *= -1.0
        elif mistake == "speed_mph":
            col /= 0.44704


def write_with_mistake(src: str | Path, dst: str | Path, mistake: str) -> dict[str, str | None]:
    """Write ``dst``, a copy of MCAP ``src`` with ``mistake`` (one of :data:`MISTAKES` or
    :data:`MORE_MISTAKES`, several joined by ``+``, or ``none`` for a plain re-encoded copy).
    Returns the IMU and speed topics it changed."""
    from pipeline.io.mcap import Channel, inspect, read_topic, write_ros2_mcap
    from pipeline.io.ros2 import cdr

    known = (*MISTAKES, *MORE_MISTAKES, "none")
    mistakes = mistake.split("+")
    if not set(mistakes) <= set(known):
        raise ValueError(f"unknown mistake {mistake!r}; one of {', '.join(known)}, joined by +")
    if Path(src).resolve() == Path(dst).resolve():
        raise ValueError(f"{dst}: would overwrite its source")
    rows = inspect(str(src))
    topics = {"imu": _busiest(rows, ("sensor_msgs/msg/Imu",)), "speed": _busiest(rows, _SPEED)}
    if topics["imu"] is None:
        raise ValueError(f"{src}: no sensor_msgs/msg/Imu topic")
    roles = {topics["imu"]: "imu", topics["speed"]: "speed"}
    channels = []
    for r in rows:
        if "no_gnss" in mistakes and r["schema"] == "sensor_msgs/msg/NavSatFix":
            continue
        has_header = r["schema"] != "std_msgs/msg/Float64"
        d = read_topic(str(src), r["topic"], time_source="header" if has_header else "log")
        cols = {k: np.array(v) for k, v in d.columns.items()}
        log_t = cols.pop("log_time_ns", d.t_ns).astype(np.int64)
        if r["topic"] in roles:
            for m in mistakes:
                _apply(m, roles[r["topic"]], cols, r["schema"])
        channels.append(Channel(r["topic"], r["schema"], cdr.encode(r["schema"], **cols), log_t))
    write_ros2_mcap(str(dst), channels)
    return {"imu": topics["imu"], "speed": topics["speed"]}
