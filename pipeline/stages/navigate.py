"""Stage ``navigate``: signals → one ``path`` table per algorithm variant.

Variants (names used for files and tables): ``basic`` (pendulum roll, eq. 2, with λ),
``basic-<model>`` (Basic with another roll model of :data:`pipeline.core.roll.ROLL_MODELS`),
``noroll`` (ψ̇ = ω), ``simplified`` (Flowchart 3), ``complete`` (Flowchart 2) and ``refined``
(Flowchart 4, wheel ticks).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.campaign import start_pose, survey_from_config
from pipeline.core.calibration import apply_calibration, calibrated_navigate
from pipeline.core.navigate import NavPath, Pose2D, navigate_basic, navigate_noroll
from pipeline.core.refined import navigate_refined
from pipeline.core.strapdown import navigate_complete, navigate_simplified
from pipeline.io.tables import read_columns, read_table, write_table
from pipeline.progress import Progress
from pipeline.stages.registry import RUN_PARAMS, Arg, Stage, pairs

ALGORITHMS = ("basic", "noroll", "simplified", "complete", "refined")

#: Signal columns every variant reads (time, forward speed u, yaw gyro ω₃) and those only some
#: algorithms read: the others are never loaded (each is 8 MB per million IMU samples).
_BASE_COLUMNS = ("t_ns", "speed_mps", "gyro_z")
_ALGORITHM_COLUMNS = {
    "basic": ("gyro_x",),  # the fused roll models' roll-rate gyro
    "noroll": (),
    "simplified": ("gyro_x", "gyro_y", "speed_accel_mps"),
    "complete": ("gyro_x", "gyro_y", "accel_x", "accel_y", "accel_z", "stationary"),
    "refined": (),
}


def variants(navigate: dict[str, Any]) -> list[str]:
    """The path variants the ``navigate`` config section asks for, in a stable order."""
    out = []
    for algo in navigate["algorithms"]:
        if algo == "basic":
            out += ["basic" if m == "pendulum" else f"basic-{m}" for m in navigate["roll_models"]]
        else:
            out.append(algo)
    return out


def initial_pose(
    policy: str,
    run: dict[str, Any],
    survey_cfg: dict[str, Any] | None,
    reference_path: str | Path,
    params: dict[str, Any] | None = None,
    signals: dict[str, np.ndarray] | None = None,
) -> tuple[Pose2D, int | None]:
    """The initial pose under ``policy`` and the time [ns] the path starts (None: the first sample).

    ``survey`` (the run's configured start; also the starting point of ``se2``, which aligns the
    finished path afterwards) or ``reference``: the reference's position at its first motion,
    heading along its course at the first moment of steady motion carried back to it through the
    yaw gyro of ``signals`` (:func:`reference_start`; without ``signals``, or with
    ``navigate.start_at: steady``, the path starts at the steady motion). ``params`` is the
    ``navigate`` section (its ``start_*`` keys; defaults when None).
    """
    if policy in ("survey", "se2"):
        survey = survey_from_config(survey_cfg) if survey_cfg else None
        if (
            survey is None
            and not {"east_m", "north_m", "heading_deg"} <= (run.get("start") or {}).keys()
        ):
            raise ValueError(
                f"navigate.initial_pose={policy} needs a survey (or an explicit runs.<run>.start "
                "pose); without one use initial_pose: reference"
            )
        return start_pose(run, survey), None
    ref, _ = read_table(reference_path, "reference")
    if ref["t_ns"].size == 0:
        raise ValueError(
            f"navigate.initial_pose=reference, but {reference_path} holds no reference trajectory"
        )
    pose, t0, _ = reference_start(ref, params or {}, signals)
    return pose, t0


def reference_start(
    ref: dict[str, np.ndarray],
    params: dict[str, Any],
    signals: dict[str, np.ndarray] | None = None,
) -> tuple[Pose2D, int, dict[str, Any]]:
    """Pose and time where a path following a reference trajectory starts.

    The first moment of *steady* motion is where the reference's speed (central difference over
    ``start_course_window_s``) stays above ``start_speed_mps`` for ``start_hold_s``; its course
    there is the heading, never the yaw of fixes at rest (GNSS course at rest is noise). A
    reference that never moves steadily is an error: there is no pose to start a path from.

    A ride that moves briefly, stops and rides on (a push off, a junction) moves before its
    first steady stretch; starting there would leave that part of the ride out of the path and
    its score. So, given the ``signals`` (de-biased yaw gyro) and unless ``start_at`` is
    ``steady``, the path starts at the *first motion* (speed above ``start_speed_mps`` for
    ``start_motion_min_s``), at the reference's position there; the course there is not yet
    defined (a metre or two of GNSS track), so the heading is the steady course carried back
    to it: ψ(t₁) = ψ(t₀) − ∫ ω dt from t₁ to t₀ (eq. 3 with cos φ ≈ 1 at these speeds).
    """
    from pipeline.core.motion import reference_velocity, steady_motion_start

    window = float(params.get("start_course_window_s", 1.0))
    v_min = float(params.get("start_speed_mps", 1.5))
    hold = float(params.get("start_hold_s", 3.0))
    tr = ref["t_ns"]
    step = 10_000_000  # a 100 Hz grid: the start is found to 10 ms
    grid = np.arange(int(tr[0]), int(tr[-1]) + 1, step, dtype=np.int64)
    speed, course, ok = reference_velocity(tr, ref["x_m"], ref["y_m"], grid, window)
    i = steady_motion_start(grid, speed, ok, v_min, hold)
    if i is None:
        raise ValueError(
            f"navigate.initial_pose=reference: the reference never moves faster than {v_min} m/s "
            f"for {hold} s (its top speed is {float(speed[ok].max()) if ok.any() else 0.0:.2f} m/s)"
            "; there is no moment of steady motion to start from"
        )
    t0 = int(grid[i])
    psi0 = float(course[i])
    info: dict[str, Any] = {
        "t_start_ns": t0,
        "speed_mps": float(speed[i]),
        "rule": f"first {hold} s above {v_min} m/s; course over {window} s",
    }
    j = None
    min_s = float(params.get("start_motion_min_s", 1.0))
    if signals is not None and params.get("start_at", "first_motion") != "steady":
        j = first_live_motion(grid, speed, ok, v_min, min_s, signals)
    if j is not None and j < i:
        t1 = int(grid[j])
        ts, w = signals["t_ns"], np.asarray(signals["gyro_z"], np.float64)
        inside = (ts >= t1) & (ts <= t0)
        if inside.sum() >= 2 and ts[0] <= t1:
            tt = (ts[inside] - t1).astype(np.float64) * 1e-9
            turned = float(np.sum(0.5 * (w[inside][1:] + w[inside][:-1]) * np.diff(tt)))
            info.update(
                steady_start_ns=t0,
                t_start_ns=t1,
                speed_mps=float(speed[j]),
                heading_carried_back_rad=-turned,
                rule=f"first motion ({min_s} s above {v_min} m/s), heading from the first "
                f"{hold} s above it (course over {window} s) carried back by the yaw gyro",
            )
            t0, psi0 = t1, psi0 - turned
    trf = (tr - tr[0]).astype(np.float64)
    x0 = float(np.interp(t0 - tr[0], trf, ref["x_m"]))
    y0 = float(np.interp(t0 - tr[0], trf, ref["y_m"]))
    return Pose2D(x0, y0, psi0), t0, info


#: A speed signal whose spread over 1 s stays below this [m/s] while it reads motion is frozen
#: (a logger repeating its last state estimate): real speed circuits jitter by cm/s.
FROZEN_SPEED_STD_MPS = 1e-3


def first_live_motion(
    grid: np.ndarray,
    speed: np.ndarray,
    ok: np.ndarray,
    v_min: float,
    min_s: float,
    signals: dict[str, np.ndarray],
) -> int | None:
    """Index on ``grid`` of the first stretch where the reference moves (above ``v_min`` for
    ``min_s``) and the speed signal is live there: reading motion and not frozen.

    A frozen speed (a real development log holds 2.93 m/s for its first 26 s while the bike is
    wheeled about and stood) cannot navigate that stretch: the path would run on at the frozen
    speed through the stop after it. Such a stretch is skipped, not navigated.
    """
    from pipeline.core.motion import moving_std

    moving = np.asarray(ok, bool) & (np.asarray(speed) > v_min)
    m = np.concatenate([[False], moving, [False]])
    edges = np.flatnonzero(np.diff(m.astype(np.int8)))
    ts = np.asarray(signals["t_ns"], np.int64)
    u = np.asarray(signals["speed_mps"], np.float64)
    if ts.size < 3:
        return None
    rate = 1e9 / max(float(np.median(np.diff(ts))), 1.0)
    spread = moving_std(u, max(int(rate), 3))
    for a, b in zip(edges[::2], edges[1::2], strict=True):
        if (int(grid[b - 1]) - int(grid[a])) * 1e-9 < min_s:
            continue
        inside = (ts >= grid[a]) & (ts <= grid[b - 1])
        live = inside & (u > 0.5 * v_min) & (spread > FROZEN_SPEED_STD_MPS)
        if live.any():
            return int(np.searchsorted(grid, ts[np.argmax(live)]))
    return None


def signal_columns(names: list[str]) -> list[str]:
    """The signal columns the path variants ``names`` read, in the table's order."""
    from pipeline.io.tables import SCHEMAS

    wanted = set(_BASE_COLUMNS)
    for name in names:
        wanted.update(_ALGORITHM_COLUMNS.get(name.split("-", 1)[0], ()))
    return [c for c in SCHEMAS["signals"].names if c in wanted]


