"""Issue #17: Crossbow packets dropped at packet boundaries hide whole timer wraps; ingest finds
the suspect step from the timer's periodicity and restores the wraps from the host clock of the
companion log (pipeline.stages.crossbow_wraps)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_crossbow_capture import _truth, _write

from pipeline.io.crossbow import PACKET_LEN, TIMER_MOD, decode_crossbow
from pipeline.io.tables import read_table
from pipeline.stages.crossbow_wraps import find_suspects, sample_period, wrap_candidates
from pipeline.stages.ingest import ingest

OFFSET_NS = 1_500_000_000
WRAP_NS = TIMER_MOD * 0.79e-6 * 1e9


@pytest.fixture(scope="module")
def capture(tmp_path_factory):
    return _write(tmp_path_factory.mktemp("wraps"), _truth(), clock_offset_ns=OFFSET_NS)


def _drop_packets(data: bytes, first: int, n: int) -> tuple[bytes, np.ndarray]:
    """The capture with packets first .. first+n-1 cut out at their boundaries (no byte hole
    left), and the original decode's times (the truth of the IMU clock)."""
    cap = decode_crossbow(data)
    offs = cap.byte_offset
    assert np.all(np.diff(offs[first - 1 : first + n + 1]) == PACKET_LEN)
    cut = data[: offs[first]] + data[offs[first + n] :]
    return cut, cap.t_ns


def _ingest(tmp_path, cap_bytes, log, default_config):
    p = tmp_path / "cut.bin"
    p.write_bytes(cap_bytes)
    out = tmp_path / "out"
    run = {"format": "crossbow", "companion_log": str(log), "clock_offset_ns": "estimate"}
    ingest(p, out, dict(default_config["ingest"]), run)
    imu, _ = read_table(out / "imu.parquet", "imu")
    return imu["t_ns"], json.loads((out / "qa.json").read_text())


def test_wrap_candidates_follow_from_the_period() -> None:
    period = 12658.2  # 100 Hz on 0.79 µs ticks
    for lost in (5, 37, 100, 250):
        true_step = round((lost + 1) * period)
        d = true_step % TIMER_MOD
        j_true = true_step // TIMER_MOD
        assert j_true in wrap_candidates(d, period, 2.0, j_true + 20)
    # a regular step has j = 0 among its candidates and is not a suspect
    timer = (60000 - np.round(np.arange(50) * period)).astype(np.int64) % TIMER_MOD
    offs = np.arange(50) * PACKET_LEN
    per, jit = sample_period(timer.astype(np.uint16), offs)
    assert abs(per - period) < 0.05 and jit < 1.0
    assert find_suspects(timer.astype(np.uint16), offs, per, 2.0 + 4 * jit).size == 0


@pytest.mark.parametrize("lost", [100, 6, 23])
def test_packets_lost_at_boundaries_are_restored_from_the_host_clock(
    tmp_path, capture, default_config, lost: int
) -> None:
    cap_p, log, _ = capture
    first = 2500  # 25 s in: two pull-aways before, two after
    cut, t_true = _drop_packets(cap_p.read_bytes(), first, lost)
    expected = np.concatenate([t_true[:first], t_true[first + lost :]])
    t_ns, qa = _ingest(tmp_path, cut, log, default_config)
    wr = qa["imu"]["timer_wraps"]
    assert wr["suspects"] >= 1 and wr["corrected"] == 1, wr
    step = next(r for r in wr["steps"] if r["status"] == "corrected")
    assert step["after_packet"] == first - 1
    assert step["packets_lost"] == lost
    # on the host clock: IMU time + offset; every sample after the loss back in its place
    err = (t_ns - OFFSET_NS) - expected
    err -= int(np.median(err[:first]))  # the estimated offset's own error (≈ ms) is not at stake
    assert np.abs(err).max() < 2_000_000, np.abs(err).max()  # < 2 ms, against 19 wraps ≈ 1 s
    assert qa["imu"]["packets_lost"] >= lost


def test_without_host_evidence_the_suspect_is_reported_not_guessed(
    tmp_path, capture, default_config
) -> None:
    cap_p, log, _ = capture
    # Lost 4 s into the ride's last rest: nothing moves after it, so the host clock cannot
    # place the later samples; the suspect is listed, uncorrected.
    n_total = decode_crossbow(cap_p.read_bytes()).t_ns.size
    first = n_total - 300
    cut, _ = _drop_packets(cap_p.read_bytes(), first, 50)
    _, qa = _ingest(tmp_path, cut, log, default_config)
    wr = qa["imu"]["timer_wraps"]
    assert wr["suspects"] >= 1 and wr["corrected"] == 0 and wr["uncorrected"] >= 1, wr
    assert any(r["status"].startswith("uncorrected") for r in wr["steps"])


def test_an_intact_capture_has_no_suspect(tmp_path, capture, default_config) -> None:
    cap_p, log, _ = capture
    _, qa = _ingest(tmp_path, cap_p.read_bytes(), log, default_config)
    assert qa["imu"]["timer_wraps"]["suspects"] == 0
