"""Issue #17 probes on a Crossbow capture and its companion log: refusals that name the file and
the figure, salvages that count, and memory bounded by the log, not by a wild time stamp."""

from __future__ import annotations

import json
import tracemalloc

import numpy as np
import pytest
from test_crossbow_capture import _truth, _write

from pipeline.io.companion_csv import read_companion_csv
from pipeline.io.companion_log import (
    ClockOffsetError,
    estimate_clock_offset,
    read_companion_log,
    screen_times,
)
from pipeline.io.crossbow import CrossbowError, check_timer_direction, decode_crossbow
from pipeline.stages.ingest import ingest

PEAK_BYTES = 200 * 2**20


@pytest.fixture(scope="module")
def truth():
    return _truth()


@pytest.fixture()
def run_files(tmp_path, truth):
    cap, log, run = _write(tmp_path, truth, clock_offset_ns=1_500_000_000)
    return cap, log, run


def _ingest(tmp_path, cap, log, default_config, name="r", **run):
    out = tmp_path / name
    ingest(
        cap,
        out,
        dict(default_config["ingest"]),
        {"format": "crossbow", "companion_log": str(log), **run},
    )
    return json.loads((out / "qa.json").read_text())


def _insert_line(log, at: int, line: str) -> int:
    """Insert ``line`` before line ``at`` (1-based) of ``log``; returns its line number."""
    lines = log.read_text().split("\n")
    lines.insert(at - 1, line)
    log.write_text("\n".join(lines))
    return at


# ------------------------------------------------------------------------------------------
# Timer direction
# ------------------------------------------------------------------------------------------
def _count_up(data: bytes, header: int) -> bytes:
    """The same capture with its timer counting up: each timer word negated mod 65536 and the
    checksum recomputed, so the packets stay valid and only the direction changes."""
    b = bytearray(data)
    for o in range(header, len(b) - 17, 18):
        tm = (b[o + 15] << 8) | b[o + 16]
        tm = (-tm) & 0xFFFF
        b[o + 15], b[o + 16] = tm >> 8, tm & 0xFF
        b[o + 17] = sum(b[o + 1 : o + 17]) & 0xFF
    return bytes(b)


def test_count_down_timer_passes_and_count_up_is_refused(tmp_path, run_files, default_config):
    cap_p, log_p, run = run_files
    data = cap_p.read_bytes()
    ok = check_timer_direction(decode_crossbow(data, source=str(cap_p)))
    assert ok["direction"] == "down" and ok["median_step_ticks"] < 0
    up = tmp_path / "up.bin"
    up.write_bytes(_count_up(data, run.header_bytes))
    # The decoder alone reads it as a 23.9 Hz stream (52878 ticks per packet): hence the check.
    assert np.median(np.diff(decode_crossbow(up.read_bytes()).t_ns)) > 40e6
    with pytest.raises(CrossbowError) as e:
        _ingest(tmp_path, up, log_p, default_config)
    msg = str(e.value)
    assert str(up) in msg and "counts UP" in msg and f"byte offset {run.header_bytes}" in msg
    # Both readings are given: 100 Hz counting up, 23.9 Hz counting down.
    assert "as counting up 100.0 Hz" in msg and "23.9 Hz" in msg


def test_ingest_reports_the_timer_direction(tmp_path, run_files, default_config):
    cap_p, log_p, _ = run_files
    qa = _ingest(tmp_path, cap_p, log_p, default_config)
    assert qa["imu"]["timer"]["direction"] == "down"
    assert qa["imu"]["timing"]["action"] == "none"
    assert qa["imu"]["sanity"]["gyro"]["frozen"] == []
    assert qa["clock_offset"]["estimate_quality"] >= 0.6