def from_start(sig: dict[str, np.ndarray], t_start_ns: int | None) -> dict[str, np.ndarray]:
    """The signal rows from ``t_start_ns`` on (all of them for None)."""
    if t_start_ns is None:
        return sig
    keep = sig["t_ns"] >= t_start_ns
    if keep.sum() < 2:
        raise ValueError("the path's start lies after the end of the IMU signals")
    first = int(np.argmax(keep))
    if keep[first:].all():
        # Time-ordered signals keep a tail: views, not copies of every column.
        return {k: v[first:] for k, v in sig.items()}
    return {k: v[keep] for k, v in sig.items()}


def level_attitude(accel_at_rest: np.ndarray) -> tuple[float, float]:
    """Initial roll and pitch from the mean specific force at rest (levelling).

    At rest f = R_bn (0, 0, −g), so f = g (cos φ sin θ, −sin φ, −cos φ cos θ) (D.4 third row).
    """
    fx, fy, fz = np.mean(accel_at_rest, axis=0)
    phi = float(np.arctan2(-fy, -fz))
    theta = float(np.arctan2(fx, np.hypot(fy, fz)))
    return phi, theta


def empty_path_columns() -> dict[str, np.ndarray]:
    """Columns of an empty ``path`` table (a skipped variant)."""
    from pipeline.io.tables import empty_columns

    return empty_columns("path")


