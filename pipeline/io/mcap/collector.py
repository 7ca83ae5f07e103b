"""Collecting the wanted channels' messages, chunk by chunk, into per-channel columns."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from pipeline.io.mcap.codecs import _CdrCodec, _check_encodings, _JsonCodec
from pipeline.io.mcap.records import (
    _INDEX_OK,
    _INDEX_UNSORTED,
    _Inflater,
    _parse_channel,
    _parse_schema,
    _scan_message_positions,
    _strided,
    _walk,
)
from pipeline.io.mcap.types import MESSAGE_PREFIX, OP_SCHEMA, McapIngestError, _BadChunk
from pipeline.io.ros2 import cdr


# ============================================================================================
# Collecting messages per channel
# ============================================================================================
class _Acc:
    """Per-channel accumulation of decoded columns.

    When the channel's message count is known up front (summary statistics or MessageIndex
    records) the columns are allocated once at exactly that size and every chunk decodes in
    place, so peak memory is the output itself. Otherwise (or if the count was too low) each
    chunk decodes into its own small arrays, joined column by column at the end, so peak memory
    is the output plus its largest column. File-order numbers are stored only for the rare
    chunks whose messages arrive out of file order (split by payload length).
    """

    def __init__(self, expected: int | None = None) -> None:
        self.expected = expected
        self.spec: dict[str, tuple[np.dtype, tuple[int, ...]]] | None = None
        self.cols: dict[str, np.ndarray] = {}
        self.cap = 0
        self.pre_fill = 0  # rows in the preallocated ``cols``
        self.pieces: list[dict[str, np.ndarray]] = []
        self.fill = 0
        self.count = 0  # messages seen in file order (order numbers handed out)
        self.order_parts: list[tuple[int, np.ndarray]] = []
        self.generic = 0
        self.validated = False
        self.crc_all_checked = True
        self.loose: list[tuple[int, bytes]] = []  # unchunked messages, decoded at the end
        self.codec: Any = None

    def window(self, spec: dict[str, tuple[np.dtype, tuple[int, ...]]], n: int) -> dict:
        """Storage for the next ``n`` rows: views into the preallocated columns, or a piece."""
        if self.spec is None:
            self.spec = dict(spec)
            if self.expected:
                self.cap = int(self.expected)
                # Column-major: each component of a vector field is one contiguous column, as
                # the canonical tables store it (no copy to write it, rotations in place).
                self.cols = {
                    k: np.empty((self.cap, *shape), dt, order="F")
                    for k, (dt, shape) in self.spec.items()
                }
        if not self.pieces and self.pre_fill + n <= self.cap:
            a = self.pre_fill
            win = {k: v[a : a + n] for k, v in self.cols.items()}
            self.pre_fill += n
        else:
            win = {k: np.empty((n, *shape), dt) for k, (dt, shape) in self.spec.items()}
            self.pieces.append(win)
        return win

    def note_order(self, order: np.ndarray | None, n: int) -> None:
        """Record file-order numbers of the next ``n`` rows (None: ``count``, ``count + 1`` …)."""
        if order is None:
            if self.count != self.fill:
                self.order_parts.append((self.fill, self.count + np.arange(n, dtype=np.int64)))
        elif n and (int(order[0]) != self.fill or int(order[-1]) != self.fill + n - 1):
            self.order_parts.append((self.fill, np.array(order, np.int64)))

    def result(self) -> tuple[dict[str, np.ndarray], np.ndarray | None]:
        """(columns, file-order numbers or None when rows are already in file order)."""
        keys = list(self.spec or {})
        if not self.pieces:
            cols = {k: v[: self.pre_fill] for k, v in self.cols.items()}
        else:
            cols = {}
            for k in keys:  # join column by column, freeing each column's parts as we go
                parts = ([self.cols[k][: self.pre_fill]] if self.pre_fill else []) + [
                    p[k] for p in self.pieces
                ]
                for p in self.pieces:
                    del p[k]
                self.cols.pop(k, None)
                cols[k] = np.concatenate(parts) if len(parts) > 1 else parts[0]
                del parts
            self.pieces = []
        order = None
        if self.order_parts:
            order = np.arange(self.fill, dtype=np.int64)
            for a, o in self.order_parts:
                order[a : a + len(o)] = o
        return cols, order


# --------------------------------------------------------------------------------------------


class _Collector:
    """Decides which channels are wanted and decodes their messages chunk by chunk.

    ``want(channel, schema)`` says, for each channel, whether it is read: falsy (no), True (all
    columns and the log times) or ``(fields, keep_log)`` — the columns to keep (None = all) and
    whether to keep log times. ``times_only`` keeps log times and nothing else (:func:`inspect`).
    """

    def __init__(self, path: str, want: Any, times_only: bool = False) -> None:
        self.path = path
        self.want = want
        self.times_only = times_only
        self.fields_of: dict[int, Sequence[str] | None] = {}
        self.keep_log_of: dict[int, bool] = {}
        self.drops: list[frozenset[int] | None] = []  # per dropped chunk: its wanted channels
        self.schemas: dict[int, Any] = {}
        self.channels: dict[int, Any] = {}
        self.acc: dict[int, _Acc] = {}
        self.expected: dict[int, int] = {}
        self.dropped: dict[int, int] = {}
        self.inflate = _Inflater()

    # -- metadata ------------------------------------------------------------------------
    def on_meta(self, op: int, body: bytes | memoryview) -> None:
        if op == OP_SCHEMA:
            s = _parse_schema(bytes(body))
            self.schemas[s.id] = s
        else:
            c = _parse_channel(bytes(body))
            self.channels[c.id] = c

    def wanted(self, cid: int) -> bool:
        ch = self.channels.get(cid)
        if ch is None:
            return False
        if cid not in self.acc:
            spec = self.want(ch, self.schemas.get(ch.schema_id))
            if not spec:
                return False
            if spec is not True:
                self.fields_of[cid], self.keep_log_of[cid] = spec
            self.acc[cid] = _Acc(self.expected.get(cid))
        return True

    def validate(self, cid: int) -> None:
        """Refuse channels we cannot decode before touching their payloads."""
        ch = self.channels[cid]
        schema = self.schemas.get(ch.schema_id)
        _check_encodings(self.path, ch, schema)

    def _schema_name(self, cid: int) -> str:
        ch = self.channels[cid]
        schema = self.schemas.get(ch.schema_id)
        if schema is None:
            raise McapIngestError(
                f"{self.path}: topic {self.channels[cid].topic!r}: schema id {ch.schema_id} not "
                "found in file"
            )
        return schema.name

    def codec(self, cid: int) -> Any:
        acc = self.acc[cid]
        if acc.codec is None:
            ch = self.channels[cid]
            schema = self.schemas[ch.schema_id]
            where = f"{self.path}: topic {ch.topic!r}"
            fields = self.fields_of.get(cid)
            if fields is not None:
                fields = [f for f in fields if f != "log_time_ns"]
            if ch.message_encoding == "json":
                acc.codec = _JsonCodec(schema.name, fields, where)
            else:
                try:
                    acc.codec = _CdrCodec(schema.name, bytes(schema.data), fields)
                except cdr.CdrEncodingError as exc:
                    raise McapIngestError(f"{where}: {exc}") from exc
        return acc.codec

    # -- decoding ------------------------------------------------------------------------
    def add_rows(
        self,
        cid: int,
        rows: np.ndarray,
        log: np.ndarray,
        rank: np.ndarray | None,
        crc_ok: bool,
    ) -> None:
        """``rows``: (n, L) uint8 payloads (possibly a strided view) of channel ``cid``;
        ``rank``: their positions among the channel's messages of this block in file order
        (None: all of them, in order)."""
        acc = self.acc[cid]
        order = None if rank is None else acc.count + rank
        n = len(rows)
        acc.crc_all_checked &= crc_ok
        if self.times_only:
            win = acc.window({"_log": (np.dtype(np.int64), ())}, n)
            win["_log"][:] = log
            acc.note_order(order, n)
            acc.fill += n
            return
        if not acc.validated:
            self.validate(cid)
            acc.validated = True
        codec = self.codec(cid)
        msgs = None
        if codec.kind == "json":
            msgs = codec.parse(cdr.rows_to_payloads(np.ascontiguousarray(rows)))
        spec = dict(codec.spec)
        keep_log = self.keep_log_of.get(cid, True)
        if keep_log:
            spec["_log"] = (np.dtype(np.int64), ())
        win = acc.window(spec, n)
        if keep_log:
            win["_log"][:] = log
        acc.note_order(order, n)
        acc.fill += n
        if msgs is not None:
            codec.decode_msgs(msgs, win)
            return
        try:
            if codec.decode(rows, win):
                acc.generic += n
        except cdr.CdrEncodingError as exc:
            raise McapIngestError(
                f"{self.path}: topic {self.channels[cid].topic!r}: {exc}"
            ) from exc

    def add_times(self, cid: int, log: np.ndarray) -> None:
        """Log times of channel ``cid``'s messages from a MessageIndex (``times_only``)."""
        acc = self.acc[cid]
        n = len(log)
        acc.window({"_log": (np.dtype(np.int64), ())}, n)["_log"][:] = log
        acc.note_order(None, n)
        acc.fill += n
        acc.count += n

    def add_buffer(
        self, buf: bytes, pos: np.ndarray | None, crc_ok: bool, index: dict[int, np.ndarray]
    ) -> None:
        """Messages of wanted channels from one decompressed chunk (or unchunked block).

        ``pos`` are record offsets from the chunk's MessageIndex records (``index``), or None to
        walk the buffer. Index offsets are verified (opcode, channel, bounds); a mismatch makes
        us distrust the index and walk instead.
        """
        u8 = np.frombuffer(buf, np.uint8)
        if len(u8) < 8:
            if len(u8) and pos is None:
                raise _BadChunk("chunk records too short")
            return
        if pos is not None and len(pos):
            status, stride, cid0, len0, head = _scan_message_positions(u8, pos)
            if status == _INDEX_UNSORTED:
                pos = np.sort(pos)
                status, stride, cid0, len0, head = _scan_message_positions(u8, pos)
            if status != _INDEX_OK:
                pos = None  # the index does not match the records: walk them instead
        if pos is None:
            pos = _walk(buf, u8, sliding_window_view(u8, 8), self.on_meta)
            if len(pos) == 0:
                return
            status, stride, cid0, len0, head = _scan_message_positions(u8, pos)
            if status != _INDEX_OK:  # cannot happen: the walker checked every record
                raise _BadChunk("walked records fail their own check")
        if len(pos) == 0:
            return
        if cid0 >= 0:
            uniq_cids = [cid0]
        else:
            cids = head[:, 9:11].view("<u2")[:, 0]
            uniq_cids = np.unique(cids).tolist()
        for cid in uniq_cids:
            if not self.wanted(cid):
                continue
            if len(uniq_cids) == 1:
                p, h = pos, head
            else:
                sel = cids == cid
                p, h = pos[sel], head[sel]
                stride = 0
                len0 = -1
            lens = h[:, 1:9].view("<u8")[:, 0]
            log = h[:, 15:23].view("<u8")[:, 0]
            acc = self.acc[cid]
            l0 = len0 if len0 >= 0 else int(lens[0])
            same = len0 >= 0 or bool((lens == l0).all())
            groups = [l0 - MESSAGE_PREFIX] if same else np.unique(lens - MESSAGE_PREFIX).tolist()
            dlen = None if same else lens.astype(np.int64) - MESSAGE_PREFIX
            for d in groups:
                rank: np.ndarray | None
                if dlen is None:
                    ps, lg, rank = p, log, None
                else:
                    rank = np.flatnonzero(dlen == d)
                    ps, lg = p[rank], log[rank]
                k = len(ps)
                if d == 0:
                    rows = np.zeros((k, 0), np.uint8)
                elif k == 1:
                    rows = _strided(u8, int(ps[0]) + 9 + MESSAGE_PREFIX, 1, d, d)
                else:
                    st = stride if rank is None else 0
                    if not st:
                        st = int(ps[1] - ps[0])
                        if not (np.diff(ps) == st).all():
                            st = 0
                    if st:  # one run of equal strides: a zero-copy strided view over the buffer
                        rows = _strided(u8, int(ps[0]) + 9 + MESSAGE_PREFIX, k, d, st)
                    else:
                        rows = sliding_window_view(u8, d)[ps + 9 + MESSAGE_PREFIX]
                self.add_rows(cid, rows, lg, rank, crc_ok)
            acc.count += len(p)

    def add_loose(self, cid: int, log_time: int, data: bytes) -> None:
        """An unchunked (top-level) Message record."""
        self.acc[cid].loose.append((log_time, data))

    def flush_loose(self, crc_ok: bool) -> None:
        for cid, acc in self.acc.items():
            if not acc.loose:
                continue
            loose, acc.loose = acc.loose, []
            by_len: dict[int, list[int]] = {}
            for i, (_, d) in enumerate(loose):
                by_len.setdefault(len(d), []).append(i)
            for d, idx in by_len.items():
                rows = np.frombuffer(b"".join(loose[i][1] for i in idx), np.uint8)
                # MCAP log times are u64; kept as int64 ns like the chunked path's view does
                # (a time past 2262, only ever seen in damaged records, wraps negative).
                log = np.array([loose[i][0] for i in idx], np.uint64).view(np.int64)
                rank = None if len(by_len) == 1 else np.asarray(idx, np.int64)
                self.add_rows(cid, rows.reshape(len(idx), d), log, rank, crc_ok)
            acc.count += len(loose)

    def drop_chunk(self, exc: _BadChunk, index: dict[int, np.ndarray]) -> None:
        self.drops.append(frozenset(index) if index else None)  # None: channels unknown
        for cid, entries in index.items():
            self.dropped[cid] = self.dropped.get(cid, 0) + len(entries)
