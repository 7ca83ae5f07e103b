"""Survey readers: GeoJSON and CSV in local east/north metres → NED Polyline."""

import json

import numpy as np
import pytest

from pipeline.core.geometry import RoundedRectangle
from pipeline.io.survey import (
    SurveyFormatError,
    read_survey,
    read_survey_csv,
    read_survey_geojson,
)

SV = RoundedRectangle(167.0, 124.0, 7.3, origin_x=12.0, origin_y=-30.0, heading=0.4)


def en(points_ned):
    """NED (north, east) vertices as [east, north] lists, the file convention."""
    return [[float(p[1]), float(p[0])] for p in points_ned]


def write_geojson(path, obj):
    path.write_text(json.dumps(obj))
    return path


def write_csv(path, rows, header="east_m,north_m"):
    path.write_text(header + "\n" + "\n".join(f"{e!r},{n!r}" for e, n in rows) + "\n")
    return path


def random_points(n=3000, seed=3):
    rng = np.random.default_rng(seed)
    a, b = rng.uniform(-30, 200, n), rng.uniform(-30, 160, n)
    return SV.from_local(a, b)


@pytest.mark.parametrize("direction", ["cw", "ccw"])
def test_rectangle_as_geojson_and_csv_matches_the_closed_form(tmp_path, direction):
    ring = en(SV.corners())  # clockwise in NED
    poly = {
        "type": "Feature",
        "properties": {"road_width_m": 7.3, "name": "block"},
        "geometry": {"type": "Polygon", "coordinates": [[*ring, ring[0]]]},
    }
    g = read_survey_geojson(write_geojson(tmp_path / "s.geojson", poly), direction=direction)
    c = read_survey_csv(write_csv(tmp_path / "s.csv", [*ring, ring[0]]), direction=direction)
    x, y = random_points()
    want = SV.cross_track_error(x, y, direction)
    for s in (g, c):
        assert s.centreline.closed
        assert s.centreline.length_m() == pytest.approx(SV.perimeter_m)
        xte, _ = s.centreline.cross_track_error(x, y)
        np.testing.assert_allclose(xte, want, atol=1e-9)
    assert g.road_width_m == 7.3 and c.road_width_m is None
    assert g.source.endswith("s.geojson")


def test_rounded_rectangle_as_linestring_ring(tmp_path):
    rounded = RoundedRectangle(167.0, 124.0, 7.3, 10.0, heading=-0.2)
    pts = rounded.centreline("cw", max_step_deg=0.05).points
    ring = en(pts)
    geo = {"type": "LineString", "coordinates": [*ring, ring[0]]}
    s = read_survey(write_geojson(tmp_path / "r.json", geo))
    assert s.centreline.closed and s.road_width_m is None
    np.testing.assert_allclose(s.centreline.points, pts)  # file order kept, swapped to NED
    x, y = rounded.from_local(*np.random.default_rng(0).uniform(-30, 190, (2, 2000)))
    xte, _ = s.centreline.cross_track_error(x, y)
    np.testing.assert_allclose(xte, rounded.cross_track_error(x, y, "cw"), atol=1e-5)


def test_axis_swap_and_open_lines(tmp_path):
    # One vertex due north of another: east 0, north 0 → 100 gives an NED segment along +x.
    s = read_survey_csv(write_csv(tmp_path / "l.csv", [(0.0, 0.0), (0.0, 100.0)]))
    np.testing.assert_array_equal(s.centreline.points, [[0.0, 0.0], [100.0, 0.0]])
    assert not s.centreline.closed
    xte, _ = s.centreline.cross_track_error(np.array([50.0]), np.array([2.0]))
    assert xte[0] == pytest.approx(2.0)  # east of a northbound line is right of travel
    # closed=False keeps a line that returns to its start open; closed=True closes without a repeat.
    tri = [(0.0, 0.0), (50.0, 0.0), (0.0, 50.0), (0.0, 0.0)]
    assert not read_survey_csv(write_csv(tmp_path / "t.csv", tri), closed=False).centreline.closed
    s = read_survey_csv(write_csv(tmp_path / "u.csv", tri[:3]), closed=True, road_width_m=6)
    assert s.centreline.closed and s.road_width_m == 6.0 and len(s.centreline.points) == 3