def write_path(path: str | Path, nav: NavPath, provenance: dict[str, Any]) -> None:
    write_table(
        path,
        "path",
        {
            "t_ns": nav.t_ns,
            "x_m": nav.x,
            "y_m": nav.y,
            "yaw_rad": nav.psi,
            "roll_rad": nav.phi,
            "speed_mps": nav.u,
        },
        {**provenance, **nav.info},
    )


def _axes(sig: dict[str, np.ndarray], sensor: str) -> tuple[np.ndarray, ...]:
    """A triad's x, y, z columns, as the tuple the strapdown algorithms take instead of an
    (n, 3) stack (which would copy 24 B per sample)."""
    return tuple(sig[f"{sensor}_{a}"] for a in "xyz")


def navigate_variant(
    name: str,
    sig: dict[str, np.ndarray],
    pose0: Pose2D,
    params: dict[str, Any],
    wheel_ticks: dict | None,
    accel_speed_missing: str | None = None,
) -> NavPath:
    """One path variant. ``accel_speed_missing`` is the condition stage's reason for an
    accelerometer speed of NaN (the signals table's ``speed_accel`` provenance), if any."""
    t, u, w = sig["t_ns"], sig["speed_mps"], sig["gyro_z"]
    max_roll = np.deg2rad(params["max_roll_deg"])
    if name == "basic" or name.startswith("basic-"):
        model = "pendulum" if name == "basic" else name.split("-", 1)[1]
        return navigate_basic(
            t,
            u,
            w,
            pose0,
            lam=params["lambda"],
            max_roll=max_roll,
            roll=model,
            roll_params=params["roll_params"].get(model, {}),
            roll_rate=sig["gyro_x"],
        )
    if name == "noroll":
        return navigate_noroll(t, u, w, pose0)
    if name == "simplified":
        # The thesis built both paths of Fig. 14 from the adjusted accelerometer speed (Fig. 11).
        speed = sig["speed_accel_mps"] if params["simplified_speed"] == "accel" else u
        if not np.isfinite(speed).all():
            why = accel_speed_missing or "the log has no rest interval to anchor it"
            raise ValueError(
                f"simplified: no accelerometer speed (Fig. 11): {why} "
                "(navigate.simplified_speed: signals uses the speed signal)"
            )
        nav = navigate_simplified(t, _axes(sig, "gyro"), speed, pose0)
        nav.info["speed"] = params["simplified_speed"]
        return nav
    if name == "complete":
        accel = _axes(sig, "accel")
        rest = sig["stationary"]
        # Level on the initial rest interval (the samples before the first moving one).
        n_rest = int(np.argmin(rest)) if rest[0] else 0
        phi0, theta0 = level_attitude(np.column_stack([a[: max(n_rest, 50)] for a in accel]))
        nav = navigate_complete(t, _axes(sig, "gyro"), accel, pose0, phi0=phi0, theta0=theta0)
        nav.info.update(phi0=phi0, theta0=theta0)
        return nav
    if name == "refined":
        if wheel_ticks is None or wheel_ticks["t_ns"].size < 3:
            raise ValueError(
                "navigate.algorithms includes refined, but the run has no wheel ticks (ingest.topics.wheel_ticks)"
            )
        rf = params["refined"]
        tt = wheel_ticks["t_ns"]
        keep = (tt >= t[0]) & (tt <= t[-1])
        model = rf["roll_model"]
        rp = (
            {"lam": params["lambda"]}
            if model == "pendulum"
            else params["roll_params"].get(model, {})
        )
        return navigate_refined(
            t,
            w,
            tt[keep],
            float(wheel_ticks["increment_rad"][0]),
            rf["r1_m"],
            rf["r2_m"],
            pose0,
            roll=model,
            roll_params=rp,
            max_roll=max_roll,
            formula=rf["formula"],
        )
    raise ValueError(f"unknown path variant {name!r}; algorithms: {ALGORITHMS}")


