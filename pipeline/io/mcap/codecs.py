"""Per-channel codecs: what to keep of each message and how to decode it (CDR through
:mod:`pipeline.io.ros2.cdr`, JSON with a jsonschema), and the encodings accepted."""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import numpy as np

from pipeline.io.mcap.types import McapIngestError
from pipeline.io.ros2 import cdr

# Per-channel codecs: what to keep and how to decode it
# --------------------------------------------------------------------------------------------
_COLS = dict[str, tuple[np.dtype, tuple[int, ...]]]


class _CdrCodec:
    """ros2msg/CDR channel: vectorised :mod:`pipeline.io.ros2.cdr` decode of the selected columns."""

    kind = "cdr"

    def __init__(self, schema_name: str, schema_data: bytes, fields: Sequence[str] | None) -> None:
        self.name = schema_name
        # The schema text is only read by the generic decoder: the fast path knows the layout
        # by name, so a damaged text (not UTF-8, say) costs nothing until the fallback needs it.
        self.data = schema_data
        self.all_spec = cdr.columns_of(schema_name)
        self.spec = cdr.columns_of(schema_name, fields)
        self.aliases: dict[str, str] = {}

    def has_stamp(self) -> bool:
        return "stamp_ns" in self.all_spec

    def decode(self, rows: np.ndarray, out: dict[str, np.ndarray]) -> bool:
        """Decode into ``out`` (its keys are the wanted columns); True if the generic path ran."""
        cols = {k: out[k] for k in self.spec}
        try:
            cdr.decode_rows(self.name, rows, out=cols)
            return False
        except cdr.CdrLayoutError:
            try:
                text = self.data.decode()
            except UnicodeDecodeError as exc:
                raise cdr.CdrEncodingError(
                    f"schema text of {self.name!r} is not UTF-8 (byte {exc.start})"
                ) from exc
            payloads = cdr.rows_to_payloads(np.ascontiguousarray(rows))
            cdr.decode_generic(self.name, text, payloads, out=cols)
            return True


def _jget(obj: Any, path: str) -> Any:
    for part in path.split("."):
        if not isinstance(obj, dict) or part not in obj:
            return None
        obj = obj[part]
    return obj


def _jstamp(msg: Any) -> int | None:
    st = _jget(msg, "header.stamp")
    if not isinstance(st, dict) or "sec" not in st:
        return None
    ns = st.get("nanosec", st.get("nsec", 0))
    return int(st["sec"]) * cdr.NS_PER_S + int(ns)


def _is_num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


