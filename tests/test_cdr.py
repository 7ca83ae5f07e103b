"""Differential tests: our vectorised CDR codecs against mcap_ros2's reference implementation.

Floats are compared by bit pattern (NaN payloads, signed zeros, infinities, subnormals), so
"equal" here means bit-identical.
"""

from __future__ import annotations

import struct
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic

from pipeline.io.ros2 import cdr
from pipeline.io.ros2.msgs import SCHEMAS

NAMES = list(SCHEMAS)

# ---------------------------------------------------------------------------------- helpers
float_bits = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True, width=64).map(
        lambda f: struct.unpack("<Q", struct.pack("<d", f))[0]
    ),
    st.integers(0, 2**64 - 1),  # any bit pattern, incl. NaNs with payloads
    st.sampled_from([0, 1 << 63, 1, 0x7FF0000000000000, 0xFFF0000000000000, 0x7FF8000000000001]),
)
frame_ids = st.text(
    alphabet=st.characters(blacklist_categories=("Cs",), blacklist_characters="\x00"),
    min_size=0,
    max_size=40,
)


def _bits(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a)
    if a.dtype.kind == "f":
        return a.view(np.uint64)
    return a


@st.composite
def columns(draw: Any, name: str) -> dict[str, np.ndarray]:
    n = draw(st.integers(1, 4))
    out: dict[str, np.ndarray] = {}
    for key, (dt, shape) in cdr.columns_of(name).items():
        size = n * int(np.prod(shape, dtype=np.int64))
        if key == "stamp_ns":
            sec = draw(st.lists(st.integers(-(2**31), 2**31 - 1), min_size=n, max_size=n))
            nsec = draw(st.lists(st.integers(0, 999_999_999), min_size=n, max_size=n))
            out[key] = np.array(sec, np.int64) * 1_000_000_000 + np.array(nsec, np.int64)
        elif dt.kind == "f":
            bits = draw(st.lists(float_bits, min_size=size, max_size=size))
            out[key] = np.array(bits, np.uint64).view(np.float64).reshape((n, *shape))
        else:
            info = np.iinfo(dt)
            vals = draw(
                st.lists(st.integers(int(info.min), int(info.max)), min_size=size, max_size=size)
            )
            out[key] = np.array(vals, dt).reshape((n, *shape))
    return out


def _set_path(msg: dict, path: str, value: Any) -> None:
    *parents, leaf = path.split(".")
    for p in parents:
        msg = msg.setdefault(p, {})
    msg[leaf] = value


def _to_ros_dicts(name: str, cols: dict[str, np.ndarray], frame: str, child: str) -> list[dict]:
    """Nested dict messages for mcap_ros2's encoder, built from the layout's attribute paths."""
    n = len(next(iter(cols.values())))
    msgs: list[dict] = [{} for _ in range(n)]
    for i, msg in enumerate(msgs):
        for it in cdr.LAYOUTS[name]:
            if isinstance(it, cdr._Stamp):
                sec, nsec = divmod(int(cols["stamp_ns"][i]), 1_000_000_000)
                _set_path(msg, "header.stamp.sec", sec)
                _set_path(msg, "header.stamp.nanosec", nsec)
            elif isinstance(it, cdr._Str):
                _set_path(msg, it.path, frame if it.name == "frame_id" else child)
            else:
                v = cols[it.key][i]
                if it.count and len(it.paths) == 1:
                    _set_path(msg, it.paths[0], [x.item() for x in v])
                elif it.count:
                    for p, x in zip(it.paths, v, strict=True):
                        _set_path(msg, p, x.item())
                else:
                    _set_path(msg, it.paths[0], v.item())
    return msgs


def _reference_decode(name: str, payloads: list[bytes]) -> dict[str, np.ndarray]:
    """mcap_ros2's decoder, flattened to our columns without using our extraction code."""
    dec = generate_dynamic(name, SCHEMAS[name])[name]
    out: dict[str, list] = {}
    for data in payloads:
        msg = dec(data)
        for it in cdr.LAYOUTS[name]:
            if isinstance(it, cdr._Stamp):
                st_ = msg.header.stamp
                out.setdefault("stamp_ns", []).append(st_.sec * 1_000_000_000 + st_.nanosec)
            elif isinstance(it, cdr._Field):
                vals = []
                for p in it.paths:
                    obj = msg
                    for part in p.split("."):
                        obj = getattr(obj, part)
                    vals.append(obj)
                if it.count and len(it.paths) == 1:
                    vals = list(vals[0])
                out.setdefault(it.key, []).append(vals if it.count else vals[0])
    spec = cdr.columns_of(name)
    return {k: np.array(v, dtype=spec[k][0]) for k, v in out.items()}


