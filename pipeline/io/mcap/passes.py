"""File-level passes: the summary and chunk indexes of an indexed file, the indexed read of the
wanted chunks, and the linear scan of anything else (index-less, unchunked, truncated)."""

from __future__ import annotations

import os
import struct
from typing import Any

import numpy as np

# The chunk and data-section CRC32 (IEEE, as zlib's) at about 27 GB/s with carry-less multiply,
# against 4.8 GB/s for CPython's zlib here: a fifth of the CRC's cost per message.
from zlib_ng.zlib_ng import crc32

from pipeline.io.mcap.collector import _Collector
from pipeline.io.mcap.records import (
    _HEAD,
    _parse_channel,
    _parse_chunk,
    _parse_message_index,
    _parse_schema,
)
from pipeline.io.mcap.types import (
    _MAX_CHUNK_RECORD,
    _MSG,
    _READ_ERRORS,
    _REC,
    _U16,
    _U32,
    FOOTER_RECORD_SIZE,
    MAGIC,
    MAX_CHUNK_BYTES,
    MESSAGE_PREFIX,
    OP_CHANNEL,
    OP_CHUNK,
    OP_DATA_END,
    OP_FOOTER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_SCHEMA,
    McapIngestError,
    _BadChunk,
)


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


def _decode_chunk(
    col: _Collector, body: bytes, idx: dict[int, np.ndarray], validate_crcs: bool
) -> None:
    """Decode one chunk into ``col`` (its MessageIndex ``idx``, empty when not trusted), or
    skip it when its index shows only known, unwanted channels; a bad chunk is dropped and
    counted."""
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
        _decode_chunk(col, body, idx, validate_crcs)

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
