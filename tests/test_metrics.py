"""Cross-track scores against hand-computed values."""

import numpy as np
import pytest

from pipeline.core.metrics import distance_travelled, first_lap_index, xte_scores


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
