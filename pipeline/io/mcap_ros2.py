"""Read and write ROS 2 MCAP logs as numpy columns — fast, honest about damage, reproducible.

Why not just ``mcap.reader``: its per-record Python objects cap ingest at ≈150 k msg/s raw and
≈40 k msg/s decoded, and on index-less files its fallback reader silently skips CRC checks and
(with ``log_time_order=True``) loads the whole file into a list. Here we walk the file ourselves:

* **Indexed files** (footer + summary with chunk indexes): only chunks holding the wanted channel
  are read; the chunk's MessageIndex gives every message offset, so decompress → CRC → a
  strided numpy view over the decompressed buffer → :func:`pipeline.io.cdr.decode_rows`. No
  Python work per message.
* **Anything else** (no summary, no chunk index, unchunked, truncated): a single linear pass over
  the top-level records. Chunks are buffered until their trailing MessageIndex records (if any)
  have been read; without them, the chunk's record sequence is walked with a run-length walker
  that jumps over runs of equal-length message records with vectorised checks.

Every chunk we decode has its ``uncompressed_crc`` checked (0 = "not computed", recorded as
such), on indexed *and* index-less files; unchunked files get the DataEnd data-section CRC. A
chunk that fails (CRC mismatch, undecompressable, malformed records) is dropped and counted, and
reading goes on. A file cut short is salvaged up to the last complete top-level record, and the
stats say where reading stopped. Memory is proportional to the output plus one chunk.

Byte layout references: MCAP spec (``foxglove/mcap`` ``docs/specification/README.md``) and
``shared/reference/mcap-snakemake-metrics.md`` §1.
"""

from __future__ import annotations

import io
import json
import os
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

# The chunk and data-section CRC32 (IEEE, as zlib's) at about 27 GB/s with carry-less multiply,
# against 4.8 GB/s for CPython's zlib here: a fifth of the CRC's cost per message.
from zlib_ng.zlib_ng import crc32

from pipeline import __version__
from pipeline.io import cdr
from pipeline.io.ros2_msgs import SCHEMAS

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = (
    0x01,
    0x02,
    0x03,
    0x04,
    0x05,
    0x06,
)
OP_MESSAGE_INDEX, OP_DATA_END = 0x07, 0x0F
FOOTER_RECORD_SIZE = 1 + 8 + 20
MESSAGE_PREFIX = 2 + 4 + 8 + 8  # channel_id, sequence, log_time, publish_time
GAP_FACTOR = 5.0

_REC = struct.Struct("<BQ")
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_MSG = struct.Struct("<HIQQ")
_CHUNK_HEAD = struct.Struct("<QQQII")

# Bounds on the sizes a file declares, checked before anything is allocated from them (no CRC
# covers a chunk's declared uncompressed size, nor — with CRCs off — any summary field).
# A chunk's records are decompressed into one buffer; 256 MiB is 64x the largest chunk size
# common writers use (rosbag2 and the mcap CLI: 4 MiB at most by default), and keeps one chunk
# plus the output inside the ingest rule's 2 GB. A larger chunk is dropped and counted.
MAX_CHUNK_BYTES = 256 << 20
# The most a compressed byte can expand to, by format: a zstd RLE block is 4 bytes for up to
# 128 KiB (2**15 : 1); an LZ4 sequence needs one byte per 255 bytes of match length; stored
# ("") is 1 : 1. A declared size beyond that cannot be honest, whatever the data.
_MAX_RATIO = {"zstd": 1 << 15, "lz4": 255, "": 1}
_RATIO_SLACK = 1 << 10  # frame headers and trailers of a tiny chunk
# Sensor logs compress 2-10x; the zstd buffer is first sized for this ratio and grows beyond.
_ZSTD_TYPICAL_RATIO = 16
# A Chunk record holds its compressed records plus a short header: compressed data may exceed
# its input by a few bytes per block (zstd: 3 per 128 KiB; LZ4: 1 per 255 plus 16).
_MAX_CHUNK_RECORD = MAX_CHUNK_BYTES + (MAX_CHUNK_BYTES >> 7) + (1 << 16)


def _check_usize(compression: str, csize: int, usize: int) -> None:
    """Refuse (as a damaged chunk) a declared uncompressed size its compressed bytes cannot give."""
    if usize > MAX_CHUNK_BYTES:
        raise _BadChunk(f"declared uncompressed size {usize} over the {MAX_CHUNK_BYTES}-byte limit")
    ratio = _MAX_RATIO.get(compression)
    if ratio is not None and usize > csize * ratio + (_RATIO_SLACK if ratio > 1 else 0):
        raise _BadChunk(
            f"declared uncompressed size {usize} impossible from {csize} {compression or 'stored'}"
            " bytes"
        )


_READ_ERRORS: tuple[type[BaseException], ...]


def _read_errors() -> tuple[type[BaseException], ...]:
    from mcap.exceptions import McapError

    return (McapError, struct.error, ValueError, EOFError, KeyError, IndexError)


_READ_ERRORS = _read_errors()


