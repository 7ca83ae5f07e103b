"""The public reader API: :func:`read_topic`, :func:`read_topics`, :func:`inspect`."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from pipeline.io.mcap.collector import _Collector
from pipeline.io.mcap.passes import (
    _check_file,
    _FileDigest,
    _index_counts,
    _indexed_read,
    _linear_scan,
    _max_messages,
    _ScanResult,
    _summary,
)
from pipeline.io.mcap.records import _parse_message_index
from pipeline.io.mcap.types import (
    _READ_ERRORS,
    _REC,
    GAP_FACTOR,
    OP_MESSAGE_INDEX,
    McapIngestError,
    ReadStats,
    TopicData,
)


# ============================================================================================
# Public reader API
# ============================================================================================
def _topics_listing(col: _Collector) -> str:
    pairs = []
    for ch in col.channels.values():
        s = col.schemas.get(ch.schema_id)
        pairs.append(f"{ch.topic} [{s.name if s else '?'}]")
    return ", ".join(sorted(set(pairs))) or "(none)"


def _finish_stats(t_file_order: np.ndarray | None, t_sorted: np.ndarray, stats: ReadStats) -> None:
    """out_of_order from file order (None = it was sorted), duplicates and gaps after sorting."""
    if t_file_order is not None and len(t_file_order) > 1:
        running = np.maximum.accumulate(t_file_order)
        stats.out_of_order = int((t_file_order[1:] < running[:-1]).sum())
    if len(t_sorted) > 1:
        dt = np.diff(t_sorted)
        stats.duplicates = int((dt == 0).sum())
        pos = dt[dt > 0]
        if len(pos):
            med = float(np.median(pos, overwrite_input=True))  # pos is ours: no third copy
            big = np.flatnonzero(dt > GAP_FACTOR * med)
            stats.gaps = [(int(t_sorted[i]), int(dt[i])) for i in big]


@dataclass(frozen=True)
class TopicRequest:
    """One topic to read with :func:`read_topics`: the arguments of :func:`read_topic`."""

    topic: str | None = None
    schema_name: str | None = None
    time_source: Literal["header", "log"] = "header"
    fields: Sequence[str] | None = None


class _Route:
    """A request being served: its checked options and the channels it selected."""

    def __init__(self, path: str, req: TopicRequest) -> None:
        if req.topic is None and req.schema_name is None:
            raise McapIngestError(f"{path}: give a topic or a schema_name")
        if req.time_source not in ("header", "log"):
            raise ValueError(f"time_source must be 'header' or 'log', got {req.time_source!r}")
        if isinstance(req.fields, str):
            raise TypeError("fields must be a sequence of column names, not a string")
        self.req = req
        self.tcol = "stamp_ns" if req.time_source == "header" else "log_time_ns"
        self.sel: list[str] | None = None
        if req.fields is not None:
            self.sel = list(dict.fromkeys([*req.fields, self.tcol]))
        self.keep_log = self.sel is None or "log_time_ns" in self.sel
        self.cids: list[int] = []

    def matches(self, ch: Any, schema: Any) -> bool:
        topic, schema_name = self.req.topic, self.req.schema_name
        if topic is not None:
            if ch.topic != topic:
                return False
            return schema_name is None or (
                schema is not None and cdr_name_equal(schema.name, schema_name)
            )
        return schema is not None and cdr_name_equal(schema.name, schema_name)


def read_topic(
    path: str | os.PathLike[str],
    topic: str | None = None,
    schema_name: str | None = None,
    *,
    validate_crcs: bool = True,
    time_source: Literal["header", "log"] = "header",
    fields: Sequence[str] | None = None,
) -> TopicData:
    """Read one topic of a ROS 2 MCAP into numpy columns sorted by time, with damage stats.

    Select by ``topic``, or (``topic=None``) by ``schema_name`` — which must then match exactly
    one topic. ``time_source="header"`` sorts by ``header.stamp`` (the sensor clock, which is what
    the estimator integrates); ``"log"`` by the recorder's log time (needed for header-less types
    such as ``std_msgs/Float64``). Raises :class:`McapIngestError` (naming file/topic/offset) for an
    empty file, a non-MCAP, an absent or ambiguous topic, a missing schema or an unsupported
    encoding (CDR/ros2msg and JSON/jsonschema are read).

    ``fields`` selects the columns to decode and keep (default: all of the type's columns plus
    ``log_time_ns``); only their bytes are read, which is what keeps an hour of 1 kHz Imu in a
    few hundred MB. The time-source column (``stamp_ns`` or ``log_time_ns``) is always decoded
    and returned, since it is ``t_ns``. Unknown names raise :class:`McapIngestError`.
    """
    req = TopicRequest(topic, schema_name, time_source, fields)
    return read_topics(path, [req], validate_crcs=validate_crcs)[0]


def read_topics(
    path: str | os.PathLike[str],
    requests: Sequence[TopicRequest],
    *,
    validate_crcs: bool = True,
    digest: Any = None,
) -> list[TopicData]:
    """Several topics of one MCAP in one pass: :func:`read_topic` for each request, in order.

    Every chunk holding a requested topic is read, CRC-checked and decompressed once, however
    many of the requested topics it interleaves; reading them one by one decompresses each
    shared chunk once per topic. A channel selected by two requests is an error. Damage stats
    are per topic: a dropped chunk counts for the topics its MessageIndex lists (for all of
    them when the chunk has none).

    ``digest`` (a hash object with ``update``, e.g. :func:`pipeline.io.digest.source_hasher`) is
    fed the whole file, every byte once and in order, from the same reads: the file's hash without
    a second pass over it.
    """
    spath = os.fspath(path)
    routes = [_Route(spath, r) for r in requests]
    size = _check_file(spath)

    def want(ch: Any, schema: Any) -> tuple[list[str] | None, bool] | None:
        hits = [r for r in routes if r.matches(ch, schema)]
        if not hits:
            return None
        if len(hits) > 1:
            raise McapIngestError(
                f"{spath}: topic {ch.topic!r} is selected by {len(hits)} requests; ask once"
            )
        hits[0].cids.append(ch.id)
        return hits[0].sel, hits[0].keep_log

    col = _Collector(spath, want)

    def check_selections(truncated: _ScanResult | None) -> None:
        """Once every channel is known: each request must have found its topic."""
        for cid in col.channels:
            col.wanted(cid)
        for r in routes:
            _check_selection(spath, r.req.topic, r.req.schema_name, col, r.cids, truncated)

    fed = _FileDigest(digest, size)
    summary = _summary(spath, size)
    scan: _ScanResult | None = None
    if summary is not None and summary.statistics is not None:
        # Exact capacities: the decoded columns are allocated once, at their final size.
        col.expected.update(
            {
                c: n
                for c, n in summary.statistics.channel_message_counts.items()
                if 0 < n <= _max_messages(summary, c, size)
            }
        )
    indexed = summary is not None and bool(summary.chunk_indexes) and bool(summary.channels)
    if indexed:
        col.schemas.update(summary.schemas)
        col.channels.update(summary.channels)
        check_selections(None)
        wanted = sorted(col.acc)
        if not all(c in col.expected for c in wanted):
            counts = _index_counts(spath, summary, wanted)
            for c in wanted:
                if counts.get(c, 0) <= _max_messages(summary, c, size):
                    col.expected.setdefault(c, counts.get(c, 0))
        for c in wanted:
            col.acc[c].expected = col.expected.get(c) or None
        for c in wanted:  # refuse undecodable channels before reading any chunk
            col.validate(c)
        _indexed_read(spath, summary, col, validate_crcs, fed)
    else:
        scan = _linear_scan(spath, size, col, validate_crcs, fed)
        check_selections(scan)
    return [_topic_result(spath, col, r, indexed, scan, validate_crcs) for r in routes]


def _topic_result(
    spath: str,
    col: _Collector,
    route: _Route,
    indexed: bool,
    scan: _ScanResult | None,
    validate_crcs: bool,
) -> TopicData:
    """One request's columns (file order, then sorted by time) and damage stats."""
    topic, time_source, sel = route.req.topic, route.req.time_source, route.sel
    tcol, keep_log = route.tcol, route.keep_log
    stats = ReadStats(indexed=indexed)
    if scan is not None:
        stats.truncated = scan.truncated
        stats.stopped_at_offset = scan.stopped_at
    cids = sorted(route.cids)
    names = {col._schema_name(c) for c in cids}
    if len(names) > 1:
        raise McapIngestError(f"{spath}: topic {topic!r} carries several schemas {sorted(names)}")
    cid0 = cids[0]
    ch0 = col.channels[cid0]
    name = names.pop()
    for c in cids:
        col.validate(c)
    encs = {col.channels[c].message_encoding for c in cids}
    if len(encs) > 1:
        raise McapIngestError(f"{spath}: topic {ch0.topic!r} mixes encodings {sorted(encs)}")
    codec = col.codec(cid0)
    if codec.kind == "json" and codec.all_spec is None:  # no message decoded: nothing learnt
        codec.all_spec = {"stamp_ns": (np.dtype(np.int64), ())} if time_source == "header" else {}
        codec.spec = {}
        if sel is not None:
            codec.spec = {k: v for k, v in codec.all_spec.items() if k in sel}
        else:
            codec.spec = dict(codec.all_spec)
    if time_source == "header" and not codec.has_stamp():
        raise McapIngestError(
            f"{spath}: topic {ch0.topic!r}: {name} has no header stamp; use time_source='log'"
        )
    if sel is not None and codec.kind == "json":
        codec._select()  # validates the names now that the columns are known

    spec = dict(codec.spec)
    results = [col.acc[c].result() for c in cids if col.acc[c].fill]
    for c in cids:
        stats.messages_dropped += col.dropped.get(c, 0)
    crc_all = all(col.acc[c].crc_all_checked for c in cids)
    generic = sum(col.acc[c].generic for c in cids)
    full = {**spec, **({"_log": (np.dtype(np.int64), ())} if keep_log else {})}
    order: np.ndarray | None = None
    if len(results) == 1:
        merged, order = results[0]
    elif results:  # one topic on several channel ids: file order is only known per channel
        stats.file_blocks = [len(next(iter(r[0].values()), ())) for r in results]
        merged = {}
        for k in full:
            merged[k] = np.concatenate([r[0][k] for r in results])
            for r in results:
                del r[0][k]
    else:
        merged = {k: np.empty((0, *shape), dt) for k, (dt, shape) in full.items()}
    del results
    columns: dict[str, np.ndarray] = {k: merged.pop(k) for k in spec}
    if keep_log:
        columns["log_time_ns"] = merged.pop("_log")
    del merged
    # File order first (a chunk's messages may have been split by payload length), then time.
    if order is not None and len(order) > 1 and not (order[1:] > order[:-1]).all():
        _permute(columns, np.argsort(order, kind="stable"))
    del order
    t = columns[tcol]
    t_file = None
    if len(t) > 1 and not (t[1:] >= t[:-1]).all():
        t_file = t  # kept for the out-of-order count
        stats.file_order = np.argsort(t, kind="stable")
        _permute(columns, stats.file_order)
        t = columns[tcol]
    for alias, target in codec.aliases.items():
        if target in columns and alias not in columns and (sel is None or alias in sel):
            columns[alias] = columns[target]
    stats.messages_read = len(t)
    mine = set(cids)
    stats.chunks_dropped = sum(1 for d in col.drops if d is None or d & mine)
    stats.crc_failures = stats.chunks_dropped
    stats.fast_path = generic == 0 and codec.kind == "cdr"
    if scan is not None and scan.data_crc_failed:
        stats.crc_failures += 1
    stats.crc_checked = bool(validate_crcs and crc_all and len(t) > 0)
    _finish_stats(t_file, t, stats)
    return TopicData(
        columns=columns,
        t_ns=np.ascontiguousarray(t, np.int64),
        schema_name=name,
        topic=ch0.topic,
        stats=stats,
    )


