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


def _fmt_all(v: np.ndarray, nd: int) -> list[str]:
    """:func:`_fmt` of every value, at C speed: formatting to ``nd`` decimals is the correctly
    rounded decimal, the same as formatting ``round(v, nd)``; a negative zero loses its sign."""
    out = [f"{x:.{nd}f}" for x in np.asarray(v, np.float64).tolist()]
    neg0 = "-0." + "0" * nd
    return [("0." + "0" * nd) if x == neg0 else x for x in out] if neg0 in out else out


def _finite(coords: np.ndarray) -> np.ndarray:
    c = np.asarray(coords, np.float64).reshape(-1, 2)
    return c[np.all(np.isfinite(c), axis=1)]


def _axes(crs: str) -> list[str]:
    return ["lon_deg", "lat_deg"] if crs == WGS84 else ["east_m", "north_m"]


def _geojson_head(crs: str, properties: dict[str, Any]) -> str:
    head = json.dumps(
        {"crs": crs, "axes": _axes(crs), **properties}, sort_keys=True, allow_nan=False
    )
    return '{"type":"FeatureCollection","properties":' + head + ',"features":[\n'


def _geojson_feature(tr: Track, crs: str, nd: int) -> str | None:
    """One LineString Feature, or None for a track with fewer than two finite vertices."""
    c = _finite(tr.coords)
    if len(c) < 2:  # RFC 7946 §3.1.4: a LineString has two or more positions
        return None
    a, b = _fmt_all(c[:, 0], nd), _fmt_all(c[:, 1], nd)
    pos = ",".join(f"[{x},{y}]" for x, y in zip(a, b, strict=True))
    props = {"name": tr.name, "crs": crs, "axes": _axes(crs), **tr.properties}
    return (
        '{"type":"Feature","properties":'
        + json.dumps(props, sort_keys=True, allow_nan=False)
        + ',"geometry":{"type":"LineString","coordinates":['
        + pos
        + "]}}"
    )


def geojson_text(
    tracks: Sequence[Track], crs: str, properties: dict[str, Any], decimals: int | None = None
) -> str:
    """A GeoJSON FeatureCollection with one LineString Feature per track (RFC 7946 §3.1.4, §3.2,
    §3.3); NaN vertices are dropped (JSON has no NaN), a track left with < 2 is skipped."""
    nd = _decimals(crs, decimals)
    feats = [f for f in (_geojson_feature(tr, crs, nd) for tr in tracks) if f is not None]
    return _geojson_head(crs, properties) + ",\n".join(feats) + "\n]}\n"


def write_geojson(
    path: str | Path,
    tracks: Sequence[Track],
    crs: str,
    properties: dict[str, Any],
    decimals: int | None = None,
) -> None:
    """Write :func:`geojson_text` to ``path`` (UTF-8, RFC 7946 §11's media type's encoding)."""
    Path(path).write_text(geojson_text(tracks, crs, properties, decimals), encoding="utf-8")


_GPX_HEAD = (
    '<?xml version="1.0" encoding="UTF-8"?>\n'
    '<gpx version="1.1" creator="motonav" xmlns="http://www.topografix.com/GPX/1/1">\n'
)


def _gpx_track(tr: Track, decimals: int) -> str:
    c = _finite(tr.coords)
    desc = json.dumps(tr.properties, sort_keys=True, allow_nan=False)
    lon, lat = _fmt_all(c[:, 0], decimals), _fmt_all(c[:, 1], decimals)
    pts = "".join(
        f"<trkpt lat={quoteattr(b)} lon={quoteattr(a)}/>\n" for a, b in zip(lon, lat, strict=True)
    )
    return f"<trk><name>{escape(tr.name)}</name><desc>{escape(desc)}</desc><trkseg>\n{pts}</trkseg></trk>\n"


def gpx_text(tracks: Sequence[Track], description: str, decimals: int = 8) -> str:
    """A GPX 1.1 document with one ``<trk>`` of one ``<trkseg>`` per track (WGS-84 only: coords
    are (lon, lat)); NaN vertices are dropped. No timestamps: the tracks are geometry."""
    body = "".join(_gpx_track(tr, decimals) for tr in tracks)
    return f"{_GPX_HEAD}<metadata><desc>{escape(description)}</desc></metadata>\n{body}</gpx>\n"


class GisWriter:
    """The GeoJSON and the GPX of :func:`write_geojson` / :func:`write_gpx`, written one track
    at a time (the same bytes), so that a run's dozen full-rate paths are never all in memory."""

    def __init__(
        self,
        geojson: str | Path,
        gpx: str | Path,
        crs: str,
        properties: dict[str, Any],
        description: str,
    ) -> None:
        self.nd = _decimals(crs, None)
        self.crs = crs
        self.n_feats = 0
        self._gj = open(geojson, "w", encoding="utf-8")
        self._gpx = open(gpx, "w", encoding="utf-8")
        self._gj.write(_geojson_head(crs, properties))
        if crs != WGS84:
            description += _GPX_NO_TRACKS
        self._gpx.write(f"{_GPX_HEAD}<metadata><desc>{escape(description)}</desc></metadata>\n")

    def add(self, tr: Track) -> None:
        feat = _geojson_feature(tr, self.crs, self.nd)
        if feat is not None:
            self._gj.write((",\n" if self.n_feats else "") + feat)
            self.n_feats += 1
        if self.crs == WGS84:
            self._gpx.write(_gpx_track(tr, 8))

    def close(self) -> None:
        self._gj.write("\n]}\n")
        self._gpx.write("</gpx>\n")
        self._gj.close()
        self._gpx.close()


_GPX_NO_TRACKS = (
    " — no tracks: GPX 1.1 holds WGS-84 latitude/longitude only and no GNSS origin is"
    " known for this run (set ingest.gnss_origin or use a NavSatFix reference); the"
    " GeoJSON export has them in local metres"
)


def write_gpx(path: str | Path, tracks: Sequence[Track], crs: str, description: str) -> None:
    """Write :func:`gpx_text` to ``path``. GPX has no local frame: for ``crs`` local metres the
    file holds no track, only a description saying so."""
    _decimals(crs, None)
    if crs != WGS84:
        tracks = []
        description += _GPX_NO_TRACKS
    Path(path).write_text(gpx_text(tracks, description), encoding="utf-8")
