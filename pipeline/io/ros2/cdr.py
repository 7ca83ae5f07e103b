"""Vectorised CDR (XCDR1, little-endian) codecs for the ROS 2 messages motonav ingests.

Why: ``mcap_ros2`` decodes field by field in Python (≈40 k Imu msg/s); an hour of 400 Hz IMU is
1.4 M messages. Every type we read is a header, at most two strings and a fixed block of
primitives, so once the string lengths are known the byte offset of every field is a constant and
a whole batch of equally-long payloads decodes with a handful of numpy views. Pure numpy, no I/O.

Layout rules (as in the mcap-ros2-support package's ``mcap_ros2/_cdr.py``; OMG DDS-XTypes, CDR):

* bytes 0–1: encapsulation kind (big-endian u16), ``00 01`` = CDR_LE; bytes 2–3: options;
* alignment of a primitive of size s is counted from buffer offset 4 (after the encapsulation);
* a string is a u32 length L that *includes* the NUL, then L bytes. L = 0 (no NUL) is also legal;
* up to 3 bytes of trailing padding are tolerated (DDS pads payloads to 4; the generic decoder
  ignores trailing bytes too).

Anything else — big-endian, XCDR2 (kinds 0x06/0x07/0x0a/0x0b/0x10/0x11, which align 8-byte
primitives to 4 and may add DHEADERs), parameter lists, inconsistent lengths — raises
:class:`CdrLayoutError` from the fast path; :func:`decode` then falls back to
:func:`decode_generic` (``mcap_ros2``'s dynamic decoder) for that group only. XCDR2 is rejected by
the generic path as well (``mcap_ros2`` would mis-align it silently) with :class:`CdrEncodingError`.

Times: ``stamp_ns = sec * 1_000_000_000 + nanosec`` as int64, with ``sec`` read as int32 (the
ROS 2 ``builtin_interfaces/Time`` definition).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pipeline.errors import LogError

NS_PER_S = 1_000_000_000
ENCAPSULATION_CDR_LE = bytes((0, 1, 0, 0))


class CdrLayoutError(ValueError):
    """The vectorised fast path does not apply to these payloads (use the generic decoder)."""


class CdrEncodingError(LogError):
    """Payloads cannot be decoded at all (unsupported encapsulation, unknown type, bad data)."""


# --------------------------------------------------------------------------------------------
# Layout tables: one per message type, shared by encoder, fast decoder and generic extractor.
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Stamp:
    """``std_msgs/Header.stamp``: int32 sec, uint32 nanosec → column ``stamp_ns``."""


@dataclass(frozen=True)
class _Str:
    """A CDR string; its length decides every later offset. Not returned as a column."""

    name: str
    path: str


@dataclass(frozen=True)
class _Field:
    """``count`` primitives of one dtype, contiguous in CDR (struct of same-typed members or a
    fixed array). ``count == 0`` means a scalar column of shape (n,).

    ``paths`` are attribute paths in the decoded ROS message: one per element, or a single path
    naming a fixed-size array attribute.
    """

    key: str
    dtype: str
    count: int
    paths: tuple[str, ...]

    # Plain attributes, not properties: the decoder reads them for every chunk.
    size: int = field(init=False)
    width: int = field(init=False)
    nbytes: int = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "size", np.dtype(self.dtype).itemsize)
        object.__setattr__(self, "width", max(self.count, 1))
        object.__setattr__(self, "nbytes", self.size * self.width)


_Item = _Stamp | _Str | _Field


def _xyz(prefix: str) -> tuple[str, ...]:
    return (f"{prefix}.x", f"{prefix}.y", f"{prefix}.z")


def _xyzw(prefix: str) -> tuple[str, ...]:
    return (*_xyz(prefix), f"{prefix}.w")


_FRAME = _Str("frame_id", "header.frame_id")

LAYOUTS: dict[str, tuple[_Item, ...]] = {
    "sensor_msgs/msg/Imu": (
        _Stamp(),
        _FRAME,
        _Field("orientation", "<f8", 4, _xyzw("orientation")),
        _Field("orientation_covariance", "<f8", 9, ("orientation_covariance",)),
        _Field("angular_velocity", "<f8", 3, _xyz("angular_velocity")),
        _Field("angular_velocity_covariance", "<f8", 9, ("angular_velocity_covariance",)),
        _Field("linear_acceleration", "<f8", 3, _xyz("linear_acceleration")),
        _Field("linear_acceleration_covariance", "<f8", 9, ("linear_acceleration_covariance",)),
    ),
    "geometry_msgs/msg/TwistStamped": (
        _Stamp(),
        _FRAME,
        _Field("linear", "<f8", 3, _xyz("twist.linear")),
        _Field("angular", "<f8", 3, _xyz("twist.angular")),
    ),
    "geometry_msgs/msg/TwistWithCovarianceStamped": (
        _Stamp(),
        _FRAME,
        _Field("linear", "<f8", 3, _xyz("twist.twist.linear")),
        _Field("angular", "<f8", 3, _xyz("twist.twist.angular")),
        _Field("covariance", "<f8", 36, ("twist.covariance",)),
    ),
    "nav_msgs/msg/Odometry": (
        _Stamp(),
        _FRAME,
        _Str("child_frame_id", "child_frame_id"),
        _Field("position", "<f8", 3, _xyz("pose.pose.position")),
        _Field("orientation", "<f8", 4, _xyzw("pose.pose.orientation")),
        _Field("pose_covariance", "<f8", 36, ("pose.covariance",)),
        _Field("linear", "<f8", 3, _xyz("twist.twist.linear")),
        _Field("angular", "<f8", 3, _xyz("twist.twist.angular")),
        _Field("twist_covariance", "<f8", 36, ("twist.covariance",)),
    ),
    "std_msgs/msg/Float64": (_Field("data", "<f8", 0, ("data",)),),
    "sensor_msgs/msg/NavSatFix": (
        _Stamp(),
        _FRAME,
        _Field("status", "<i1", 0, ("status.status",)),
        _Field("service", "<u2", 0, ("status.service",)),
        _Field("latitude", "<f8", 0, ("latitude",)),
        _Field("longitude", "<f8", 0, ("longitude",)),
        _Field("altitude", "<f8", 0, ("altitude",)),
        _Field("position_covariance", "<f8", 9, ("position_covariance",)),
        _Field("position_covariance_type", "<u1", 0, ("position_covariance_type",)),
    ),
    "motonav_msgs/msg/WheelTicks": (
        _Stamp(),
        _FRAME,
        _Field("count", "<u4", 0, ("count",)),
        _Field("increment_rad", "<f8", 0, ("increment_rad",)),
    ),
}

_ALIASES = {f"{k.split('/')[0]}/{k.split('/')[-1]}": k for k in LAYOUTS}


def canonical_name(schema_name: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` → the ``pkg/msg/Type`` key of :data:`LAYOUTS`."""
    if schema_name in LAYOUTS:
        return schema_name
    try:
        return _ALIASES[schema_name]
    except KeyError:
        raise CdrEncodingError(
            f"no column layout for message type {schema_name!r}; known: {sorted(LAYOUTS)}"
        ) from None


