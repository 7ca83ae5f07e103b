"""Runs along a centreline at known stations, shared by the survey- and reference-metric tests."""

from __future__ import annotations

import numpy as np

from pipeline.core.geometry import Polyline


def stations(line: Polyline):
    p = np.vstack([line.points, line.points[:1]]) if line.closed else np.asarray(line.points)
    return p, np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])


def point_at(line: Polyline, s):
    """Points of the centreline at along-track stations ``s`` (wrapping for closed lines)."""
    p, st = stations(line)
    q = np.mod(s, st[-1]) if line.closed else np.asarray(s)
    return np.column_stack([np.interp(q, st, p[:, 0]), np.interp(q, st, p[:, 1])])


def loop_run(line: Polyline, speed=10.0, rate_hz=50.0, laps=2.0, s0=60.0):
    """Time stamps and stations of a run along ``line`` at constant speed, starting at ``s0``."""
    lap = line.length_m()
    n = round(laps * lap / speed * rate_hz) + 1
    t_ns = np.arange(n, dtype=np.int64) * round(1e9 / rate_hz)
    s = s0 + speed * t_ns * 1e-9
    return t_ns, s
