"""The path covers the whole ride (issue #26, item 4): a ride that moves, stops and moves on
starts at its first motion, with the heading carried back from the first steady stretch; a
first "motion" whose speed signal is frozen (a stale logger value) is skipped."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.core.navigate import navigate_noroll
from pipeline.stages.navigate import reference_start

S = 1_000_000_000


def _ride(frozen_speed: bool = False):
    """Rest 0-5 s; north at 2.5 m/s for 2 s (too short to be steady), turning right by 90° in
    its last second; rest 7-17 s; east at 3 m/s from 17 s to 40 s. GNSS at 10 Hz, IMU 100 Hz."""
    tr = np.arange(0, 40 * S + 1, S // 10, dtype=np.int64)
    ts = np.arange(0, 40 * S + 1, S // 100, dtype=np.int64)
    t = ts * 1e-9
    u = np.where((t >= 5) & (t < 7), 2.5, 0.0) + np.where(t >= 17, 3.0, 0.0)
    w = np.where((t >= 6) & (t < 7), np.pi / 2, 0.0)  # FRD z: right turn, rad/s for 1 s
    psi = np.concatenate([[0.0], np.cumsum(0.5 * (w[1:] + w[:-1]) * np.diff(t))])
    x = np.concatenate([[0.0], np.cumsum(u[1:] * np.cos(psi[1:]) * np.diff(t))])  # north
    y = np.concatenate([[0.0], np.cumsum(u[1:] * np.sin(psi[1:]) * np.diff(t))])  # east
    ref = {"t_ns": tr, "x_m": np.interp(tr, ts, x), "y_m": np.interp(tr, ts, y)}
    rng = np.random.default_rng(3)
    speed = u + np.where(u > 0, rng.normal(0, 0.02, t.size), 0.0)  # a live circuit jitters
    if frozen_speed:
        speed = np.where(t < 17, 2.93, speed)  # the logger holds a stale value until 17 s
    sig = {"t_ns": ts, "gyro_z": w, "speed_mps": speed}
    return ref, sig, (x, y, psi, t)


def test_a_ride_that_stops_is_navigated_from_its_first_motion_with_the_heading_carried_back():
    ref, sig, (x, y, _psi, t) = _ride()
    pose, t0, info = reference_start(ref, {}, sig)
    steady_pose, t_steady, _ = reference_start(ref, {"start_at": "steady"}, sig)
    assert t_steady * 1e-9 == pytest.approx(17.0, abs=0.3)
    # The first motion: the 1 s window's speed passes 1.5 m/s just after 5 s.
    assert 5.0 < t0 * 1e-9 < 5.8
    assert info["steady_start_ns"] == t_steady
    # The course at the steady start is east; carried back through the 90° right turn: north.
    assert steady_pose.psi == pytest.approx(np.pi / 2, abs=0.02)
    assert pose.psi == pytest.approx(0.0, abs=0.02)
    assert info["heading_carried_back_rad"] == pytest.approx(-np.pi / 2, abs=0.01)
    assert pose.x == pytest.approx(np.interp(t0 * 1e-9, t, x), abs=0.1)
    # Navigated from there, the whole ride ends where it did (no heading or distance lost).
    keep = sig["t_ns"] >= t0
    nav = navigate_noroll(sig["t_ns"][keep], sig["speed_mps"][keep], sig["gyro_z"][keep], pose)
    assert np.hypot(nav.x[-1] - x[-1], nav.y[-1] - y[-1]) < 0.5
    # Started at the steady motion instead, the 5 m before the stop are not in the path.
    assert np.hypot(steady_pose.x - pose.x, steady_pose.y - pose.y) > 4.0


def test_a_first_motion_with_a_frozen_speed_signal_is_skipped():
    ref, sig, _ = _ride(frozen_speed=True)
    pose, t0, info = reference_start(ref, {}, sig)
    assert t0 * 1e-9 == pytest.approx(17.0, abs=0.3)
    assert "steady_start_ns" not in info
    assert pose.psi == pytest.approx(np.pi / 2, abs=0.02)


def test_without_signals_the_path_starts_at_the_steady_motion_as_before():
    ref, _, _ = _ride()
    _, t0, info = reference_start(ref, {})
    assert t0 * 1e-9 == pytest.approx(17.0, abs=0.3) and "steady_start_ns" not in info


def test_the_sweep_starts_its_paths_where_navigate_does(tmp_path, monkeypatch):
    """Under initial_pose reference the sweep's paths start at the first motion with the heading
    carried back, as the navigate stage's do (the sweep once kept the steady start's pose while
    starting the path at the first motion)."""
    from pipeline.io.tables import SCHEMAS, write_table
    from pipeline.stages import sweep as sweep_stage

    ref, sig, _ = _ride()
    n = ref["t_ns"].size
    cols = {
        **ref,
        **{f.name: np.full(n, np.nan) for f in SCHEMAS["reference"] if f.name not in ref},
    }
    write_table(tmp_path / "reference.parquet", "reference", cols, {})
    # The conditioning itself is the condition stage's (its own tests): here it hands back the ride.
    monkeypatch.setattr(sweep_stage, "condition_signals", lambda *a, **k: (dict(sig), {}))
    monkeypatch.setattr(sweep_stage, "read_columns", lambda *a, **k: ({}, {}))
    nav = {"initial_pose": "reference"}
    sw = sweep_stage._Sweep("r", {"direction": "cw"}, nav, None, ref, {}, None, {})
    tables = {"imu": "-", "reference": tmp_path / "reference.parquet"}
    out = sweep_stage._conditioned(sw, tables, {}, {}, 0.3, {}, None, None)
    pose, t0, _ = reference_start(ref, nav, sig)
    assert sw.pose0 == pose and out["t_ns"][0] >= t0 and out["t_ns"][0] - t0 < 10_000_000
    assert 5.0 < t0 * 1e-9 < 5.8 and pose.psi == pytest.approx(0.0, abs=0.02)
