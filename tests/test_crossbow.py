"""Crossbow IMU300CC decoder: doc example, round trip, fault injection, timer, properties."""

from __future__ import annotations

import numpy as np
import pytest
from _crossbow_reference import reference_parse, timer_median
from _fuzz import fuzz_examples
from hypothesis import example, given, settings
from hypothesis import strategies as st

from pipeline.io.crossbow import (
    G0,
    CrossbowError,
    decode_crossbow,
    encode_crossbow,
    quantise_accel,
    quantise_rates,
    quantise_temperature,
    read_crossbow,
    timer_for_times,
)

DOC_EXAMPLE = bytes.fromhex("ff0100ff0003e82aabd555000008" + "00fff0e1")


def _packets(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    # Small signals around zero put many 0xFF bytes inside the data, as in a real capture.
    g = rng.normal(0, 40, (n, 3)).astype(np.int16)
    a = np.column_stack([rng.normal(0, 60, (n, 2)), rng.normal(-10923, 60, n)]).astype(np.int16)
    temp = rng.integers(1900, 2200, n).astype(np.uint16)
    timer = timer_for_times(np.arange(n) * 0.01)
    return g, a, temp, timer


def _split(g, a, temp, timer) -> list[bytes]:
    raw = encode_crossbow(g, a, temp, timer)
    return [raw[i : i + 18] for i in range(0, len(raw), 18)]


# ------------------------------------------------------------------------------------------
# Reference-doc example (verified by hand first: checksum Σ bytes 1..16 = 1505 = 5·256 + 0xE1)
# ------------------------------------------------------------------------------------------


def test_doc_example_checksum_independently() -> None:
    assert sum(DOC_EXAMPLE[1:17]) % 256 == 0xE1 == DOC_EXAMPLE[17]
    words = np.frombuffer(DOC_EXAMPLE[1:13], ">i2")
    assert words.tolist() == [256, -256, 1000, 10923, -10923, 0]
    assert DOC_EXAMPLE[3] == 0xFF and DOC_EXAMPLE[15] == 0xFF  # 0xFF inside the data


def test_doc_example_decodes_to_listed_values() -> None:
    cap = decode_crossbow(DOC_EXAMPLE)
    assert len(cap) == 1 and cap.byte_offset.tolist() == [0]
    np.testing.assert_allclose(np.rad2deg(cap.gyro[0]), [1.1719, -1.1719, 4.5776], atol=5e-5)
    np.testing.assert_allclose(cap.accel[0] / G0, [1.0, -1.0, 0.0], atol=5e-5)
    assert cap.temperature_c[0] == pytest.approx(49.995, abs=1e-9)
    assert int(cap.timer_raw[0]) == 0xFFF0
    assert cap.stats.packets_ok == 1 and cap.stats.bytes_skipped == 0


def test_doc_example_with_divisor_32767_and_voltage_mode() -> None:
    cap = decode_crossbow(DOC_EXAMPLE, divisor=32767)
    assert np.rad2deg(cap.gyro[0, 0]) == pytest.approx(256 * 150 / 32767)
    v = decode_crossbow(DOC_EXAMPLE, mode="voltage")
    assert v.gyro is None and v.accel is None
    np.testing.assert_allclose(v.volts[0], np.array([256, 65280, 1000, 10923, 54613, 0]) * 5 / 4096)
    with pytest.raises(ValueError):
        decode_crossbow(DOC_EXAMPLE, divisor=1000)


# ------------------------------------------------------------------------------------------
# Round trip
# ------------------------------------------------------------------------------------------


def test_encode_decode_round_trip_within_one_lsb() -> None:
    rng = np.random.default_rng(3)
    n = 5000
    t = np.arange(n) * 0.01
    w = rng.uniform(-2.5, 2.5, (n, 3))  # rad/s, within ±150 °/s
    f = rng.uniform(-25, 25, (n, 3))  # m/s², within ±3 g
    tc = rng.uniform(-10, 60, n)
    raw = encode_crossbow(
        quantise_rates(w), quantise_accel(f), quantise_temperature(tc), timer_for_times(t)
    )
    cap = decode_crossbow(raw)
    assert len(cap) == n and cap.stats.bytes_skipped == 0 and cap.stats.resyncs == 0
    lsb_w = np.deg2rad(150 / 32768)
    lsb_f = 3 / 32768 * G0
    assert np.max(np.abs(cap.gyro - w)) <= 0.5 * lsb_w + 1e-12
    assert np.max(np.abs(cap.accel - f)) <= 0.5 * lsb_f + 1e-12
    assert np.max(np.abs(cap.temperature_c - tc)) <= 5 / 4096 * 44.44
    assert np.max(np.abs(cap.t_ns - np.rint(t * 1e9))) <= 0.79e3  # one tick
    assert cap.stats.gaps == []


def test_quantise_saturates() -> None:
    assert quantise_rates(np.array([100.0, -100.0])).tolist() == [32767, -32768]
    assert quantise_accel(np.array([1e3, -1e3])).tolist() == [32767, -32768]


# ------------------------------------------------------------------------------------------
# Fault injection: only intact packets survive, with their original values
# ------------------------------------------------------------------------------------------


def _assemble(pieces: list[tuple[bytes, int | None]]) -> tuple[bytes, dict[int, int]]:
    """Join pieces; map new byte offset → original index for pieces that are intact packets."""
    out, where, pos = [], {}, 0
    for chunk, idx in pieces:
        if idx is not None:
            where[pos] = idx
        out.append(chunk)
        pos += len(chunk)
    return b"".join(out), where


def _check_exact(
    data: bytes, where: dict[int, int], g, a, tolerated: dict[int, int] | None = None
) -> object:
    """Decoded packets are exactly the intact ones, with the original values.

    ``tolerated``: damaged packets that may still decode (lost checksum / timer-low byte, see
    the decoder's docstring); if they do, their gyro/accel values must be the originals, and
    the packet they borrowed their last byte from (17 bytes on) may be lost.
    """
    tolerated = tolerated or {}
    cap = decode_crossbow(data)
    got = cap.byte_offset.tolist()
    extra = set(got) - set(where)
    displaced = {t + 17 for t in extra}
    missing = set(where) - set(got)
    assert extra <= set(tolerated) and missing <= displaced, (extra, missing)
    assert cap.stats.packets_ok == len(where) + len(extra) - len(missing)
    both = {**where, **tolerated}
    idx = np.array([both[o] for o in got], dtype=np.int64)
    ref = decode_crossbow(
        encode_crossbow(
            g[idx], a[idx], np.zeros(idx.size, np.uint16), np.zeros(idx.size, np.uint16)
        )
    )
    np.testing.assert_array_equal(cap.gyro, ref.gyro)
    np.testing.assert_array_equal(cap.accel, ref.accel)
    assert got == reference_parse(data)
    return cap


JUNK = [b"C", b"H", b"R", b"DMU-6X Version 2.0$", b"\xff", b"\xff\xff\x00"]


@pytest.mark.parametrize("seed", range(6))
def test_garbage_between_packets(seed: int) -> None:
    g, a, temp, timer = _packets(600, seed)
    pk = _split(g, a, temp, timer)
    rng = np.random.default_rng(100 + seed)
    pieces: list[tuple[bytes, int | None]] = []
    for i, p in enumerate(pk):
        if rng.random() < 0.15:
            if rng.random() < 0.5:
                junk = JUNK[rng.integers(len(JUNK))]
            else:
                junk = rng.integers(0, 256, rng.integers(1, 30), dtype=np.uint8).tobytes()
            pieces.append((junk, None))
        pieces.append((p, i))
    data, where = _assemble(pieces)
    _check_exact(data, where, g, a)
    cap = decode_crossbow(data)
    if any(j == JUNK[3] for j, i in pieces if i is None):
        assert any(t == "DMU-6X Version 2.0$" for _, t in cap.stats.ascii_runs)


@pytest.mark.parametrize("seed", range(6))
def test_deleted_and_flipped_bytes(seed: int) -> None:
    g, a, temp, timer = _packets(600, seed)
    pk = _split(g, a, temp, timer)
    rng = np.random.default_rng(200 + seed)
    pieces: list[tuple[bytes, int | None]] = []
    for i, p in enumerate(pk):
        r = rng.random()
        if r < 0.08:  # delete one byte: packet is lost
            k = int(rng.integers(18))
            pieces.append((p[:k] + p[k + 1 :], -1 - i if k >= 16 else None))
        elif r < 0.16:  # flip one bit: packet is lost (any single-byte change breaks the sum)
            q = bytearray(p)
            q[rng.integers(18)] ^= 1 << int(rng.integers(8))
            pieces.append((bytes(q), None))
        else:
            pieces.append((p, i))
    data, where = _assemble([(c, i if i is None or i >= 0 else None) for c, i in pieces])
    _, tol = _assemble([(c, -1 - i if i is not None and i < 0 else None) for c, i in pieces])
    _check_exact(data, where, g, a, tol)


def test_truncation_at_each_tenth() -> None:
    g, a, temp, timer = _packets(300, 9)
    raw = encode_crossbow(g, a, temp, timer)
    for k in range(1, 11):
        cut = len(raw) * k // 10 - (7 if k < 10 else 0)
        data = raw[:cut]
        where = {o: o // 18 for o in range(0, cut - 17, 18)}
        _check_exact(data, where, g, a)
        cap = decode_crossbow(data)
        assert cap.stats.trailing_partial_bytes == cut % 18
        assert cap.stats.bytes_skipped == 0


def test_never_raises_on_tiny_or_empty_buffers() -> None:
    for data in [b"", b"\xff", DOC_EXAMPLE[:17], b"\xff" * 40, bytes(100)]:
        cap = decode_crossbow(data)
        assert len(cap) == 0
    cap = decode_crossbow(np.frombuffer(DOC_EXAMPLE, np.uint8))
    assert len(cap) == 1


def test_read_crossbow_errors_name_file(tmp_path) -> None:
    p = tmp_path / "empty.bin"
    p.write_bytes(b"")
    with pytest.raises(CrossbowError, match=r"empty\.bin.*offset 0"):
        read_crossbow(p)
    q = tmp_path / "junk.bin"
    q.write_bytes(b"DMU-6X Version 2.0$" + b"\xff" * 50)
    with pytest.raises(CrossbowError, match=r"junk\.bin.*bytes 0\.\.69"):
        read_crossbow(q)
    r = tmp_path / "ok.bin"
    r.write_bytes(b"C" + DOC_EXAMPLE * 3)
    cap = read_crossbow(r)
    assert len(cap) == 3 and cap.source == str(r) and cap.stats.bytes_skipped == 1


def test_isolated_false_positive_loses_to_chained_packet() -> None:
    g, a, temp, timer = _packets(10, 1)
    pk = _split(g, a, temp, timer)
    # A fake packet whose last 7 bytes overlap the first real packet: 11 bytes of junk
    # (0xFF + 10 bytes) chosen so the 18-byte window checksums.
    real = pk[0]
    body = bytearray(b"\xff" + bytes(range(1, 11)) + real[:7])
    body[10] = (body[17] - sum(body[1:10]) - sum(body[11:17])) % 256
    assert (sum(body[1:17]) & 0xFF) == body[17]
    data = bytes(body[:11]) + b"".join(pk)
    cap = decode_crossbow(data)
    assert cap.byte_offset.tolist() == [11 + 18 * i for i in range(10)]
    assert cap.stats.false_positives_rejected == 1


# ------------------------------------------------------------------------------------------
# Time base
# ------------------------------------------------------------------------------------------


def test_timer_unwrap_over_many_wraps() -> None:
    n = 20_000
    t = np.arange(n) * 0.0123  # 12.3 ms spacing: a wrap every ~4 packets, ~4,700 wraps
    g, a, temp, _ = _packets(n, 4)
    cap = decode_crossbow(encode_crossbow(g, a, temp, timer_for_times(t, start=1234)))
    err = cap.t_ns - np.rint(t * 1e9)
    assert np.max(np.abs(err)) <= 0.79e3  # ≤ one tick, no drift
    assert cap.stats.gaps == []


def test_gap_from_lost_packets_and_custom_tick() -> None:
    n = 400
    t = np.arange(n) * 0.02  # 20 ms spacing
    g, a, temp, _ = _packets(n, 5)
    pk = _split(g, a, temp, timer_for_times(t, tick_s=1e-6))
    # Corrupt 5 consecutive packets (120 ms step > one 65.5 ms wrap) and drop 2 more entirely.
    bad = [bytes([p[0], p[1] ^ 1]) + p[2:] for p in pk[100:105]]
    # The 2 dropped packets leave no hole in the bytes; 3 × 20 ms is still below one wrap.
    data = b"".join(pk[:100] + bad + pk[105:200] + pk[202:])
    cap = decode_crossbow(data, tick_s=1e-6)
    assert len(cap) == n - 7
    keep = np.r_[0:100, 105:200, 202:n]
    np.testing.assert_allclose(cap.t_ns, np.rint(t[keep] * 1e9), atol=1e3)
    gaps = dict(cap.stats.gaps)
    assert gaps[round(t[105] * 1e9)] == 5
    assert gaps[round(t[202] * 1e9)] == 2
    assert cap.stats.resyncs == 1


# ------------------------------------------------------------------------------------------
# Properties
# ------------------------------------------------------------------------------------------


@settings(max_examples=fuzz_examples(200), deadline=None)
@given(st.binary(min_size=0, max_size=600))
def test_random_bytes_never_crash_and_packets_checksum(data: bytes) -> None:
    cap = decode_crossbow(data)
    for o in cap.byte_offset.tolist():
        assert data[o] == 0xFF and (sum(data[o + 1 : o + 17]) & 0xFF) == data[o + 17]
    ends = cap.byte_offset + 18
    assert np.all(cap.byte_offset[1:] >= ends[:-1])
    assert cap.byte_offset.tolist() == reference_parse(data)
    st_ = cap.stats
    assert st_.bytes_skipped + 18 * st_.packets_ok + st_.trailing_partial_bytes == len(data)


@settings(max_examples=fuzz_examples(150), deadline=None)
@given(
    st.integers(1, 40),
    st.integers(0, 2**32 - 1),
    st.lists(st.tuples(st.integers(0, 40), st.binary(min_size=1, max_size=25)), max_size=8),
)
# Found by long campaigns: junk after packet 0 starts a false positive that chains back to it
# (checksum and timer both pass by chance) and hid packet 1; junk before packet 7 ends a false
# positive starting in packet 6 that chains forwards. The timer step's closeness decides.
@example(36, 22019, [(1, b"\xff\x84\xb0\xe0")])
@example(21, 2125, [(7, b"\xd7\xdc\xec")])
@example(6, 20, [(4, b"\x00"), (5, b"\x7f")])  # packet 4 isolated, a false overlap chains on
@example(19, 80906, [(18, b"\x00"), (19, b"\xa7")])  # ... a false overlap ends the capture
@example(29, 56971068, [(1, b"\xff\x05\x1c!\x7f\x05\x1c!\x7f")])  # false one after packet 0
def test_valid_stream_with_insertions_keeps_all_packets(n, seed, inserts) -> None:
    g, a, temp, timer = _packets(n, seed)
    pk = _split(g, a, temp, timer)
    ins: dict[int, bytes] = {}
    for at, junk in inserts:
        ins[min(at, n)] = ins.get(min(at, n), b"") + junk
    pieces: list[tuple[bytes, int | None]] = []
    for i in range(n + 1):
        if i in ins:
            pieces.append((ins[i], None))
        if i < n:
            pieces.append((pk[i], i))
    data, where = _assemble(pieces)
    cap = decode_crossbow(data)
    got = set(cap.byte_offset.tolist())
    if timer_median(data) > 0:
        # Without a timer median (few packets, one chance pair among them: fewer than 90 % of
        # the pairs agree) links alone cannot tell a false positive chained backwards from the real
        # packet chained forwards, e.g. (3, 10502474, [(1, b"\xff\x89")]), or a lone packet
        # from a false one that ends the capture, (1, 18, [(1, b"[^a\x96\xc2\xff\xb2")]).
        # The module docstring names this risk.
        assert set(where) <= got
    assert cap.byte_offset.tolist() == reference_parse(data)