def has_header(schema_name: str) -> bool:
    """Whether the type carries ``header.stamp`` (so a ``stamp_ns`` column)."""
    return any(isinstance(it, _Stamp) for it in LAYOUTS[canonical_name(schema_name)])


def columns_of(
    schema_name: str, fields: Sequence[str] | None = None
) -> dict[str, tuple[np.dtype, tuple[int, ...]]]:
    """Column name → (dtype, per-row shape) that the decoders return for ``schema_name``.

    ``fields`` restricts (and validates) the selection; layout order is kept. An unknown name
    raises :class:`CdrEncodingError` listing the available columns.
    """
    cols: dict[str, tuple[np.dtype, tuple[int, ...]]] = {}
    for it in LAYOUTS[canonical_name(schema_name)]:
        if isinstance(it, _Stamp):
            cols["stamp_ns"] = (np.dtype(np.int64), ())
        elif isinstance(it, _Field):
            shape = (it.count,) if it.count else ()
            cols[it.key] = (np.dtype(it.dtype).newbyteorder("="), shape)
    if fields is None:
        return cols
    unknown = [f for f in fields if f not in cols]
    if unknown:
        raise CdrEncodingError(f"{schema_name} has no column(s) {unknown}; columns: {list(cols)}")
    keep = set(fields)
    return {k: v for k, v in cols.items() if k in keep}


