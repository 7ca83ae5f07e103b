"""Companion speed / wheel-tick log: format round trip, malformed lines, clock offset."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from pipeline.io.companion_log import (
    MAGIC,
    CompanionLogError,
    CompanionLogWarning,
    estimate_clock_offset,
    read_companion_log,
    write_companion_log,
)


def test_speed_round_trip_and_byte_reproducible(tmp_path) -> None:
    t = 1_000_000_000 + np.arange(500, dtype=np.int64) * 10_000_000
    v = np.abs(np.sin(np.arange(500) / 50.0)) * 20.0
    p1, p2 = tmp_path / "a.csv", tmp_path / "b.csv"
    write_companion_log(p1, "speed", t, v)
    write_companion_log(p2, "speed", t, v)
    b1 = p1.read_bytes()
    assert b1 == p2.read_bytes()
    assert hashlib.sha256(b1).hexdigest() == hashlib.sha256(p2.read_bytes()).hexdigest()
    assert b1.startswith((MAGIC + "\n# clock: host\n# kind: speed\nt_ns,speed_mps\n").encode())
    log = read_companion_log(p1)
    assert log.kind == "speed" and log.clock == "host" and log.n_malformed == 0
    np.testing.assert_array_equal(log.t_ns, t)
    np.testing.assert_allclose(log.values, v, rtol=1e-8)


def test_wheel_ticks_round_trip(tmp_path) -> None:
    t = np.arange(10, dtype=np.int64) * 5_000_000
    c = np.cumsum(np.arange(10))
    p = tmp_path / "w.csv"
    write_companion_log(p, "wheel_ticks", t, c, increment_rad=2 * np.pi / 48)
    log = read_companion_log(p)
    assert log.kind == "wheel_ticks" and log.values.dtype == np.int64
    assert log.increment_rad == pytest.approx(2 * np.pi / 48, rel=0, abs=0)
    np.testing.assert_array_equal(log.values, c)
    with pytest.raises(ValueError):
        write_companion_log(p, "wheel_ticks", t, c)  # increment_rad required


def test_malformed_lines_skipped_counted_and_reported(tmp_path) -> None:
    p = tmp_path / "bad.csv"
    p.write_text(
        f"{MAGIC}\n# clock: host\n# kind: speed\nt_ns,speed_mps\n"
        "0,1.0\n"
        "10,abc\n"  # line 6
        "20,2.0,9\n"  # line 7
        "\n"
        "30,nan\n"  # line 9
        "40,3.5\n"
    )
    with pytest.warns(CompanionLogWarning, match=r"bad\.csv:6"):
        log = read_companion_log(p)
    assert log.t_ns.tolist() == [0, 40]
    assert [ln for ln, _ in log.malformed] == [6, 7, 9]
    assert log.n_malformed == 3


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("# motonav companion log v2\n# kind: speed\nt_ns,speed_mps\n", r"x\.csv:1"),
        (f"{MAGIC}\n# clock: host\nt_ns,speed_mps\n", "kind"),
        (f"{MAGIC}\n# kind: speed\nt_ns,speed\n", r"x\.csv:3.*header"),
        (f"{MAGIC}\n# kind: wheel_ticks\nt_ns,count\n", "increment_rad"),
        ("", r"x\.csv:1"),
    ],
)
def test_bad_header_fails_clearly(tmp_path, text: str, match: str) -> None:
    p = tmp_path / "x.csv"
    p.write_text(text)
    with pytest.raises(CompanionLogError, match=match):
        read_companion_log(p)


def _ride(t_s: np.ndarray, onsets: list[float]) -> np.ndarray:
    """Speed profile: accelerate at each onset, then coast down."""
    v = np.zeros_like(t_s)
    for t0 in onsets:
        dt = t_s - t0
        v += np.where(dt > 0, 8.0 * (1 - np.exp(-dt / 1.5)) * np.exp(-np.clip(dt - 6, 0, None)), 0)
    return v


@pytest.mark.parametrize("offset_ms", [-3210.0, 0.0, 47.5, 1234.567])
def test_clock_offset_recovered_within_20ms(offset_ms: float) -> None:
    rng = np.random.default_rng(7)
    onsets = [5.0, 17.3, 31.0, 44.2]
    # IMU at 100 Hz on its own clock; |ω| rises with motion (lean/steer activity) plus noise.
    ti = np.arange(0, 60, 0.01)
    v_imu = _ride(ti, onsets)
    gyro_norm = 0.05 * v_imu + np.abs(rng.normal(0, 0.02, ti.size))
    # Log at 20 Hz with jitter, on the host clock: log_time = imu_time + offset.
    tl_true = np.sort(rng.uniform(2.0, 58.0, 1100))
    speed = _ride(tl_true, onsets) + rng.normal(0, 0.05, tl_true.size)
    off_ns = round(offset_ms * 1e6)
    imu_t_ns = np.rint(ti * 1e9).astype(np.int64) + 1_700_000_000_000_000_000
    log_t_ns = np.rint(tl_true * 1e9).astype(np.int64) + 1_700_000_000_000_000_000 + off_ns
    est, quality = estimate_clock_offset(imu_t_ns, gyro_norm, log_t_ns, speed)
    assert abs(est - off_ns) <= 20_000_000, (est, off_ns)
    assert quality > 0.3


def test_clock_offset_needs_samples() -> None:
    with pytest.raises(ValueError):
        estimate_clock_offset(np.array([0]), np.array([0.0]), np.array([0, 1]), np.zeros(2))