class McapIngestError(ValueError):
    """An MCAP file cannot be ingested as asked; the message names file, topic and offset."""


# ============================================================================================
# Writer
# ============================================================================================
@dataclass
class Channel:
    """One topic to write: ``payloads`` as an (n, L) uint8 array or n ``bytes``.

    ``schema_text`` defaults to :data:`pipeline.io.ros2_msgs.SCHEMAS` ``[schema_name]``.
    """

    topic: str
    schema_name: str
    payloads: np.ndarray | Sequence[bytes]
    log_time_ns: np.ndarray
    schema_text: str | None = None


def _payload_list(payloads: np.ndarray | Sequence[bytes]) -> list[bytes]:
    if isinstance(payloads, np.ndarray):
        if payloads.ndim != 2 or payloads.dtype != np.uint8:
            raise ValueError("array payloads must be (n, L) uint8")
        return cdr.rows_to_payloads(payloads)
    return [bytes(p) for p in payloads]


#: Messages written between two ``progress`` calls of :func:`write_ros2_mcap`.
_WRITE_BLOCK = 1 << 16


def write_ros2_mcap(
    path: str | os.PathLike[str],
    channels: list[Channel],
    *,
    chunk_size: int = 1 << 20,
    compression: Literal["zstd", "lz4", "none"] = "zstd",
    metadata: dict[str, str] | None = None,
    progress: Callable[[int, int], None] | None = None,
    **writer_options: Any,
) -> None:
    """Write ``channels`` to a ROS 2 profile MCAP, messages interleaved in log-time order.

    Ties in log time keep channel order, then message order (stable sort), so the output is a
    pure function of the inputs: no wall clock, no random ids, the library string is fixed per
    motonav/mcap version, and metadata keys are sorted. ``writer_options`` go to
    :class:`mcap.writer.Writer` (``use_chunking``, ``index_types``, ``use_summary_offsets``,
    ``use_statistics``, ``repeat_channels``, ``repeat_schemas``, ``enable_crcs``, ...) so tests can
    produce the index-less and unchunked variants that real recorders emit. ``progress(done,
    total)`` is called after every block of messages written (:mod:`pipeline.progress`).
    """
    from mcap.writer import CompressionType, Writer
    from mcap.writer import __version__ as mcap_version

    comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
    if compression not in comp:
        raise ValueError(f"compression must be one of {sorted(comp)}, got {compression!r}")
    payload_lists = [_payload_list(ch.payloads) for ch in channels]
    times = [np.asarray(ch.log_time_ns, dtype=np.int64) for ch in channels]
    for ch, pl, t in zip(channels, payload_lists, times, strict=True):
        if t.ndim != 1 or len(t) != len(pl):
            raise ValueError(f"{ch.topic}: {len(pl)} payloads but log_time_ns has shape {t.shape}")
        if len(t) and t.min() < 0:
            raise ValueError(f"{ch.topic}: log times must be non-negative (MCAP uses uint64)")
    with open(path, "wb") as fh:
        writer = Writer(fh, chunk_size=chunk_size, compression=comp[compression], **writer_options)
        writer.start(profile="ros2", library=f"motonav/{__version__} mcap-python/{mcap_version}")
        schema_ids: dict[tuple[str, str], int] = {}
        channel_ids: list[int] = []
        for ch in channels:
            text = ch.schema_text if ch.schema_text is not None else SCHEMAS[ch.schema_name]
            key = (ch.schema_name, text)
            if key not in schema_ids:
                schema_ids[key] = writer.register_schema(ch.schema_name, "ros2msg", text.encode())
            channel_ids.append(
                writer.register_channel(ch.topic, "cdr", schema_ids[key], metadata={})
            )
        if channels:
            all_t = np.concatenate(times)
            which = np.concatenate([np.full(len(t), i, np.int64) for i, t in enumerate(times)])
            index = np.concatenate([np.arange(len(t)) for t in times])
            order = np.argsort(all_t, kind="stable")
            for b in range(0, order.size, _WRITE_BLOCK):
                o = order[b : b + _WRITE_BLOCK]
                for t_ns, c, j in zip(
                    all_t[o].tolist(), which[o].tolist(), index[o].tolist(), strict=True
                ):
                    writer.add_message(
                        channel_ids[c],
                        log_time=t_ns,
                        data=payload_lists[c][j],
                        publish_time=t_ns,
                        sequence=j & 0xFFFFFFFF,
                    )
                if progress is not None:
                    progress(b + o.size, order.size)
        if metadata:
            writer.add_metadata("motonav", {k: metadata[k] for k in sorted(metadata)})
        writer.finish()