def test_extra_columns_comments_duplicates_and_collections(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("# surveyed 2004\nid,north_m,east_m\n\na,0,0\nb,0,0\nc,10,0\nd,10,5\n")
    s = read_survey_csv(p)
    np.testing.assert_array_equal(s.centreline.points, [[0, 0], [10, 0], [10, 5]])
    line = {"type": "LineString", "coordinates": [[0, 0], [0, 10, 1.5]]}
    fc = {
        "type": "FeatureCollection",
        "features": [
            {"type": "Feature", "id": "kerb", "properties": {}, "geometry": line},
            {"type": "Feature", "properties": {"name": "centre"}, "geometry": line},
        ],
    }
    f = write_geojson(tmp_path / "fc.geojson", fc)
    assert read_survey_geojson(f, feature="centre").centreline.points.shape == (2, 2)
    assert read_survey_geojson(f, feature=0).centreline.points.shape == (2, 2)
    with pytest.raises(SurveyFormatError, match="2 features"):
        read_survey_geojson(f)


def test_errors_name_the_file_and_the_place(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text("east_m,north_m\n0,0\n1,x\n")
    with pytest.raises(SurveyFormatError, match=r"bad\.csv, line 3"):
        read_survey_csv(p)
    p.write_text("x,y\n0,0\n")
    with pytest.raises(SurveyFormatError, match=r"bad\.csv, line 1: header lacks"):
        read_survey_csv(p)
    p.write_text("east_m,north_m\n0,0\n0,0\n")
    with pytest.raises(SurveyFormatError, match="fewer than 2 distinct"):
        read_survey_csv(p)
    p.write_text("east_m,north_m\n0,0\n1,nan\n")
    with pytest.raises(SurveyFormatError, match="line 3: non-finite"):
        read_survey_csv(p)

    g = tmp_path / "bad.geojson"
    cases = [
        ({"type": "Point", "coordinates": [0, 0]}, "unsupported geometry type 'Point'"),
        ({"type": "MultiLineString", "coordinates": []}, "unsupported geometry type"),
        ({"type": "LineString", "coordinates": [[0, 0]]}, "fewer than 2 distinct"),
        ({"type": "LineString", "coordinates": [[0, 0], [1, "2"]]}, r"vertex 1: non-numeric"),
        ({"type": "LineString", "coordinates": [[0, 0], [True, 2]]}, r"vertex 1: non-numeric"),
        (
            {
                "type": "FeatureCollection",
                "features": [{"type": "Feature", "properties": {}, "geometry": None}],
            },
            "feature 0: has no geometry",
        ),
        (
            {
                "type": "Feature",
                "properties": {"road_width_m": -3},
                "geometry": {"type": "LineString", "coordinates": [[0, 0], [1, 1]]},
            },
            "road_width_m must be a positive number",
        ),
        (
            {
                "type": "Polygon",
                "coordinates": [[[0, 0], [9, 0], [9, 9], [0, 0]], [[1, 1], [2, 1], [2, 2], [1, 1]]],
            },
            "interior ring",
        ),
        (
            {
                "type": "LineString",
                "crs": {"type": "name", "properties": {"name": "EPSG:4326"}},
                "coordinates": [[0, 0], [1, 1]],
            },
            "'crs' member",
        ),
    ]
    for obj, msg in cases:
        write_geojson(g, obj)
        with pytest.raises(SurveyFormatError, match=msg) as info:
            read_survey_geojson(g)
        assert "bad.geojson" in str(info.value)
    g.write_text('{"type": "LineString",\n "coordinates": [[0, 0], [1, 1]')
    with pytest.raises(SurveyFormatError, match="invalid JSON at line 2"):
        read_survey_geojson(g)
    write_geojson(g, {"type": "LineString", "coordinates": [[0, 0], [1, 1]]})
    with pytest.raises(SurveyFormatError, match="needs a closed ring"):
        read_survey_geojson(g, direction="cw")
    with pytest.raises(SurveyFormatError, match="unknown survey format"):
        read_survey(tmp_path / "s.kml")