# ------------------------------------------------------------------------------------------
# Companion rows: wild times and speeds are malformed rows with line numbers
# ------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "row",
    ["9223372036854775807,1.0", "{far},1.0", "{mid},1e300"],
    ids=["int64-max", "plus-1e15-ns", "speed-1e300"],
)
def test_one_bad_companion_row_is_counted_not_fatal_and_memory_stays_bounded(
    tmp_path, run_files, default_config, row
):
    cap_p, log_p, _ = run_files
    clean = read_companion_log(log_p)
    t_mid = int(clean.t_ns[clean.t_ns.size // 2])
    row = row.format(far=t_mid + 10**15, mid=t_mid + 1)
    line = _insert_line(log_p, 2000, row)
    tracemalloc.start()
    try:
        with pytest.warns(UserWarning, match=f":{line}:"):
            qa = _ingest(tmp_path, cap_p, log_p, default_config)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < PEAK_BYTES, f"peak {peak / 2**20:.0f} MiB"
    assert qa["speed"]["malformed_lines"] == 1
    assert qa["speed"]["samples"] == clean.t_ns.size
    # The offset is still found from the intact rows (the writer applied 1.5 s).
    assert abs(qa["clock_offset"]["clock_offset_ns"] - 1_500_000_000) < 150_000_000


def test_screen_times_flags_isolated_wild_rows_and_backward_rows():
    t = np.arange(0, 600_000_000_000, 20_000_000, dtype=np.int64)  # 10 min at 50 Hz
    bad_t = t.copy()
    bad_t[100] = 2**63 - 1
    bad_t[200] = -(10**15)
    bad_t[3000] = bad_t[2999] - 5_000_000_000  # 5 s behind its predecessor
    bad_t[4000] -= 300_000_000  # 0.3 s late arrival: jitter, kept (sorted by the reader)
    got = [i for i, _ in screen_times(bad_t)]
    assert got == [100, 200, 3000]
    assert screen_times(t) == []


def test_a_late_burst_of_wheel_ticks_is_not_a_wild_row():
    """Ticks stop while the wheel rests: 10 min of riding, 30 min at rest, 20 s of riding. The
    last 20 s lie outside the robust span but form a cluster of their own: kept."""
    ride = np.arange(0, 600e9, 5e6)
    late = 2400e9 + np.arange(0, 20e9, 5e6)
    t = np.concatenate([ride, late]).astype(np.int64)
    assert screen_times(t) == []


def test_v1_reader_bounds_speed_and_sorts_jitter(tmp_path):
    p = tmp_path / "l.csv"
    p.write_text(
        "# motonav companion log v1\n# kind: speed\nt_ns,speed_mps\n"
        "0,1.0\n20000000,1e300\n30000000,-151\n60000000,2.0\n40000000,3.0\n80000000,4.0\n"
    )
    with pytest.warns(UserWarning):
        log = read_companion_log(p)
    assert [n for n, _ in log.malformed] == [5, 6]
    assert log.t_ns.tolist() == [0, 40000000, 60000000, 80000000]  # jitter sorted
    assert log.values.tolist() == [1.0, 3.0, 2.0, 4.0]


def test_csv_reader_drops_a_wild_time_with_its_line(tmp_path):
    p = tmp_path / "c.csv"
    rows = [f"{k * 0.02:.2f},1.0" for k in range(500)]
    rows[250] = "1e12,1.0"  # 31 700 years
    p.write_text("t_s,speed_mps\n" + "\n".join(rows) + "\n")
    with pytest.warns(UserWarning):
        log = read_companion_csv(p)
    assert [n for n, _ in log.malformed] == [252]
    assert log.t_ns.size == 499 and np.all(np.diff(log.t_ns) > 0)


# ------------------------------------------------------------------------------------------
# Clock-offset estimate: bounded grid, quality threshold
# ------------------------------------------------------------------------------------------
def test_clock_offset_grid_is_bounded():
    ti = np.arange(0, 10_000_000_000, 10_000_000, dtype=np.int64)
    tl = np.array([0, 10**15], dtype=np.int64)  # two rows 11.6 days apart: 10^9 grid points
    tracemalloc.start()
    try:
        with pytest.raises(ClockOffsetError, match=r"exceeds the cap of 10000000"):
            estimate_clock_offset(ti, np.ones(ti.size), tl, np.ones(2))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 10 * 2**20


def test_untrustworthy_clock_offset_estimate_is_refused(tmp_path, run_files, default_config):
    """A speed log unrelated to the ride (noise, no pull-away) has no onset to align: the
    estimate is refused with its quality, and the user is told to give the offset."""
    cap_p, log_p, _ = run_files
    clean = read_companion_log(log_p)
    rng = np.random.default_rng(7)
    noise = tmp_path / "noise.csv"
    body = "\n".join(
        f"{t},{v:.6f}"
        for t, v in zip(clean.t_ns.tolist(), rng.uniform(0, 9, clean.t_ns.size), strict=True)
    )
    noise.write_text(f"# motonav companion log v1\n# kind: speed\nt_ns,speed_mps\n{body}\n")
    with pytest.raises(ClockOffsetError) as e:
        _ingest(tmp_path, cap_p, noise, default_config)
    msg = str(e.value)
    assert str(cap_p) in msg and str(noise) in msg
    assert "ingest.clock_offset_min_quality = 0.6" in msg and "clock_offset_ns" in msg
    q = float(msg.split("has quality ")[1].split(",")[0])
    assert q < 0.6
    # Given the offset, the same files ingest.
    qa = _ingest(
        tmp_path, cap_p, noise, default_config, name="given", clock_offset_ns=1_500_000_000
    )
    assert qa["clock_offset"]["estimated"] is False