def navigate_run(
    signals_path: str | Path,
    reference_path: str | Path,
    out: dict[str, str | Path],
    run: dict[str, Any],
    survey_cfg: dict[str, Any],
    params: dict[str, Any],
    wheel_ticks_path: str | Path | None = None,
    calibration_path: str | Path | None = None,
) -> None:
    """Run every variant in ``out`` (variant → output path); ``params`` is the ``navigate`` section.

    With ``calibration_path`` (stage calibrate's JSON, issue #27), its speed scale and yaw-gyro
    scale and bias are applied to the signals, and its λ and fused crossovers replace the
    configured ones."""
    sig, meta = read_columns(signals_path, "signals", signal_columns(list(out)))
    cal = applied_calibration(calibration_path)
    if cal:
        sig["speed_mps"], sig["gyro_z"] = apply_calibration(sig["speed_mps"], sig["gyro_z"], cal)
        params = calibrated_navigate(params, cal)
    pose0, t_start = initial_pose(
        params["initial_pose"], run, survey_cfg, reference_path, params, sig
    )
    sig = from_start(sig, t_start)
    wheel_ticks = read_table(wheel_ticks_path, "wheel_ticks")[0] if wheel_ticks_path else None
    prov = {
        "stage": "navigate",
        "initial_pose_policy": params["initial_pose"],
        "initial_pose": {"x_m": pose0.x, "y_m": pose0.y, "yaw_rad": pose0.psi},
        "path_start_ns": t_start,
        "signals_provenance": meta["provenance"],
        **({"calibration": cal} if cal else {}),
    }
    ref = read_table(reference_path, "reference")[0] if params["initial_pose"] == "se2" else None
    # One step per variant (a 1-hour 1 kHz variant takes seconds): a line at most every 10 s.
    progress = Progress(f"navigate {Path(signals_path).parent.name}", len(out))
    for name, path in out.items():
        progress.update(0)  # a line if 10 s have passed
        try:
            nav = navigate_variant(
                name, sig, pose0, params, wheel_ticks, meta["provenance"].get("speed_accel")
            )
        except ValueError as e:
            # One variant that cannot run (a missing signal) must not cost the others: it is
            # written empty, with the reason, and the score stage reports it as skipped.
            empty = empty_path_columns()
            write_table(path, "path", empty, {**prov, "variant": name, "skipped": str(e)})
            continue
        extra = {"variant": name}
        if ref is not None:
            extra["se2_alignment"] = align_to_reference(nav, ref, params["align_seconds"])
        write_path(path, nav, {**prov, **extra})
        # Free this path before the next variant runs rather than when ``nav`` is rebound.
        del nav
        progress.update()
    progress.done()


