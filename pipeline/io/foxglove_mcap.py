"""A run's navigation result as an MCAP file that Foxglove opens with no set-up.

Encoding: JSON messages (MCAP message encoding ``json``) described by JSON Schemas (schema
encoding ``jsonschema``), the pairing the MCAP registry defines for JSON
(https://mcap.dev/spec/registry#json, https://mcap.dev/spec/registry#jsonschema). Why JSON rather
than Protobuf or ROS 2 CDR: it needs no dependency beyond the ``mcap`` writer (no protobuf
runtime, no generated descriptors), a message is human-readable with ``mcap cat --json`` or any
JSON tool, and Foxglove decodes it natively, recognising the well-known schemas by their title
(``foxglove.PoseInFrame`` …) exactly as it does their Protobuf twins.

Schemas: the published Foxglove JSON Schemas (https://docs.foxglove.dev/docs/visualization/
message-schemas/introduction, generated files in https://github.com/foxglove/foxglove-sdk/tree/
main/schemas/jsonschema), reduced to the fields written here: names, types, ``required`` lists
and the ``time`` object ``{sec, nsec}`` are as published; optional fields this file never writes
(``message_id``, ``lineage``, LocationFix ``heading``/``velocity``/``color``, the primitive
types other than lines) are left out, and unused primitive arrays are declared as arrays of
objects only. Plottable series use small ``motonav.*`` schemas: a Foxglove ``timestamp`` and
numeric fields, each optional (a sample whose value is not finite omits the field, since JSON has
no NaN).

Determinism: no wall clock anywhere, keys sorted in every JSON text, messages in log-time order
with ties in topic order then sample order (stable sort), fixed chunk size and compression, a
fixed library string per motonav/mcap version: the same topics give the same bytes.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, overload

import numpy as np

from pipeline import __version__

# ---------------------------------------------------------------------------------------------
# Published Foxglove JSON Schemas (the fields used), after foxglove-sdk schemas/jsonschema/*.json
# ---------------------------------------------------------------------------------------------
_NUMBER: dict[str, Any] = {"type": "number"}
_TIME: dict[str, Any] = {  # foxglove "time": unsigned seconds and nanoseconds
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
    },
}
_DURATION: dict[str, Any] = {  # foxglove "duration": signed seconds
    "type": "object",
    "title": "duration",
    "properties": {
        "sec": {"type": "integer"},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999},
    },
}


def _xyz(title: str) -> dict[str, Any]:
    return {
        "title": title,
        "type": "object",
        "properties": {k: _NUMBER for k in "xyz"},
        "required": ["x", "y", "z"],
    }


_VECTOR3 = _xyz("foxglove.Vector3")
_POINT3 = _xyz("foxglove.Point3")
_QUATERNION: dict[str, Any] = {
    "title": "foxglove.Quaternion",
    "type": "object",
    "properties": {k: _NUMBER for k in "xyzw"},
    "required": ["x", "y", "z", "w"],
}
_POSE: dict[str, Any] = {
    "title": "foxglove.Pose",
    "type": "object",
    "properties": {"position": _VECTOR3, "orientation": _QUATERNION},
    "required": ["position", "orientation"],
}
_COLOR: dict[str, Any] = {
    "title": "foxglove.Color",
    "type": "object",
    "properties": {k: _NUMBER for k in "rgba"},
    "required": ["r", "g", "b", "a"],
}
_KEY_VALUE: dict[str, Any] = {
    "title": "foxglove.KeyValuePair",
    "type": "object",
    "properties": {"key": {"type": "string"}, "value": {"type": "string"}},
    "required": ["key", "value"],
}


def _enum(title: str, names: list[str]) -> dict[str, Any]:
    return {"title": title, "oneOf": [{"title": n, "const": i} for i, n in enumerate(names)]}


def _objects(title: str) -> dict[str, Any]:
    """An array of a primitive this file never writes (declared, always empty)."""
    return {"type": "array", "items": {"title": title, "type": "object"}}


POSE_IN_FRAME: dict[str, Any] = {
    "title": "foxglove.PoseInFrame",
    "description": "A timestamped pose for an object or reference frame in 3D space",
    "type": "object",
    "properties": {"timestamp": _TIME, "frame_id": {"type": "string"}, "pose": _POSE},
    "required": ["timestamp", "frame_id", "pose"],
}
POSES_IN_FRAME: dict[str, Any] = {
    "title": "foxglove.PosesInFrame",
    "description": "An array of timestamped poses for an object or reference frame in 3D space",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "poses": {"type": "array", "items": _POSE},
    },
    "required": ["timestamp", "frame_id", "poses"],
}
FRAME_TRANSFORM: dict[str, Any] = {
    "title": "foxglove.FrameTransform",
    "description": "A transform between two reference frames in 3D space",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "parent_frame_id": {"type": "string"},
        "child_frame_id": {"type": "string"},
        "translation": _VECTOR3,
        "rotation": _QUATERNION,
    },
    "required": ["timestamp", "parent_frame_id", "child_frame_id", "translation", "rotation"],
}
LOCATION_FIX: dict[str, Any] = {
    "title": "foxglove.LocationFix",
    "description": "A navigation satellite fix for any Global Navigation Satellite System",
    "type": "object",
    "properties": {
        "timestamp": _TIME,
        "frame_id": {"type": "string"},
        "latitude": _NUMBER,
        "longitude": _NUMBER,
        "altitude": _NUMBER,
        "position_covariance": {
            "type": "array",
            "items": _NUMBER,
            "minItems": 9,
            "maxItems": 9,
        },
        "position_covariance_type": _enum(
            "foxglove.PositionCovarianceType",
            ["UNKNOWN", "APPROXIMATED", "DIAGONAL_KNOWN", "KNOWN"],
        ),
    },
    "required": [
        "timestamp",
        "frame_id",
        "latitude",
        "longitude",
        "altitude",
        "position_covariance",
        "position_covariance_type",
    ],
}
_LINE_PRIMITIVE: dict[str, Any] = {
    "title": "foxglove.LinePrimitive",
    "type": "object",
    "properties": {
        "type": _enum("foxglove.LineType", ["LINE_STRIP", "LINE_LOOP", "LINE_LIST"]),
        "pose": _POSE,
        "thickness": _NUMBER,
        "scale_invariant": {"type": "boolean"},
        "points": {"type": "array", "items": _POINT3},
        "color": _COLOR,
        "colors": {"type": "array", "items": _COLOR},
        "indices": {"type": "array", "items": {"type": "integer", "minimum": 0}},
    },
    "required": [
        "type",
        "pose",
        "thickness",
        "scale_invariant",
        "points",
        "color",
        "colors",
        "indices",
    ],
}
SCENE_UPDATE: dict[str, Any] = {
    "title": "foxglove.SceneUpdate",
    "description": "An update to the entities displayed in a 3D scene",
    "type": "object",
    "properties": {
        "deletions": _objects("foxglove.SceneEntityDeletion"),
        "entities": {
            "type": "array",
            "items": {
                "title": "foxglove.SceneEntity",
                "type": "object",
                "properties": {
                    "timestamp": _TIME,
                    "frame_id": {"type": "string"},
                    "id": {"type": "string"},
                    "lifetime": _DURATION,
                    "frame_locked": {"type": "boolean"},
                    "metadata": {"type": "array", "items": _KEY_VALUE},
                    "arrows": _objects("foxglove.ArrowPrimitive"),
                    "cubes": _objects("foxglove.CubePrimitive"),
                    "spheres": _objects("foxglove.SpherePrimitive"),
                    "cylinders": _objects("foxglove.CylinderPrimitive"),
                    "lines": {"type": "array", "items": _LINE_PRIMITIVE},
                    "triangles": _objects("foxglove.TriangleListPrimitive"),
                    "texts": _objects("foxglove.TextPrimitive"),
                    "models": _objects("foxglove.ModelPrimitive"),
                },
                "required": [
                    "timestamp",
                    "frame_id",
                    "id",
                    "lifetime",
                    "frame_locked",
                    "metadata",
                    "arrows",
                    "cubes",
                    "spheres",
                    "cylinders",
                    "lines",
                    "triangles",
                    "texts",
                    "models",
                ],
            },
        },
    },
    "required": ["deletions", "entities"],
}

#: LineType LINE_STRIP (foxglove.LineType 0): connected segments 0-1, 1-2, …
LINE_STRIP = 0
#: PositionCovarianceType UNKNOWN (0): the fixes are computed positions, not measurements.
COVARIANCE_UNKNOWN = 0


def series_schema(title: str, fields: dict[str, str], description: str) -> dict[str, Any]:
    """A plottable series: a Foxglove ``timestamp`` and optional numeric ``fields`` (name →
    description with unit). Foxglove's Plot panel plots any numeric JSON field."""
    props: dict[str, Any] = {"timestamp": _TIME}
    props.update({k: {"type": "number", "description": d} for k, d in fields.items()})
    return {
        "title": title,
        "description": description,
        "type": "object",
        "properties": props,
        "required": ["timestamp"],
        "additionalProperties": False,
    }


