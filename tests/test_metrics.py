"""Survey metrics against hand-computed values: cross-track scores, along-track error per lap,
corner cutting."""

import itertools

import numpy as np
import pytest
from _lines import loop_run, point_at, stations

from pipeline.core.geometry import Polyline, RoundedRectangle
from pipeline.core.metrics import (
    along_track_error_at_distance_laps,
    along_track_error_at_laps,
    corner_cutting,
    distance_travelled,
    first_lap_index,
    unwrap_along_track,
    xte_scores,
)


def test_scores_of_a_known_error_signal():
    t = (np.arange(100) * 1e8).astype(np.int64)  # 0.1 s steps
    xte = np.zeros(100)
    xte[60:70] = 5.0  # off the road (half width 3.65) from t = 6.0 s for 1 s
    dist = np.arange(100) * 1.0
    m = xte_scores(t, xte, dist, 3.65, lap_index=50)
    assert m["xte_rms_m"] == pytest.approx(np.sqrt(10 * 25 / 100))
    assert m["xte_max_m"] == 5.0
    assert m["xte_p95_m"] == 5.0  # 10 % of samples are at 5 m
    assert m["on_road_fraction"] == pytest.approx(0.9)
    assert m["time_to_leave_road_s"] == pytest.approx(6.0)
    assert m["distance_to_leave_road_m"] == pytest.approx(60.0)
    assert m["on_road_first_lap"] is True
    assert xte_scores(t, xte, dist, 3.65, lap_index=80)["on_road_first_lap"] is False


def test_never_leaving_gives_nan_time():
    t = (np.arange(10) * 1e8).astype(np.int64)
    m = xte_scores(t, np.ones(10), np.arange(10.0), 3.65, None)
    assert np.isnan(m["time_to_leave_road_s"]) and m["on_road_fraction"] == 1.0


def test_vectorised_rows_equal_single_rows():
    rng = np.random.default_rng(2)
    t = (np.arange(500) * 1e7).astype(np.int64)
    xte = rng.normal(0, 3, (4, 500))
    dist = np.arange(500) * 0.07
    many = xte_scores(t, xte, dist, 3.65, 300)
    for i in range(4):
        one = xte_scores(t, xte[i], dist, 3.65, 300)
        for k, v in one.items():
            assert many[k][i] == pytest.approx(v, nan_ok=True)


def test_distance_and_lap():
    t = (np.arange(11) * 1e9).astype(np.int64)
    d = distance_travelled(t, np.full(11, 2.0))
    assert d[-1] == pytest.approx(20.0)
    assert first_lap_index(d, 9.0) == 5
    assert first_lap_index(d, 100.0) is None


SV = RoundedRectangle(167.0, 124.0, 7.3)


# ------------------------------------------------------------------------------ along-track


@pytest.mark.parametrize("s0", [60.0, SV.perimeter_m - 1.0])  # the second starts at the seam
def test_along_track_error_of_a_path_one_percent_long(s0):
    line = SV.centreline("cw")
    lap = line.length_m()
    t_ns, s = loop_run(line, laps=2.2, s0=s0)
    ref = point_at(line, s)
    est = point_at(line, s0 + 1.01 * (s - s0))
    rows = along_track_error_at_laps(t_ns, est, t_ns, ref, line)
    assert [r["lap"] for r in rows] == [1, 2]
    assert rows[0]["along_track_error_m"] == pytest.approx(0.01 * lap, abs=1e-6)
    assert rows[0]["along_track_error_pct_of_lap"] == pytest.approx(1.0, abs=1e-8)
    assert rows[1]["along_track_error_pct_of_lap"] == pytest.approx(2.0, abs=1e-8)
    assert rows[0]["t_ns"] == pytest.approx(lap / 10.0 * 1e9, abs=1)
    # Without a reference: the same path against the true distance travelled.
    rows = along_track_error_at_distance_laps(est, s - s0, line)
    assert rows[0]["along_track_error_pct_of_lap"] == pytest.approx(1.0, abs=1e-8)
    # A path running 1 % short is behind: negative.
    slow = point_at(line, s0 + 0.99 * (s - s0))
    rows = along_track_error_at_laps(t_ns, slow, t_ns, ref, line)
    assert rows[0]["along_track_error_pct_of_lap"] == pytest.approx(-1.0, abs=1e-8)


