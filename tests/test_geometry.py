"""Survey centreline and signed cross-track error."""

import numpy as np
import pytest

from pipeline.core.geometry import Polyline, RoundedRectangle


@pytest.mark.parametrize("rc", [0.0, 10.0])
@pytest.mark.parametrize("heading", [0.0, 1.1])
@pytest.mark.parametrize("direction", ["cw", "ccw"])
def test_closed_form_matches_polyline(rc, heading, direction):
    """The closed-form XTE equals the brute-force nearest-segment XTE of the centreline."""
    sv = RoundedRectangle(167, 124, 7.3, rc, origin_x=3.0, origin_y=-8.0, heading=heading)
    rng = np.random.default_rng(5)
    a, b = rng.uniform(-30, 200, 5000), rng.uniform(-30, 160, 5000)
    x, y = sv.from_local(a, b)
    brute, _ = sv.centreline(direction, max_step_deg=0.05).cross_track_error(x, y)
    np.testing.assert_allclose(sv.cross_track_error(x, y, direction), brute, atol=1e-5)


def test_known_points_and_signs():
    sv = RoundedRectangle(167, 124, 7.3)  # first side due north from the origin
    # One metre inside the block on the first side: right of travel when clockwise.
    x, y = np.array([80.0]), np.array([1.0])
    assert sv.cross_track_error(x, y, "cw")[0] == pytest.approx(1.0)
    assert sv.cross_track_error(x, y, "ccw")[0] == pytest.approx(-1.0)
    # Outside a sharp corner the distance is to the vertex.
    assert sv.signed_distance(np.array([-3.0]), np.array([-4.0]))[0] == pytest.approx(5.0)
    assert sv.perimeter_m == pytest.approx(2 * (167 + 124))


def test_rounded_perimeter():
    sv = RoundedRectangle(167, 124, 7.3, 10.0)
    assert sv.perimeter_m == pytest.approx(sv.centreline(max_step_deg=0.05).length_m(), rel=1e-7)


def test_open_polyline_sign_and_along_track():
    line = Polyline(np.array([[0.0, 0.0], [100.0, 0.0]]))  # due north
    xte, along = line.cross_track_error(np.array([30.0, 30.0]), np.array([2.0, -2.0]))
    np.testing.assert_allclose(xte, [2.0, -2.0])  # east of a northbound line is its right
    np.testing.assert_allclose(along, [30.0, 30.0])


def test_invalid_rectangle():
    with pytest.raises(ValueError, match="corner_radius_m"):
        RoundedRectangle(10, 10, 2, corner_radius_m=6)