class _JsonCodec:
    """json/jsonschema channel: ``json.loads`` per message, mapped onto column names.

    A schema named like a ROS type motonav knows (``sensor_msgs/msg/Imu`` …) gets exactly the
    CDR decoder's columns, read from the same field paths (``header.stamp.sec`` +
    ``nanosec``/``nsec``, ``angular_velocity.x`` …; absent floats are NaN). Any other schema is
    flattened from its first message: numeric leaves and numeric arrays become columns named by
    their dotted path, ``header.stamp`` becomes ``stamp_ns``; a lone ``speed`` number is also
    exposed as ``data`` (as ``std_msgs/Float64``).
    """

    kind = "json"

    def __init__(self, schema_name: str, fields: Sequence[str] | None, where: str) -> None:
        self.fields = fields
        self.where = where
        self.aliases: dict[str, str] = {}
        try:
            self.cname: str | None = cdr.canonical_name(schema_name)
        except cdr.CdrEncodingError:
            self.cname = None
        self.paths: dict[str, tuple[str, ...] | str] = {}
        self.all_spec: _COLS | None = None
        self.spec: _COLS | None = None
        if self.cname is not None:
            self.all_spec = cdr.columns_of(self.cname)
            for it in cdr.LAYOUTS[self.cname]:
                if isinstance(it, cdr._Field):
                    self.paths[it.key] = it.paths if len(it.paths) > 1 else it.paths[0]
            self._select()

    def _select(self) -> None:
        assert self.all_spec is not None
        spec = dict(self.all_spec)
        names = list(spec) + list(self.aliases)
        if self.fields is not None:
            unknown = [f for f in self.fields if f not in names]
            if unknown:
                raise McapIngestError(f"{self.where}: no column(s) {unknown}; columns: {names}")
            want = {self.aliases.get(f, f) for f in self.fields}
            spec = {k: v for k, v in spec.items() if k in want}
        self.spec = spec

    def _learn(self, msg: Any) -> None:
        """Columns of an unknown type, from its first message."""
        spec: _COLS = {}
        if _jstamp(msg) is not None:
            spec["stamp_ns"] = (np.dtype(np.int64), ())

        def visit(obj: Any, prefix: str) -> None:
            for k, v in obj.items():
                path = f"{prefix}{k}"
                if path == "header.stamp":
                    continue
                if isinstance(v, dict):
                    visit(v, path + ".")
                elif _is_num(v):
                    spec[path] = (np.dtype(np.float64), ())
                    self.paths[path] = path
                elif isinstance(v, list) and v and all(_is_num(x) for x in v):
                    spec[path] = (np.dtype(np.float64), (len(v),))
                    self.paths[path] = path

        if not isinstance(msg, dict):
            raise McapIngestError(f"{self.where}: JSON message is not an object")
        visit(msg, "")
        data_like = [k for k in spec if k != "stamp_ns"]
        if data_like == ["speed"]:
            spec["data"] = spec.pop("speed")
            self.paths["data"] = "speed"
            self.aliases["speed"] = "data"
        self.all_spec = spec
        self._select()

    def has_stamp(self) -> bool:
        return self.all_spec is not None and "stamp_ns" in self.all_spec

    def parse(self, payloads: Sequence[bytes]) -> list[Any]:
        out = []
        for i, p in enumerate(payloads):
            try:
                out.append(json.loads(p))
            except (ValueError, UnicodeDecodeError) as exc:
                raise McapIngestError(
                    f"{self.where}: message {i} is not valid JSON: {exc}"
                ) from exc
        if self.all_spec is None and out:
            self._learn(out[0])
        return out

    def decode_msgs(self, msgs: list[Any], out: dict[str, np.ndarray]) -> None:
        assert self.spec is not None
        for k, (dt, shape) in self.spec.items():
            col = out[k]
            if k == "stamp_ns":
                st = [_jstamp(m) for m in msgs]
                if any(s is None for s in st):
                    raise McapIngestError(f"{self.where}: a JSON message has no header.stamp")
                col[:] = st
                continue
            path = self.paths[k]
            if dt.kind != "f":
                fill: Any = 0
            else:
                fill = np.nan
            if isinstance(path, tuple):  # struct members x, y, z(, w)
                vals = [[_num(_jget(m, p), fill) for p in path] for m in msgs]
            elif shape:
                vals = [_arr(_jget(m, path), shape[0], fill) for m in msgs]
                if k == "data" and path == "speed":
                    vals = [_arr(_jget(m, "speed"), shape[0], fill) for m in msgs]
            else:
                if k == "data":
                    vals = [
                        _num(_jget(m, "data") if "data" in m else _jget(m, "speed"), fill)
                        for m in msgs
                    ]
                else:
                    vals = [_num(_jget(m, path), fill) for m in msgs]
            col[:] = np.asarray(vals, dtype=dt).reshape(col.shape)


def _num(v: Any, fill: Any) -> Any:
    return v if _is_num(v) else fill


def _arr(v: Any, k: int, fill: Any) -> list[Any]:
    if isinstance(v, list) and len(v) == k:
        return [_num(x, fill) for x in v]
    return [fill] * k


_ENCODINGS = {"cdr": "ros2msg", "json": "jsonschema"}


def _check_encodings(path: str, ch: Any, schema: Any) -> None:
    """Message/schema encodings we decode: CDR with ros2msg, JSON with jsonschema."""
    enc = ch.message_encoding
    if enc not in _ENCODINGS:
        raise McapIngestError(
            f"{path}: topic {ch.topic!r}: message encoding {enc!r} is not supported "
            f"(only {' or '.join(repr(k) for k in _ENCODINGS)})"
        )
    if schema is None:
        raise McapIngestError(
            f"{path}: topic {ch.topic!r}: schema not found (schema id {ch.schema_id})"
        )
    if schema.encoding != _ENCODINGS[enc]:
        raise McapIngestError(
            f"{path}: topic {ch.topic!r}: schema encoding {schema.encoding!r} is not supported "
            f"with message encoding {enc!r} (only {_ENCODINGS[enc]!r})"
        )
