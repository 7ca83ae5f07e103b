"""Property-based fuzz of the MCAP reader: damaged logs end in salvage or in a clear error.

Hypothesis damages small logs of every writer layout (cut, overwrite, insert, delete, flip bits;
set a size, length or offset field to a huge or flipped value; zero the summary CRC; duplicate
or delete a whole record; one to three times) and checks what ``read_topic``, ``read_topics``
and ``inspect`` make of them, and that they stay within bounded memory. Whatever the damage, the reader must either raise :class:`McapIngestError` naming the file,
or return rows that are consistent with what it reports. Where every chunk the rows came from
carried a verified CRC (``crc_checked``), each returned row must be one of the rows written:
damage is dropped, never decoded into invented values. Without a CRC the format cannot tell a
changed float from a good one, so only the structure is checked there.
"""

from __future__ import annotations

import struct
import tracemalloc
from functools import cache
from pathlib import Path

import blake3
import numpy as np
import pytest
from _fuzz import fuzz_examples
from _mcap_layout import records, set_u64, size_fields, zero_summary_crc
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from test_mcap import IMU, VARIANTS, WHEEL, imu_columns, wheel_columns

from pipeline.io.digest import source_hasher
from pipeline.io.mcap import (
    Channel,
    McapIngestError,
    TopicRequest,
    inspect,
    read_topic,
    read_topics,
    write_ros2_mcap,
)
from pipeline.io.ros2 import cdr

N_IMU = 240  # about 15 chunks of 4 KiB: damage lands in chunks, indexes and the summary alike


