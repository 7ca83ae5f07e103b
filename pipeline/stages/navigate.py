"""Stage ``navigate``: signals → one ``path`` table per algorithm variant.

Variants (names used for files and tables): ``basic`` (pendulum roll, eq. 2, with λ),
``basic-<model>`` (Basic with another roll model of :data:`pipeline.core.roll.ROLL_MODELS`),
``noroll`` (ψ̇ = ω), ``simplified`` (Flowchart 3), ``complete`` (Flowchart 2) and ``refined``
(Flowchart 4, wheel ticks).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pipeline.campaign import start_pose, survey_from_config
from pipeline.core.navigate import NavPath, Pose2D, navigate_basic, navigate_noroll
from pipeline.core.refined import navigate_refined
from pipeline.core.strapdown import navigate_complete, navigate_simplified
from pipeline.io.tables import read_table, write_table

ALGORITHMS = ("basic", "noroll", "simplified", "complete", "refined")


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
    policy: str, run: dict[str, Any], survey_cfg: dict[str, Any], reference_path: str | Path
) -> Pose2D:
    """The initial pose under ``policy``: ``survey`` (the run's configured start; also the starting
    point of ``se2``, which aligns the finished path afterwards) or ``reference``."""
    if policy in ("survey", "se2"):
        return start_pose(run, survey_from_config(survey_cfg))
    ref, _ = read_table(reference_path, "reference")
    if ref["t_ns"].size == 0:
        raise ValueError(
            f"navigate.initial_pose=reference, but {reference_path} holds no reference trajectory"
        )
    return Pose2D(float(ref["x_m"][0]), float(ref["y_m"][0]), float(ref["yaw_rad"][0]))


def level_attitude(accel_at_rest: np.ndarray) -> tuple[float, float]:
    """Initial roll and pitch from the mean specific force at rest (levelling).

    At rest f = R_bn (0, 0, −g), so f = g (cos φ sin θ, −sin φ, −cos φ cos θ) (D.4 third row).
    """
    fx, fy, fz = np.mean(accel_at_rest, axis=0)
    phi = float(np.arctan2(-fy, -fz))
    theta = float(np.arctan2(fx, np.hypot(fy, fz)))
    return phi, theta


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


def navigate_variant(
    name: str,
    sig: dict[str, np.ndarray],
    pose0: Pose2D,
    params: dict[str, Any],
    wheel_ticks: dict | None,
) -> NavPath:
    t, u, w = sig["t_ns"], sig["speed_mps"], sig["gyro_z"]
    max_roll = np.deg2rad(params["max_roll_deg"])
    gyro = np.column_stack([sig["gyro_x"], sig["gyro_y"], sig["gyro_z"]])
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
        )
    if name == "noroll":
        return navigate_noroll(t, u, w, pose0)
    rest = sig["stationary"]
    if name == "simplified":
        # The thesis built both paths of Fig. 14 from the adjusted accelerometer speed (Fig. 11).
        speed = sig["speed_accel_mps"] if params["simplified_speed"] == "accel" else u
        nav = navigate_simplified(t, gyro, speed, pose0)
        nav.info["speed"] = params["simplified_speed"]
        return nav
    if name == "complete":
        accel = np.column_stack([sig["accel_x"], sig["accel_y"], sig["accel_z"]])
        # Level on the initial rest interval (the samples before the first moving one).
        n_rest = int(np.argmin(rest)) if rest[0] else 0
        phi0, theta0 = level_attitude(accel[: max(n_rest, 50)])
        nav = navigate_complete(t, gyro, accel, pose0, phi0=phi0, theta0=theta0)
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
) -> None:
    """Run every variant in ``out`` (variant → output path); ``params`` is the ``navigate`` section."""
    sig, meta = read_table(signals_path, "signals")
    pose0 = initial_pose(params["initial_pose"], run, survey_cfg, reference_path)
    wheel_ticks = read_table(wheel_ticks_path, "wheel_ticks")[0] if wheel_ticks_path else None
    prov = {
        "stage": "navigate",
        "initial_pose_policy": params["initial_pose"],
        "initial_pose": {"x_m": pose0.x, "y_m": pose0.y, "yaw_rad": pose0.psi},
        "signals_provenance": meta["provenance"],
    }
    ref = read_table(reference_path, "reference")[0] if params["initial_pose"] == "se2" else None
    for name, path in out.items():
        nav = navigate_variant(name, sig, pose0, params, wheel_ticks)
        extra = {"variant": name}
        if ref is not None:
            extra["se2_alignment"] = align_to_reference(nav, ref, params["align_seconds"])
        write_path(path, nav, {**prov, **extra})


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
