"""Stage ``export-gis``: each path variant, the reference and the survey as GeoJSON and GPX.

Positions are NED metres (x north, y east) about the survey's local origin. They become WGS-84
longitude/latitude through :func:`pipeline.io.geodesy.enu_to_geodetic` (exact ECEF rotation, at
the origin's height: the tables are planar) when the GNSS origin is known: the config's
``ingest.gnss_origin``, or the one the ingest recorded in the reference table's provenance
(``gnss_origin``: the first valid NavSatFix). Otherwise the GeoJSON holds local metres, said in
its properties, and the GPX no track (:mod:`pipeline.io.gis`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pipeline.campaign import survey_from_config
from pipeline.io.gis import LOCAL, WGS84, GisWriter, Track
from pipeline.io.tables import read_table
from pipeline.progress import Progress
from pipeline.stages.registry import RUN_PARAMS, Arg, Param, Stage, pairs


def gnss_origin(params: dict[str, Any], ref_meta: dict[str, Any]) -> tuple[list[float], str] | None:
    """(lat °, lon °, alt m) of the local origin and where it came from, or None if unknown."""
    cfg = (params.get("ingest") or {}).get("gnss_origin")
    if cfg:
        return [float(v) for v in cfg], "config ingest.gnss_origin"
    rec = (ref_meta.get("provenance") or {}).get("gnss_origin")
    if rec:
        return [float(v) for v in rec], "first valid NavSatFix fix (reference table provenance)"
    return None


def ned_to_geodetic(
    x: np.ndarray, y: np.ndarray, origin: list[float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(lat °, lon °, ellipsoidal height m) of NED points (x north, y east, on the origin's
    tangent plane: the height rises as d²/2R away from the origin)."""
    from pipeline.io.geodesy import enu_to_geodetic

    x = np.asarray(x, np.float64)
    enu = np.column_stack([np.asarray(y, np.float64), x, np.zeros_like(x)])
    return enu_to_geodetic(enu, *origin)


def ned_to_lonlat(x: np.ndarray, y: np.ndarray, origin: list[float]) -> np.ndarray:
    """(n, 2) longitude, latitude [°] of NED points (x north, y east, on the origin's plane)."""
    lat, lon, _ = ned_to_geodetic(x, y, origin)
    return np.column_stack([lon, lat])


def export_gis(
    paths: dict[str, str],
    reference: str,
    params: dict[str, Any],
    out_geojson: str | Path,
    out_gpx: str | Path,
) -> None:
    """Write the run's path variants (``paths``: variant → path table), its reference (when the
    table has rows) and the survey's centreline to ``out_geojson`` and ``out_gpx``."""
    ref_cols, ref_meta = read_table(reference, "reference")
    org = gnss_origin(params, ref_meta)
    direction = params["run"]["direction"]
    survey = survey_from_config(params["survey"])
    meta: dict[str, Any] = {"run_id": params.get("run_id"), "generator": "motonav export-gis"}
    if org:
        meta["gnss_origin_lat_lon_alt"] = org[0]
        meta["gnss_origin_source"] = org[1]
    else:
        meta["note"] = (
            "no GNSS origin known (ingest.gnss_origin unset, reference not NavSatFix): "
            "coordinates are local metres (east, north) about the survey origin, not RFC 7946 "
            "WGS-84 positions"
        )
    crs = WGS84 if org else LOCAL

    def track(name: str, x: np.ndarray, y: np.ndarray, props: dict[str, Any]) -> Track:
        x = np.asarray(x, np.float64)
        y = np.asarray(y, np.float64)
        coords = ned_to_lonlat(x, y, org[0]) if org else np.column_stack([y, x])
        return Track(name, coords, props)

    # One table at a time, written as it is read (pipeline.io.gis.GisWriter): a long run's
    # dozen full-rate paths never sit in memory together.
    out = GisWriter(
        out_geojson,
        out_gpx,
        crs,
        meta,
        f"motonav run {params.get('run_id')}: paths, reference, survey",
    )
    progress = Progress(f"export-gis {params.get('run_id')}", len(paths) + 2)
    try:
        for name in sorted(paths):
            progress.update()
            cols, _ = read_table(paths[name], "path")
            if not cols["t_ns"].size:  # a skipped variant: metrics.json says why
                continue
            out.add(
                track(f"path_{name}", cols["x_m"], cols["y_m"], {"kind": "path", "variant": name})
            )
            del cols
        if ref_cols["t_ns"].size:
            out.add(track("reference", ref_cols["x_m"], ref_cols["y_m"], {"kind": "reference"}))
        if survey is not None:
            line = survey.centreline(direction)
            pts = np.asarray(line.points, np.float64)
            if line.closed:  # RFC 7946 §3.1.4 LineString: a closed ring repeats its first position
                pts = np.vstack([pts, pts[:1]])
            props = {"kind": "survey", "direction": direction}
            out.add(track("survey", pts[:, 0], pts[:, 1], props))
    finally:
        out.close()
    progress.done()


def _gnss_origin(cfg: dict[str, Any], run_id: str | None) -> dict[str, Any]:
    """Only the GNSS origin of the ingest section (what places a local path on the globe)."""
    return {"gnss_origin": cfg["ingest"].get("gnss_origin")}


#: The export stages' parameters (export_foxglove's too).
EXPORT_PARAMS = (*RUN_PARAMS, Param("ingest", dict, _gnss_origin))

STAGES = (
    Stage(
        name="export-gis",
        help="paths, reference and survey as GeoJSON and GPX (WGS-84 if known)",
        inputs=(Arg("--path", many="append", metavar="ALGO=PATH"), Arg("--reference")),
        outputs=(Arg("--out-geojson"), Arg("--out-gpx")),
        params=EXPORT_PARAMS,
        call=lambda a, p: export_gis(pairs(a.path), a.reference, p, a.out_geojson, a.out_gpx),
    ),
)