def _empty_columns(
    schema_name: str, n: int, fields: Sequence[str] | None = None
) -> dict[str, np.ndarray]:
    spec = columns_of(schema_name, fields)
    return {k: np.empty((n, *shape), dt) for k, (dt, shape) in spec.items()}


def _align(offset: int, size: int) -> int:
    """Next offset aligned to ``size`` counted from the end of the encapsulation header."""
    return offset + (-(offset - 4)) % size


# --------------------------------------------------------------------------------------------
# Fast path
# --------------------------------------------------------------------------------------------
def _check_encapsulation(rows: np.ndarray) -> None:
    # bytes 0-1 read as one little-endian u16: CDR_LE ``00 01`` is 0x0100 (one pass, no temps)
    bad = rows[:, 0:2].view("<u2")[:, 0] != 0x0100
    if bad.any():
        i = int(np.argmax(bad))
        kind = int(rows[i, 0]) << 8 | int(rows[i, 1])
        names = {0: "CDR_BE (big-endian)", 2: "PL_CDR_BE", 3: "PL_CDR_LE"}
        label = names.get(kind, "XCDR2" if kind >= 6 else "unknown")
        raise CdrLayoutError(f"encapsulation kind 0x{kind:04x} ({label}) is not CDR_LE")


def _u32_at(rows: np.ndarray, off: int) -> np.ndarray:
    return rows[:, off : off + 4].view("<u4")[:, 0]


def decode_rows(
    schema_name: str,
    rows: np.ndarray,
    out: dict[str, np.ndarray] | None = None,
    fields: Sequence[str] | None = None,
) -> dict[str, np.ndarray]:
    """Fast-path decode of ``rows`` (n, L) uint8 — n payloads of one common length L.

    ``rows`` may be a strided view straight into a decompressed chunk (only the last axis must
    be contiguous). Rows may still differ in how L splits between strings (e.g. two Odometry
    frame ids of swapped lengths); they are split into sub-groups by string length. Raises
    :class:`CdrLayoutError` if any row does not fit the XCDR1-LE layout exactly. ``out``, if
    given, receives the columns in place (arrays of length n, e.g. slices of a bigger buffer).
    ``fields`` (default: all, or the keys of ``out``) selects the columns: only their byte
    ranges are read; the layout (string lengths, total length) is still checked in full.
    """
    items = LAYOUTS[canonical_name(schema_name)]
    if rows.ndim != 2 or rows.dtype != np.uint8:
        raise CdrLayoutError("rows must be a 2-D uint8 array")
    n, length = rows.shape
    if out is None:
        out = _empty_columns(schema_name, n, fields)
    keep = frozenset(out) if fields is None else frozenset(fields)
    if n == 0:
        return out
    if length < 4:
        raise CdrLayoutError(f"payload of {length} bytes has no encapsulation header")
    _check_encapsulation(rows)
    _decode_group(items, 0, rows, slice(None), 4, out, keep)
    return out


def _copy_field(
    rows: np.ndarray, off: int, nbytes: int, it: _Field, dst: np.ndarray, where: slice | np.ndarray
) -> None:
    """Copy the field at bytes ``off : off + nbytes`` of every row into ``dst[where]``.

    Into a whole row-major column the field's bytes move as one opaque ``V<nbytes>`` item per
    row: numpy then runs one copy loop over the rows instead of a loop over the rows with an
    inner loop over the 3 (or 9) numbers, twice as fast on strided chunk views. A byte copy is
    also exactly what decoding a little-endian IEEE field means.
    """
    src = rows[:, off : off + nbytes]
    whole = isinstance(where, slice) and where == slice(None)
    if whole and dst.flags.c_contiguous and dst.dtype == np.dtype(it.dtype) and len(dst):
        void = np.dtype(f"V{nbytes}")
        dst.view(np.uint8).reshape(len(dst), nbytes).view(void)[:, 0] = src.view(void)[:, 0]
        return
    vals = src.view(it.dtype)
    dst[where] = vals if it.count else vals[:, 0]


