"""Readers for surveyed track geometry in local metres: GeoJSON and CSV → :class:`Polyline`.

Input files are in a local planar frame, **east and north in metres** (the order GIS tools
write: x = east, y = north). The returned centreline is in the navigation frame of
:mod:`pipeline`, **x north, y east** (NED), so each vertex (east, north) becomes (north, east).

GeoJSON
    A ``Geometry`` (``LineString`` or ``Polygon``), a ``Feature`` holding one, or a
    ``FeatureCollection`` (choose the feature with ``feature=``; without it the collection must hold
    exactly one). Positions are ``[east_m, north_m]`` (a third element, height, is ignored). The
    file must not carry a ``"crs"`` member: RFC 7946 GeoJSON is WGS 84 longitude/latitude, and a
    file declaring any CRS is refused rather than misread as metres. A Polygon's exterior ring is
    the centreline (closed); interior rings are refused. A LineString whose last position repeats
    the first is a closed ring. Optional feature property ``road_width_m`` (positive number).
CSV
    A header with columns ``east_m`` and ``north_m`` (others are ignored), one vertex per row;
    blank lines and lines starting with ``#`` are skipped. A last row repeating the first closes
    the ring. CSV carries no properties; pass ``road_width_m=`` to attach one.

Vertices are kept in file order, which is the direction of travel unless ``direction`` ("cw" or
"ccw", closed rings only) asks for a given sense; consecutive duplicate vertices are dropped (a
zero-length segment has no normal). Malformed input raises :class:`SurveyFormatError` (a
``ValueError``) naming the file and the feature, vertex or line at fault.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pipeline.core.geometry import Polyline
from pipeline.errors import InputError

__all__ = [
    "SurveyFormatError",
    "SurveyGeometry",
    "read_survey",
    "read_survey_csv",
    "read_survey_geojson",
]


class SurveyFormatError(InputError):
    """A survey file that cannot be read as a centreline; the message names file and location."""


@dataclass(frozen=True)
class SurveyGeometry:
    """A surveyed centreline in NED (x north, y east) metres, with its optional road width."""

    centreline: Polyline
    road_width_m: float | None
    source: str


def _finite_number(v: Any) -> float | None:
    if isinstance(v, bool) or not isinstance(v, int | float):
        return None
    f = float(v)
    return f if math.isfinite(f) else None


def _finish(
    en: NDArray[np.float64],
    closed: bool | None,
    direction: str | None,
    road_width_m: Any,
    where: str,
    source: str,
) -> SurveyGeometry:
    """(east, north) vertices → SurveyGeometry: close, drop repeats, check, orient, swap to NED.

    ``closed=None`` closes the ring when the last vertex repeats the first; ``True`` closes it
    (dropping such a repeat); ``False`` keeps every vertex as an open line.
    """
    ring = en.shape[0] >= 2 and np.array_equal(en[0], en[-1])
    if closed is None:
        closed = bool(ring)
    if closed and ring:
        en = en[:-1]
    keep = np.ones(en.shape[0], bool)
    keep[1:] = np.any(np.diff(en, axis=0) != 0, axis=1)
    en = en[keep]
    while closed and en.shape[0] >= 2 and np.array_equal(en[0], en[-1]):
        en = en[:-1]  # the closing segment must not have zero length either
    if en.shape[0] < 2:
        raise SurveyFormatError(f"{where}: fewer than 2 distinct vertices")
    if closed and en.shape[0] < 3:
        raise SurveyFormatError(f"{where}: a closed ring needs at least 3 distinct vertices")
    ned = np.ascontiguousarray(en[:, ::-1])
    if direction is not None:
        if direction not in ("cw", "ccw"):
            raise ValueError(f"direction must be 'cw', 'ccw' or None, got {direction!r}")
        if not closed:
            raise SurveyFormatError(f"{where}: direction={direction!r} needs a closed ring")
        x, y = ned[:, 0], ned[:, 1]
        area = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))  # > 0: clockwise
        if (area > 0) != (direction == "cw"):
            ned = ned[::-1].copy()
    if road_width_m is not None:
        w = _finite_number(road_width_m)
        if w is None or w <= 0:
            raise SurveyFormatError(
                f"{where}: road_width_m must be a positive number, got {road_width_m!r}"
            )
        road_width_m = w
    return SurveyGeometry(Polyline(ned, closed=closed), road_width_m, source)


def _positions(coords: Any, where: str) -> NDArray[np.float64]:
    if not isinstance(coords, list):
        raise SurveyFormatError(f"{where}: coordinates must be a list of [east_m, north_m]")
    out = np.empty((len(coords), 2))
    for k, pos in enumerate(coords):
        if not isinstance(pos, list) or len(pos) not in (2, 3):
            raise SurveyFormatError(f"{where}, vertex {k}: expected [east_m, north_m], got {pos!r}")
        vals = [_finite_number(v) for v in pos[:2]]
        if None in vals:
            raise SurveyFormatError(
                f"{where}, vertex {k}: non-numeric or non-finite coordinate {pos!r}"
            )
        out[k] = vals
    return out


def _lonlat_to_en(lonlat: NDArray, origin: tuple[float, float, float]) -> NDArray:
    """(n, 2) longitude, latitude [°] → east, north [m] about a geodetic origin (on its plane)."""
    from pipeline.io.geodesy import geodetic_to_enu

    enu = geodetic_to_enu(lonlat[:, 1], lonlat[:, 0], np.full(len(lonlat), origin[2]), *origin)
    return np.asarray(enu)[:, :2]


def read_survey_geojson(
    path: str | Path,
    *,
    feature: int | str | None = None,
    direction: str | None = None,
    geodetic_origin: tuple[float, float, float] | None = None,
) -> SurveyGeometry:
    """Read a centreline from a GeoJSON file (see the module docstring).

    With ``geodetic_origin`` (lat °, lon °, alt m) the positions are RFC 7946 WGS-84
    ``[longitude, latitude]`` and become east/north metres about that origin (the GNSS
    reference's origin, so survey and GNSS share one frame); without it they are local metres.

    ``feature`` selects a feature of a FeatureCollection by index or by its ``id`` or
    ``properties.name``. ``direction`` orients a closed ring clockwise or counter-clockwise seen
    from above; ``None`` keeps the file's vertex order.
    """
    path = Path(path)
    name = str(path)
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise SurveyFormatError(f"{name}: invalid JSON at line {exc.lineno}: {exc.msg}") from exc
    if not isinstance(doc, dict) or "type" not in doc:
        raise SurveyFormatError(f"{name}: not a GeoJSON object (no 'type')")
    if "crs" in doc and geodetic_origin is None:
        raise SurveyFormatError(
            f"{name}: has a 'crs' member; expected a crs-less file in local east/north metres"
        )
    where = name
    props: dict[str, Any] = {}
    geom: Any = doc
    if doc["type"] == "FeatureCollection":
        feats = doc.get("features")
        if not isinstance(feats, list) or not feats:
            raise SurveyFormatError(f"{name}: FeatureCollection has no features")
        if feature is None:
            if len(feats) != 1:
                raise SurveyFormatError(
                    f"{name}: FeatureCollection has {len(feats)} features; choose one with feature="
                )
            idx = 0
        elif isinstance(feature, int):
            if not -len(feats) <= feature < len(feats):
                raise SurveyFormatError(f"{name}: no feature {feature} (has {len(feats)})")
            idx = feature
        else:
            hits = [
                i
                for i, f in enumerate(feats)
                if isinstance(f, dict)
                and (f.get("id") == feature or (f.get("properties") or {}).get("name") == feature)
            ]
            if len(hits) != 1:
                raise SurveyFormatError(
                    f"{name}: {len(hits)} features have id or name {feature!r}, expected 1"
                )
            idx = hits[0]
        doc = feats[idx]
        where = f"{name}: feature {idx}"
        if not isinstance(doc, dict) or doc.get("type") != "Feature":
            raise SurveyFormatError(f"{where}: not a GeoJSON Feature")
    if doc.get("type") == "Feature":
        if where == name:
            where = f"{name}: feature"
        props = doc.get("properties") or {}
        if not isinstance(props, dict):
            raise SurveyFormatError(f"{where}: properties must be an object")
        geom = doc.get("geometry")
        if not isinstance(geom, dict):
            raise SurveyFormatError(f"{where}: has no geometry")
    gtype = geom.get("type")
    coords = geom.get("coordinates")
    closed: bool | None
    if gtype == "LineString":
        en, closed = _positions(coords, f"{where} (LineString)"), None
    elif gtype == "Polygon":
        if not isinstance(coords, list) or not coords:
            raise SurveyFormatError(f"{where} (Polygon): has no exterior ring")
        if len(coords) > 1:
            raise SurveyFormatError(
                f"{where} (Polygon): has {len(coords) - 1} interior ring(s); only the exterior "
                "ring (the centreline) is supported"
            )
        en, closed = _positions(coords[0], f"{where} (Polygon exterior ring)"), True
    else:
        raise SurveyFormatError(
            f"{where}: unsupported geometry type {gtype!r}; expected LineString or Polygon"
        )
    if geodetic_origin is not None:
        if np.any(np.abs(en[:, 1]) > 90) or np.any(np.abs(en[:, 0]) > 180):
            raise SurveyFormatError(f"{where}: positions are not longitude, latitude in degrees")
        en = _lonlat_to_en(en, geodetic_origin)
    return _finish(en, closed, direction, props.get("road_width_m"), where, name)


def read_survey_csv(
    path: str | Path,
    *,
    road_width_m: float | None = None,
    closed: bool | None = None,
    direction: str | None = None,
    geodetic_origin: tuple[float, float, float] | None = None,
) -> SurveyGeometry:
    """Read a centreline from a CSV of ``east_m,north_m`` vertices (see the module docstring).

    ``closed=None`` closes the ring only when the last row repeats the first; ``True`` closes it
    regardless; ``False`` keeps an open line even if it ends where it started.
    """
    path = Path(path)
    name = str(path)
    with path.open(newline="", encoding="utf-8") as fh:
        lines = [
            (k, ln) for k, ln in enumerate(fh, start=1) if ln.strip() and not ln.startswith("#")
        ]
    if not lines:
        raise SurveyFormatError(f"{name}: empty file (expected a header east_m,north_m)")
    rows = list(csv.reader(ln for _, ln in lines))
    header = [h.strip() for h in rows[0]]
    cols = ("longitude", "latitude") if geodetic_origin is not None else ("east_m", "north_m")
    if geodetic_origin is not None:  # WGS-84 columns: longitude/latitude or lon/lat
        alias = {"lon": "longitude", "lat": "latitude"}
        header = [alias.get(h, h) for h in header]
    missing = [c for c in cols if c not in header]
    if missing:
        raise SurveyFormatError(
            f"{name}, line {lines[0][0]}: header lacks column(s) {', '.join(missing)} "
            f"(got {', '.join(header)})"
        )
    ie, inn = header.index(cols[0]), header.index(cols[1])
    en = np.empty((len(rows) - 1, 2))
    for r, ((lineno, _), row) in enumerate(zip(lines[1:], rows[1:], strict=True)):
        try:
            e, n = float(row[ie]), float(row[inn])
        except (IndexError, ValueError):
            raise SurveyFormatError(
                f"{name}, line {lineno}: expected numeric {','.join(cols)}, got {','.join(row)!r}"
            ) from None
        if not (math.isfinite(e) and math.isfinite(n)):
            raise SurveyFormatError(f"{name}, line {lineno}: non-finite coordinate")
        en[r] = e, n
    if geodetic_origin is not None:
        en = _lonlat_to_en(en, geodetic_origin)
    return _finish(en, closed, direction, road_width_m, name, name)


def read_survey(path: str | Path, **kwargs: Any) -> SurveyGeometry:
    """Read a survey by file suffix: ``.geojson``/``.json`` or ``.csv``; keyword arguments pass on."""
    suffix = Path(path).suffix.lower()
    if suffix in (".geojson", ".json"):
        return read_survey_geojson(path, **kwargs)
    if suffix == ".csv":
        return read_survey_csv(path, **kwargs)
    raise SurveyFormatError(f"{path}: unknown survey format {suffix!r} (use .geojson or .csv)")