@cache
def _log(variant: str, tmp: str) -> tuple[bytes, dict[str, np.ndarray], dict[str, np.ndarray]]:
    """An undamaged log of ``variant`` (bytes) and the IMU and wheel columns written to it."""
    imu = imu_columns(N_IMU, seed=7)
    wheel = wheel_columns(N_IMU // 4)
    path = Path(tmp) / f"{variant}.mcap"
    write_ros2_mcap(
        path,
        [
            Channel("/imu", IMU, cdr.encode(IMU, frame_id="imu", **imu), imu["stamp_ns"] + 100),
            Channel("/wheel", WHEEL, cdr.encode(WHEEL, frame_id="w", **wheel), wheel["stamp_ns"]),
        ],
        chunk_size=4096,
        **VARIANTS[variant],
    )
    return path.read_bytes(), imu, wheel


# One edit: (kind, where as a fraction of the length in 1/2**20, bytes or bit number).
# For "size", "dup" and "drop", ``where`` picks a size field or a record among those present.
EDITS = st.tuples(
    st.sampled_from(
        ["cut", "overwrite", "insert", "delete", "flip", "size", "crc0", "dup", "drop"]
    ),
    st.integers(0, 2**20 - 1),
    st.binary(min_size=1, max_size=64),
)
# Values a size field is set to: at and past every integer width a reader might use.
HUGE = [0, 1, 2**31, 2**32, 2**32 + 1, 2**40, 2**62, 2**63, 2**64 - 1]
# Traced allocation limit per example: an undamaged read of these logs traces about 1 MB.
PEAK_LIMIT = 64 << 20


def _pick(items: list, where: int) -> object:
    return items[where * len(items) >> 20]


def damage(data: bytes, edits: list[tuple[str, int, bytes]]) -> bytes:
    """``data`` after ``edits`` (drawn as small tuples, so a failing case prints short)."""
    out = bytearray(data)
    for kind, where, junk in edits:
        if not out:
            break
        at = where * len(out) >> 20
        if kind in ("size", "dup", "drop", "crc0"):
            try:  # the log may be damaged already: its fields are found as far as they parse
                if kind == "size":
                    fields = sorted(o for f in size_fields(bytes(out)).values() for o in f)
                    if not fields:
                        continue
                    o = _pick(fields, where)
                    if junk[0] % 2:  # a huge value, or one bit of the true value flipped
                        value = HUGE[junk[0] // 2 % len(HUGE)]
                    else:
                        value = struct.unpack_from("<Q", out, o)[0] ^ (1 << (junk[0] // 2 % 64))
                    set_u64(out, o, value)
                elif kind == "crc0":
                    if len(out) >= 8 + 28:
                        zero_summary_crc(out)
                else:
                    recs = records(bytes(out))
                    if not recs:
                        continue
                    i = recs.index(_pick(recs, where))
                    a = recs[i][0]
                    b = recs[i + 1][0] if i + 1 < len(recs) else len(out)
                    if kind == "dup":
                        out[b:b] = out[a:b]
                    else:
                        del out[a:b]
            except struct.error:
                pass
        elif kind == "cut":
            del out[at:]
        elif kind == "overwrite":
            out[at : at + len(junk)] = junk
        elif kind == "insert":
            out[at:at] = junk
        elif kind == "delete":
            del out[at : at + len(junk)]
        else:
            out[at] ^= 1 << (junk[0] % 8)
    return bytes(out)


def _check_rows(path: Path, d, want: dict[str, np.ndarray], copies: bool = False) -> None:
    """Rows are consistent with the stats; with verified CRCs, each is a row that was written.

    ``copies``: the damage duplicated whole records, so an intact chunk may be there twice:
    its rows are then read twice (each copy passes its CRC) and must be counted as duplicates.
    """
    n = len(d.t_ns)
    assert d.stats.messages_read == n
    assert all(len(v) == n for v in d.columns.values())
    assert np.all(np.diff(d.t_ns) >= 0), "rows must come sorted by time"
    assert d.stats.messages_dropped >= 0 and d.stats.chunks_dropped >= 0
    if d.stats.truncated:
        assert d.stats.stopped_at_offset is not None
        assert 0 <= d.stats.stopped_at_offset <= path.stat().st_size
    if not d.stats.crc_checked:
        return
    # Every message was written once, with a unique stamp: no duplicates, no invented rows.
    n_unique = len(np.unique(d.t_ns))
    assert d.stats.duplicates == n - n_unique
    assert copies or d.stats.duplicates == 0
    idx = np.searchsorted(want["stamp_ns"], d.t_ns)
    assert np.all(idx < len(want["stamp_ns"]))
    np.testing.assert_array_equal(want["stamp_ns"][idx], d.t_ns)
    for k, v in want.items():
        np.testing.assert_array_equal(d.columns[k], v[idx], err_msg=k)
    if not copies:
        assert n + d.stats.messages_dropped <= len(want["stamp_ns"]), "more drops than messages"


def _read_damaged(path: Path, imu: dict, wheel: dict, copies: bool = False) -> None:
    # Bounded memory whatever the damage: no size read from the file is allocated unchecked.
    tracemalloc.start()
    try:
        _read_damaged_traced(path, imu, wheel, copies)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < PEAK_LIMIT, f"reading the damaged log traced {peak / 2**20:.0f} MiB"


def _read_damaged_traced(path: Path, imu: dict, wheel: dict, copies: bool) -> None:
    for topic, want in (("/imu", imu), ("/wheel", wheel)):
        try:
            d = read_topic(path, topic)
        except McapIngestError as exc:
            assert str(path) in str(exc), f"error does not name the file: {exc}"
            continue
        _check_rows(path, d, want, copies)
    h = source_hasher()  # the stage's provenance hash, fed by the reads that decode
    try:
        both = read_topics(path, [TopicRequest("/imu"), TopicRequest("/wheel")], digest=h)
    except McapIngestError as exc:
        assert str(path) in str(exc), f"error does not name the file: {exc}"
    else:
        for d, want in zip(both, (imu, wheel), strict=True):
            _check_rows(path, d, want, copies)
        # whatever was skipped or damaged, the hash covers the whole file as it is on disk
        assert h.hexdigest() == blake3.blake3(path.read_bytes()).hexdigest()
    try:
        listing = inspect(path)
    except McapIngestError as exc:
        assert str(path) in str(exc), f"error does not name the file: {exc}"
    else:
        assert all(r["message_count"] >= 0 for r in listing)


@pytest.mark.fuzz
@settings(
    max_examples=fuzz_examples(500),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(variant=st.sampled_from(sorted(VARIANTS)), edits=st.lists(EDITS, min_size=1, max_size=3))
# Cases this test found (each failed before its fix):
@example("uncompressed_chunks", [("insert", 1516, b"\x00\x00\x00\x01\x80")])  # schema name
@example("uncompressed_chunks", [("insert", 1188, b"\x00")])  # in a chunk, not UTF-8
@example("unchunked", [("overwrite", 1263, b"\x80")])  # schema text not UTF-8, fast path
@example("indexed", [("overwrite", 1228, b"\x00")])  # compression "\x00std": unnamed error
@example("unchunked", [("insert", 55106, b"\x00")])  # a log time past 2**63
@example("lz4", [("overwrite", 488671, b"\x01")])  # inspect: malformed MessageIndex
# Declared sizes set to 2**32 (junk 7) and 2**63 (junk 15): GBs allocated before the bounds.
@example("no_crc", [("size", 300000, b"\x07")])
@example("indexed", [("crc0", 0, b"\x00"), ("size", 900000, b"\x0f")])
@example("no_summary", [("size", 100000, b"\x07")])
# A field of the schema text renamed (it still parses) and a payload cut out of the fast path:
# the interpreted decoder's message lacked the field, an AttributeError escaped (issue #28).
@example("unchunked", [("overwrite", 2642, b"q"), ("insert", 26210, b"\x00")])
def test_damaged_log_is_salvaged_or_refused(
    tmp_path: Path, variant: str, edits: list[tuple[str, int, bytes]]
) -> None:
    raw, imu, wheel = _log(variant, str(tmp_path.parent))
    path = tmp_path / "damaged.mcap"
    path.write_bytes(damage(raw, edits))
    _read_damaged(path, imu, wheel, copies=any(e[0] == "dup" for e in edits))


@pytest.mark.fuzz
@settings(
    max_examples=fuzz_examples(100),
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(noise=st.binary(max_size=400), magic=st.booleans())
def test_random_bytes_are_refused_clearly(tmp_path: Path, noise: bytes, magic: bool) -> None:
    path = tmp_path / "noise.mcap"
    path.write_bytes((b"\x89MCAP0\r\n" if magic else b"") + noise)
    _read_damaged(path, imu_columns(0), wheel_columns(0))