# ============================================================================================
# Reader data classes
# ============================================================================================
@dataclass
class ReadStats:
    """What happened while reading one topic — so downstream can refuse damaged inputs.

    ``out_of_order`` counts messages whose time is earlier than a message before them in file
    order (they were moved by the sort); ``duplicates`` counts messages with the same time as
    their predecessor after sorting (kept, not removed); ``gaps`` lists (start, duration) of
    spacings above 5× the median spacing. ``crc_failures`` counts chunks that failed integrity
    checks (CRC mismatch, undecompressable, malformed records inside); their messages are
    dropped: ``messages_dropped`` counts those of the topic when a MessageIndex says how many,
    ``chunks_dropped`` counts the chunks either way. ``crc_checked`` is True only if every chunk
    (or, unchunked, the data section) the rows came from carried a CRC that was verified.
    """

    messages_read: int = 0
    messages_dropped: int = 0
    chunks_dropped: int = 0
    out_of_order: int = 0
    duplicates: int = 0
    gaps: list[tuple[int, int]] = field(default_factory=list)
    truncated: bool = False
    stopped_at_offset: int | None = None
    crc_checked: bool = False
    crc_failures: int = 0
    fast_path: bool = True
    indexed: bool = False
    #: Row k of the time-sorted columns was message ``file_order[k]`` of the topic in file
    #: order; None when file order was already time order. Timing checks need the stamps as
    #: written (a clock that jumps back 20 s is invisible once sorted and merged).
    file_order: np.ndarray | None = None
    #: Lengths of the runs, one per channel, that make the file-order sequence when a topic
    #: spans several channels (file order is only known within each); None for one channel.
    file_blocks: list[int] | None = None


@dataclass
class TopicData:
    """Decoded columns of one topic, sorted by ``t_ns`` (stable: file order breaks ties).

    ``columns`` holds the :mod:`pipeline.io.cdr` fields plus ``log_time_ns``.
    """

    columns: dict[str, np.ndarray]
    t_ns: np.ndarray
    schema_name: str
    topic: str
    stats: ReadStats


# ============================================================================================
# Low-level helpers
# ============================================================================================
class _BadChunk(Exception):
    """A chunk failed integrity checks; drop it and go on."""

    def __init__(self, reason: str, crc: bool = False) -> None:
        super().__init__(reason)
        self.crc = crc


def _u64_at(w8: np.ndarray, pos: np.ndarray) -> np.ndarray:
    return w8[pos].view("<u8")[:, 0]


def _strided(u8: np.ndarray, start: int, n: int, width: int, stride: int) -> np.ndarray:
    """(n, width) zero-copy view of ``u8`` rows ``stride`` bytes apart (bounds are checked)."""
    return np.ndarray((n, width), np.uint8, buffer=u8, offset=start, strides=(stride, 1))


_HEAD = 9 + MESSAGE_PREFIX  # a Message record's opcode, length and fixed fields: 31 bytes
_INDEX_OK, _INDEX_UNSORTED, _INDEX_BAD = 0, 1, 2


def _scan_message_positions(
    u8: np.ndarray, pos: np.ndarray
) -> tuple[int, int, int, int, np.ndarray | None]:
    """Check Message records claimed at ``pos`` in a chunk's records ``u8``.

    Returns (status, stride, channel, length, headers): status is ``_INDEX_OK``,
    ``_INDEX_UNSORTED`` (offsets not increasing: sort and ask again) or ``_INDEX_BAD`` (an
    offset outside the buffer, not at a Message opcode, a record length too short for the fixed
    fields or running past the buffer, or records that overlap — e.g. two index entries at one
    record, which would decode it twice: the index cannot be trusted). ``stride`` is the common
    spacing of the records (0 if not equally spaced), ``channel`` their common channel id and
    ``length`` their common record length (-1 where they differ); ``headers`` the (n, 31)
    record headers (a zero-copy view when equally spaced). Vectorised: a few passes over the
    headers, no Python work per message.
    """
    n = len(pos)
    size = len(u8)
    stride = 0
    if n > 1:
        step = np.diff(pos)
        stride = int(step[0])
        if stride <= 0 or not (step == stride).all():
            stride = 0
            if not (step > 0).all():
                return _INDEX_UNSORTED, 0, -1, -1, None
    if int(pos[0]) < 0 or int(pos[-1]) > size - _HEAD:
        return _INDEX_BAD, 0, -1, -1, None
    head = (
        _strided(u8, int(pos[0]), n, _HEAD, stride)
        if stride
        else sliding_window_view(u8, _HEAD)[pos]
    )
    lens = head[:, 1:9].view("<u8")[:, 0]
    len0 = int(lens[0])
    if not (lens == len0).all():
        len0 = -1
    if not (head[:, 0] == OP_MESSAGE).all():
        return _INDEX_BAD, 0, -1, -1, None
    if len0 >= 0 and (n == 1 or stride):
        # One record length at one spacing (the usual chunk of one sensor): the bounds and
        # overlap checks hold for all records if they hold for the last and the spacing.
        ok = MESSAGE_PREFIX <= len0 <= size - 9 - int(pos[-1]) and (n == 1 or stride >= 9 + len0)
    else:
        room = (size - 9 - pos).astype(np.uint64)  # ≥ 22: every pos ≤ size - 31
        ok = bool(
            (lens >= MESSAGE_PREFIX).all()
            and (lens <= room).all()
            and (n < 2 or (step >= 9 + lens[:-1].astype(np.int64)).all())  # no overlap
        )
    if not ok:
        return _INDEX_BAD, 0, -1, -1, None
    cids = head[:, 9:11].view("<u2")[:, 0]
    cid0 = int(cids[0]) if (cids == cids[0]).all() else -1
    return _INDEX_OK, stride, cid0, len0, head


