"""Stage ``export-foxglove``: a run's paths, reference, signals and survey as one MCAP for Foxglove.

Frames: the tables' NED metres (x north, y east, about the survey's local origin) become the ENU
frame ``map`` (x east, y north, z up), the frame Foxglove's 3D panel and ROS (REP 103) expect;
yaw ψ (from north towards east) becomes π/2 − ψ about +z. One foxglove.FrameTransform puts the
tables' own frame ``ned`` in ``map`` (a half turn about the north-east diagonal), so both are
named in Foxglove's frame tree.

Topics (``<v>`` is a path variant, or ``reference``; skipped variants have none):

- ``/tf`` foxglove.FrameTransform ``map`` → ``ned``, once at the first log time;
- ``/motonav/<v>/pose`` foxglove.PoseInFrame per sample (at most :data:`POSE_RATE_HZ`);
- ``/motonav/<v>/path`` foxglove.PosesInFrame, the whole path once (at most :data:`DRAW_RATE_HZ`);
- ``/motonav/<v>/fix`` foxglove.LocationFix per pose sample, when the GNSS origin is known
  (:func:`pipeline.stages.export_gis.gnss_origin`): Foxglove's Map panel;
- ``/motonav/<v>/state`` motonav.NavigationState: roll, yaw, yaw rate (the yaw's derivative),
  speed, cross-track error to the survey and position error against the reference;
- ``/motonav/signals`` motonav.Signals: the conditioned gyro z rate and speed;
- ``/motonav/survey`` foxglove.SceneUpdate: the survey's centreline as a line strip as wide as
  the road, when the run has a survey.

Log times are the tables' ``t_ns`` (the log's own clock), so the file overlays the raw log.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.campaign import survey_from_config
from pipeline.io.foxglove_mcap import (
    FRAME_TRANSFORM,
    LOCATION_FIX,
    POSE_IN_FRAME,
    POSES_IN_FRAME,
    SCENE_UPDATE,
    Topic,
    decimate,
    frame_transform,
    line_strip,
    location_fix_messages,
    ned_to_enu,
    pose_in_frame_messages,
    poses_in_frame,
    scene_update,
    series_messages,
    series_schema,
    write_foxglove_mcap,
)
from pipeline.io.tables import SCHEMAS, read_columns
from pipeline.progress import Progress
from pipeline.stages.export_gis import EXPORT_PARAMS, gnss_origin, ned_to_geodetic
from pipeline.stages.registry import Arg, Stage, pairs

#: Rate cap of the per-sample topics (poses, fixes, series) [Hz]; slower tables are kept whole.
POSE_RATE_HZ = 25.0
#: Rate cap of the whole-path PosesInFrame drawn in the 3D panel [Hz].
DRAW_RATE_HZ = 2.0
FRAME = "map"
#: Columns read: every one of a path table; of the reference, its track while the paths are
#: scored against it, and then what its own topics show (not pitch).
PATH_COLUMNS = tuple(SCHEMAS["path"].names)
_REFERENCE_XY = ("t_ns", "x_m", "y_m")
_REFERENCE_STATE = ("t_ns", "x_m", "y_m", "yaw_rad", "roll_rad")
NED_FRAME = "ned"
#: ``ned`` in ``map``: axes (north, east, down) = ENU (y, x, −z), a half turn about (1, 1, 0)/√2.
NED_IN_ENU = {"x": math.sqrt(0.5), "y": math.sqrt(0.5), "z": 0.0, "w": 0.0}

STATE_SCHEMA = series_schema(
    "motonav.NavigationState",
    {
        "roll_rad": "roll φ, right side down positive [rad]",
        "yaw_rad": "yaw ψ, NED: from north towards east (unwrapped) [rad]",
        "yaw_rate_rad_s": "dψ/dt, NED (clockwise seen from above positive) [rad/s]",
        "speed_mps": "forward speed u used [m/s]",
        "cross_track_error_m": "signed distance to the survey centreline, + right of travel [m]",
        "position_error_m": "distance to the reference at the same time [m]",
    },
    "A path's state against time (motonav path or reference table)",
)

SIGNALS_SCHEMA = series_schema(
    "motonav.Signals",
    {
        "gyro_z_rad_s": "filtered, de-biased rate about body z (down) [rad/s]",
        "speed_mps": "forward speed u, configured source [m/s]",
    },
    "Conditioned signals (motonav signals table)",
)


def _yaw_rate(t_ns: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """dψ/dt [rad/s] by central differences of the unwrapped yaw (NaN where undefined)."""
    if t_ns.size < 2:
        return np.full(t_ns.size, np.nan)
    ok = np.isfinite(yaw)
    out = np.full(t_ns.size, np.nan)
    if ok.sum() >= 2:
        t = (t_ns[ok] - t_ns[0]) * 1e-9
        with np.errstate(
            divide="ignore", invalid="ignore"
        ):  # repeated stamps: not finite, left out
            out[ok] = np.gradient(np.unwrap(yaw[ok]), t)
    return out


def _position_error(cols: dict[str, np.ndarray], ref: dict[str, np.ndarray]) -> np.ndarray:
    """Distance to the reference interpolated at the path's stamps (NaN outside its span)."""
    ok = np.isfinite(ref["x_m"]) & np.isfinite(ref["y_m"])
    if ok.sum() < 2:
        return np.full(cols["t_ns"].size, np.nan)
    rt = ref["t_ns"][ok]
    err = np.hypot(
        cols["x_m"] - np.interp(cols["t_ns"], rt, ref["x_m"][ok]),
        cols["y_m"] - np.interp(cols["t_ns"], rt, ref["y_m"][ok]),
    )
    return np.where((cols["t_ns"] >= rt[0]) & (cols["t_ns"] <= rt[-1]), err, np.nan)


