"""Stage ``navigate``: signals → one ``path`` table per algorithm (Basic and No-roll)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from pipeline.campaign import start_pose, survey_from_config
from pipeline.core.navigate import NavPath, Pose2D, navigate_basic, navigate_noroll
from pipeline.io.tables import read_table, write_table

ALGORITHMS = ("basic", "noroll")


def initial_pose(
    policy: str, run: dict[str, Any], survey_cfg: dict[str, Any], reference_path: str | Path
) -> Pose2D:
    """The initial pose under ``policy``: ``survey`` (the run's configured start) or ``reference``."""
    if policy == "survey":
        return start_pose(run, survey_from_config(survey_cfg))
    ref, _ = read_table(reference_path, "reference")
    if ref["t_ns"].size == 0:
        raise ValueError(
            f"navigate.initial_pose=reference, but {reference_path} holds no reference trajectory"
        )
    return Pose2D(float(ref["x_m"][0]), float(ref["y_m"][0]), float(ref["yaw_rad"][0]))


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


def navigate_run(
    signals_path: str | Path,
    reference_path: str | Path,
    out: dict[str, str | Path],
    run: dict[str, Any],
    survey_cfg: dict[str, Any],
    params: dict[str, Any],
) -> None:
    """Run every algorithm in ``out`` (algorithm → output path); ``params`` is the ``navigate`` section."""
    sig, meta = read_table(signals_path, "signals")
    pose0 = initial_pose(params["initial_pose"], run, survey_cfg, reference_path)
    prov = {
        "stage": "navigate",
        "initial_pose_policy": params["initial_pose"],
        "initial_pose": {"x_m": pose0.x, "y_m": pose0.y, "yaw_rad": pose0.psi},
        "signals_provenance": meta["provenance"],
    }
    t, u, w = sig["t_ns"], sig["speed_mps"], sig["gyro_z"]
    for algo, path in out.items():
        if algo == "basic":
            nav = navigate_basic(
                t, u, w, pose0, lam=params["lambda"], max_roll=np.deg2rad(params["max_roll_deg"])
            )
        elif algo == "noroll":
            nav = navigate_noroll(t, u, w, pose0)
        else:
            raise ValueError(f"unknown algorithm {algo!r}; known: {ALGORITHMS}")
        write_path(path, nav, prov)