# ---------------------------------------------------------------------------------------------
# Message builders (pure; numpy in, JSON-able dicts out)
# ---------------------------------------------------------------------------------------------
def foxglove_time(t_ns: int) -> dict[str, int]:
    """foxglove ``time`` of a non-negative nanosecond stamp."""
    t = int(t_ns)
    if t < 0:
        raise ValueError(
            f"time stamp {t} ns is negative: Foxglove time and MCAP log time are unsigned"
        )
    return {"sec": t // 1_000_000_000, "nsec": t % 1_000_000_000}


def yaw_quaternion(yaw_rad: float) -> dict[str, float]:
    """Unit quaternion of a rotation by ``yaw_rad`` about +z (right-handed)."""
    h = 0.5 * float(yaw_rad)
    return {"x": 0.0, "y": 0.0, "z": math.sin(h), "w": math.cos(h)}


def ned_to_enu(
    x_m: np.ndarray, y_m: np.ndarray, yaw_rad: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """motonav NED (x north, y east, yaw from north towards east) → ENU (x east, y north, yaw
    counter-clockwise from east): (x_enu, y_enu, yaw_enu) = (y_m, x_m, π/2 − yaw_rad)."""
    return (
        np.asarray(y_m, np.float64),
        np.asarray(x_m, np.float64),
        0.5 * np.pi - np.asarray(yaw_rad, np.float64),
    )


def pose(x: float, y: float, yaw: float, z: float = 0.0) -> dict[str, Any]:
    """foxglove.Pose at (x, y, z) turned by ``yaw`` about z."""
    return {
        "position": {"x": float(x), "y": float(y), "z": float(z)},
        "orientation": yaw_quaternion(yaw),
    }


class Messages(Sequence[dict[str, Any]]):
    """Messages built one at a time, on demand, from per-sample columns.

    A 1-hour log has some 10^5 messages per topic: as dicts, all topics at once would take
    gigabytes; the writer needs one at a time (log-time order interleaves topics), so each is
    built when it is written and dropped after. The builders keep their columns as numpy arrays
    and take one value at a time (``ndarray.item``, the same Python number ``tolist`` gives):
    as Python lists the columns would take 32 B per value, four times the array."""

    def __init__(self, n: int, build: Callable[[int], dict[str, Any]]) -> None:
        self._n = n
        self._build = build

    def __len__(self) -> int:
        return self._n

    @overload
    def __getitem__(self, i: int) -> dict[str, Any]: ...
    @overload
    def __getitem__(self, i: slice) -> list[dict[str, Any]]: ...
    def __getitem__(self, i: int | slice) -> dict[str, Any] | list[dict[str, Any]]:
        if isinstance(i, slice):
            return [self._build(k) for k in range(*i.indices(self._n))]
        if not -self._n <= i < self._n:
            raise IndexError(i)
        return self._build(i % self._n)


def pose_in_frame_messages(
    t_ns: np.ndarray, x: np.ndarray, y: np.ndarray, yaw: np.ndarray, frame_id: str
) -> Messages:
    """One foxglove.PoseInFrame per sample (ENU position and yaw in ``frame_id``)."""
    t, a, b, c = _columns(t_ns, x, y, yaw, caller="pose_in_frame_messages")
    return Messages(
        t.size,
        lambda i: {
            "timestamp": foxglove_time(t.item(i)),
            "frame_id": frame_id,
            "pose": pose(a.item(i), b.item(i), c.item(i)),
        },
    )


def _columns(t_ns: np.ndarray, *cols: np.ndarray, caller: str) -> tuple[np.ndarray, ...]:
    """A builder's stamps and value columns as 1-D arrays of one length (dtypes kept: ``item``
    gives what ``tolist`` gave)."""
    out = tuple(np.asarray(c).ravel() for c in (t_ns, *cols))
    if any(c.size != out[0].size for c in out):
        raise ValueError(f"{caller}: columns differ in length")
    return out


def poses_in_frame(
    t_ns: int, x: np.ndarray, y: np.ndarray, yaw: np.ndarray, frame_id: str
) -> dict[str, Any]:
    """A whole path as one foxglove.PosesInFrame stamped ``t_ns``."""
    return {
        "timestamp": foxglove_time(t_ns),
        "frame_id": frame_id,
        "poses": [
            pose(a, b, c) for a, b, c in zip(x.tolist(), y.tolist(), yaw.tolist(), strict=True)
        ],
    }


def frame_transform(
    t_ns: int,
    parent: str,
    child: str,
    translation: tuple[float, float, float],
    rotation: dict[str, float],
) -> dict[str, Any]:
    """foxglove.FrameTransform: the pose of ``child`` in ``parent``."""
    return {
        "timestamp": foxglove_time(t_ns),
        "parent_frame_id": parent,
        "child_frame_id": child,
        "translation": dict(zip("xyz", map(float, translation), strict=True)),
        "rotation": {k: float(rotation[k]) for k in "xyzw"},
    }


def location_fix_messages(
    t_ns: np.ndarray, lat: np.ndarray, lon: np.ndarray, alt: np.ndarray, frame_id: str
) -> Messages:
    """One foxglove.LocationFix per sample; covariance unknown (computed, not measured)."""
    t, a, b, c = _columns(t_ns, lat, lon, alt, caller="location_fix_messages")
    zeros = [0.0] * 9
    return Messages(
        t.size,
        lambda i: {
            "timestamp": foxglove_time(t.item(i)),
            "frame_id": frame_id,
            "latitude": a.item(i),
            "longitude": b.item(i),
            "altitude": c.item(i),
            "position_covariance": zeros,
            "position_covariance_type": COVARIANCE_UNKNOWN,
        },
    )


def line_strip(
    x: np.ndarray,
    y: np.ndarray,
    thickness_m: float,
    rgba: tuple[float, float, float, float],
    z: float = 0.0,
) -> dict[str, Any]:
    """foxglove.LinePrimitive LINE_STRIP through (x, y, z), thickness in world metres."""
    return {
        "type": LINE_STRIP,
        "pose": pose(0.0, 0.0, 0.0),
        "thickness": float(thickness_m),
        "scale_invariant": False,
        "points": [
            {"x": a, "y": b, "z": float(z)} for a, b in zip(x.tolist(), y.tolist(), strict=True)
        ],
        "color": dict(zip("rgba", map(float, rgba), strict=True)),
        "colors": [],
        "indices": [],
    }


def scene_update(
    t_ns: int,
    frame_id: str,
    entity_id: str,
    lines: list[dict[str, Any]],
    metadata: dict[str, str],
) -> dict[str, Any]:
    """foxglove.SceneUpdate adding one entity of line primitives that stays until replaced."""
    return {
        "deletions": [],
        "entities": [
            {
                "timestamp": foxglove_time(t_ns),
                "frame_id": frame_id,
                "id": entity_id,
                "lifetime": {"sec": 0, "nsec": 0},  # zero: visible until replaced
                "frame_locked": False,
                "metadata": [{"key": k, "value": metadata[k]} for k in sorted(metadata)],
                "arrows": [],
                "cubes": [],
                "spheres": [],
                "cylinders": [],
                "lines": lines,
                "triangles": [],
                "texts": [],
                "models": [],
            }
        ],
    }


def series_messages(t_ns: np.ndarray, fields: dict[str, np.ndarray]) -> Messages:
    """One series message per sample; a field whose value is not finite is left out."""
    names = sorted(fields)
    t_ns = np.asarray(t_ns).ravel()
    cols = [np.asarray(fields[k], np.float64).ravel() for k in names]
    if any(c.size != t_ns.size for c in cols):
        raise ValueError("series_messages: fields differ in length from t_ns")

    def build(i: int) -> dict[str, Any]:
        msg: dict[str, Any] = {"timestamp": foxglove_time(t_ns.item(i))}
        for k, c in zip(names, cols, strict=True):
            v = c.item(i)
            if math.isfinite(v):
                msg[k] = v
        return msg

    return Messages(t_ns.size, build)


def decimate(t_ns: np.ndarray, max_rate_hz: float) -> np.ndarray:
    """Indices of the samples kept at no more than about ``max_rate_hz``: the first sample of
    each 1/rate bin from the first stamp, and the last sample. A series sampled at less than
    twice the rate is kept whole, so that jitter never empties a bin (the rate kept is then at
    least ``max_rate_hz`` or every sample). ``t_ns`` must be non-decreasing."""
    t = np.asarray(t_ns, np.int64)
    if t.size <= 2:
        return np.arange(t.size)
    period = round(1e9 / max_rate_hz)
    if np.median(np.diff(t)) * 2 >= period:
        return np.arange(t.size)
    bins = (t - t[0]) // period
    keep = np.flatnonzero(np.diff(bins, prepend=bins[0] - 1) != 0)
    if keep[-1] != t.size - 1:
        keep = np.append(keep, t.size - 1)
    return keep


# ---------------------------------------------------------------------------------------------
# Writer
# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Topic:
    """One channel: its topic name, JSON Schema (its ``title`` is the schema name), and the
    messages with their log times (ns on the log's own clock)."""

    topic: str
    schema: dict[str, Any]
    log_time_ns: np.ndarray
    messages: Sequence[dict[str, Any]]


#: Messages whose (log time, topic, index) are made Python ints at a time by the writer.
_ORDER_BLOCK = 65_536


def _log_time_order(times: list[np.ndarray]) -> Iterator[tuple[int, int, int]]:
    """(Log time, topic, message index) of every message in log-time order (stable: equal times
    keep the topics' order), as Python ints a block at a time: three whole lists of them would
    take ~100 B per message of a run's ~10^6."""
    all_t = np.concatenate(times)
    which = np.concatenate([np.full(t.size, i, np.int64) for i, t in enumerate(times)])
    index = np.concatenate([np.arange(t.size) for t in times])
    order = np.argsort(all_t, kind="stable")
    for a in range(0, order.size, _ORDER_BLOCK):
        o = order[a : a + _ORDER_BLOCK]
        yield from zip(all_t[o].tolist(), which[o].tolist(), index[o].tolist(), strict=True)


def _json(obj: Any) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def write_foxglove_mcap(
    path: str | os.PathLike[str],
    topics: list[Topic],
    metadata: dict[str, str] | None = None,
    *,
    chunk_size: int = 1 << 20,
    compression: Literal["zstd", "none"] = "zstd",
    progress: Callable[[int, int], None] | None = None,
) -> None:
    """Write ``topics`` as JSON messages to an MCAP file (no profile: the Foxglove schemas are
    profile-independent), in log-time order, atomically (a temporary name, then a rename).
    ``progress(done, total)`` is called every 4096 messages."""
    from mcap.writer import CompressionType, Writer
    from mcap.writer import __version__ as mcap_version

    comp = {"zstd": CompressionType.ZSTD, "none": CompressionType.NONE}[compression]
    times = []
    for tp in topics:
        t = np.asarray(tp.log_time_ns, np.int64)
        if t.ndim != 1 or t.size != len(tp.messages):
            raise ValueError(
                f"{tp.topic}: {len(tp.messages)} messages, log times of shape {t.shape}"
            )
        if t.size and t.min() < 0:
            raise ValueError(f"{tp.topic}: log times must be non-negative (MCAP uses uint64)")
        times.append(t)
    if len({tp.topic for tp in topics}) != len(topics):
        raise ValueError("topic names must be unique")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    part = path.with_name(f".{path.name}.{os.getpid()}.part")
    try:
        with open(part, "wb") as fh:
            w = Writer(fh, chunk_size=chunk_size, compression=comp)
            w.start(profile="", library=f"motonav/{__version__} mcap-python/{mcap_version}")
            schema_ids: dict[bytes, int] = {}
            channel_ids = []
            for tp in topics:
                text = _json(tp.schema)
                if text not in schema_ids:
                    schema_ids[text] = w.register_schema(tp.schema["title"], "jsonschema", text)
                channel_ids.append(w.register_channel(tp.topic, "json", schema_ids[text]))
            if topics:
                total = sum(t.size for t in times)
                for done, (t_ns, c, j) in enumerate(_log_time_order(times)):
                    if progress is not None and not done & 0xFFF:
                        progress(done, total)
                    w.add_message(
                        channel_ids[c],
                        log_time=t_ns,
                        data=_json(topics[c].messages[j]),
                        publish_time=t_ns,
                        sequence=j & 0xFFFFFFFF,
                    )
            if metadata:
                w.add_metadata("motonav", {k: str(metadata[k]) for k in sorted(metadata)})
            w.finish()
        path.unlink(missing_ok=True)
        part.rename(path)
    finally:
        part.unlink(missing_ok=True)


__all__ = [
    "FRAME_TRANSFORM",
    "LOCATION_FIX",
    "POSES_IN_FRAME",
    "POSE_IN_FRAME",
    "SCENE_UPDATE",
    "Messages",
    "Topic",
    "decimate",
    "foxglove_time",
    "frame_transform",
    "line_strip",
    "location_fix_messages",
    "ned_to_enu",
    "pose",
    "pose_in_frame_messages",
    "poses_in_frame",
    "scene_update",
    "series_messages",
    "series_schema",
    "write_foxglove_mcap",
    "yaw_quaternion",
]