def _permute(columns: dict[str, np.ndarray], perm: np.ndarray) -> None:
    """Reorder every column by ``perm``, one column at a time (peak = output + one column)."""
    for k in list(columns):
        columns[k] = columns[k][perm]


def cdr_name_equal(a: str, b: str | None) -> bool:
    """Schema names match ignoring the optional ``/msg/`` (``sensor_msgs/Imu`` ≡ ``…/msg/Imu``)."""
    if b is None:
        return False

    def short(s: str) -> str:
        parts = s.split("/")
        return f"{parts[0]}/{parts[-1]}"

    return short(a) == short(b)


def _check_selection(
    path: str,
    topic: str | None,
    schema_name: str | None,
    col: _Collector,
    cids: list[int],
    truncated: _ScanResult | None,
) -> None:
    """``cids``: the channels one request selected (after ``col.wanted`` saw every channel)."""
    note = ""
    if truncated is not None and truncated.truncated:
        note = f" (file truncated; reading stopped at byte offset {truncated.stopped_at})"
    if not cids:
        what = f"topic {topic!r}" if topic is not None else f"no topic with schema {schema_name!r}"
        if topic is not None and schema_name is not None:
            what += f" with schema {schema_name!r}"
        prefix = "topic not present: " if topic is not None else ""
        raise McapIngestError(
            f"{path}: {prefix}{what}{note}; topics in file: {_topics_listing(col)}"
        )
    topics = sorted({col.channels[c].topic for c in cids})
    if len(topics) > 1:
        raise McapIngestError(
            f"{path}: schema {schema_name!r} is carried by several topics {topics}; "
            "pass topic= to choose one"
        )
    for cid in cids:
        ch = col.channels[cid]
        if ch.schema_id not in col.schemas:
            raise McapIngestError(
                f"{path}: topic {ch.topic!r}: schema not found (schema id {ch.schema_id}){note}"
            )