def _parse_chunk(body: bytes | memoryview) -> tuple[str, int, int, memoryview]:
    """Chunk record body → (compression, uncompressed_size, uncompressed_crc, records)."""
    mv = memoryview(body)
    if len(mv) < 32:
        raise _BadChunk("chunk record too short")
    _, _, usize, crc, clen = _CHUNK_HEAD.unpack_from(mv, 0)
    if 32 + clen + 8 > len(mv):
        raise _BadChunk("chunk compression field overruns record")
    compression = bytes(mv[32 : 32 + clen]).decode("ascii", "replace")
    (rlen,) = struct.unpack_from("<Q", mv, 32 + clen)
    start = 40 + clen
    if start + rlen > len(mv):
        raise _BadChunk("chunk records overrun record")
    return compression, usize, crc, mv[start : start + rlen]


class _Inflater:
    """Decompresses chunk records into one reused, growing buffer.

    Why: a fresh ``bytes`` per 1 MiB chunk costs page faults and evicts the data from cache;
    decompressing into the same buffer keeps it cache-hot for the CRC and the decode that follow
    (measured here: zstd 2x faster, crc32 2x faster). The returned memoryview is only valid
    until the next call — callers copy what they keep (the decoders always do).
    """

    def __init__(self) -> None:
        self._zstd: Any = None
        self._buf = bytearray()

    def __call__(self, compression: str, data: memoryview, usize: int) -> memoryview | bytes:
        # The declared size is not covered by the chunk CRC (which is over the output): check
        # it against what the compressed bytes can produce before allocating anything.
        _check_usize(compression, len(data), usize)
        try:
            if compression == "zstd":
                if self._zstd is None:
                    import zstandard

                    self._zstd = zstandard.ZstdDecompressor()
                need = usize + 1  # one spare byte detects overlong output
                if len(self._buf) < need:
                    # Up front, only what a typical ratio gives; more is allocated as output
                    # arrives, so a declared size that lies costs what the data really holds.
                    first = min(need, max(len(data) * _ZSTD_TYPICAL_RATIO, 1 << 16))
                    self._buf = bytearray(max(first, min(need, len(self._buf) * 5 // 4)))
                got = 0
                with self._zstd.stream_reader(data, read_across_frames=True) as reader:
                    while got <= usize:
                        if got == len(self._buf):  # full, output still coming: grow (≤ need)
                            grown = bytearray(min(need, 2 * got))
                            grown[:got] = self._buf
                            self._buf = grown
                        k = reader.readinto(memoryview(self._buf)[got:need])
                        if k == 0:
                            break
                        got += k
                out: memoryview | bytes = memoryview(self._buf)[:got]
            elif compression == "lz4":
                import lz4.frame

                # max_length bounds the output (and the buffer, which it sizes) by the checked
                # declared size, not by the frame's own content-size field.
                out = lz4.frame.LZ4FrameDecompressor().decompress(data, max_length=usize + 1)
            elif compression == "":
                out = data
            else:
                # Not a damage we can tell from a writer we do not know; either way the chunk
                # cannot be read: dropped and counted like a CRC failure, the rest salvaged.
                raise _BadChunk(f"unsupported chunk compression {compression!r}")
        except _BadChunk:
            raise
        except Exception as exc:  # zstandard.ZstdError, lz4 RuntimeError, ...
            raise _BadChunk(f"decompression failed: {exc}") from exc
        if len(out) != usize:
            raise _BadChunk(f"decompressed {len(out)} bytes, header says {usize}")
        return out


def _decompress(compression: str, data: memoryview, usize: int) -> bytes:
    """One chunk's records as an independent ``bytes`` (see :class:`_Inflater` for the fast way)."""
    return bytes(_Inflater()(compression, data, usize))


def _walk(buf: bytes, u8: np.ndarray, w8: np.ndarray, on_meta: Any) -> np.ndarray:
    """Positions of all Message records in a chunk's record buffer, in order.

    Sequential by nature (each record's length locates the next), but message records of one
    channel usually have one length, so after two equal-length messages the walker checks the
    following candidates in vectorised, doubling blocks and jumps over the whole run. Schema
    and Channel records go to ``on_meta(opcode, body)``. Malformed lengths raise _BadChunk.
    """
    end = len(buf)
    p = 0
    singles: list[int] = []
    runs: list[np.ndarray] = []
    while p < end:
        if end - p < 9:
            raise _BadChunk(f"record header cut off at chunk offset {p}")
        op, ln = _REC.unpack_from(buf, p)
        nxt = p + 9 + ln
        if nxt > end:
            raise _BadChunk(f"record at chunk offset {p} overruns chunk")
        if op == OP_MESSAGE:
            if ln < MESSAGE_PREFIX:
                raise _BadChunk(f"message record at chunk offset {p} too short")
            stride = 9 + ln
            # Short runs (interleaved channels) are cheaper to follow one record at a time.
            k = 1
            q = nxt
            while (
                k < 16
                and q + 9 <= end
                and buf[q] == OP_MESSAGE
                and _REC.unpack_from(buf, q)[1] == ln
                and q + stride <= end
            ):
                k += 1
                q += stride
            if k == 16:
                block = 32
                while True:
                    base = p + k * stride
                    avail = (end - base) // stride
                    if avail == 0:
                        break
                    b = min(block, avail)
                    cand = base + stride * np.arange(b)
                    good = (u8[cand] == OP_MESSAGE) & (_u64_at(w8, cand + 1) == ln)
                    if not good.all():
                        k += int(np.argmin(good))
                        break
                    k += b
                    block *= 2
            if k > 1:
                runs.append(p + stride * np.arange(k, dtype=np.int64))
                p += k * stride
                continue
            singles.append(p)
        elif op in (OP_SCHEMA, OP_CHANNEL):
            try:
                on_meta(op, buf[p + 9 : nxt])
            except _READ_ERRORS as exc:  # e.g. a name that is not UTF-8: the chunk is damaged
                raise _BadChunk(
                    f"malformed record (opcode {op}) at chunk offset {p}: {exc}"
                ) from exc
        p = nxt
    if singles:
        runs.append(np.asarray(singles, np.int64))
    if not runs:
        return np.empty(0, np.int64)
    pos = np.concatenate(runs)
    return np.sort(pos) if len(runs) > 1 else pos


def _parse_schema(body: bytes) -> Any:
    from mcap.data_stream import ReadDataStream
    from mcap.records import Schema

    return Schema.read(ReadDataStream(io.BytesIO(body)))


def _parse_channel(body: bytes) -> Any:
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel as McapChannel

    return McapChannel.read(ReadDataStream(io.BytesIO(body)))


def _parse_message_index(body: bytes | memoryview) -> tuple[int, np.ndarray]:
    """MessageIndex body → (channel_id, (k, 2) uint64 array of (log_time, offset))."""
    (cid,) = _U16.unpack_from(body, 0)
    (nbytes,) = _U32.unpack_from(body, 2)
    if 6 + nbytes > len(body) or nbytes % 16:
        raise ValueError("malformed message index")
    arr = np.frombuffer(body, dtype="<u8", count=nbytes // 8, offset=6).reshape(-1, 2)
    return cid, arr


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
# Per-channel codecs: what to keep and how to decode it
# --------------------------------------------------------------------------------------------
_COLS = dict[str, tuple[np.dtype, tuple[int, ...]]]


class _CdrCodec:
    """ros2msg/CDR channel: vectorised :mod:`pipeline.io.cdr` decode of the selected columns."""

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


# ============================================================================================
# File-level passes
# ============================================================================================
def _check_file(path: str) -> int:
    try:
        size = os.path.getsize(path)
    except OSError as exc:
        raise McapIngestError(f"{path}: cannot open: {exc}") from exc
    if size == 0:
        raise McapIngestError(f"{path}: empty file (0 bytes), not an MCAP log")
    with open(path, "rb") as fh:
        head = fh.read(8)
    if head != MAGIC:
        short = len(head) < 8 and head == MAGIC[: len(head)]
        kind = "truncated inside the MCAP magic" if short else "not an MCAP file (bad magic)"
        raise McapIngestError(f"{path}: {kind} (first bytes {head[:8].hex()})")
    return size


OP_STATISTICS, OP_CHUNK_INDEX = 0x0B, 0x08
_CHUNK_INDEX_HEAD = struct.Struct("<QQQQI")
_STATISTICS_HEAD = struct.Struct("<QHIIIIQQI")


def _id_map(body: memoryview, at: int) -> tuple[dict[int, int], int]:
    """A ``map<uint16, uint64>`` whose byte length (uint32) is at ``at`` → (map, next offset)."""
    (nbytes,) = _U32.unpack_from(body, at)
    at += 4
    if nbytes % 10 or at + nbytes > len(body):
        raise ValueError("malformed id map")
    pairs = struct.iter_unpack("<HQ", body[at : at + nbytes])
    return dict(pairs), at + nbytes


def _prefixed_str(body: memoryview, at: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(body, at)
    at += 4
    if at + n > len(body):
        raise ValueError("string overruns record")
    return bytes(body[at : at + n]).decode(), at + n


def _parse_chunk_index(body: memoryview) -> Any:
    from mcap.records import ChunkIndex

    t0, t1, start, length, _ = _CHUNK_INDEX_HEAD.unpack_from(body, 0)
    offsets, at = _id_map(body, 32)
    (index_length,) = struct.unpack_from("<Q", body, at)
    compression, at = _prefixed_str(body, at + 8)
    csize, usize = struct.unpack_from("<QQ", body, at)
    return ChunkIndex(
        message_start_time=t0,
        message_end_time=t1,
        chunk_start_offset=start,
        chunk_length=length,
        message_index_offsets=offsets,
        message_index_length=index_length,
        compression=compression,
        compressed_size=csize,
        uncompressed_size=usize,
    )


def _parse_statistics(body: memoryview) -> Any:
    from mcap.records import Statistics

    n, schemas, channels, attachments, metadata, chunks, t0, t1, _ = _STATISTICS_HEAD.unpack_from(
        body, 0
    )
    counts, _ = _id_map(body, _STATISTICS_HEAD.size - 4)
    return Statistics(
        message_count=n,
        schema_count=schemas,
        channel_count=channels,
        attachment_count=attachments,
        metadata_count=metadata,
        chunk_count=chunks,
        message_start_time=t0,
        message_end_time=t1,
        channel_message_counts=counts,
    )


def _summary(path: str, size: int) -> Any:
    """The summary section (an ``mcap.summary.Summary``) if the file ends in a valid footer +
    magic and the summary is intact, else None (the caller then scans the data section).

    Parsed here rather than by ``mcap``'s ``SeekingReader.get_summary``, which builds chunk
    indexes field by field in Python (≈ 30 µs each, 10 ns per message of a 1 MiB-chunk IMU log).
    Unlike it, the footer's summary CRC is checked: a damaged index would send the reader to
    wrong offsets, where the linear scan salvages every intact chunk.
    """
    from mcap.summary import Summary

    tail = 9 + 20 + 8  # Footer record (opcode, length, 20-byte body) + magic
    if size < 8 + tail:
        return None
    with open(path, "rb") as fh:
        fh.seek(size - tail)
        foot = fh.read(tail)
        if foot[-8:] != MAGIC or foot[0] != OP_FOOTER:
            return None
        start, _, crc = struct.unpack_from("<QQI", foot, 9)
        footer_at = size - tail
        if start == 0 or not 8 <= start <= footer_at:
            return None
        fh.seek(start)
        section = fh.read(footer_at - start)
    if crc != 0 and crc32(foot[:25], crc32(section)) != crc:
        return None
    summary = Summary()
    body = memoryview(section)
    p = 0
    try:
        while p + 9 <= len(body):
            op, ln = _REC.unpack_from(body, p)
            if p + 9 + ln > len(body):
                return None
            rec = body[p + 9 : p + 9 + ln]
            if op == OP_CHUNK_INDEX:
                summary.chunk_indexes.append(_parse_chunk_index(rec))
            elif op == OP_SCHEMA:
                schema = _parse_schema(bytes(rec))
                summary.schemas[schema.id] = schema
            elif op == OP_CHANNEL:
                channel = _parse_channel(bytes(rec))
                summary.channels[channel.id] = channel
            elif op == OP_STATISTICS:
                summary.statistics = _parse_statistics(rec)
            p += 9 + ln  # attachment / metadata indexes and summary offsets are not needed
    except (*_READ_ERRORS, ValueError, UnicodeDecodeError):
        return None
    if p != len(body):
        return None
    # Checked even under a good CRC (a writer's bug is not caught by it), and the only check
    # when the CRC is 0: the indexed read seeks to and allocates from these fields.
    if not all(_chunk_index_fits(ci, start) for ci in summary.chunk_indexes):
        return None
    return summary


def _chunk_index_fits(ci: Any, data_end: int) -> bool:
    """Whether a ChunkIndex points at bytes the data section (``[8, data_end)``) can hold.

    The chunk and the MessageIndex records after it must lie inside the data section, each
    MessageIndex offset inside those records (with room for its 15-byte header), the chunk no
    larger than a decodable chunk record and its sizes consistent with its length. A failing
    index makes the whole summary untrusted: the linear scan then reads every intact chunk.
    """
    start, length, mil = ci.chunk_start_offset, ci.chunk_length, ci.message_index_length
    if not (8 <= start and 9 <= length <= _MAX_CHUNK_RECORD and 0 <= mil):
        return False
    index_at = start + length
    if index_at + mil > data_end:
        return False
    if not all(index_at <= o <= index_at + mil - 15 for o in ci.message_index_offsets.values()):
        return False
    return ci.compressed_size <= length and ci.uncompressed_size <= MAX_CHUNK_BYTES


class _FileDigest:
    """Feeds a hash (an object with ``update``, or None) with every byte of a file, once and in
    order, mostly from the reads the reader makes anyway.

    Why: the ingest stage records the hash of its input (BLAKE3), and hashing the file in a pass
    of its own reads every byte twice — from disk, for a log that is not in the page cache. Bytes
    the reader skips (unwanted chunks, index records, the summary) are read here when a later
    read or :meth:`finish` passes them; reads that go back (the footer, read first) are ignored.
    """

    def __init__(self, h: Any, size: int) -> None:
        self.h = h
        self.size = size
        self.at = 0  # bytes [0, at) hashed

    def saw(self, offset: int, data: bytes | memoryview) -> None:
        """``data`` was just read at ``offset``: hash what of it is next."""
        if self.h is None or offset > self.at:
            return
        end = min(offset + len(data), self.size)
        if end > self.at:
            self.h.update(memoryview(data)[self.at - offset : end - offset])
            self.at = end

    def catch_up(self, fh: Any, offset: int) -> None:
        """Hash the file up to ``offset`` (moves ``fh``'s position; callers seek afterwards)."""
        offset = min(offset, self.size)  # a damaged index may point past the end
        if self.h is None or offset <= self.at:
            return
        block = bytearray(min(1 << 20, offset - self.at))
        fh.seek(self.at)
        while self.at < offset:
            k = fh.readinto(memoryview(block)[: min(len(block), offset - self.at)])
            if not k:
                raise McapIngestError(
                    f"{getattr(fh, 'name', '?')}: file shrank while read (ended at byte "
                    f"{self.at}, expected {self.size})"
                )
            self.saw(self.at, memoryview(block)[:k])

    def finish(self, fh: Any) -> None:
        self.catch_up(fh, self.size)


class _ScanResult:
    truncated = False
    stopped_at: int | None = None
    data_crc_checked = False
    data_crc_failed = False


def _linear_scan(
    path: str, size: int, col: _Collector, validate_crcs: bool, digest: _FileDigest
) -> _ScanResult:
    """One pass over the data section; salvages everything up to the first damaged record."""
    res = _ScanResult()
    crc = crc32(MAGIC)
    pending: tuple[int, bytes] | None = None
    index: dict[int, np.ndarray] = {}
    saw_loose = False

    def flush_chunk(index_complete: bool) -> None:
        """Decode the pending chunk. Its MessageIndex records are trusted only if the record
        after them was read (a cut inside them may have lost the wanted channel's index)."""
        nonlocal pending, index
        if pending is None:
            return
        _, body = pending
        idx, pending, index = (index if index_complete else {}), None, {}
        # Skip chunks whose MessageIndex shows only known, unwanted channels.
        if idx and all(c in col.channels for c in idx) and not any(col.wanted(c) for c in idx):
            return
        if col.times_only and idx and all(c in col.channels for c in idx):
            # Listing a cut-off log (inspect): its MessageIndex records already hold every
            # message's log time, as the summary's would. Decompress only chunks that may
            # bring a new Channel record, not every chunk of the file.
            for c, entries in idx.items():
                if col.wanted(c):
                    col.add_times(c, entries[:, 0])
            return
        try:
            compression, usize, ccrc, records = _parse_chunk(body)
            buf = col.inflate(compression, records, usize)
            crc_ok = False
            if ccrc != 0 and validate_crcs:
                if crc32(buf) != ccrc:
                    raise _BadChunk("chunk CRC mismatch", crc=True)
                crc_ok = True
            pos = None
            if idx:
                wanted = [c for c in idx if col.wanted(c)]
                if wanted and all(c in col.channels for c in idx):
                    pos = np.concatenate([idx[c][:, 1] for c in wanted]).astype(np.int64)
            col.add_buffer(buf, pos, crc_ok, idx)
        except _BadChunk as exc:
            col.drop_chunk(exc, {c: e for c, e in idx.items() if col.wanted(c)})

    with open(path, "rb", buffering=1 << 20) as fh:
        digest.catch_up(fh, 8)
        fh.seek(8)
        p = 8
        while True:
            head = fh.read(9)
            digest.saw(p, head)
            if len(head) < 9:
                res.truncated, res.stopped_at = True, p
                break
            op, ln = _REC.unpack(head)
            if ln > size - p - 9:
                res.truncated, res.stopped_at = True, p
                break
            body = fh.read(ln)
            digest.saw(p + 9, body)
            if op != OP_MESSAGE_INDEX:
                flush_chunk(True)
            if op == OP_DATA_END:
                if validate_crcs and len(body) >= 4:
                    (dcrc,) = _U32.unpack_from(body, 0)
                    if dcrc != 0:
                        res.data_crc_checked = True
                        res.data_crc_failed = dcrc != crc
                p += 9 + ln
                break
            if validate_crcs:
                crc = crc32(body, crc32(head, crc))
            try:
                if op == OP_CHUNK:
                    pending = (p, body)
                elif op == OP_MESSAGE_INDEX:
                    if pending is not None:
                        cid, entries = _parse_message_index(body)
                        index[cid] = entries
                elif op in (OP_SCHEMA, OP_CHANNEL):
                    col.on_meta(op, body)
                elif op == OP_MESSAGE:
                    cid, _, log_time, _ = _MSG.unpack_from(body, 0)
                    if col.wanted(cid):
                        col.add_loose(cid, log_time, body[MESSAGE_PREFIX:])
                        saw_loose = True
                elif op == OP_FOOTER:
                    p += 9 + ln
                    break
            except _READ_ERRORS:
                res.truncated, res.stopped_at = True, p
                break
            p += 9 + ln
        flush_chunk(False)
        if not res.truncated:
            fh.seek(max(size - 8, 0))
            if size - p < FOOTER_RECORD_SIZE + 8 or fh.read(8) != MAGIC:
                # Data section complete but the summary/footer is missing or cut.
                res.truncated, res.stopped_at = True, p
        digest.finish(fh)
    if saw_loose:
        col.flush_loose(res.data_crc_checked and not res.data_crc_failed)
    return res


def _max_messages(summary: Any, cid: int, size: int) -> int:
    """The most messages of channel ``cid`` the file can hold, by its chunk indexes.

    Message counts (Statistics, MessageIndex headers) only size the decoded columns up front;
    a count above this bound is a damaged one (unverified with the summary CRC off) and is not
    used — the columns then grow as chunks decode, so a lie costs no allocation. A Message
    record takes at least 31 bytes of a chunk's records, and 16 bytes of its MessageIndex.
    """
    if not summary.chunk_indexes:
        return size // _HEAD  # unchunked: top-level Message records
    total = 0
    for ci in summary.chunk_indexes:
        offsets = ci.message_index_offsets
        if offsets and cid not in offsets:
            continue
        n = ci.uncompressed_size // _HEAD
        if offsets:
            n = min(n, ci.message_index_length // 16)
        total += n
    return total


def _index_counts(path: str, summary: Any, wanted: list[int]) -> dict[int, int]:
    """Messages per wanted channel from the MessageIndex record headers (15 bytes per chunk).

    Only used when the summary has no statistics; an unreadable index gives no count (the
    collector then grows piecewise instead).
    """
    counts: dict[int, int] = {}
    with open(path, "rb") as fh:
        for ci in summary.chunk_indexes:
            offsets = ci.message_index_offsets
            if not offsets:
                return {}
            for c in wanted:
                if c not in offsets:
                    continue
                fh.seek(offsets[c])
                head = fh.read(15)
                if len(head) < 15:
                    return {}
                op, _ = _REC.unpack_from(head, 0)
                (cidx,) = _U16.unpack_from(head, 9)
                (nbytes,) = _U32.unpack_from(head, 11)
                if op != OP_MESSAGE_INDEX or cidx != c or nbytes % 16:
                    return {}
                counts[c] = counts.get(c, 0) + nbytes // 16
    return counts


def _indexed_read(
    path: str, summary: Any, col: _Collector, validate_crcs: bool, digest: _FileDigest
) -> None:
    """Read only the chunks holding wanted channels (and, for ``digest``, the rest once)."""
    wanted = [cid for cid in summary.channels if col.wanted(cid)]
    rawbuf = bytearray()
    with open(path, "rb") as fh:
        for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
            offsets = ci.message_index_offsets
            if not wanted or (offsets and not any(c in offsets for c in wanted)):
                continue
            digest.catch_up(fh, ci.chunk_start_offset)
            fh.seek(ci.chunk_start_offset)
            need = ci.chunk_length + ci.message_index_length
            if len(rawbuf) < need:
                rawbuf = bytearray(max(need, len(rawbuf) * 5 // 4))
            raw = memoryview(rawbuf)[: fh.readinto(memoryview(rawbuf)[:need])]
            digest.saw(ci.chunk_start_offset, raw)
            index: dict[int, np.ndarray] = {}
            try:
                for c in wanted:
                    if c in offsets:
                        rel = offsets[c] - ci.chunk_start_offset
                        op, ln = _REC.unpack_from(raw, rel)
                        if op != OP_MESSAGE_INDEX:
                            raise ValueError("message index offset does not point at one")
                        cidx, entries = _parse_message_index(raw[rel + 9 : rel + 9 + ln])
                        if cidx != c:
                            raise ValueError("message index for another channel")
                        index[c] = entries
            except (struct.error, ValueError):
                index = {}
            try:
                if len(raw) < 9 or raw[0] != OP_CHUNK:
                    raise _BadChunk(f"no chunk record at offset {ci.chunk_start_offset}")
                (ln,) = struct.unpack_from("<Q", raw, 1)
                compression, usize, ccrc, records = _parse_chunk(raw[9 : 9 + ln])
                buf = col.inflate(compression, records, usize)
                crc_ok = False
                if ccrc != 0 and validate_crcs:
                    if crc32(buf) != ccrc:
                        raise _BadChunk("chunk CRC mismatch", crc=True)
                    crc_ok = True
                pos = None
                if offsets and index and all(c in index for c in wanted if c in offsets):
                    off = [e[:, 1] for e in index.values()]
                    pos = (np.concatenate(off) if len(off) > 1 else off[0]).astype(np.int64)
                col.add_buffer(buf, pos, crc_ok, index)
            except _BadChunk as exc:
                col.drop_chunk(exc, index)
        digest.finish(fh)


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


__all__ = [
    "Channel",
    "McapIngestError",
    "ReadStats",
    "TopicData",
    "TopicRequest",
    "inspect",
    "read_topic",
    "read_topics",
    "summary_topics",
    "write_ros2_mcap",
]
