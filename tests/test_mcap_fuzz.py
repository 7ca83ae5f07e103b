"""Property-based fuzz of the MCAP reader: damaged logs end in salvage or in a clear error.

Hypothesis damages small logs of every writer layout (cut, overwrite, insert, delete, flip bits;
one to three times) and checks what ``read_topic``, ``read_topics`` and ``inspect`` make of
them. Whatever the damage, the reader must either raise :class:`McapIngestError` naming the file,
or return rows that are consistent with what it reports. Where every chunk the rows came from
carried a verified CRC (``crc_checked``), each returned row must be one of the rows written:
damage is dropped, never decoded into invented values. Without a CRC the format cannot tell a
changed float from a good one, so only the structure is checked there.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import blake3
import numpy as np
from _fuzz import fuzz_examples
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
from test_mcap_ros2 import IMU, VARIANTS, WHEEL, imu_columns, wheel_columns

from pipeline.io import cdr
from pipeline.io.digest import source_hasher
from pipeline.io.mcap_ros2 import (
    Channel,
    McapIngestError,
    TopicRequest,
    inspect,
    read_topic,
    read_topics,
    write_ros2_mcap,
)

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
EDITS = st.tuples(
    st.sampled_from(["cut", "overwrite", "insert", "delete", "flip"]),
    st.integers(0, 2**20 - 1),
    st.binary(min_size=1, max_size=64),
)


def damage(data: bytes, edits: list[tuple[str, int, bytes]]) -> bytes:
    """``data`` after ``edits`` (drawn as small tuples, so a failing case prints short)."""
    out = bytearray(data)
    for kind, where, junk in edits:
        if not out:
            break
        at = where * len(out) >> 20
        if kind == "cut":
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


def _check_rows(path: Path, d, want: dict[str, np.ndarray]) -> None:
    """Rows are consistent with the stats; with verified CRCs, each is a row that was written."""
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
    assert d.stats.duplicates == 0 and len(np.unique(d.t_ns)) == n
    idx = np.searchsorted(want["stamp_ns"], d.t_ns)
    assert np.all(idx < len(want["stamp_ns"]))
    np.testing.assert_array_equal(want["stamp_ns"][idx], d.t_ns)
    for k, v in want.items():
        np.testing.assert_array_equal(d.columns[k], v[idx], err_msg=k)
    assert n + d.stats.messages_dropped <= len(want["stamp_ns"]), "more drops than messages"


def _read_damaged(path: Path, imu: dict, wheel: dict) -> None:
    for topic, want in (("/imu", imu), ("/wheel", wheel)):
        try:
            d = read_topic(path, topic)
        except McapIngestError as exc:
            assert str(path) in str(exc), f"error does not name the file: {exc}"
            continue
        _check_rows(path, d, want)
    h = source_hasher()  # the stage's provenance hash, fed by the reads that decode
    try:
        both = read_topics(path, [TopicRequest("/imu"), TopicRequest("/wheel")], digest=h)
    except McapIngestError as exc:
        assert str(path) in str(exc), f"error does not name the file: {exc}"
    else:
        for d, want in zip(both, (imu, wheel), strict=True):
            _check_rows(path, d, want)
        # whatever was skipped or damaged, the hash covers the whole file as it is on disk
        assert h.hexdigest() == blake3.blake3(path.read_bytes()).hexdigest()
    try:
        listing = inspect(path)
    except McapIngestError as exc:
        assert str(path) in str(exc), f"error does not name the file: {exc}"
    else:
        assert all(r["message_count"] >= 0 for r in listing)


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
def test_damaged_log_is_salvaged_or_refused(
    tmp_path: Path, variant: str, edits: list[tuple[str, int, bytes]]
) -> None:
    raw, imu, wheel = _log(variant, str(tmp_path.parent))
    path = tmp_path / "damaged.mcap"
    path.write_bytes(damage(raw, edits))
    _read_damaged(path, imu, wheel)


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