def _assert_same(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> None:
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].shape == b[k].shape, k
        assert a[k].dtype == b[k].dtype, k
        np.testing.assert_array_equal(_bits(a[k]), _bits(b[k]), err_msg=k)


# ---------------------------------------------------------------------------------- tests
@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=60, deadline=None)
@given(data=st.data(), frame=frame_ids, child=frame_ids)
def test_fast_decoder_equals_mcap_ros2(name: str, data: Any, frame: str, child: str) -> None:
    cols = data.draw(columns(name))
    enc = serialize_dynamic(name, SCHEMAS[name])[name]
    payloads = [enc(m) for m in _to_ros_dicts(name, cols, frame, child)]
    ref = _reference_decode(name, payloads)
    stats: dict[str, int] = {}
    ours = cdr.decode(name, SCHEMAS[name], payloads, stats=stats)
    assert stats["generic"] == 0, "fast path must apply to reference-encoded payloads"
    _assert_same(ours, ref)
    _assert_same(ours, cols)  # and the values are the ones we put in
    _assert_same(cdr.decode_generic(name, SCHEMAS[name], payloads), ref)


@pytest.mark.parametrize("name", NAMES)
@settings(max_examples=60, deadline=None)
@given(data=st.data(), frame=frame_ids, child=frame_ids)
def test_encoder_roundtrips_through_mcap_ros2(name: str, data: Any, frame: str, child: str) -> None:
    cols = data.draw(columns(name))
    rows = cdr.encode(name, frame_id=frame, child_frame_id=child, **cols)
    payloads = cdr.rows_to_payloads(rows)
    _assert_same(_reference_decode(name, payloads), cols)
    # byte-identical to the reference encoder
    enc = serialize_dynamic(name, SCHEMAS[name])[name]
    assert payloads == [enc(m) for m in _to_ros_dicts(name, cols, frame, child)]
    # strings decode to what we wrote
    msg = generate_dynamic(name, SCHEMAS[name])[name](payloads[0])
    if cdr.has_header(name):
        assert msg.header.frame_id == frame
    if name == "nav_msgs/msg/Odometry":
        assert msg.child_frame_id == child


def test_mixed_frame_lengths_keep_order() -> None:
    name = "sensor_msgs/msg/Imu"
    payloads, expect = [], []
    for i, frame in enumerate(["", "imu", "imu_link", "a_very_long_frame_identifier", "imu"]):
        rows = cdr.encode(
            name, frame_id=frame, stamp_ns=np.array([i]), angular_velocity=np.full((1, 3), i)
        )
        payloads += cdr.rows_to_payloads(rows)
        expect.append(i)
    out = cdr.decode(name, SCHEMAS[name], payloads)
    np.testing.assert_array_equal(out["stamp_ns"], expect)
    np.testing.assert_array_equal(out["angular_velocity"][:, 2], expect)


def test_odometry_swapped_string_lengths_same_total() -> None:
    name = "nav_msgs/msg/Odometry"
    a = cdr.encode(
        name,
        frame_id="ab",
        child_frame_id="abcdef",
        stamp_ns=np.array([1]),
        position=np.full((1, 3), 1.0),
    )
    b = cdr.encode(
        name,
        frame_id="abcdef",
        child_frame_id="ab",
        stamp_ns=np.array([2]),
        position=np.full((1, 3), 2.0),
    )
    assert a.shape == b.shape  # same total length, different offsets of child_frame_id
    rows = np.concatenate([a, b, a])
    out = cdr.decode_rows(name, rows)
    np.testing.assert_array_equal(out["stamp_ns"], [1, 2, 1])
    np.testing.assert_array_equal(out["position"][:, 0], [1.0, 2.0, 1.0])
    _assert_same(out, _reference_decode(name, cdr.rows_to_payloads(rows)))


@pytest.mark.parametrize("name", ["sensor_msgs/msg/Imu", "sensor_msgs/msg/NavSatFix"])
def test_zero_length_string_is_legal(name: str) -> None:
    """Some serializers write L=0 (no NUL) for an empty string."""
    cols = {"stamp_ns": np.array([5_000_000_123])}
    if name.endswith("NavSatFix"):
        cols |= {"status": np.array([-1], np.int8), "latitude": np.array([37.5])}
    else:
        cols |= {"linear_acceleration": np.array([[1.0, 2.0, 3.0]])}
    row = cdr.encode(name, frame_id="", **cols)[0].copy()
    assert row[12:16].view("<u4")[0] == 1
    row[12:16] = 0  # L = 0: the string now takes no bytes
    if name.endswith("NavSatFix"):  # status moves from offset 17 to 16; the rest keeps alignment
        row[16], row[17] = row[17], 0
    payload = row.tobytes()
    ours = cdr.decode(name, SCHEMAS[name], [payload], stats=(s := {}))
    assert s == {"fast": 1, "generic": 0}
    _assert_same(ours, _reference_decode(name, [payload]))
    for k, v in cols.items():
        np.testing.assert_array_equal(ours[k], v)