def _track_topics(
    name: str,
    cols: dict[str, np.ndarray],
    state_at: Any,
    origin: list[float] | None,
) -> list[Topic]:
    """Pose, path, fix and state topics of one path table (or the reference).

    ``state_at(i)`` gives the state series at the sample indices ``i``: each is computed only
    where it is written (the topics are decimated), and nothing of the full-rate table outlives
    this call."""
    t = cols["t_ns"]
    okp = np.flatnonzero(np.isfinite(cols["x_m"]) & np.isfinite(cols["y_m"]))
    ok = okp[np.isfinite(cols["yaw_rad"][okp])]
    out: list[Topic] = []
    if ok.size:
        # Decimated first, then converted (pointwise): no full-rate copies of the columns.
        tk = t[ok]
        i = ok[decimate(tk, POSE_RATE_HZ)]
        x, y, yaw = ned_to_enu(cols["x_m"][i], cols["y_m"][i], cols["yaw_rad"][i])
        out.append(
            Topic(
                f"/motonav/{name}/pose",
                POSE_IN_FRAME,
                t[i],
                pose_in_frame_messages(t[i], x, y, yaw, FRAME),
            )
        )
        d = ok[decimate(tk, DRAW_RATE_HZ)]
        del tk
        x, y, yaw = ned_to_enu(cols["x_m"][d], cols["y_m"][d], cols["yaw_rad"][d])
        out.append(
            Topic(
                f"/motonav/{name}/path",
                POSES_IN_FRAME,
                t[ok[:1]],
                [poses_in_frame(int(t[ok[0]]), x, y, yaw, FRAME)],
            )
        )
    if origin is not None and okp.size:
        i = okp[decimate(t[okp], POSE_RATE_HZ)]
        lat, lon, alt = ned_to_geodetic(cols["x_m"][i], cols["y_m"][i], origin)
        out.append(
            Topic(
                f"/motonav/{name}/fix",
                LOCATION_FIX,
                t[i],
                location_fix_messages(t[i], lat, lon, alt, FRAME),
            )
        )
    i = decimate(t, POSE_RATE_HZ)
    out.append(
        Topic(f"/motonav/{name}/state", STATE_SCHEMA, t[i], series_messages(t[i], state_at(i)))
    )
    return out


def _path_state(
    cols: dict[str, np.ndarray], survey: Any, direction: str, ref: dict[str, np.ndarray]
) -> Any:
    """The state series of a path table at given indices (see :func:`_track_topics`)."""
    yaw_rate = _yaw_rate(cols["t_ns"], cols["yaw_rad"])  # central differences: the full rate

    def at(i: np.ndarray) -> dict[str, np.ndarray]:
        state = {
            "roll_rad": cols["roll_rad"][i],
            "yaw_rad": cols["yaw_rad"][i],
            "yaw_rate_rad_s": yaw_rate[i],
            "speed_mps": cols["speed_mps"][i],
        }
        if survey is not None:  # pointwise: the same at a sample whatever else is scored
            state["cross_track_error_m"] = survey.cross_track_error(
                cols["x_m"][i], cols["y_m"][i], direction
            )
        if ref["t_ns"].size:
            state["position_error_m"] = _position_error(
                {k: cols[k][i] for k in ("t_ns", "x_m", "y_m")}, ref
            )
        return state

    return at


def _reference_state(ref: dict[str, np.ndarray], survey: Any, direction: str) -> Any:
    """The state series of the reference at given indices."""
    yaw_rate = _yaw_rate(ref["t_ns"], ref["yaw_rad"])

    def at(i: np.ndarray) -> dict[str, np.ndarray]:
        state = {
            "roll_rad": ref["roll_rad"][i],
            "yaw_rad": ref["yaw_rad"][i],
            "yaw_rate_rad_s": yaw_rate[i],
        }
        if survey is not None:
            state["cross_track_error_m"] = survey.cross_track_error(
                ref["x_m"][i], ref["y_m"][i], direction
            )
        return state

    return at