def _decode_group(
    items: tuple[_Item, ...],
    start: int,
    rows: np.ndarray,
    where: slice | np.ndarray,
    off: int,
    out: dict[str, np.ndarray],
    keep: frozenset[str],
) -> None:
    length = rows.shape[1]
    for pos in range(start, len(items)):
        it = items[pos]
        if isinstance(it, _Stamp):
            off = _align(off, 4)
            if off + 8 > length:
                raise CdrLayoutError("payload too short for header.stamp")
            if "stamp_ns" in keep:
                sec = rows[:, off : off + 4].view("<i4")[:, 0]
                nsec = rows[:, off + 4 : off + 8].view("<u4")[:, 0]
                if isinstance(where, slice) and where == slice(None):
                    dst = out["stamp_ns"]
                    np.multiply(sec, NS_PER_S, out=dst, dtype=np.int64)
                    np.add(dst, nsec, out=dst, dtype=np.int64)
                else:
                    out["stamp_ns"][where] = sec.astype(np.int64) * NS_PER_S + nsec
            off += 8
        elif isinstance(it, _Str):
            off = _align(off, 4)
            if off + 4 > length:
                raise CdrLayoutError(f"payload too short for length of {it.name}")
            lens = _u32_at(rows, off)
            first = int(lens[0])
            if not (lens == first).all():
                lens = lens.astype(np.int64)
                # Same total length, different string split: decode each split on its own.
                for value in np.unique(lens):
                    sel = np.flatnonzero(lens == value)
                    sub_where = sel if isinstance(where, slice) else where[sel]
                    end = off + 4 + int(value)
                    if end > length:
                        raise CdrLayoutError(f"{it.name} length {int(value)} overruns payload")
                    _decode_group(items, pos + 1, rows[sel], sub_where, end, out, keep)
                return
            off += 4 + first
            if off > length:
                raise CdrLayoutError(f"{it.name} length {first} overruns payload")
        else:
            off = _align(off, it.size)
            nbytes = it.nbytes
            if off + nbytes > length:
                raise CdrLayoutError(f"payload too short for field {it.key}")
            if it.key in keep:
                _copy_field(rows, off, nbytes, it, out[it.key], where)
            off += nbytes
    if not 0 <= length - off <= 3:
        raise CdrLayoutError(f"payload is {length} bytes but the layout ends at {off}")


# --------------------------------------------------------------------------------------------
# Generic fallback (mcap_ros2 dynamic decoder)
# --------------------------------------------------------------------------------------------
@functools.lru_cache(maxsize=64)
def _generic_decoder(schema_name: str, schema_text: str) -> Any:
    from mcap_ros2._dynamic import generate_dynamic

    try:
        decoders = generate_dynamic(schema_name, schema_text)
    except Exception as exc:  # the vendored rosidl parser raises its own exception types
        raise CdrEncodingError(f"cannot parse schema text of {schema_name!r}: {exc}") from exc
    if schema_name not in decoders:
        raise CdrEncodingError(f"schema text does not define {schema_name!r}")
    return decoders[schema_name]


def _get_path(msg: Any, path: str) -> Any:
    for part in path.split("."):
        msg = getattr(msg, part)
    return msg


