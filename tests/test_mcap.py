"""MCAP writer/reader: layouts real recorders produce, damaged files, and error messages."""

from __future__ import annotations

import hashlib
import os
import struct
import subprocess
import sys
import tracemalloc
from pathlib import Path

import blake3
import numpy as np
import pytest
from _mcap_layout import records, set_u64, size_fields, zero_summary_crc
from mcap.reader import SeekingReader, make_reader
from mcap.writer import IndexType, Writer
from mcap_ros2.decoder import DecoderFactory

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

IMU = "sensor_msgs/msg/Imu"
WHEEL = "motonav_msgs/msg/WheelTicks"
T0 = 1_700_000_000_000_000_000

VARIANTS = {
    "indexed": {},
    "lz4": {"compression": "lz4"},
    "uncompressed_chunks": {"compression": "none"},
    "unchunked": {"use_chunking": False},
    "no_index": {"index_types": IndexType.NONE, "use_summary_offsets": False},
    "no_summary": {
        "index_types": IndexType.NONE,
        "use_summary_offsets": False,
        "use_statistics": False,
        "repeat_channels": False,
        "repeat_schemas": False,
    },
    "msg_index_only": {
        "index_types": IndexType.MESSAGE,
        "use_summary_offsets": False,
        "use_statistics": False,
        "repeat_channels": False,
        "repeat_schemas": False,
    },
    "no_crc": {"enable_crcs": False},
}