def test_unwrap_along_track():
    s = np.array([990.0, 999.0, 3.0, 12.0, 5.0])
    np.testing.assert_allclose(unwrap_along_track(s, 1000.0), [990, 999, 1003, 1012, 1005])


# ------------------------------------------------------------------------------ corner cutting


def cut_path(line: Polyline, d: float, spacing=0.1, laps=2.0, s0=60.0):
    """Samples along ``line`` with every sharp corner replaced by a chord cutting ``d`` m."""
    lap = line.length_m()
    s = s0 + np.arange(0.0, laps * lap, spacing)
    xy = point_at(line, s)
    _, st = stations(line)
    for sv in st[:-1]:  # the four sharp vertices
        for m in range(-1, int(laps) + 2):
            c = sv + m * lap
            w = np.abs(s - c) < d
            a, b = point_at(line, [c - d, c + d])
            u = (s[w] - (c - d)) / (2 * d)
            xy[w] = a + u[:, None] * (b - a)
    return xy


@pytest.mark.parametrize("direction", ["cw", "ccw"])
def test_chord_cut_gives_the_triangle_area_with_turn_relative_sign(direction):
    line = SV.centreline(direction)
    d = 5.0
    xy = cut_path(line, d)
    rows = corner_cutting(xy, line, SV.corners(), radius_m=15.0)
    # Two laps starting mid-side: 8 complete corner passes.
    assert len(rows) == 8
    for r in rows:
        assert r["area_m2"] == pytest.approx(d * d / 2, rel=0.02)
        assert r["peak_cut_m"] == pytest.approx(d / 2, rel=0.02)
        assert r["turn"] == ("right" if direction == "cw" else "left")
        assert np.sign(r["peak_xte_m"]) == (1 if direction == "cw" else -1)
    assert [r["lap"] for r in rows] == [0] * 4 + [1] * 4
    assert sorted(r["corner"] for r in rows[:4]) == [0, 1, 2, 3]
    # Passes are in time order.
    assert all(a["i_start"] < b["i_start"] for a, b in itertools.pairwise(rows))


def test_wide_line_round_a_fillet_is_negative():
    rc = 10.0
    rounded = RoundedRectangle(167.0, 124.0, 7.3, corner_radius_m=rc)
    line = rounded.centreline("cw", max_step_deg=0.25)
    t_ns, s = loop_run(SV.centreline("cw"), rate_hz=100.0, laps=1.0)
    xy = point_at(SV.centreline("cw"), s)  # the sharp rectangle: outside every fillet
    rows = corner_cutting(xy, line, rounded.corners(), radius_m=20.0, t_ns=t_ns)
    assert len(rows) == 4  # one lap from mid-side 0 passes all four corners
    for r in rows:
        assert r["area_m2"] == pytest.approx(-(rc**2) * (1 - np.pi / 4), rel=0.01)
        assert r["peak_cut_m"] < 1e-9  # never inside the turn
        # Widest at the vertex: rc(√2 − 1) outside, i.e. left of travel (negative XTE) when cw.
        assert r["peak_xte_m"] == pytest.approx(-rc * (np.sqrt(2) - 1), rel=1e-3)
        assert r["t_start_ns"] < r["t_end_ns"]


def test_on_centreline_path_has_no_corner_area():
    line = SV.centreline("cw")
    xy = cut_path(line, 1e-9)
    for r in corner_cutting(xy, line, SV.corners(), radius_m=15.0):
        assert abs(r["area_m2"]) < 1e-6
