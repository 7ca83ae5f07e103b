"""WGS-84 geodetic ↔ ECEF ↔ ENU against hand-computed values and round trips."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.io import geodesy as g


def test_ecef_known_points() -> None:
    np.testing.assert_allclose(g.geodetic_to_ecef(0, 0, 0), [g.WGS84_A, 0, 0], atol=1e-9)
    np.testing.assert_allclose(g.geodetic_to_ecef(0, 90, 100), [0, g.WGS84_A + 100, 0], atol=1e-6)
    b = g.WGS84_A * (1 - g.WGS84_F)  # polar radius 6 356 752.314 m
    np.testing.assert_allclose(g.geodetic_to_ecef(90, 0, 0), [0, 0, b], atol=1e-6)
    assert b == pytest.approx(6_356_752.314245, abs=1e-6)


def test_north_step_at_equator() -> None:
    # Meridian radius of curvature at the equator M = a(1-e²) = 6 335 439.327 m; 0.001° of arc is
    # M·π/180·1e-3 = 110.574 m north (and ~1 mm down from the curvature).
    enu = g.geodetic_to_enu(0.001, 0.0, 0.0, 0.0, 0.0, 0.0)
    m = g.WGS84_A * (1 - g.WGS84_E2)
    assert enu[1] == pytest.approx(m * np.radians(1e-3), abs=1e-3)
    assert enu[1] == pytest.approx(110.57, abs=0.01)
    assert abs(enu[0]) < 1e-9
    assert enu[2] == pytest.approx(-(110.574**2) / (2 * m), abs=1e-4)


def test_east_step_and_up() -> None:
    # 0.001° of longitude at latitude 45°: N cos φ · π/180 · 1e-3 with N = a / sqrt(1 - e² sin² φ).
    lat = 45.0
    n = g.WGS84_A / np.sqrt(1 - g.WGS84_E2 * np.sin(np.radians(lat)) ** 2)
    enu = g.geodetic_to_enu(lat, 10.001, 5.0, lat, 10.0, 5.0)
    assert enu[0] == pytest.approx(n * np.cos(np.radians(lat)) * np.radians(1e-3), abs=1e-3)
    assert enu[0] == pytest.approx(78.85, abs=0.01)
    up = g.geodetic_to_enu(lat, 10.0, 105.0, lat, 10.0, 5.0)
    np.testing.assert_allclose(up, [0, 0, 100], atol=1e-6)
    ned = g.geodetic_to_ned(lat, 10.001, 5.0, lat, 10.0, 5.0)
    np.testing.assert_allclose(ned, [enu[1], enu[0], -enu[2]])


@pytest.mark.parametrize("lat0", [-89.9, -33.9, 0.0, 37.87, 60.0, 89.99])
def test_round_trip_sub_millimetre(lat0: float) -> None:
    rng = np.random.default_rng(7)
    enu = rng.uniform(-5000, 5000, (1000, 3)) * [1, 1, 0.1]
    lon0, alt0 = -122.26, 50.0
    lat, lon, alt = g.enu_to_geodetic(enu, lat0, lon0, alt0)
    back = g.geodetic_to_enu(lat, lon, alt, lat0, lon0, alt0)
    assert np.abs(back - enu).max() < 1e-3
    lat2, lon2, alt2 = g.ecef_to_geodetic(g.geodetic_to_ecef(lat, lon, alt))
    assert np.abs(lat2 - lat).max() < 1e-9 and np.abs(alt2 - alt).max() < 1e-3
    assert np.abs((lon2 - lon + 180) % 360 - 180).max() < 1e-9


def test_fixes_to_enu_drops_invalid_and_uses_first_valid() -> None:
    lat = np.array([np.nan, 37.0, 37.0, 37.001, 37.002])
    lon = np.array([-122.0, -122.0, -122.0, -122.0, -122.0])
    alt = np.zeros(5)
    status = np.array([0, -1, 0, 1, 2], np.int8)  # second fix: STATUS_NO_FIX
    enu, ok, origin = g.fixes_to_enu(lat, lon, alt, status)
    np.testing.assert_array_equal(ok, [False, False, True, True, True])
    assert origin == (37.0, -122.0, 0.0)
    np.testing.assert_allclose(enu[0], 0, atol=1e-9)
    assert 110.9 < enu[1, 1] < 111.1 and enu.shape == (3, 3)
    enu2, _, o2 = g.fixes_to_enu(lat, lon, alt, status, origin=(36.999, -122.0, 0.0))
    assert o2 == (36.999, -122.0, 0.0) and enu2[0, 1] == pytest.approx(enu[1, 1], abs=0.01)
    with pytest.raises(ValueError, match="no valid GNSS fix"):
        g.fixes_to_enu(lat[:2], lon[:2], alt[:2], status[:2])
    with pytest.raises(ValueError, match="invalid geodetic origin"):
        g.geodetic_to_enu(0, 0, 0, np.nan, 0, 0)


def test_fixes_without_altitude_are_kept_and_null_island_is_not():
    """Phones often report no altitude (NaN): the fix is still a position. (0°, 0°) is what a
    logger writes before its first fix: dropped."""
    import numpy as np

    from pipeline.io.geodesy import fixes_to_enu

    lat = np.array([0.0, 57.7, 57.7001, 57.7002])
    lon = np.array([0.0, 11.97, 11.97, 11.97])
    alt = np.array([0.0, np.nan, 20.0, np.nan])
    enu, ok, origin = fixes_to_enu(lat, lon, alt, np.zeros(4), None)
    assert ok.tolist() == [False, True, True, True]
    assert origin[2] == 20.0  # the known altitude stands in for the unknown ones
    np.testing.assert_allclose(enu[:, 1], [0.0, 11.1, 22.3], atol=0.1)  # 0.0001° ≈ 11.1 m north