def imu_columns(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {
        "stamp_ns": T0 + np.arange(n, dtype=np.int64) * 2_500_000,
        "orientation": rng.normal(size=(n, 4)),
        "orientation_covariance": rng.normal(size=(n, 9)),
        "angular_velocity": rng.normal(size=(n, 3)),
        "angular_velocity_covariance": rng.normal(size=(n, 9)),
        "linear_acceleration": rng.normal(size=(n, 3)),
        "linear_acceleration_covariance": rng.normal(size=(n, 9)),
    }


def wheel_columns(n: int) -> dict[str, np.ndarray]:
    return {
        "stamp_ns": T0 + np.arange(n, dtype=np.int64) * 10_000_000 + 1_000,
        "count": (np.arange(n) * 3).astype(np.uint32),
        "increment_rad": np.full(n, 2 * np.pi / 48),
    }


def make_file(
    path: Path, n: int = 3000, *, chunk_size: int = 32 * 1024, imu_stamps=None, **opts
) -> tuple[dict, dict]:
    imu = imu_columns(n)
    log_t = imu["stamp_ns"].copy()
    if imu_stamps is not None:
        imu["stamp_ns"] = imu_stamps
    wheel = wheel_columns(n // 4)
    chans = [
        Channel("/imu", IMU, cdr.encode(IMU, frame_id="imu_link", **imu), log_t + 100),
        Channel("/wheel", WHEEL, cdr.encode(WHEEL, frame_id="wheel", **wheel), wheel["stamp_ns"]),
    ]
    write_ros2_mcap(path, chans, chunk_size=chunk_size, metadata={"run": "t"}, **opts)
    return imu, wheel


def assert_columns_equal(got: dict, want: dict) -> None:
    for k, v in want.items():
        np.testing.assert_array_equal(got[k], v, err_msg=k)


# ----------------------------------------------------------------------------- writer
def test_writer_is_byte_reproducible(tmp_path: Path) -> None:
    a, b = tmp_path / "a.mcap", tmp_path / "sub" / "b.mcap"
    b.parent.mkdir()
    make_file(a)
    make_file(b)
    assert a.read_bytes() == b.read_bytes()
    # nothing time- or host-dependent in the bytes
    assert str(tmp_path).encode() not in a.read_bytes()


def test_writer_interleaves_in_log_time_order(tmp_path: Path) -> None:
    p = tmp_path / "x.mcap"
    make_file(p, n=400)
    with open(p, "rb") as fh:
        reader = make_reader(fh)
        assert reader.get_header().profile == "ros2"
        msgs = list(reader.iter_messages(log_time_order=False))
        schemas = {s.name: s.encoding for s, _, _ in msgs}
        assert schemas == {IMU: "ros2msg", WHEEL: "ros2msg"}
        assert {c.message_encoding for _, c, _ in msgs} == {"cdr"}
        t = [m.log_time for _, _, m in msgs]
        assert t == sorted(t)
        assert next(iter(reader.iter_metadata())).metadata == {"run": "t"}


def test_writer_ties_keep_channel_order(tmp_path: Path) -> None:
    p = tmp_path / "tie.mcap"
    t = np.array([5, 5, 6], np.int64)
    rows = cdr.encode("std_msgs/msg/Float64", data=np.array([1.0, 2.0, 3.0]))
    write_ros2_mcap(
        p,
        [
            Channel("/b", "std_msgs/msg/Float64", rows, t),
            Channel("/a", "std_msgs/msg/Float64", rows, t),
        ],
    )
    with open(p, "rb") as fh:
        order = [
            (c.topic, m.sequence) for _, c, m in make_reader(fh).iter_messages(log_time_order=False)
        ]
    assert order == [("/b", 0), ("/b", 1), ("/a", 0), ("/a", 1), ("/b", 2), ("/a", 2)]


def test_writer_blocks_give_the_global_stable_log_time_order(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The writer merges a block at a time; with blocks of 3 messages per channel the messages
    must still come out in the order of one stable sort of every log time (ties: channel
    order, then message order), including a channel whose times are not sorted and runs of
    equal times longer than a block, and the file must equal the one written in one block.
    Payloads given as rows, as bytes and as CdrColumns (encoded per block) must agree."""
    from pipeline.io.mcap import CdrColumns
    from pipeline.io.mcap import writer as writer_mod

    rng = np.random.default_rng(4)
    times = [
        np.sort(rng.integers(0, 40, 57)),  # sorted, many ties
        rng.integers(0, 40, 31),  # unsorted
        np.full(9, 17),  # one time stamp, longer than a block
    ]
    data = [rng.normal(size=t.size) for t in times]

    def channels(kind: str) -> list[Channel]:
        out = []
        for c, (t, d) in enumerate(zip(times, data, strict=True)):
            rows = cdr.encode("std_msgs/msg/Float64", data=d)
            payload = {
                "rows": rows,
                "bytes": cdr.rows_to_payloads(rows),
                "columns": CdrColumns("std_msgs/msg/Float64", d.size, {"data": d}),
            }[kind]
            out.append(Channel(f"/c{c}", "std_msgs/msg/Float64", payload, t))
        return out

    whole = tmp_path / "whole.mcap"
    write_ros2_mcap(whole, channels("rows"))
    monkeypatch.setattr(writer_mod, "_WRITE_BLOCK", 3)
    for kind in ("rows", "bytes", "columns"):
        p = tmp_path / f"{kind}.mcap"
        write_ros2_mcap(p, channels(kind))
        assert p.read_bytes() == whole.read_bytes(), kind
    all_t = np.concatenate(times)
    which = np.concatenate([np.full(t.size, c) for c, t in enumerate(times)])
    index = np.concatenate([np.arange(t.size) for t in times])
    order = np.argsort(all_t, kind="stable")
    want = [(f"/c{which[k]}", int(index[k])) for k in order]
    with open(whole, "rb") as fh:
        got = [
            (c.topic, m.sequence) for _, c, m in make_reader(fh).iter_messages(log_time_order=False)
        ]
    assert got == want


def test_cdr_columns_tell_a_constant_row_from_one_value_per_message() -> None:
    """A column shaped like one row is a constant even when n equals the row's length."""
    from pipeline.io.mcap import CdrColumns

    cov = np.arange(9.0)
    cols = CdrColumns("sensor_msgs/msg/Imu", 9, {"orientation_covariance": cov})
    rows = cols.rows(np.arange(9))
    got = cdr.decode_rows("sensor_msgs/msg/Imu", rows)["orientation_covariance"]
    np.testing.assert_array_equal(got, np.tile(cov, (9, 1)))
    per = CdrColumns(
        "sensor_msgs/msg/Imu", 2, {"orientation_covariance": np.ones(9)[None] * [[1], [2]]}
    )
    np.testing.assert_array_equal(
        cdr.decode_rows("sensor_msgs/msg/Imu", per.rows(np.array([1])))["orientation_covariance"],
        np.full((1, 9), 2.0),
    )
    with pytest.raises(ValueError, match="neither one row"):
        CdrColumns("sensor_msgs/msg/Imu", 2, {"orientation_covariance": np.ones(4)}).rows(
            np.arange(2)
        )


# ----------------------------------------------------------------------------- reading
@pytest.mark.parametrize("variant", list(VARIANTS))
def test_read_variants(tmp_path: Path, variant: str) -> None:
    p = tmp_path / f"{variant}.mcap"
    imu, wheel = make_file(p, **VARIANTS[variant])
    d = read_topic(p, "/imu")
    assert_columns_equal(d.columns, imu)
    np.testing.assert_array_equal(d.t_ns, imu["stamp_ns"])
    np.testing.assert_array_equal(d.columns["log_time_ns"], imu["stamp_ns"] + 100)
    s = d.stats
    assert (s.messages_read, s.messages_dropped, s.out_of_order, s.duplicates) == (3000, 0, 0, 0)
    assert s.gaps == [] and not s.truncated and s.stopped_at_offset is None and s.fast_path
    assert s.crc_failures == 0
    chunked_crc = variant not in ("unchunked", "no_crc")
    assert s.crc_checked is chunked_crc  # unchunked files carry no chunk CRC, data CRC is off
    w = read_topic(p, "/wheel", time_source="log")
    assert_columns_equal(w.columns, wheel)
    assert d.schema_name == IMU and d.topic == "/imu"


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_summary_equals_mcap_library(tmp_path: Path, variant: str) -> None:
    # Our summary parser (speed) must see exactly what mcap's SeekingReader sees.
    from pipeline.io.mcap.passes import _summary

    p = tmp_path / f"{variant}.mcap"
    make_file(p, **VARIANTS[variant])
    ours = _summary(str(p), p.stat().st_size)
    with open(p, "rb") as fh:
        ref = SeekingReader(fh).get_summary()
    if ref is None:
        assert ours is None
        return
    assert ours.chunk_indexes == ref.chunk_indexes
    assert ours.statistics == ref.statistics
    assert ours.channels == ref.channels and ours.schemas == ref.schemas


def test_damaged_summary_falls_back_to_the_scan(tmp_path: Path) -> None:
    # A flipped bit in a chunk index would send an indexed reader to a wrong offset; the
    # summary CRC catches it and the linear scan reads every message.
    p = tmp_path / "x.mcap"
    imu, _ = make_file(p)
    data = bytearray(p.read_bytes())
    summary_start, _, summary_crc = struct.unpack_from("<QQI", data, len(data) - 8 - 20)
    assert summary_crc != 0
    at = summary_start
    while data[at] != 0x08:  # walk the summary records to the first ChunkIndex
        at += 9 + struct.unpack_from("<Q", data, at + 1)[0]
    data[at + 9 + 16] ^= 0x04  # its chunk_start_offset
    p.write_bytes(bytes(data))
    d = read_topic(p, "/imu")
    assert d.stats.messages_read == 3000 and d.stats.crc_failures == 0
    assert not d.stats.indexed
    assert_columns_equal(d.columns, imu)


class _CountingFile:
    """A binary file that counts the bytes read through it."""

    total = 0

    def __init__(self, path, mode="rb", buffering=-1):
        self._f = open(path, mode, buffering=0)  # unbuffered: count what reaches the reader
        self.name = self._f.name

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self._f.close()

    def seek(self, *a):
        return self._f.seek(*a)

    def read(self, n=-1):
        b = self._f.read(n)
        _CountingFile.total += len(b)
        return b

    def readinto(self, mv):
        k = self._f.readinto(mv)
        _CountingFile.total += k
        return k


def _flip_middle_of_chunk_1(p: Path) -> int:
    """Flip a bit in the middle of the second chunk's record; its /imu message count."""
    counts = _complete_chunk_counts(p, "/imu")
    data = bytearray(p.read_bytes())
    data[(counts[0][0] + counts[1][0]) // 2] ^= 0x20
    p.write_bytes(bytes(data))
    return counts[1][1]


@pytest.mark.parametrize("damage", ["none", "cut", "flip", "summary"])
@pytest.mark.parametrize("variant", list(VARIANTS))
def test_digest_is_the_files_hash_from_one_read(
    tmp_path: Path, variant: str, damage: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The stage's provenance hash comes from the reads that decode: it must equal hashing the
    # file on its own, whatever was skipped (the other topic's chunks), damaged or cut off —
    # and the file must be read about once, not once for decoding and once for hashing.
    from pipeline.io.mcap import passes, reader

    p = tmp_path / f"{variant}.mcap"
    make_file(p, **VARIANTS[variant])
    if damage == "cut":
        p.write_bytes(p.read_bytes()[: p.stat().st_size * 6 // 10])
    elif damage == "flip" and variant != "unchunked":  # (an unchunked file has no chunk)
        _flip_middle_of_chunk_1(p)
    elif damage == "summary":
        data = bytearray(p.read_bytes())
        data[-8 - 20 - 9 - 1] ^= 0x01  # inside the summary section, just before the footer
        p.write_bytes(bytes(data))
    want = blake3.blake3(p.read_bytes()).hexdigest()
    size = p.stat().st_size
    for module in (passes, reader):  # the modules that open the file to read it
        monkeypatch.setattr(module, "open", _CountingFile, raising=False)
    for requests in (
        [TopicRequest("/wheel", time_source="log")],
        [TopicRequest("/imu"), TopicRequest("/wheel", time_source="log")],
    ):
        _CountingFile.total = 0
        h = source_hasher()  # the stage's provenance hash
        read_topics(p, requests, digest=h)
        assert h.hexdigest() == want
        # Once, plus the magic, the footer and the summary, read first to find the chunks
        # (0.5 % of these files); hashing in a pass of its own would read 2x the file.
        assert _CountingFile.total <= size + size // 50 + 4096


def test_digest_covers_chunks_the_reader_skips(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # IMU first, wheel ticks an hour later: no chunk holds both, so reading the wheel topic
    # skips every IMU chunk — which the hash must still cover.
    imu, wheel = imu_columns(3000), wheel_columns(300)
    wheel["stamp_ns"] = wheel["stamp_ns"] + 3600 * 10**9
    p = tmp_path / "apart.mcap"
    chans = [
        Channel("/imu", IMU, cdr.encode(IMU, frame_id="imu_link", **imu), imu["stamp_ns"]),
        Channel("/wheel", WHEEL, cdr.encode(WHEEL, frame_id="w", **wheel), wheel["stamp_ns"]),
    ]
    write_ros2_mcap(p, chans, chunk_size=32 * 1024)
    calls = []
    from pipeline.io.mcap import collector

    real = collector._Collector.add_buffer
    monkeypatch.setattr(collector._Collector, "add_buffer", lambda *a: calls.append(1) or real(*a))
    h = hashlib.sha256()
    d = read_topics(p, [TopicRequest("/wheel")], digest=h)[0]
    assert d.stats.messages_read == 300 and d.stats.indexed
    assert len(calls) < len(_complete_chunk_counts(p, "/imu"))  # IMU chunks were skipped
    assert h.hexdigest() == hashlib.sha256(p.read_bytes()).hexdigest()


def test_message_index_pointing_twice_at_one_record_is_distrusted(tmp_path: Path) -> None:
    # Two index entries at one offset would decode that message twice (an invented row); the
    # reader must notice, walk the chunk's records instead, and read each message once.
    p = tmp_path / "x.mcap"
    imu, _ = make_file(p)
    with open(p, "rb") as fh:
        summary = SeekingReader(fh).get_summary()
    cid = next(c for c, ch in summary.channels.items() if ch.topic == "/imu")
    at = summary.chunk_indexes[0].message_index_offsets[cid]
    data = bytearray(p.read_bytes())
    entries = at + 9 + 2 + 4  # record header, channel id, byte length of the entries
    first_offset = data[entries + 8 : entries + 16]
    data[entries + 16 + 8 : entries + 16 + 16] = first_offset  # entry 1 → entry 0's record
    p.write_bytes(bytes(data))
    d = read_topic(p, "/imu")
    assert d.stats.messages_read == 3000 and d.stats.duplicates == 0
    assert_columns_equal(d.columns, imu)


def _same_topic_data(a, b) -> None:
    assert a.topic == b.topic and a.schema_name == b.schema_name
    assert sorted(a.columns) == sorted(b.columns)
    assert_columns_equal(a.columns, b.columns)
    np.testing.assert_array_equal(a.t_ns, b.t_ns)
    assert a.stats == b.stats


@pytest.mark.parametrize("variant", list(VARIANTS))
def test_read_topics_equals_reading_one_by_one(tmp_path: Path, variant: str) -> None:
    p = tmp_path / f"{variant}.mcap"
    make_file(p, **VARIANTS[variant])
    imu_req = TopicRequest("/imu", fields=["angular_velocity"])
    wheel_req = TopicRequest("/wheel", time_source="log")
    both = read_topics(p, [imu_req, wheel_req])
    _same_topic_data(both[0], read_topic(p, "/imu", fields=["angular_velocity"]))
    _same_topic_data(both[1], read_topic(p, "/wheel", time_source="log"))


def test_read_topics_decompresses_each_chunk_once(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from pipeline.io.mcap import records

    p = tmp_path / "x.mcap"
    make_file(p)
    with open(p, "rb") as fh:
        n_chunks = len(SeekingReader(fh).get_summary().chunk_indexes)
    calls = []
    real = records._Inflater.__call__

    def counting(self, compression, data, usize):
        calls.append(usize)
        return real(self, compression, data, usize)

    monkeypatch.setattr(records._Inflater, "__call__", counting)
    read_topics(p, [TopicRequest("/imu"), TopicRequest("/wheel", time_source="log")])
    assert len(calls) == n_chunks  # both topics share every chunk: one pass reads each once
    calls.clear()
    read_topic(p, "/imu")
    read_topic(p, "/wheel", time_source="log")
    assert len(calls) == 2 * n_chunks


def test_read_topics_refuses_a_channel_asked_for_twice(tmp_path: Path) -> None:
    p = tmp_path / "x.mcap"
    make_file(p)
    with pytest.raises(McapIngestError, match="selected by 2 requests"):
        read_topics(p, [TopicRequest("/imu"), TopicRequest(schema_name=IMU)])


def test_read_topics_counts_a_bad_chunk_for_each_topic_in_it(tmp_path: Path) -> None:
    p = tmp_path / "bad.mcap"
    _, wheel = make_file(p)
    imu_counts = _complete_chunk_counts(p, "/imu")
    wheel_counts = _complete_chunk_counts(p, "/wheel")
    start, (end, n_imu) = imu_counts[0][0], imu_counts[1]
    n_wheel = wheel_counts[1][1]
    assert n_imu and n_wheel
    data = bytearray(p.read_bytes())
    data[(start + end) // 2] ^= 0x20  # inside chunk 1, which holds both topics
    p.write_bytes(bytes(data))
    d_imu, d_wheel = read_topics(
        p, [TopicRequest("/imu"), TopicRequest("/wheel", time_source="log")]
    )
    assert (d_imu.stats.chunks_dropped, d_imu.stats.messages_dropped) == (1, n_imu)
    assert (d_wheel.stats.chunks_dropped, d_wheel.stats.messages_dropped) == (1, n_wheel)
    assert d_imu.stats.messages_read == 3000 - n_imu
    assert d_wheel.stats.messages_read == len(wheel["stamp_ns"]) - n_wheel


def test_read_equals_mcap_ros2_decoder(tmp_path: Path) -> None:
    p = tmp_path / "x.mcap"
    make_file(p, n=500)
    d = read_topic(p, "/imu")
    with open(p, "rb") as fh:
        ref = [
            m.decoded_message
            for m in make_reader(fh, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                topics=["/imu"]
            )
        ]
    gyro = np.array(
        [[m.angular_velocity.x, m.angular_velocity.y, m.angular_velocity.z] for m in ref]
    )
    np.testing.assert_array_equal(d.columns["angular_velocity"], gyro)
    cov = np.array([m.linear_acceleration_covariance for m in ref])
    np.testing.assert_array_equal(d.columns["linear_acceleration_covariance"], cov)


def test_select_by_schema_and_ambiguity(tmp_path: Path) -> None:
    p = tmp_path / "x.mcap"
    make_file(p, n=100)
    assert read_topic(p, schema_name=IMU).topic == "/imu"
    assert read_topic(p, schema_name="sensor_msgs/Imu").topic == "/imu"
    q = tmp_path / "two.mcap"
    rows = cdr.encode(IMU, stamp_ns=np.arange(3))
    t = np.arange(3)
    write_ros2_mcap(q, [Channel("/imu_a", IMU, rows, t), Channel("/imu_b", IMU, rows, t)])
    for opts in ({}, {"index_types": IndexType.NONE}):
        write_ros2_mcap(
            q, [Channel("/imu_a", IMU, rows, t), Channel("/imu_b", IMU, rows, t)], **opts
        )
        with pytest.raises(McapIngestError, match=r"several topics \['/imu_a', '/imu_b'\]"):
            read_topic(q, schema_name=IMU)
        assert read_topic(q, "/imu_b").stats.messages_read == 3


def test_out_of_order_stamps_sorted_and_counted(tmp_path: Path) -> None:
    n = 1000
    rng = np.random.default_rng(3)
    stamps = T0 + np.arange(n, dtype=np.int64) * 2_500_000
    swap = rng.choice(n - 1, 20, replace=False)
    for i in swap:
        stamps[i], stamps[i + 1] = stamps[i + 1], stamps[i]
    stamps[500] = stamps[499]  # a duplicate stamp
    stamps[700:] += 1_000_000_000  # a 1 s gap
    p = tmp_path / "ooo.mcap"
    imu, _ = make_file(p, n=n, imu_stamps=stamps.copy())
    for ts, variant in (("header", {}), ("header", {"index_types": IndexType.NONE})):
        make_file(p, n=n, imu_stamps=stamps.copy(), **variant)
        d = read_topic(p, "/imu", time_source=ts)
        assert (np.diff(d.t_ns) >= 0).all()
        running = np.maximum.accumulate(stamps)
        assert d.stats.out_of_order == int((stamps[1:] < running[:-1]).sum()) > 0
        assert d.stats.duplicates == int((np.diff(np.sort(stamps)) == 0).sum()) >= 1
        assert [g[1] for g in d.stats.gaps] == [1_002_500_000]
        order = np.argsort(stamps, kind="stable")
        np.testing.assert_array_equal(d.columns["angular_velocity"], imu["angular_velocity"][order])
        np.testing.assert_array_equal(d.columns["stamp_ns"], stamps[order])
    # log time is in order in the file
    d = read_topic(p, "/imu", time_source="log")
    assert d.stats.out_of_order == 0


def _complete_chunk_counts(path: Path, channel_topic: str) -> list[tuple[int, int]]:
    """(end offset of each Chunk record, messages of the topic in it), by the mcap library."""
    from mcap.records import Channel as McapChannel
    from mcap.records import Chunk, Message
    from mcap.stream_reader import StreamReader, breakup_chunk

    out = []
    with open(path, "rb") as fh:
        reader = StreamReader(fh, emit_chunks=True)
        cid = None
        for rec in reader.records:
            if isinstance(rec, Chunk):
                inner = breakup_chunk(rec)
                for r in inner:
                    if isinstance(r, McapChannel) and r.topic == channel_topic:
                        cid = r.id
                n = sum(1 for r in inner if isinstance(r, Message) and r.channel_id == cid)
                out.append((reader._stream.count, n))
    return out


@pytest.mark.parametrize("index", ["indexed", "no_index"])
def test_truncation_at_every_tenth(tmp_path: Path, index: str) -> None:
    src = tmp_path / "src.mcap"
    imu, _ = make_file(src, n=3000, **({} if index == "indexed" else VARIANTS["no_index"]))
    chunks = _complete_chunk_counts(src, "/imu")
    assert len(chunks) > 5 and sum(n for _, n in chunks) == 3000
    data = src.read_bytes()
    cut_file = tmp_path / "cut.mcap"
    for tenth in range(10):
        cut = len(data) * tenth // 10
        cut_file.write_bytes(data[:cut])
        try:
            d = read_topic(cut_file, "/imu")
        except McapIngestError as exc:
            assert str(cut_file) in str(exc)
            assert cut < chunks[0][0], f"chunks were complete at cut {cut} but nothing salvaged"
            continue
        expected = sum(n for end, n in chunks if end <= cut)
        assert d.stats.messages_read == expected, (tenth, cut)
        assert d.stats.truncated and d.stats.stopped_at_offset is not None
        assert d.stats.stopped_at_offset <= cut
        idx = np.searchsorted(imu["stamp_ns"], d.t_ns)
        np.testing.assert_array_equal(imu["stamp_ns"][idx], d.t_ns)  # no invented rows
        for k in imu:
            np.testing.assert_array_equal(d.columns[k], imu[k][idx], err_msg=k)


def test_truncation_unchunked_and_random_cuts(tmp_path: Path) -> None:
    src = tmp_path / "u.mcap"
    imu, _ = make_file(src, n=500, use_chunking=False)
    data = src.read_bytes()
    cut_file = tmp_path / "cut.mcap"
    rng = np.random.default_rng(0)
    last = -1
    for cut in [*sorted(rng.integers(0, len(data), 25).tolist()), len(data) - 3]:
        cut_file.write_bytes(data[:cut])
        try:
            d = read_topic(cut_file, "/imu")
        except McapIngestError:
            continue
        assert d.stats.truncated
        assert d.stats.messages_read >= last  # more file, never fewer messages
        last = d.stats.messages_read
        np.testing.assert_array_equal(
            d.columns["orientation"], imu["orientation"][: d.stats.messages_read]
        )
    assert last == 500  # cutting the footer only loses nothing


@pytest.mark.parametrize("compression", ["none", "zstd"])
@pytest.mark.parametrize("index", ["indexed", "msg_index_only", "no_index"])
def test_flipped_byte_in_chunk(tmp_path: Path, compression: str, index: str) -> None:
    p = tmp_path / "bad.mcap"
    imu, _ = make_file(p, compression=compression, **VARIANTS[index])
    n_bad = _flip_middle_of_chunk_1(p)
    d = read_topic(p, "/imu")
    assert d.stats.crc_failures == 1 and d.stats.chunks_dropped == 1
    assert d.stats.messages_read == 3000 - n_bad
    if index == "no_index":
        assert d.stats.messages_dropped == 0  # not countable without a MessageIndex
    else:
        assert d.stats.messages_dropped == n_bad
    assert not d.stats.truncated
    idx = np.searchsorted(imu["stamp_ns"], d.t_ns)
    np.testing.assert_array_equal(d.columns["orientation"], imu["orientation"][idx])
    assert d.stats.gaps  # the hole shows up as a gap


# ------------------------------------------------------------ declared sizes that lie
HUGE = [2**32, 2**40, 2**63]
# Fields of the summary: the chunks themselves are intact, so everything must be read.
SUMMARY_FIELDS = ["ci_start", "ci_length", "ci_mi_offset", "ci_mi_length", "ci_csize"]
SUMMARY_FIELDS += ["ci_usize", "stat_count"]
# Fields of one chunk record: at most that chunk is lost.
CHUNK_FIELDS = ["chunk_usize", "chunk_records_length", "chunk_record_length"]


def _lie(src: Path, dst: Path, field: str, value: int, crc0: bool) -> None:
    """``src`` with the second occurrence of ``field`` (first if only one) set to ``value``."""
    data = bytearray(src.read_bytes())
    fields = size_fields(bytes(data))
    if field == "chunk_record_length":
        where = [at + 1 for at, op in records(bytes(data)) if op == 0x06]
    else:
        where = fields[field]
    set_u64(data, where[min(1, len(where) - 1)], value)
    if crc0:
        zero_summary_crc(data)
    dst.write_bytes(bytes(data))


def _read_bounded(path: Path) -> tuple[list, int]:
    """read_topic of both topics and inspect, with the traced peak allocation in bytes."""
    tracemalloc.start()
    try:
        got = [read_topic(path, "/imu"), read_topic(path, "/wheel"), inspect(path)]
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    return got, peak


@pytest.fixture(scope="module")
def lie_sources(tmp_path_factory) -> dict[str, tuple[Path, dict]]:
    d = tmp_path_factory.mktemp("lie")
    out = {}
    for variant in ("indexed", "lz4", "no_summary", "unchunked"):
        p = d / f"{variant}.mcap"
        imu, _ = make_file(p, **VARIANTS[variant])
        out[variant] = (p, imu)
    return out


# Undamaged, this read allocates about 3 MB (3000 Imu rows and 32 KiB chunks); the declared
# sizes below asked for 4 GB to 8 EB before they were checked.
PEAK_LIMIT = 64 << 20


@pytest.mark.parametrize("crc0", [False, True], ids=["crc", "crc0"])
@pytest.mark.parametrize("value", HUGE, ids=lambda v: f"2^{v.bit_length() - 1}")
@pytest.mark.parametrize("field", SUMMARY_FIELDS)
@pytest.mark.parametrize("variant", ["indexed", "lz4"])
def test_summary_size_lie_reads_everything_in_bounded_memory(
    tmp_path: Path, lie_sources, variant: str, field: str, value: int, crc0: bool
) -> None:
    # With the CRC on, the summary fails it; with CRC 0 (legal), the fields fail their bounds.
    # Either way the summary is distrusted and the scan reads every (intact) chunk.
    src, imu = lie_sources[variant]
    p = tmp_path / "lie.mcap"
    _lie(src, p, field, value, crc0)
    (d, w, listing), peak = _read_bounded(p)
    assert peak < PEAK_LIMIT, f"{peak / 2**20:.0f} MiB traced"
    assert d.stats.messages_read == 3000 and d.stats.chunks_dropped == 0
    assert w.stats.messages_read == 750 and w.stats.chunks_dropped == 0
    assert_columns_equal(d.columns, imu)
    assert {r["topic"]: r["message_count"] for r in listing} == {"/imu": 3000, "/wheel": 750}


@pytest.mark.parametrize("crc0", [False, True], ids=["crc", "crc0"])
@pytest.mark.parametrize("value", HUGE, ids=lambda v: f"2^{v.bit_length() - 1}")
@pytest.mark.parametrize("field", CHUNK_FIELDS)
@pytest.mark.parametrize("variant", ["indexed", "lz4", "no_summary"])
def test_chunk_size_lie_drops_at_most_that_chunk_in_bounded_memory(
    tmp_path: Path, lie_sources, variant: str, field: str, value: int, crc0: bool
) -> None:
    src, imu = lie_sources[variant]
    p = tmp_path / "lie.mcap"
    _lie(src, p, field, value, crc0)
    (d, w, _), peak = _read_bounded(p)
    assert peak < PEAK_LIMIT, f"{peak / 2**20:.0f} MiB traced"
    for got, n in ((d, 3000), (w, 750)):
        s = got.stats
        if field == "chunk_record_length" and variant == "no_summary":
            # The scan cannot find the records after a chunk whose length lies: it stops
            # there, says where, and keeps what came before.
            assert s.truncated and s.stopped_at_offset is not None
            assert 0 < s.stopped_at_offset < p.stat().st_size
            assert s.messages_read < n
        else:
            assert s.chunks_dropped <= 1 and s.messages_read < n + 1
            assert s.messages_read + s.messages_dropped == n or variant == "no_summary"
    # what is read is what was written (CRC-verified rows: never invented)
    idx = np.searchsorted(imu["stamp_ns"], d.t_ns)
    np.testing.assert_array_equal(imu["stamp_ns"][idx], d.t_ns)
    np.testing.assert_array_equal(d.columns["angular_velocity"], imu["angular_velocity"][idx])


def test_unchunked_statistics_lie_is_not_allocated(tmp_path: Path, lie_sources) -> None:
    # An unchunked log's Statistics count sizes the columns up front; 2^40 rows of Imu would be
    # 300 TB. The count is bounded by what the file can hold, so the columns grow instead.
    src, imu = lie_sources["unchunked"]
    p = tmp_path / "lie.mcap"
    _lie(src, p, "stat_count", 2**40, crc0=True)
    (d, _, _), peak = _read_bounded(p)
    assert peak < PEAK_LIMIT
    assert d.stats.messages_read == 3000
    assert_columns_equal(d.columns, imu)


_RSS_CHILD = """
import resource, sys
from pipeline.io.mcap import McapIngestError, inspect, read_topic
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
for p in sys.argv[1:]:
    try:
        read_topic(p, "/imu")
        inspect(p)
    except McapIngestError as exc:
        assert p in str(exc), exc
print((resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base) * 1024)
"""


def test_size_lies_peak_rss_bounded(tmp_path: Path, lie_sources) -> None:
    # tracemalloc misses allocations made in C (zstd, lz4 buffers, numpy via its own hooks is
    # traced, the C libraries are not): the process's peak resident size catches all of them.
    paths = []
    for variant in ("indexed", "lz4", "no_summary"):
        src, _ = lie_sources[variant]
        for field in [*SUMMARY_FIELDS, *CHUNK_FIELDS]:
            if variant == "no_summary" and field in SUMMARY_FIELDS:
                continue
            for value in HUGE:
                for crc0 in (False, True):
                    p = tmp_path / f"{variant}-{field}-{value.bit_length()}-{crc0}.mcap"
                    _lie(src, p, field, value, crc0)
                    paths.append(str(p))
    out = subprocess.run(
        [sys.executable, "-c", _RSS_CHILD, *paths],
        capture_output=True,
        text=True,
        check=True,
        cwd=Path(__file__).resolve().parents[1],
    )
    grew = int(out.stdout.strip())
    assert grew < 300 << 20, f"peak RSS grew by {grew / 2**20:.0f} MiB over {len(paths)} logs"


@pytest.mark.parametrize("index", ["indexed", "no_index"])
def test_damaged_compression_name_drops_only_that_chunk(tmp_path: Path, index: str) -> None:
    """A chunk whose compression field no longer names a codec is dropped and counted; the
    chunks around it are salvaged (one bad byte must not make the whole log unreadable)."""
    p = tmp_path / "bad.mcap"
    imu, _ = make_file(p, **VARIANTS[index])
    counts = _complete_chunk_counts(p, "/imu")
    data = bytearray(p.read_bytes())
    at = data.index(b"zstd", counts[0][0])  # the second chunk's compression field
    assert at < counts[1][0]
    data[at + 1] = ord("X")
    p.write_bytes(bytes(data))
    d = read_topic(p, "/imu")
    assert d.stats.chunks_dropped == 1 and d.stats.crc_failures == 1
    assert d.stats.messages_read == 3000 - counts[1][1]
    assert d.stats.messages_dropped == (counts[1][1] if index == "indexed" else 0)
    idx = np.searchsorted(imu["stamp_ns"], d.t_ns)
    np.testing.assert_array_equal(d.columns["angular_velocity"], imu["angular_velocity"][idx])


def test_crc_not_validated_when_disabled(tmp_path: Path) -> None:
    p = tmp_path / "x.mcap"
    make_file(p, compression="none")
    with open(p, "rb") as fh:
        ci = SeekingReader(fh).get_summary().chunk_indexes[0]
    data = bytearray(p.read_bytes())
    data[ci.chunk_start_offset + ci.chunk_length - 20] ^= 0x01  # inside a float of the last msg
    p.write_bytes(bytes(data))
    d = read_topic(p, "/imu", validate_crcs=False)
    assert d.stats.crc_failures == 0 and not d.stats.crc_checked
    assert read_topic(p, "/imu").stats.crc_failures == 1


# ----------------------------------------------------------------------------- errors
def test_empty_file(tmp_path: Path) -> None:
    p = tmp_path / "empty.mcap"
    p.write_bytes(b"")
    with pytest.raises(McapIngestError, match=r"empty\.mcap: empty file"):
        read_topic(p, "/imu")


@pytest.mark.parametrize("seed", range(5))
def test_random_bytes(tmp_path: Path, seed: int) -> None:
    p = tmp_path / "noise.mcap"
    p.write_bytes(np.random.default_rng(seed).integers(0, 256, 5000, dtype=np.uint8).tobytes())
    with pytest.raises(McapIngestError, match="not an MCAP"):
        read_topic(p, "/imu")


def test_random_bytes_after_magic(tmp_path: Path) -> None:
    p = tmp_path / "noise.mcap"
    noise = np.random.default_rng(1).integers(0, 256, 5000, dtype=np.uint8).tobytes()
    p.write_bytes(b"\x89MCAP0\r\n" + noise)
    with pytest.raises(McapIngestError, match="topic not present"):
        read_topic(p, "/imu")


def test_missing_topic_lists_topics(tmp_path: Path) -> None:
    p = tmp_path / "x.mcap"
    make_file(p, n=100)
    with pytest.raises(McapIngestError, match=r"'/gps'.*/imu \[sensor_msgs/msg/Imu\].*/wheel"):
        read_topic(p, "/gps")
    with pytest.raises(McapIngestError, match="no topic with schema"):
        read_topic(p, schema_name="sensor_msgs/msg/NavSatFix")


def test_unknown_encoding_and_missing_schema(tmp_path: Path) -> None:
    p = tmp_path / "json.mcap"
    with open(p, "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="test")
        sid = w.register_schema("sensor_msgs/msg/Imu", "protobuf", b"")
        cid = w.register_channel("/imu", "protobuf", sid)
        w.add_message(cid, log_time=1, data=b"{}", publish_time=1)
        cid2 = w.register_channel("/noschema", "cdr", 0)
        w.add_message(cid2, log_time=1, data=b"\x00\x01\x00\x00", publish_time=1)
        sid3 = w.register_schema("sensor_msgs/msg/Imu", "ros2msg", b"")
        cid3 = w.register_channel("/json_ros2msg", "json", sid3)
        w.add_message(cid3, log_time=1, data=b"{}", publish_time=1)
        w.finish()
    with pytest.raises(McapIngestError, match="message encoding 'protobuf' is not supported"):
        read_topic(p, "/imu")
    with pytest.raises(McapIngestError, match="schema not found"):
        read_topic(p, "/noschema")
    with pytest.raises(McapIngestError, match="schema encoding 'ros2msg' is not supported"):
        read_topic(p, "/json_ros2msg")


def test_header_time_needs_header(tmp_path: Path) -> None:
    p = tmp_path / "f.mcap"
    rows = cdr.encode("std_msgs/msg/Float64", data=np.array([1.0, 2.0]))
    write_ros2_mcap(p, [Channel("/speed", "std_msgs/msg/Float64", rows, np.array([10, 20]))])
    with pytest.raises(McapIngestError, match="time_source='log'"):
        read_topic(p, "/speed")
    d = read_topic(p, "/speed", time_source="log")
    np.testing.assert_array_equal(d.t_ns, [10, 20])
    np.testing.assert_array_equal(d.columns["data"], [1.0, 2.0])


# ----------------------------------------------------------------------------- inspect
@pytest.mark.parametrize("variant", ["indexed", "no_summary", "unchunked"])
def test_inspect(tmp_path: Path, variant: str) -> None:
    p = tmp_path / "x.mcap"
    make_file(p, n=2000, **VARIANTS[variant])
    info = {r["topic"]: r for r in inspect(p)}
    assert info["/imu"]["message_count"] == 2000 and info["/wheel"]["message_count"] == 500
    assert info["/imu"]["schema"] == IMU
    assert info["/imu"]["rate_hz"] == pytest.approx(400.0)
    assert info["/wheel"]["rate_hz"] == pytest.approx(100.0)
    assert info["/imu"]["t_start_ns"] == T0 + 100
    assert os.path.getsize(p) > 0


def test_inspect_cut_off_log_reads_times_from_the_message_indexes(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A recorder that lost power leaves no summary, but a MessageIndex after every chunk: the
    # listing must count what the complete chunks hold without decompressing each of them.
    from pipeline.io.mcap import records

    src = tmp_path / "src.mcap"
    make_file(src, n=3000)
    cut = src.stat().st_size * 7 // 10
    p = tmp_path / "cut.mcap"
    p.write_bytes(src.read_bytes()[:cut])
    imu_chunks = _complete_chunk_counts(src, "/imu")
    wheel_chunks = _complete_chunk_counts(src, "/wheel")
    inflated = []
    real = records._Inflater.__call__
    monkeypatch.setattr(records._Inflater, "__call__", lambda *a: inflated.append(1) or real(*a))
    info = {r["topic"]: r for r in inspect(p)}
    assert info["/imu"]["message_count"] == sum(n for end, n in imu_chunks if end <= cut)
    assert info["/wheel"]["message_count"] == sum(n for end, n in wheel_chunks if end <= cut)
    assert info["/imu"]["t_start_ns"] == T0 + 100
    assert info["/imu"]["rate_hz"] == pytest.approx(400.0, rel=1e-3)
    complete = sum(1 for end, _ in imu_chunks if end <= cut)
    assert complete > 10 and len(inflated) <= 2  # the first chunk (channels), the cut one
    # Equal to what decoding every message says.
    assert info["/imu"]["message_count"] == read_topic(p, "/imu").stats.messages_read


# ----------------------------------------------------------------------------- fields / memory
IMU_FIELDS = ["stamp_ns", "angular_velocity", "linear_acceleration"]


def _capacity(a: np.ndarray) -> int:
    """Rows of the allocation behind ``a`` (catches over-reserved, doubled buffers)."""
    while isinstance(a.base, np.ndarray):
        a = a.base
    return a.shape[0]


@pytest.mark.parametrize(
    "variant", ["indexed", "no_stats", "no_index", "unchunked", "msg_index_only", "lz4"]
)
def test_fields_selects_columns(tmp_path: Path, variant: str) -> None:
    opts = {"no_stats": {"use_statistics": False}}.get(variant, VARIANTS.get(variant, {}))
    p = tmp_path / f"{variant}.mcap"
    imu, _ = make_file(p, n=3000, **opts)
    full = read_topic(p, "/imu")
    d = read_topic(p, "/imu", fields=IMU_FIELDS)
    assert list(d.columns) == IMU_FIELDS
    assert_columns_equal(d.columns, {k: imu[k] for k in IMU_FIELDS})
    np.testing.assert_array_equal(d.t_ns, imu["stamp_ns"])
    assert d.stats == full.stats
    # log time and the time source column are added as needed
    d2 = read_topic(p, "/imu", fields=["angular_velocity"], time_source="log")
    assert set(d2.columns) == {"angular_velocity", "log_time_ns"}
    np.testing.assert_array_equal(d2.t_ns, imu["stamp_ns"] + 100)
    d3 = read_topic(p, "/imu", fields=["log_time_ns", "orientation"])
    assert set(d3.columns) == {"stamp_ns", "log_time_ns", "orientation"}
    assert_columns_equal(d3.columns, {"orientation": imu["orientation"]})
    if variant in ("indexed", "no_stats", "lz4"):
        # count known (statistics or MessageIndex records): allocated once, exactly
        for k in IMU_FIELDS:
            assert _capacity(d.columns[k]) == 3000, k
    with pytest.raises(McapIngestError, match="no column"):
        read_topic(p, "/imu", fields=["angular_velocity", "nope"])


def test_fields_generic_fallback(tmp_path: Path) -> None:
    """Big-endian payloads go through the generic decoder; fields still select."""
    n = 50
    imu = imu_columns(n)
    rows = cdr.encode(IMU, frame_id="imu", **imu)
    be = []
    for i in range(n):  # byte-swap every field by hand: CDR_BE encapsulation 00 00
        r = bytearray(rows[i].tobytes())
        r[1] = 0
        r[4:8] = r[4:8][::-1]
        r[8:12] = r[8:12][::-1]
        r[12:16] = r[12:16][::-1]
        for o in range(20, len(r), 8):  # frame "imu": L = 4, floats at 4 + align8(16)
            r[o : o + 8] = r[o : o + 8][::-1]
        be.append(bytes(r))
    p = tmp_path / "g.mcap"
    write_ros2_mcap(p, [Channel("/imu", IMU, be, imu["stamp_ns"])])
    d = read_topic(p, "/imu", fields=["angular_velocity"])
    assert set(d.columns) == {"angular_velocity", "stamp_ns"} and not d.stats.fast_path
    np.testing.assert_array_equal(d.columns["angular_velocity"], imu["angular_velocity"])
    np.testing.assert_array_equal(d.t_ns, imu["stamp_ns"])


def test_gap_of_two_seconds_reported(tmp_path: Path) -> None:
    t = T0 + np.arange(3000, dtype=np.int64) * 10_000_000  # 100 Hz, 30 s
    hole = (t > T0 + 5_000_000_000) & (t < T0 + 7_000_000_000)  # drop (5 s, 7 s)
    t = t[~hole]
    rows = cdr.encode(WHEEL, frame_id="w", stamp_ns=t, count=np.arange(len(t), dtype=np.uint32))
    for opts in ({}, {"index_types": IndexType.NONE}):
        p = tmp_path / "gap.mcap"
        write_ros2_mcap(p, [Channel("/w", WHEEL, rows, t)], chunk_size=4096, **opts)
        d = read_topic(p, "/w", fields=["count"])
        assert d.stats.gaps == [(T0 + 5_000_000_000, 2_000_000_000)]
        assert d.stats.messages_read == 3000 - 199 and d.stats.out_of_order == 0
        assert d.stats.duplicates == 0


def test_navsatfix_status_exposed(tmp_path: Path) -> None:
    from pipeline.io.geodesy import fixes_to_enu

    n = 20
    status = np.zeros(n, np.int8)
    status[[0, 7]] = -1  # STATUS_NO_FIX
    status[10:] = 2  # GBAS
    lat = 37.8719 + np.arange(n) * 1e-5
    cols = {
        "stamp_ns": T0 + np.arange(n, dtype=np.int64) * 100_000_000,
        "status": status,
        "service": np.full(n, 1, np.uint16),
        "latitude": lat,
        "longitude": np.full(n, -122.2585),
        "altitude": np.full(n, 50.0),
    }
    name = "sensor_msgs/msg/NavSatFix"
    p = tmp_path / "gps.mcap"
    write_ros2_mcap(
        p, [Channel("/fix", name, cdr.encode(name, frame_id="gps", **cols), cols["stamp_ns"])]
    )
    d = read_topic(p, "/fix", fields=["status", "latitude", "longitude", "altitude"])
    np.testing.assert_array_equal(d.columns["status"], status)
    assert d.columns["status"].dtype == np.int8
    c = d.columns
    enu, ok, origin = fixes_to_enu(c["latitude"], c["longitude"], c["altitude"], c["status"])
    assert ok.sum() == n - 2 and origin[0] == lat[1]
    assert enu[-1, 1] == pytest.approx((lat[-1] - lat[1]) * 111_000, rel=0.01)


# ----------------------------------------------------------------------------- JSON channels
def _write_json_mcap(path: Path, topics: dict[str, tuple[str, list[dict], np.ndarray]]) -> None:
    import json

    with open(path, "wb") as fh:
        w = Writer(fh, chunk_size=2048)
        w.start(profile="", library="test")
        for topic, (schema, msgs, log) in topics.items():
            sid = w.register_schema(schema, "jsonschema", json.dumps({"type": "object"}).encode())
            cid = w.register_channel(topic, "json", sid)
            for m, t in zip(msgs, log.tolist(), strict=True):
                w.add_message(cid, log_time=t, data=json.dumps(m).encode(), publish_time=t)
        w.finish()


@pytest.mark.parametrize("nsec_key", ["nanosec", "nsec"])
def test_json_imu_and_speed(tmp_path: Path, nsec_key: str) -> None:
    n = 300
    imu = imu_columns(n)
    stamps = imu["stamp_ns"].copy()
    stamps[[10, 11]] = stamps[[11, 10]]  # one swap: out of order
    stamps[200:] += 1_000_000_000  # a 1 s gap
    imu["stamp_ns"] = stamps
    msgs = []
    for i in range(n):
        sec, ns = divmod(int(stamps[i]), 10**9)
        av, la = imu["angular_velocity"][i], imu["linear_acceleration"][i]
        msgs.append(
            {
                "header": {"stamp": {"sec": sec, nsec_key: ns}, "frame_id": "imu_link"},
                "orientation": dict(zip("xyzw", imu["orientation"][i].tolist(), strict=True)),
                "angular_velocity": dict(zip("xyz", av.tolist(), strict=True)),
                "linear_acceleration": dict(zip("xyz", la.tolist(), strict=True)),
                "orientation_covariance": imu["orientation_covariance"][i].tolist(),
            }
        )
    log_imu = np.sort(stamps) + 100  # recorder order; the header stamps are out of order
    speed = np.linspace(0, 12, 100)
    log_s = T0 + np.arange(100, dtype=np.int64) * 10_000_000
    p = tmp_path / "json.mcap"
    _write_json_mcap(
        p,
        {
            "/imu": ("sensor_msgs/msg/Imu", msgs, log_imu),
            "/speed": ("motonav/Speed", [{"speed": float(v)} for v in speed], log_s),
        },
    )
    d = read_topic(p, "/imu")
    order = np.argsort(stamps, kind="stable")
    for k in ("stamp_ns", "orientation", "angular_velocity", "linear_acceleration"):
        np.testing.assert_array_equal(d.columns[k], imu[k][order], err_msg=k)
    np.testing.assert_array_equal(
        d.columns["orientation_covariance"], imu["orientation_covariance"][order]
    )
    assert np.isnan(d.columns["angular_velocity_covariance"]).all()  # absent in the JSON
    assert d.columns["angular_velocity"].dtype == np.float64
    # stats counted exactly as for the CDR version of the same stream
    q = tmp_path / "cdr.mcap"
    write_ros2_mcap(q, [Channel("/imu", IMU, cdr.encode(IMU, **imu), log_imu)])
    ref = read_topic(q, "/imu")
    for attr in ("messages_read", "out_of_order", "duplicates", "gaps", "crc_checked"):
        assert getattr(d.stats, attr) == getattr(ref.stats, attr), attr
    assert d.stats.out_of_order == 1 and len(d.stats.gaps) == 1
    assert not d.stats.fast_path
    sub = read_topic(p, "/imu", fields=["angular_velocity"])
    assert set(sub.columns) == {"angular_velocity", "stamp_ns"}
    # speed: a lone number field, exposed as "data" (like std_msgs/Float64) and as "speed"
    s = read_topic(p, "/speed", time_source="log")
    np.testing.assert_array_equal(s.columns["data"], speed)
    np.testing.assert_array_equal(s.columns["speed"], speed)
    np.testing.assert_array_equal(s.t_ns, log_s)
    with pytest.raises(McapIngestError, match="no header stamp"):
        read_topic(p, "/speed")
    with pytest.raises(McapIngestError, match="no column"):
        read_topic(p, "/speed", time_source="log", fields=["velocity"])


def test_json_float64_with_data_and_bad_json(tmp_path: Path) -> None:
    p = tmp_path / "f.mcap"
    log = np.array([1, 2, 3], np.int64)
    _write_json_mcap(
        p, {"/v": ("std_msgs/msg/Float64", [{"data": 1.5}, {"data": 2}, {"data": -3.0}], log)}
    )
    d = read_topic(p, "/v", time_source="log")
    np.testing.assert_array_equal(d.columns["data"], [1.5, 2.0, -3.0])
    with open(p, "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="test")
        sid = w.register_schema("std_msgs/msg/Float64", "jsonschema", b"{}")
        cid = w.register_channel("/v", "json", sid)
        w.add_message(cid, log_time=1, data=b"{not json", publish_time=1)
        w.finish()
    with pytest.raises(McapIngestError, match="not valid JSON"):
        read_topic(p, "/v", time_source="log")


def _records(lengths: list[int], cids: list[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """A chunk's records: Message records with these record lengths; their offsets."""
    out, pos = bytearray(), []
    for i, ln in enumerate(lengths):
        pos.append(len(out))
        cid = cids[i] if cids else 1
        out += struct.pack("<BQHIQQ", 0x05, ln, cid, i, i, i) + bytes(ln - 22)
    return np.frombuffer(bytes(out), np.uint8), np.array(pos, np.int64)


def _poke(u8: np.ndarray, at: list[int], length: int) -> np.ndarray:
    """A copy of ``u8`` with a Message opcode and record ``length`` written at each of ``at``."""
    out = u8.copy()
    for a in at:
        out[a : a + 9] = np.frombuffer(struct.pack("<BQ", 0x05, length), np.uint8)
    return out


def test_scan_message_positions_checks_every_record() -> None:
    # The index check is the guard against decoding a message twice or reading garbage: each
    # kind of bad index must be refused, on the equal-spacing shortcut and the general path.
    from pipeline.io.mcap.records import (
        _INDEX_BAD,
        _INDEX_OK,
        _INDEX_UNSORTED,
        _scan_message_positions,
    )

    u8, pos = _records([60] * 8)
    status, stride, cid, length, head = _scan_message_positions(u8, pos)
    assert (status, stride, cid, length) == (_INDEX_OK, 69, 1, 60) and head.shape == (8, 31)
    # Equally spaced, each a valid Message header, but closer than a record: they overlap.
    fake = _poke(u8, [10, 20, 30], 60)
    assert _scan_message_positions(fake, np.array([0, 10, 20, 30]))[0] == _INDEX_BAD
    # Equally spaced, the last record running past the buffer.
    assert _scan_message_positions(u8[:-1], pos)[0] == _INDEX_BAD
    # A position not at a Message opcode.
    assert _scan_message_positions(u8, pos + 1)[0] == _INDEX_BAD
    # Two entries at one record, and an order that is not increasing.
    assert _scan_message_positions(u8, np.r_[pos[:3], pos[2:]])[0] == _INDEX_UNSORTED
    assert _scan_message_positions(u8, pos[::-1].copy())[0] == _INDEX_UNSORTED
    # Mixed lengths and channels (the general path): fine, and refused when one overlaps.
    u8, pos = _records([60, 40, 60, 90, 22], cids=[1, 2, 1, 1, 2])
    status, stride, cid, length, _ = _scan_message_positions(u8, pos)
    assert (status, stride, cid, length) == (_INDEX_OK, 0, -1, -1)
    inside = int(pos[1]) + 20  # a valid-looking header inside record 1 (40 bytes long)
    bad = pos.copy()
    bad[2] = inside
    assert _scan_message_positions(_poke(u8, [inside], 22), bad)[0] == _INDEX_BAD
    # A record length too short for the Message fields, on either path.
    u8, pos = _records([60] * 3)
    assert _scan_message_positions(_poke(u8, [int(pos[1])], 21), pos)[0] == _INDEX_BAD
    u8, pos = _records([60, 40, 30])
    assert _scan_message_positions(_poke(u8, [int(pos[1])], 21), pos)[0] == _INDEX_BAD
