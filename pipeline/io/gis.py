"""GIS exports of tracks: GeoJSON (RFC 7946) and GPX 1.1 writers. Pure writers, no numerics.

A track is a name, a sequence of coordinates and a dict of properties. Coordinates are given
ready for the file: (longitude °, latitude °) when the GNSS origin is known, or local metres
(east, north) otherwise — the caller says which with ``crs`` and the files state it:

* GeoJSON: RFC 7946 §4 fixes WGS-84 longitude, latitude (in that order) and drops the old
  ``crs`` member, so local metres are not valid RFC 7946 positions; they are written anyway
  (viewers that take planar data read them) with ``"crs": "local-ned-metres"`` and the axis
  order (east, north) in the collection's and every feature's properties, where a reader looks.
* GPX 1.1 (https://www.topografix.com/GPX/1/1/gpx.xsd) has WGS-84 ``lat``/``lon`` attributes
  only, so with local metres :func:`write_gpx` writes a valid GPX without tracks whose metadata
  description says why (the workflow's outputs exist for every run).

Numbers are written with a fixed number of decimals (``decimals``, default 8 for degrees ≈ 1 mm,
3 for metres), and keys in a fixed order, so a rerun gives the same bytes.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.sax.saxutils import escape, quoteattr

import numpy as np

WGS84 = "wgs84-lonlat"
LOCAL = "local-ned-metres"


@dataclass(frozen=True)
class Track:
    """One polyline: ``coords`` (n, 2) in the file's axis order (lon, lat) or (east, north)."""

    name: str
    coords: np.ndarray
    properties: dict[str, Any] = field(default_factory=dict)


def _decimals(crs: str, decimals: int | None) -> int:
    if crs not in (WGS84, LOCAL):
        raise ValueError(f"crs must be {WGS84!r} or {LOCAL!r}, got {crs!r}")
    return decimals if decimals is not None else (8 if crs == WGS84 else 3)


def _fmt(v: float, nd: int) -> str:
    s = f"{round(float(v), nd):.{nd}f}"
    return "0." + "0" * nd if s == "-0." + "0" * nd else s  # no negative zero


def geojson_text(
    tracks: Sequence[Track], crs: str, properties: dict[str, Any], decimals: int | None = None
) -> str:
    """A GeoJSON FeatureCollection with one LineString Feature per track (RFC 7946 §3.1.4, §3.2,
    §3.3); NaN vertices are dropped (JSON has no NaN), a track left with < 2 is skipped."""
    nd = _decimals(crs, decimals)
    axes = ["lon_deg", "lat_deg"] if crs == WGS84 else ["east_m", "north_m"]
    feats = []
    for tr in tracks:
        c = np.asarray(tr.coords, np.float64).reshape(-1, 2)
        c = c[np.all(np.isfinite(c), axis=1)]
        if len(c) < 2:  # RFC 7946 §3.1.4: a LineString has two or more positions
            continue
        pos = ",".join(f"[{_fmt(a, nd)},{_fmt(b, nd)}]" for a, b in c)
        props = {"name": tr.name, "crs": crs, "axes": axes, **tr.properties}
        feats.append(
            '{"type":"Feature","properties":'
            + json.dumps(props, sort_keys=True, allow_nan=False)
            + ',"geometry":{"type":"LineString","coordinates":['
            + pos
            + "]}}"
        )
    head = json.dumps({"crs": crs, "axes": axes, **properties}, sort_keys=True, allow_nan=False)
    return (
        '{"type":"FeatureCollection","properties":'
        + head
        + ',"features":[\n'
        + ",\n".join(feats)
        + "\n]}\n"
    )


def write_geojson(
    path: str | Path,
    tracks: Sequence[Track],
    crs: str,
    properties: dict[str, Any],
    decimals: int | None = None,
) -> None:
    """Write :func:`geojson_text` to ``path`` (UTF-8, RFC 7946 §11's media type's encoding)."""
    Path(path).write_text(geojson_text(tracks, crs, properties, decimals), encoding="utf-8")


def gpx_text(tracks: Sequence[Track], description: str, decimals: int = 8) -> str:
    """A GPX 1.1 document with one ``<trk>`` of one ``<trkseg>`` per track (WGS-84 only: coords
    are (lon, lat)); NaN vertices are dropped. No timestamps: the tracks are geometry."""
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<gpx version="1.1" creator="motonav" xmlns="http://www.topografix.com/GPX/1/1">',
        f"<metadata><desc>{escape(description)}</desc></metadata>",
    ]
    for tr in tracks:
        c = np.asarray(tr.coords, np.float64).reshape(-1, 2)
        c = c[np.all(np.isfinite(c), axis=1)]
        desc = json.dumps(tr.properties, sort_keys=True, allow_nan=False)
        lines.append(f"<trk><name>{escape(tr.name)}</name><desc>{escape(desc)}</desc><trkseg>")
        for lon, lat in c:
            lines.append(
                f"<trkpt lat={quoteattr(_fmt(lat, decimals))} lon={quoteattr(_fmt(lon, decimals))}/>"
            )
        lines.append("</trkseg></trk>")
    lines.append("</gpx>")
    return "\n".join(lines) + "\n"


def write_gpx(path: str | Path, tracks: Sequence[Track], crs: str, description: str) -> None:
    """Write :func:`gpx_text` to ``path``. GPX has no local frame: for ``crs`` local metres the
    file holds no track, only a description saying so."""
    _decimals(crs, None)
    if crs != WGS84:
        tracks = []
        description += (
            " — no tracks: GPX 1.1 holds WGS-84 latitude/longitude only and no GNSS origin is"
            " known for this run (set ingest.gnss_origin or use a NavSatFix reference); the"
            " GeoJSON export has them in local metres"
        )
    Path(path).write_text(gpx_text(tracks, description), encoding="utf-8")