def decode_generic(
    schema_name: str,
    schema_text: str,
    payloads: Sequence[bytes],
    out: dict[str, np.ndarray] | None = None,
    fields: Sequence[str] | None = None,
) -> dict[str, np.ndarray]:
    """Decode with ``mcap_ros2``'s interpreted decoder; same dict-of-arrays shape as :func:`decode`.

    Slow (one Python object per message) but handles big-endian payloads and any string lengths.
    XCDR2 encapsulations are refused: ``mcap_ros2`` applies XCDR1 alignment to them and would
    return wrong numbers without complaint.
    """
    name = canonical_name(schema_name)
    items = LAYOUTS[name]
    decoder = _generic_decoder(schema_name, schema_text)
    n = len(payloads)
    if out is None:
        out = _empty_columns(name, n, fields)
    keep = frozenset(out) if fields is None else frozenset(fields)
    items = tuple(
        it
        for it in items
        if (isinstance(it, _Stamp) and "stamp_ns" in keep)
        or (isinstance(it, _Field) and it.key in keep)
    )
    for i, data in enumerate(payloads):
        if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
            kind = data[:2].hex() if len(data) >= 2 else "<short>"
            raise CdrEncodingError(f"message {i}: unsupported CDR encapsulation 0x{kind}")
        try:
            msg = decoder(bytes(data))
        except Exception as exc:  # the interpreted decoder raises struct.error, IndexError, ...
            raise CdrEncodingError(f"message {i}: {type(exc).__name__}: {exc}") from exc
        try:
            _copy_generic(msg, items, out, i)
        except AttributeError as exc:
            # The schema text parsed but does not declare a field the layout reads (a damaged
            # or foreign definition under a known name): found by tests/test_mcap_fuzz.py.
            raise CdrEncodingError(
                f"message {i}: the schema text of {schema_name!r} lacks a field: {exc}"
            ) from exc
    return out


def _copy_generic(msg: Any, items: tuple, out: dict[str, np.ndarray], i: int) -> None:
    """Row ``i`` of ``out`` from a message the interpreted decoder built."""
    for it in items:
        if isinstance(it, _Stamp):
            sec = int(msg.header.stamp.sec)
            if sec >= 2**31:  # mcap_ros2's built-in Time reads sec as uint32
                sec -= 2**32
            out["stamp_ns"][i] = sec * NS_PER_S + int(msg.header.stamp.nanosec)
        elif isinstance(it, _Field):
            if len(it.paths) == 1 and it.count:
                val = _get_path(msg, it.paths[0])
            elif it.count:
                val = [_get_path(msg, p) for p in it.paths]
            else:
                val = _get_path(msg, it.paths[0])
            out[it.key][i] = val


