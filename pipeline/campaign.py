"""From the validated config to domain objects: the survey, start poses, λ grids, sim parameters.

Pure functions of plain dicts (the config after schema validation has filled its defaults).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline.core.geometry import RoundedRectangle
from pipeline.core.navigate import Pose2D
from pipeline.frames import G, wrap_angle


def survey_from_config(survey: dict[str, Any]) -> RoundedRectangle:
    """The ``survey`` config section (east/north, compass heading) as a rectangle in NED."""
    east, north = survey["origin_en_m"]
    return RoundedRectangle(
        length_m=survey["length_m"],
        width_m=survey["width_m"],
        road_width_m=survey["road_width_m"],
        corner_radius_m=survey["corner_radius_m"],
        origin_x=float(north),
        origin_y=float(east),
        heading=float(np.deg2rad(survey["heading_deg"])),
    )


def start_pose(run: dict[str, Any], survey: RoundedRectangle) -> Pose2D:
    """The run's initial pose for the ``survey`` policy.

    ``start.along_m`` puts it on the centreline of the survey's first side, that far from the
    corner where travel along the side begins (the first corner for cw, the second for ccw),
    heading along the side in the direction of travel.
    """
    start = run.get("start") or {}
    if {"east_m", "north_m", "heading_deg"} <= start.keys():
        return Pose2D(
            float(start["north_m"]), float(start["east_m"]), float(np.deg2rad(start["heading_deg"]))
        )
    if "along_m" not in start:
        raise ValueError("start: give either along_m, or east_m, north_m and heading_deg")
    along = float(start["along_m"])
    if not 0 <= along <= survey.length_m:
        raise ValueError(f"start.along_m={along} is not on the first side (0..{survey.length_m} m)")
    if run["direction"] == "cw":
        a, psi = along, survey.heading
    else:
        a, psi = survey.length_m - along, survey.heading + np.pi
    x, y = survey.from_local(np.array(a), np.array(0.0))
    return Pose2D(float(x), float(y), float(wrap_angle(psi)))


def lambda_grid(spec: dict[str, float]) -> np.ndarray:
    """λ values start, start + step, …, ≤ stop (rounded to 1e-9 so grids are exact decimals)."""
    n = int(np.floor((spec["stop"] - spec["start"]) / spec["step"] + 1e-9)) + 1
    if n < 1:
        raise ValueError("sweep.lambda: stop must be >= start")
    return np.round(spec["start"] + spec["step"] * np.arange(n), 9)


def vehicle_params(sim: dict[str, Any]):
    from pipeline.sim.vehicle import VehicleParams

    return VehicleParams(
        com_height_m=sim["com_height_m"],
        crown_radius_front_m=sim["crown_radius_front_m"],
        crown_radius_rear_m=sim["crown_radius_rear_m"],
        wheel_radius_rear_m=sim["wheel_radius_rear_m"],
        roll_natural_freq_rad_s=sim["roll_natural_freq_rad_s"],
    )


def tyre_lambda(sim: dict[str, Any], lateral_accel_g: float = 0.3) -> float:
    """λ that the simulated machine's toroidal tyres imply at a given lateral acceleration.

    With a knife-edge tyre sin φ = uω/g holds exactly; with crown radius t the machine leans to
    φ = φ₀ + asin(t sin φ₀/(h − t)) and the gyro reads ω = ψ̇ cos φ, so eq. 2 needs
    λ = g sin φ / (u ω) = sin φ / (tan φ₀ cos φ) = tan φ / tan φ₀ (reference doc §3).
    """
    from pipeline.sim.vehicle import roll_steady_toroidal

    vp = vehicle_params(sim)
    phi = float(
        roll_steady_toroidal(np.array(lateral_accel_g * G), vp.com_height_m, vp.crown_radius_m)
    )
    return float(np.tan(phi) / lateral_accel_g)