def test_big_endian_falls_back_to_generic() -> None:
    name = "std_msgs/msg/Float64"
    payload = b"\x00\x00\x00\x00" + struct.pack(">d", 2.5)
    with pytest.raises(cdr.CdrLayoutError, match="big-endian"):
        cdr.decode_rows(name, np.frombuffer(payload, np.uint8).reshape(1, -1))
    stats: dict[str, int] = {}
    le = cdr.rows_to_payloads(cdr.encode(name, data=np.array([1.5])))[0]
    out = cdr.decode(name, SCHEMAS[name], [le, payload, le], stats=stats)
    np.testing.assert_array_equal(out["data"], [1.5, 2.5, 1.5])
    assert stats == {"fast": 2, "generic": 1}


@pytest.mark.parametrize("kind", [0x06, 0x07, 0x0A, 0x0B, 0x10, 0x11, 0x03])
def test_xcdr2_and_parameter_lists_rejected(kind: int) -> None:
    name = "std_msgs/msg/Float64"
    payload = bytes([0, kind, 0, 0]) + struct.pack("<d", 1.0)
    with pytest.raises(cdr.CdrLayoutError):
        cdr.decode_rows(name, np.frombuffer(payload, np.uint8).reshape(1, -1))
    with pytest.raises(cdr.CdrEncodingError):
        cdr.decode(name, SCHEMAS[name], [payload])


def test_inconsistent_length_raises_layout_error() -> None:
    name = "sensor_msgs/msg/Imu"
    rows = cdr.encode(name, frame_id="imu", stamp_ns=np.array([1, 2]))
    longer = np.concatenate([rows, np.zeros((2, 8), np.uint8)], axis=1)
    with pytest.raises(cdr.CdrLayoutError, match="layout ends"):
        cdr.decode_rows(name, longer)
    shorter = rows[:, :-8]
    with pytest.raises(cdr.CdrLayoutError):
        cdr.decode_rows(name, np.ascontiguousarray(shorter))
    bad_len = rows.copy()
    bad_len[:, 12:16] = np.frombuffer(struct.pack("<I", 10_000), np.uint8)
    with pytest.raises(cdr.CdrLayoutError, match="overruns"):
        cdr.decode_rows(name, bad_len)
    # trailing DDS padding (≤ 3 bytes) is accepted, as by mcap_ros2
    nav = cdr.encode("sensor_msgs/msg/NavSatFix", stamp_ns=np.array([1]), altitude=np.array([9.0]))
    padded = np.concatenate([nav, np.zeros((1, 3), np.uint8)], axis=1)
    assert cdr.decode_rows("sensor_msgs/msg/NavSatFix", padded)["altitude"][0] == 9.0


def test_strided_view_input() -> None:
    """decode_rows must accept views whose rows are not contiguous (rows inside a chunk)."""
    name = "sensor_msgs/msg/Imu"
    rows = cdr.encode(
        name, frame_id="imu_link", stamp_ns=np.arange(5), angular_velocity=np.ones((5, 3))
    )
    wide = np.zeros((5, rows.shape[1] + 37), np.uint8)
    wide[:, 5 : 5 + rows.shape[1]] = rows
    view = wide[:, 5 : 5 + rows.shape[1]]
    assert not view.flags.c_contiguous
    _assert_same(cdr.decode_rows(name, view), cdr.decode_rows(name, rows))


def test_schema_texts_parse_with_rosbags() -> None:
    from rosbags.typesys import get_types_from_msg

    for name, text in SCHEMAS.items():
        types = get_types_from_msg(text.split("=" * 80)[0], name)
        assert name in types
        assert f"{'=' * 80}\nMSG: std_msgs/Header\n" in text or name == "std_msgs/msg/Float64"


def test_encode_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="no column"):
        cdr.encode("sensor_msgs/msg/Imu", gyro=np.zeros((2, 3)))
    with pytest.raises(ValueError, match="shape"):
        cdr.encode(
            "sensor_msgs/msg/Imu", stamp_ns=np.zeros(2, np.int64), orientation=np.zeros((2, 3))
        )
    with pytest.raises(ValueError, match="int32"):
        cdr.encode("sensor_msgs/msg/Imu", stamp_ns=np.array([2**31 * 1_000_000_000], np.int64))
    with pytest.raises(cdr.CdrEncodingError):
        cdr.canonical_name("sensor_msgs/msg/Image")
