"""Low-level record parsing: record heads, chunk bodies, decompression, the run-length walker
over a chunk's message records, Schema / Channel / MessageIndex records."""

from __future__ import annotations

import io
import struct
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from pipeline.io.mcap.types import (
    _CHUNK_HEAD,
    _READ_ERRORS,
    _REC,
    _U16,
    _U32,
    _ZSTD_TYPICAL_RATIO,
    MESSAGE_PREFIX,
    OP_CHANNEL,
    OP_MESSAGE,
    OP_SCHEMA,
    _BadChunk,
    _check_usize,
)

# ============================================================================================
# Low-level helpers
# ============================================================================================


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