def _index_times(path: str, summary: Any) -> dict[int, list[np.ndarray]]:
    """Log times per channel from the MessageIndex records the summary points at."""
    times: dict[int, list[np.ndarray]] = {}
    with open(path, "rb") as fh:
        for ci in summary.chunk_indexes:
            fh.seek(ci.chunk_start_offset + ci.chunk_length)
            raw = fh.read(ci.message_index_length)
            p = 0
            while p + 9 <= len(raw):
                op, ln = _REC.unpack_from(raw, p)
                if op == OP_MESSAGE_INDEX:
                    cid, entries = _parse_message_index(raw[p + 9 : p + 9 + ln])
                    times.setdefault(cid, []).append(entries[:, 0].astype(np.int64))
                p += 9 + ln
    return times


def inspect(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """Per-topic overview: topic, schema, message_count, rate_hz, t_start_ns, t_end_ns (log time).

    Uses the MessageIndex records (no decompression): the summary's, else those after each
    chunk, found by a scan — which decompresses a chunk only when its channels are not known yet,
    or when it has no MessageIndex (files written without one: then every chunk).
    """
    spath = os.fspath(path)
    size = _check_file(spath)
    summary = _summary(spath, size)
    times: dict[int, list[np.ndarray]] = {}
    channels: dict[int, Any]
    schemas: dict[int, Any]
    use_index = (
        summary is not None
        and summary.chunk_indexes
        and summary.channels
        and all(ci.message_index_offsets for ci in summary.chunk_indexes)
    )
    if use_index:
        channels, schemas = dict(summary.channels), dict(summary.schemas)
        try:
            times = _index_times(spath, summary)
        except _READ_ERRORS:  # a damaged MessageIndex: list what a scan of the records finds
            use_index = False
    if not use_index:
        col = _Collector(spath, lambda ch, s: True, times_only=True)
        _linear_scan(spath, size, col, False, _FileDigest(None, size))
        channels, schemas = col.channels, col.schemas
        for cid, acc in col.acc.items():
            times[cid] = [acc.result()[0]["_log"]] if acc.fill else []
    out = []
    for cid, ch in sorted(channels.items()):
        t = np.concatenate(times[cid]) if times.get(cid) else np.empty(0, np.int64)
        n = len(t)
        t0 = int(t.min()) if n else None
        t1 = int(t.max()) if n else None
        rate = (n - 1) / ((t1 - t0) * 1e-9) if n > 1 and t1 != t0 else None
        s = schemas.get(ch.schema_id)
        out.append(
            {
                "topic": ch.topic,
                "schema": s.name if s is not None else None,
                "message_count": n,
                "rate_hz": rate,
                "t_start_ns": t0,
                "t_end_ns": t1,
            }
        )
    return out


def summary_topics(path: str | os.PathLike[str]) -> dict[str, str | None] | None:
    """Topic → schema name from the file's summary section, without reading any data.

    For the start-up check of a campaign's inputs: raises :class:`McapIngestError` when the file
    is empty or not an MCAP (bad magic); returns None when the summary is missing or damaged (a
    cut or unfinished log; ingest then scans the data section and salvages what it can).
    """
    spath = os.fspath(path)
    size = _check_file(spath)
    summary = _summary(spath, size)
    if summary is None or not summary.channels:
        return None
    out: dict[str, str | None] = {}
    for ch in summary.channels.values():
        s = summary.schemas.get(ch.schema_id)
        out[ch.topic] = s.name if s is not None else None
    return out
