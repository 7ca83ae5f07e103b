"""MCAP record opcodes, size limits and the reader's result types (the bottom of :mod:`pipeline.io.mcap`)."""

from __future__ import annotations

import struct
from dataclasses import dataclass, field

import numpy as np

from pipeline.errors import LogError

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


class McapIngestError(LogError):
    """An MCAP file cannot be ingested as asked; the message names file, topic and offset."""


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

    ``columns`` holds the :mod:`pipeline.io.ros2.cdr` fields plus ``log_time_ns``.
    """

    columns: dict[str, np.ndarray]
    t_ns: np.ndarray
    schema_name: str
    topic: str
    stats: ReadStats


class _BadChunk(Exception):
    """A chunk failed integrity checks; drop it and go on."""

    def __init__(self, reason: str, crc: bool = False) -> None:
        super().__init__(reason)
        self.crc = crc
