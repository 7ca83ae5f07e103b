"""Issue #17 probes on stream timing and sensor values: a named refusal or a counted salvage.

Each test injects one fault with a known position and size into an otherwise clean log and checks
what ingest does with it: under ``ingest.timing.on_violation: refuse`` an error naming the file,
stream, message index and the size; under ``truncate`` the longest consistent IMU segment, the
other streams clipped to it, and the counts in ``qa.json``.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline.io.mcap import Channel, write_ros2_mcap
from pipeline.io.ros2 import cdr
from pipeline.io.tables import read_table
from pipeline.stages.ingest import ingest_mcap
from pipeline.stages.stream_sanity import (
    TimingError,
    imu_sanity,
    stuck_intervals,
    timing_segments,
)

T0 = 1_700_000_000_000_000_000  # a plausible epoch stamp (ns)
FS = 100.0
DUR_S = 60.0
N = int(DUR_S * FS)
DT = int(1e9 / FS)


def _clean(rng: np.random.Generator, n: int = N) -> tuple[np.ndarray, np.ndarray]:
    gyro = 0.01 * rng.standard_normal((n, 3))
    gyro[:, 2] += 0.2 * np.sin(np.arange(n) / FS)
    acc = 0.05 * rng.standard_normal((n, 3)) + [0.0, 0.0, 9.81]
    return gyro, acc


def _write_log(path, imu_stamps: np.ndarray, gyro=None, acc=None, seed: int = 0) -> None:
    """IMU (100 Hz) and speed (50 Hz) topics; the IMU header stamps are ``imu_stamps`` (the
    sensor's clock, damaged by the test) while log times are the recorder's steady arrival
    times, so file order is the arrival order, as a recorder writes it."""
    rng = np.random.default_rng(seed)
    n = imu_stamps.size
    g, a = _clean(rng, n)
    gyro = g if gyro is None else gyro
    acc = a if acc is None else acc
    arrival = T0 + np.arange(n, dtype=np.int64) * DT
    imu_rows = cdr.encode(
        "sensor_msgs/msg/Imu", stamp_ns=imu_stamps, angular_velocity=gyro, linear_acceleration=acc
    )
    ts = T0 + np.arange(0, n * DT, 2 * DT, dtype=np.int64)
    v = np.full(ts.size, 5.0)
    spd_rows = cdr.encode(
        "geometry_msgs/msg/TwistStamped",
        stamp_ns=ts,
        linear=np.column_stack([v, np.zeros(ts.size), np.zeros(ts.size)]),
        angular=np.zeros((ts.size, 3)),
    )
    write_ros2_mcap(
        path,
        [
            Channel("/imu/data", "sensor_msgs/msg/Imu", imu_rows, arrival),
            Channel("/vehicle/speed", "geometry_msgs/msg/TwistStamped", spd_rows, ts),
        ],
    )


def _params(default_config, **timing):
    p = dict(default_config["ingest"])
    p["topics"] = {**p["topics"], "reference": None, "wheel_ticks": None}
    p["timing"] = {**p.get("timing", {}), **timing}
    return p


def _stamps() -> np.ndarray:
    return T0 + np.arange(N, dtype=np.int64) * DT


# ------------------------------------------------------------------------------------------
# The pure part: breaks, outlier stamps, longest segment
# ------------------------------------------------------------------------------------------
def test_backward_jump_splits_and_the_longer_part_is_kept():
    t = _stamps()
    k = 4000  # the clock jumps back 20 s at message 4000
    t[k:] -= 20_000_000_000
    breaks, outlier, keep = timing_segments(t, 1.0, 5.0)
    assert [b["kind"] for b in breaks] == ["backward_jump"]
    assert breaks[0]["message_index"] == k
    assert breaks[0]["size_s"] == pytest.approx(-20.0 + 1 / FS)
    assert not outlier.any()
    assert keep[:k].all() and not keep[k:].any()


def test_gap_and_a_persistent_forward_jump_are_breaks():
    t = _stamps()
    t[1000:] += 30_000_000_000  # 30 s gap: the first 1000 messages are the shorter part
    breaks, _, keep = timing_segments(t, 1.0, 5.0)
    assert [b["kind"] for b in breaks] == ["gap"]
    assert breaks[0]["size_s"] == pytest.approx(30.0 + 1 / FS)
    assert keep.sum() == N - 1000 and keep[1000:].all()
    # Without a gap limit (streams other than the IMU) a gap is not a break.
    assert timing_segments(t, 1.0, None)[0] == []


def test_one_corrupted_stamp_is_an_outlier_not_a_split():
    t = _stamps()
    t[2500] += int(11.6 * 86400e9)  # one stamp 11.6 days ahead, its neighbours intact
    breaks, outlier, keep = timing_segments(t, 1.0, 5.0)
    assert breaks == []
    assert np.flatnonzero(outlier).tolist() == [2500]
    assert keep.sum() == N - 1 and not keep[2500]


def test_jitter_within_the_limit_is_not_a_break():
    t = _stamps()
    t[10::7] -= 15_000_000  # 15 ms late arrivals swapped with their neighbours: jitter
    breaks, outlier, keep = timing_segments(t, 1.0, 5.0)
    assert breaks == [] and not outlier.any() and keep.all()


# ------------------------------------------------------------------------------------------
# ingest_mcap: refuse or truncate, streams clipped, QA
# ------------------------------------------------------------------------------------------
def test_imu_clock_jumping_back_is_refused_with_file_stream_index_and_size(
    tmp_path, default_config
):
    t = _stamps()
    t[4000:] -= 20_000_000_000
    log = tmp_path / "jump.mcap"
    _write_log(log, t)
    with pytest.raises(TimingError) as e:
        ingest_mcap(log, tmp_path / "r", _params(default_config, on_violation="refuse"))
    msg = str(e.value)
    assert str(log) in msg and "stream imu" in msg and "/imu/data" in msg
    assert "message 4000" in msg and "jump back by 19.990 s" in msg
    assert "ingest.timing.max_backward_jump_s" in msg


def test_imu_clock_jumping_back_keeps_the_longest_segment_and_clips_speed(tmp_path, default_config):
    t = _stamps()
    k = 4000
    t[k:] -= 20_000_000_000
    log = tmp_path / "jump.mcap"
    _write_log(log, t)
    ingest_mcap(log, tmp_path / "r", _params(default_config))
    imu, _ = read_table(tmp_path / "r" / "imu.parquet", "imu")
    # Exactly the first segment, not the two merged by the sort.
    assert np.array_equal(imu["t_ns"], _stamps()[:k])
    spd, _ = read_table(tmp_path / "r" / "speed.parquet", "speed")
    lo, hi = int(imu["t_ns"][0]), int(imu["t_ns"][-1])
    assert spd["t_ns"].min() >= lo - 1_000_000_000 and spd["t_ns"].max() <= hi + 1_000_000_000
    qa = json.loads((tmp_path / "r" / "qa.json").read_text())
    tq = qa["imu"]["timing"]
    assert tq["backward_jumps"] == 1 and tq["gaps_over_limit"] == 0
    assert tq["samples_kept"] == k and tq["samples_dropped"] == N - k
    assert tq["action"] == "kept the longest consistent segment"
    assert tq["breaks"][0]["message_index"] == k
    assert qa["speed"]["timing"]["clipped_to_imu_segment"] > 0


def test_imu_gap_is_refused_or_truncated(tmp_path, default_config):
    t = _stamps()
    t[4500:] += 30_000_000_000
    log = tmp_path / "gap.mcap"
    _write_log(log, t)
    with pytest.raises(TimingError, match=r"gap of 30\.010 s .*max_gap_s"):
        ingest_mcap(log, tmp_path / "a", _params(default_config, on_violation="refuse"))
    ingest_mcap(log, tmp_path / "b", _params(default_config))
    imu, _ = read_table(tmp_path / "b" / "imu.parquet", "imu")
    assert imu["t_ns"].size == 4500
    assert np.diff(imu["t_ns"]).max() == DT  # no bridged gap left
    # A larger limit accepts the same gap: the limit is the config's, not a constant.
    ingest_mcap(log, tmp_path / "c", _params(default_config, max_gap_s=40.0))
    assert read_table(tmp_path / "c" / "imu.parquet", "imu")[0]["t_ns"].size == N


def test_a_jump_of_days_is_a_gap_and_the_longer_side_is_kept(tmp_path, default_config):
    t = _stamps()
    t[1500:] += int(11.6 * 86400e9)  # the clock jumps 11.6 days ahead and stays there
    log = tmp_path / "days.mcap"
    _write_log(log, t)
    # The longer side is on the jumped clock, where the speed stream (on the recorder's clock)
    # has no sample: nothing is left to navigate with, and the error says why.
    with pytest.raises(TimingError, match=r"stream speed .* no sample within the kept IMU") as e:
        ingest_mcap(log, tmp_path / "r", _params(default_config))
    assert "gap of 1002240.010 s at message 1500" in str(e.value)
    # Shorter after the jump than before: the part on the true clock is kept, with its speed.
    t2 = _stamps()
    t2[4500:] += int(11.6 * 86400e9)
    _write_log(log, t2)
    ingest_mcap(log, tmp_path / "s", _params(default_config))
    imu, _ = read_table(tmp_path / "s" / "imu.parquet", "imu")
    assert np.array_equal(imu["t_ns"], t2[:4500])
    qa = json.loads((tmp_path / "s" / "qa.json").read_text())
    assert qa["imu"]["timing"]["gaps_over_limit"] == 1
    assert read_table(tmp_path / "s" / "speed.parquet", "speed")[0]["t_ns"].size > 0


# ------------------------------------------------------------------------------------------
# Saturation and frozen sensors: flagged, not dropped
# ------------------------------------------------------------------------------------------
def test_gyro_stuck_at_full_scale_is_flagged_with_its_interval():
    rng = np.random.default_rng(3)
    gyro, acc = _clean(rng)
    t = _stamps()
    full = 2.618  # 150 deg/s
    gyro[1000:1500, 2] = full  # 5 s at full scale, from 10 s to 14.99 s
    flags = imu_sanity(t, gyro, acc, {"stuck_min_s": 0.5})
    sat = flags["gyro"]["saturated"]
    assert len(sat) == 1 and sat[0]["axis"] == "z" and sat[0]["value"] == full
    assert sat[0]["start_s"] == pytest.approx(10.0) and sat[0]["stop_s"] == pytest.approx(14.99)
    assert flags["accel"]["saturated"] == [] and flags["accel"]["frozen"] == []
    # A single touch of the extreme (an ordinary peak) is not a saturation.
    g2 = gyro.copy()
    g2[1000:1500, 2] = 0.0
    g2[700, 2] = full
    assert imu_sanity(t, g2, acc, None)["gyro"]["saturated"] == []


def test_frozen_sensor_is_flagged_and_short_repeats_are_not():
    rng = np.random.default_rng(4)
    _, acc = _clean(rng)
    t = _stamps()
    acc[3000:3200] = acc[3000]  # frozen for 2 s (200 samples)
    acc[100:120] = acc[100]  # 0.2 s: shorter than stuck_min_s
    f = stuck_intervals(t, acc, 0.5)
    assert [(x["start_s"], x["samples"]) for x in f["frozen"]] == [(pytest.approx(30.0), 200)]


def test_flags_reach_qa_and_samples_are_kept(tmp_path, default_config):
    rng = np.random.default_rng(5)
    gyro, acc = _clean(rng)
    gyro[2000:2500, 0] = -gyro[:, 0].__abs__().max() - 1.0  # 5 s stuck at the negative extreme
    log = tmp_path / "sat.mcap"
    _write_log(log, _stamps(), gyro, acc)
    ingest_mcap(log, tmp_path / "r", _params(default_config))
    qa = json.loads((tmp_path / "r" / "qa.json").read_text())
    sat = qa["imu"]["sanity"]["gyro"]["saturated"]
    assert [(s["axis"], round(s["start_s"], 2)) for s in sat] == [("x", 20.0)]
    assert read_table(tmp_path / "r" / "imu.parquet", "imu")[0]["t_ns"].size == N
    assert qa["imu"]["timing"]["action"] == "none"
