"""GIS exports: GeoJSON (RFC 7946) and GPX 1.1 read back, coordinates against an independent
spherical-earth-free reference (the meridian and prime-vertical radii of WGS-84)."""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from pipeline.io.geodesy import WGS84_A, WGS84_E2, enu_to_geodetic
from pipeline.io.tables import empty_columns, write_table
from pipeline.stages.export_gis import export_gis

GPX_NS = "{http://www.topografix.com/GPX/1/1}"
SURVEY = {
    "length_m": 167.0,
    "width_m": 124.0,
    "road_width_m": 7.3,
    "corner_radius_m": 10.0,
    "origin_en_m": [0.0, 0.0],
    "heading_deg": 90.0,
}


def _radii(lat_deg):
    """Meridian (M) and prime-vertical (N) radii of curvature of WGS-84 at a latitude."""
    s2 = np.sin(np.radians(lat_deg)) ** 2
    n = WGS84_A / np.sqrt(1 - WGS84_E2 * s2)
    return n * (1 - WGS84_E2) / (1 - WGS84_E2 * s2), n


def test_enu_to_geodetic_small_offsets_follow_the_radii_of_curvature():
    """10 m north / east of (45°, 7°): Δlat = 10/M, Δlon = 10/(N cos φ) (to 1e-10°: the tangent
    plane leaves the ellipsoid by 8 µm there)."""
    lat0, lon0 = 45.0, 7.0
    m, n = _radii(lat0)
    lat, lon, _ = enu_to_geodetic(np.array([[0.0, 10.0, 0.0], [10.0, 0.0, 0.0]]), lat0, lon0, 0.0)
    assert lat[0] - lat0 == pytest.approx(np.degrees(10.0 / m), abs=1e-10)
    assert lon[0] == pytest.approx(lon0, abs=1e-12)
    assert lon[1] - lon0 == pytest.approx(
        np.degrees(10.0 / (n * np.cos(np.radians(lat0)))), abs=1e-10
    )
    assert lat[1] == pytest.approx(lat0, abs=1e-10)


def _tables(tmp_path, gnss_origin=None):
    t = np.arange(50, dtype=np.int64) * 100_000_000
    x = np.linspace(0.0, 40.0, t.size)  # north
    y = 3.0 + 0.1 * x  # east
    cols = {
        "t_ns": t,
        "x_m": x,
        "y_m": y,
        "yaw_rad": np.zeros(t.size),
        "roll_rad": np.zeros(t.size),
        "speed_mps": np.full(t.size, 4.0),
    }
    for name in ("basic", "noroll"):
        write_table(tmp_path / f"path_{name}.parquet", "path", cols, {"test": True})
    ref = {k: cols[k] for k in ("t_ns", "x_m", "y_m", "yaw_rad", "roll_rad")}
    ref["pitch_rad"] = np.zeros(t.size)
    prov = {"gnss_origin": gnss_origin} if gnss_origin else {"test": True}
    write_table(tmp_path / "reference.parquet", "reference", ref, prov)
    paths = {n: str(tmp_path / f"path_{n}.parquet") for n in ("basic", "noroll")}
    params = {"run_id": "r1", "run": {"direction": "cw"}, "survey": SURVEY, "ingest": {}}
    return paths, str(tmp_path / "reference.parquet"), params, x, y


@pytest.mark.parametrize("source", ["config", "provenance"])
def test_geojson_and_gpx_in_wgs84(tmp_path, source):
    origin = [48.0, 11.5, 520.0]
    paths, ref, params, x, y = _tables(tmp_path, origin if source == "provenance" else None)
    if source == "config":
        params["ingest"] = {"gnss_origin": origin}
    gj, gpx = tmp_path / "paths.geojson", tmp_path / "paths.gpx"
    export_gis(paths, ref, params, gj, gpx)
    doc = json.loads(gj.read_text())
    assert doc["type"] == "FeatureCollection"  # RFC 7946 §3.3
    names = [f["properties"]["name"] for f in doc["features"]]
    assert names == ["path_basic", "path_noroll", "reference", "survey"]
    m, n = _radii(origin[0])
    m, n = m + origin[2], n + origin[2]  # the paths lie on the origin's tangent plane, 520 m up
    for f in doc["features"]:
        assert f["type"] == "Feature" and f["geometry"]["type"] == "LineString"  # §3.2, §3.1.4
        c = np.array(f["geometry"]["coordinates"])
        assert c.ndim == 2 and c.shape[1] == 2 and len(c) >= 2
        assert np.all(np.abs(c[:, 0] - 11.5) < 0.01) and np.all(np.abs(c[:, 1] - 48.0) < 0.01)
    c = np.array(doc["features"][0]["geometry"]["coordinates"])  # path_basic: lon, lat order
    np.testing.assert_allclose(c[:, 1] - 48.0, np.degrees(x / m), atol=2e-8)
    np.testing.assert_allclose(
        c[:, 0] - 11.5, np.degrees(y / (n * np.cos(np.radians(48.0)))), atol=2e-8
    )
    survey = np.array(doc["features"][-1]["geometry"]["coordinates"])
    assert np.array_equal(survey[0], survey[-1])  # the closed centreline repeats its start
    root = ET.parse(gpx).getroot()
    assert root.tag == f"{GPX_NS}gpx" and root.get("version") == "1.1"
    trks = root.findall(f"{GPX_NS}trk")
    assert [t.find(f"{GPX_NS}name").text for t in trks] == names
    pts = trks[0].findall(f"{GPX_NS}trkseg/{GPX_NS}trkpt")
    lat = np.array([float(p.get("lat")) for p in pts])
    lon = np.array([float(p.get("lon")) for p in pts])
    np.testing.assert_allclose(lat, c[:, 1], atol=1e-8)
    np.testing.assert_allclose(lon, c[:, 0], atol=1e-8)
    # A rerun gives the same bytes.
    before = gj.read_bytes(), gpx.read_bytes()
    export_gis(paths, ref, params, gj, gpx)
    assert (gj.read_bytes(), gpx.read_bytes()) == before