def applied_calibration(path: str | Path | None) -> dict[str, Any] | None:
    """The applied calibration of stage calibrate's JSON, or None (none given, or not applied)."""
    if not path:
        return None
    cal = json.loads(Path(path).read_text())
    return cal if cal.get("applied") else None


def align_to_reference(nav: NavPath, ref: dict[str, np.ndarray], seconds: float) -> dict[str, Any]:
    """The ``se2`` initial-pose policy: move the whole path by the rigid motion that best fits it
    to the reference over its first ``seconds`` of motion (Umeyama, no scale), in place."""
    from pipeline.core.trajectory_metrics import align_se2

    if ref["t_ns"].size == 0:
        raise ValueError(
            "navigate.initial_pose = se2 needs a reference trajectory (ingest.topics.reference)"
        )
    moving = np.flatnonzero(nav.u > 0.5)
    if moving.size < 2:
        raise ValueError("navigate.initial_pose = se2: the path never moves, nothing to align")
    t0 = nav.t_ns[moving[0]]
    mask = (nav.t_ns >= t0) & (nav.t_ns <= t0 + int(seconds * 1e9))
    mask &= (nav.t_ns >= ref["t_ns"][0]) & (nav.t_ns <= ref["t_ns"][-1])
    ref_xy = np.column_stack(
        [np.interp(nav.t_ns, ref["t_ns"], ref["x_m"]), np.interp(nav.t_ns, ref["t_ns"], ref["y_m"])]
    )
    r, t, yaw = align_se2(np.column_stack([nav.x, nav.y]), ref_xy, mask)
    xy = np.column_stack([nav.x, nav.y]) @ r.T + t
    nav.x, nav.y, nav.psi = xy[:, 0].copy(), xy[:, 1].copy(), nav.psi + yaw
    return {
        "yaw_rad": float(yaw),
        "t_m": [float(t[0]), float(t[1])],
        "samples": int(mask.sum()),
        "seconds_of_motion": float(seconds),
    }


STAGES = (
    Stage(
        name="navigate",
        help="signals -> path tables (Basic, No-roll, Simplified, Complete, Refined)",
        inputs=(
            Arg("--signals"),
            Arg("--reference"),
            Arg("--wheel-ticks", required=False),
            Arg("--calibration", required=False, help="stage calibrate's JSON, applied"),
        ),
        outputs=(Arg("--out", many="append", metavar="ALGO=PATH"),),
        params=RUN_PARAMS,
        call=lambda a, p: navigate_run(
            a.signals,
            a.reference,
            pairs(a.out),
            p["run"],
            p["survey"],
            p["navigate"],
            a.wheel_ticks,
            a.calibration,
        ),
    ),
)