def export_foxglove(
    paths: dict[str, str],
    reference: str,
    signals: str,
    params: dict[str, Any],
    out: str | Path,
) -> None:
    """Write the run's path variants (``paths``: variant → path table), reference, signals and
    survey to ``out`` (see the module docstring for the topics)."""
    # Through the loop over the paths only what their position error needs of the reference.
    ref, ref_meta = read_columns(reference, "reference", _REFERENCE_XY)
    org = gnss_origin(params, ref_meta)
    direction = params["run"]["direction"]
    survey = survey_from_config(params["survey"])
    origin = org[0] if org else None
    # One table at a time: read, turned into its (decimated) topics, dropped. A 1-hour 1 kHz
    # run has a dozen path tables of 3.6 M rows; held together they would take gigabytes.
    track_topics: list[Topic] = []
    starts: list[int] = []
    skipped = []
    for name in sorted(paths):
        cols, _ = read_columns(paths[name], "path", PATH_COLUMNS)
        if not cols["t_ns"].size:  # a skipped variant: metrics.json says why
            skipped.append(name)
            continue
        starts.append(int(cols["t_ns"][0]))
        track_topics += _track_topics(name, cols, _path_state(cols, survey, direction, ref), origin)
        del cols
    if ref["t_ns"].size:
        ref, _ = read_columns(reference, "reference", _REFERENCE_STATE)
        starts.append(int(ref["t_ns"][0]))
        track_topics += _track_topics(
            "reference", ref, _reference_state(ref, survey, direction), origin
        )
    del ref
    sig, _ = read_columns(signals, "signals", ("t_ns", "gyro_z", "speed_mps"))
    if sig["t_ns"].size:
        starts.append(int(sig["t_ns"][0]))
    t0 = min(starts, default=0)  # the static topics' log time: the run's first sample

    topics = [
        Topic(
            "/tf",
            FRAME_TRANSFORM,
            np.array([t0]),
            [frame_transform(t0, FRAME, NED_FRAME, (0.0, 0.0, 0.0), NED_IN_ENU)],
        )
    ]
    topics += track_topics
    if sig["t_ns"].size:
        i = decimate(sig["t_ns"], POSE_RATE_HZ)
        topics.append(
            Topic(
                "/motonav/signals",
                SIGNALS_SCHEMA,
                sig["t_ns"][i],
                series_messages(
                    sig["t_ns"][i],
                    {"gyro_z_rad_s": sig["gyro_z"][i], "speed_mps": sig["speed_mps"][i]},
                ),
            )
        )
    del sig
    if survey is not None:
        line = survey.centreline(direction)
        pts = np.asarray(line.points, np.float64)
        if line.closed:  # a LINE_STRIP closes only by repeating its first point
            pts = np.vstack([pts, pts[:1]])
        e, n, _ = ned_to_enu(pts[:, 0], pts[:, 1], np.zeros(len(pts)))
        road = line_strip(e, n, 2.0 * survey.half_width_m, (0.55, 0.55, 0.55, 0.5), z=-0.05)
        centre = line_strip(e, n, 0.15, (1.0, 1.0, 1.0, 0.9), z=-0.04)
        props = {"direction": direction, "road_width_m": f"{2.0 * survey.half_width_m:g}"}
        topics.append(
            Topic(
                "/motonav/survey",
                SCENE_UPDATE,
                np.array([t0]),
                [scene_update(t0, FRAME, "survey", [road, centre], props)],
            )
        )
    meta: dict[str, str] = {
        "run_id": str(params.get("run_id")),
        "generator": "motonav export-foxglove",
        "frame_map": "ENU (x east, y north, z up) about the survey's local origin [m]",
        "frame_ned": "motonav's tables: NED (x north, y east, z down), the same origin",
        "pose_rate_max_hz": f"{POSE_RATE_HZ:g}",
        "skipped_variants": json.dumps(skipped),
    }
    if org:
        meta["gnss_origin_lat_lon_alt"] = json.dumps(org[0])
        meta["gnss_origin_source"] = org[1]
    else:
        meta["note"] = (
            "no GNSS origin known (ingest.gnss_origin unset, reference not NavSatFix): no LocationFix topics"
        )
    # The messages are written one by one (JSON): a line at most every 10 s on a long run.
    progress = Progress(f"export-foxglove {params.get('run_id')}: messages", 0)
    write_foxglove_mcap(out, topics, meta, progress=lambda done, total: progress.update(k=done))
    progress.done()


STAGES = (
    Stage(
        name="export-foxglove",
        help="paths, reference, signals and survey as one MCAP for Foxglove",
        inputs=(
            Arg("--path", many="append", metavar="ALGO=PATH"),
            Arg("--reference"),
            Arg("--signals"),
        ),
        outputs=(Arg("--out"),),
        params=EXPORT_PARAMS,
        call=lambda a, p: export_foxglove(pairs(a.path), a.reference, a.signals, p, a.out),
    ),
)
