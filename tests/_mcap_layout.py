"""Where the size, length and offset fields of an MCAP file are, for tests that damage them.

Walks the top-level records (and the summary) by the byte layout of the MCAP specification, so
a test can overwrite one field exactly — e.g. a chunk's declared uncompressed size — instead of
flipping bytes at random and hoping to hit it.
"""

from __future__ import annotations

import struct

MAGIC_LEN = 8
FOOTER_AT_END = 8 + 20  # the footer body (summary_start, summary_offset_start, crc) + magic


def records(data: bytes, start: int = MAGIC_LEN, end: int | None = None) -> list[tuple[int, int]]:
    """(offset, opcode) of the records in ``data[start:end]``, stopping at a damaged length."""
    end = len(data) if end is None else end
    out = []
    at = start
    while at + 9 <= end:
        op, ln = struct.unpack_from("<BQ", data, at)
        out.append((at, op))
        if op == 0x02 or ln > end - at - 9:  # the footer, or a length past the end
            break
        at += 9 + ln
    return out


def summary_start(data: bytes) -> int:
    return struct.unpack_from("<Q", data, len(data) - FOOTER_AT_END)[0]


def size_fields(data: bytes) -> dict[str, list[int]]:
    """Byte offsets of the u64 size/length/offset fields, by name.

    ``record_length`` (every top-level record's length), ``chunk_usize`` (a Chunk's
    uncompressed_size), ``chunk_records_length`` (a Chunk's records byte length); and, in the
    summary's ChunkIndex records, ``ci_start``, ``ci_length``, ``ci_mi_offset``,
    ``ci_mi_length``, ``ci_csize`` and ``ci_usize``; in the Statistics record, ``stat_count``
    (a channel's message count).
    """
    fields: dict[str, list[int]] = {}

    def add(name: str, at: int) -> None:
        fields.setdefault(name, []).append(at)

    for at, op in records(data):
        add("record_length", at + 1)
        if op == 0x06:  # Chunk: t0, t1, uncompressed_size, crc, compression str, records length
            body = at + 9
            add("chunk_usize", body + 16)
            (clen,) = struct.unpack_from("<I", data, body + 28)
            add("chunk_records_length", body + 32 + clen)
    s = summary_start(data) if len(data) >= MAGIC_LEN + FOOTER_AT_END else 0
    if s:
        for at, op in records(data, s, len(data) - MAGIC_LEN - 9 - 20):
            if op == 0x0B:  # Statistics: ... 42 bytes of counts and times, map<u16,u64>
                (nmap,) = struct.unpack_from("<I", data, at + 9 + 42)
                for k in range(nmap // 10):
                    add("stat_count", at + 9 + 46 + 10 * k + 2)
            if op != 0x08:
                continue
            body = at + 9  # ChunkIndex: t0, t1, start, length, map<u16,u64>, ...
            add("ci_start", body + 16)
            add("ci_length", body + 24)
            (nmap,) = struct.unpack_from("<I", data, body + 32)
            for k in range(nmap // 10):
                add("ci_mi_offset", body + 36 + 10 * k + 2)
            q = body + 36 + nmap
            add("ci_mi_length", q)
            (ncomp,) = struct.unpack_from("<I", data, q + 8)
            add("ci_csize", q + 12 + ncomp)
            add("ci_usize", q + 20 + ncomp)
    return fields


def set_u64(data: bytearray, at: int, value: int) -> None:
    struct.pack_into("<Q", data, at, value)


def zero_summary_crc(data: bytearray) -> None:
    """Set the footer's summary CRC to 0 ("not computed"), as writers with CRCs off do."""
    struct.pack_into("<I", data, len(data) - MAGIC_LEN - 4, 0)