# --------------------------------------------------------------------------------------------
# Public decode: fast path per length group, generic fallback per failing group
# --------------------------------------------------------------------------------------------
def decode(
    schema_name: str,
    schema_text: str,
    payloads: Sequence[bytes],
    *,
    stats: dict[str, int] | None = None,
    fields: Sequence[str] | None = None,
) -> dict[str, np.ndarray]:
    """Decode ``payloads`` (in order) into columns; fast path where possible.

    Payloads are grouped by length, each group is decoded with :func:`decode_rows`, and a group
    that raises :class:`CdrLayoutError` is handed to :func:`decode_generic`. If ``stats`` is
    given, ``stats["fast"]`` / ``stats["generic"]`` count messages per path. ``fields`` selects
    columns (default all).
    """
    name = canonical_name(schema_name)
    n = len(payloads)
    # Group key: payload length, and whether the encapsulation is CDR_LE (so one big-endian
    # message does not push its equally long CDR_LE neighbours onto the slow path).
    keys = np.fromiter(
        (len(p) * 2 + (p[:2] == b"\x00\x01") for p in payloads), dtype=np.int64, count=n
    )
    out = _empty_columns(name, n, fields)
    if stats is not None:
        stats.setdefault("fast", 0)
        stats.setdefault("generic", 0)
    if n == 0:
        return out
    groups = np.unique(keys)
    for key in groups:
        if len(groups) == 1:
            idx: np.ndarray | slice = slice(None)
            group = list(payloads)
        else:
            idx = np.flatnonzero(keys == key)
            group = [payloads[i] for i in idx]
        try:
            if not key & 1:
                raise CdrLayoutError("not CDR_LE")
            rows = np.frombuffer(b"".join(group), np.uint8).reshape(len(group), int(key) // 2)
            res = decode_rows(name, rows, fields=fields)
            path = "fast"
        except CdrLayoutError:
            res = decode_generic(schema_name, schema_text, group, fields=fields)
            path = "generic"
        if stats is not None:
            stats[path] += len(group)
        for k, v in res.items():
            out[k][idx] = v
    return out


# --------------------------------------------------------------------------------------------
# Encoders
# --------------------------------------------------------------------------------------------
def encode(
    schema_name: str,
    *,
    frame_id: str = "",
    child_frame_id: str = "",
    **columns: Any,
) -> np.ndarray:
    """Encode n messages of ``schema_name`` as an (n, L) uint8 array (XCDR1-LE, ``00 01 00 00``).

    ``columns`` use the decoder's names and shapes (``stamp_ns`` int64, ``orientation`` (n, 4)
    xyzw, ...). n is taken from the first column; missing columns are zero. frame ids are constant
    per call, which is what makes every row the same length (one row = one MCAP message).
    Strings are written as L = len + 1 with a NUL, like rclcpp/Fast-DDS and ``mcap_ros2``.
    """
    name = canonical_name(schema_name)
    items = LAYOUTS[name]
    spec = columns_of(name)
    unknown = set(columns) - set(spec)
    if unknown:
        raise ValueError(f"{name} has no column(s) {sorted(unknown)}; columns: {list(spec)}")
    if not columns:
        raise ValueError("at least one column is needed to know the number of messages")
    n = len(np.asarray(next(iter(columns.values()))))
    strings = {"frame_id": frame_id, "child_frame_id": child_frame_id}

    # First pass: offsets (constant for the whole batch).
    plan: list[tuple[_Item, int]] = []
    off = 4
    for it in items:
        if isinstance(it, _Stamp):
            off = _align(off, 4)
            plan.append((it, off))
            off += 8
        elif isinstance(it, _Str):
            off = _align(off, 4)
            plan.append((it, off))
            off += 4 + len(strings[it.name].encode()) + 1
        else:
            off = _align(off, it.size)
            plan.append((it, off))
            off += it.nbytes
    rows = np.zeros((n, off), np.uint8)
    rows[:, :4] = np.frombuffer(ENCAPSULATION_CDR_LE, np.uint8)
    for it, o in plan:
        if isinstance(it, _Stamp):
            stamp = np.asarray(columns.get("stamp_ns", np.zeros(n, np.int64)), np.int64)
            if stamp.shape != (n,):
                raise ValueError(f"stamp_ns must have shape ({n},), got {stamp.shape}")
            sec, nsec = np.divmod(stamp, NS_PER_S)
            if sec.size and (sec.min() < -(2**31) or sec.max() >= 2**31):
                raise ValueError(
                    "stamp_ns out of the int32-seconds range of builtin_interfaces/Time"
                )
            rows[:, o : o + 4].view("<i4")[:, 0] = sec
            rows[:, o + 4 : o + 8].view("<u4")[:, 0] = nsec
        elif isinstance(it, _Str):
            raw = strings[it.name].encode()
            rows[:, o : o + 4].view("<u4")[:, 0] = len(raw) + 1
            if raw:
                rows[:, o + 4 : o + 4 + len(raw)] = np.frombuffer(raw, np.uint8)
        else:
            shape = (n, it.count) if it.count else (n,)
            if it.key in columns:
                vals = np.asarray(columns[it.key])
                if vals.shape != shape:
                    raise ValueError(f"{it.key} must have shape {shape}, got {vals.shape}")
                target = rows[:, o : o + it.nbytes].view(it.dtype)
                if it.count:
                    target[:] = vals
                else:
                    target[:, 0] = vals
    return rows


def rows_to_payloads(rows: np.ndarray) -> list[bytes]:
    """Split an (n, L) array from :func:`encode` into n ``bytes`` payloads."""
    flat = np.ascontiguousarray(rows).tobytes()
    width = rows.shape[1]
    return [flat[i : i + width] for i in range(0, len(flat), width)]


__all__ = [
    "LAYOUTS",
    "CdrEncodingError",
    "CdrLayoutError",
    "canonical_name",
    "columns_of",
    "decode",
    "decode_generic",
    "decode_rows",
    "encode",
    "has_header",
    "rows_to_payloads",
]