def test_without_origin_local_metres_are_stated(tmp_path):
    paths, ref, params, x, y = _tables(tmp_path)
    gj, gpx = tmp_path / "paths.geojson", tmp_path / "paths.gpx"
    export_gis(paths, ref, params, gj, gpx)
    doc = json.loads(gj.read_text())
    assert doc["properties"]["crs"] == "local-ned-metres"
    f = doc["features"][0]
    assert f["properties"]["crs"] == "local-ned-metres"
    assert f["properties"]["axes"] == ["east_m", "north_m"]
    np.testing.assert_allclose(
        np.array(f["geometry"]["coordinates"]), np.column_stack([y, x]), atol=5e-4
    )
    root = ET.parse(gpx).getroot()
    assert root.findall(f"{GPX_NS}trk") == []
    assert "no GNSS origin" in root.find(f"{GPX_NS}metadata/{GPX_NS}desc").text


def test_empty_reference_is_left_out(tmp_path):
    paths, _, params, _, _ = _tables(tmp_path)
    write_table(tmp_path / "ref0.parquet", "reference", empty_columns("reference"), {})
    gj = tmp_path / "p.geojson"
    export_gis(paths, str(tmp_path / "ref0.parquet"), params, gj, tmp_path / "p.gpx")
    names = [f["properties"]["name"] for f in json.loads(gj.read_text())["features"]]
    assert names == ["path_basic", "path_noroll", "survey"]


def test_vector_formatting_is_the_scalar_rounding() -> None:
    """_fmt_all (one f-string per value) gives round(v, nd) written with nd decimals, negative
    zero unsigned, for values across twelve decades."""
    from pipeline.io.gis import _fmt, _fmt_all

    rng = np.random.default_rng(3)
    v = rng.normal(0, 1, 50_000) * 10.0 ** rng.integers(-10, 3, 50_000)
    v[:4] = [-0.0, -1e-12, 0.5e-8, -0.5e-3]
    for nd in (3, 8):
        assert _fmt_all(v, nd) == [_fmt(x, nd) for x in v]
    assert "-" not in "".join(_fmt_all(v[:2], 8))


def test_streamed_writer_matches_the_whole_file_writers(tmp_path) -> None:
    from pipeline.io.gis import LOCAL, WGS84, GisWriter, Track, write_geojson, write_gpx

    rng = np.random.default_rng(4)
    c = np.column_stack([-122.3 + rng.normal(0, 1e-3, 300), 37.9 + rng.normal(0, 1e-3, 300)])
    c[5] = np.nan
    tracks = [Track("p<1>", c, {"k": 1}), Track("one", c[:1], {}), Track("r", c[::-1], {})]
    for crs in (WGS84, LOCAL):
        write_geojson(tmp_path / "a.geojson", tracks, crs, {"run_id": "x"})
        write_gpx(tmp_path / "a.gpx", tracks, crs, "d")
        w = GisWriter(tmp_path / "b.geojson", tmp_path / "b.gpx", crs, {"run_id": "x"}, "d")
        for tr in tracks:
            w.add(tr)
        w.close()
        assert (tmp_path / "a.geojson").read_bytes() == (tmp_path / "b.geojson").read_bytes()
        assert (tmp_path / "a.gpx").read_bytes() == (tmp_path / "b.gpx").read_bytes()
        json.loads((tmp_path / "b.geojson").read_text())  # valid JSON
        ET.parse(tmp_path / "b.gpx")  # well-formed XML
