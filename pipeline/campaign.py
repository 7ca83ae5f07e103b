"""From the validated config to domain objects: the survey, start poses, λ grids, sim parameters.

Pure functions of plain dicts (the config after schema validation has filled its defaults).
"""

from __future__ import annotations

from dataclasses import asdict, fields
from typing import Any

import numpy as np

from pipeline.core.geometry import RoundedRectangle
from pipeline.core.navigate import Pose2D
from pipeline.frames import G, wrap_angle
from pipeline.sim.effects import Effects


class SurveyedPolyline:
    """A surveyed centreline read from a GeoJSON or CSV file (:mod:`pipeline.io.survey`).

    Offers the interface of :class:`RoundedRectangle` that the stages use: ``cross_track_error``,
    ``centreline``, ``half_width_m``, ``perimeter_m``, ``corners``.
    """

    def __init__(
        self,
        path: str,
        road_width_m: float | None,
        corner_angle_deg: float = 45.0,
        geodetic_origin: list[float] | None = None,
        corner_window_m: float = 20.0,
    ) -> None:
        from pipeline.io.survey import read_survey

        org = tuple(geodetic_origin) if geodetic_origin else None
        geo = read_survey(path, geodetic_origin=org) if org else read_survey(path)
        width = road_width_m if road_width_m is not None else geo.road_width_m
        if width is None:
            raise ValueError(
                f"survey.road_width_m: {path} gives no road width; set it in the config"
            )
        self.path = path
        self.road_width_m = float(width)
        self._line = geo.centreline  # in file order, oriented by centreline(direction)
        self._corner_angle = np.deg2rad(corner_angle_deg)
        self._corner_window = float(corner_window_m)

    @property
    def half_width_m(self) -> float:
        return 0.5 * self.road_width_m

    @property
    def perimeter_m(self) -> float:
        return self._line.length_m()

    def centreline(self, direction: str = "cw", max_step_deg: float = 1.0):
        from pipeline.core.geometry import Polyline

        p = np.asarray(self._line.points)
        if self._line.closed:
            d = np.vstack([p[1:], p[:1]]) - p
            area = 0.5 * np.sum(p[:, 0] * d[:, 1] - p[:, 1] * d[:, 0])  # > 0: clockwise in NED
            if (area > 0) != (direction == "cw"):
                p = p[::-1]
        return Polyline(p, closed=self._line.closed)

    def cross_track_error(self, x: np.ndarray, y: np.ndarray, direction: str) -> np.ndarray:
        return self.centreline(direction).cross_track_error(x, y)[0]

    def corners(self) -> np.ndarray:
        """The street corners: where the centreline turns by more than ``corner_angle_deg``
        within ``corner_window_m`` of arc length, one point per corner (its sharpest place).

        Curvature over a length, not the turn at one vertex: a survey sampled in 1° arcs turns
        by 1° at every vertex, yet its corners turn by 90° within a few metres.
        """
        p = np.asarray(self._line.points)
        closed = self._line.closed
        q = np.vstack([p, p[:1]]) if closed else p
        seg = np.hypot(*np.diff(q, axis=0).T)
        s = np.concatenate([[0.0], np.cumsum(seg)])
        step = 0.5
        st = np.arange(0.0, s[-1], step)
        xs, ys = np.interp(st, s, q[:, 0]), np.interp(st, s, q[:, 1])
        head = np.unwrap(
            np.arctan2(
                np.diff(ys, append=ys[:1] if closed else ys[-1:]),
                np.diff(xs, append=xs[:1] if closed else xs[-1:]),
            )
        )
        if not closed:
            head[-1] = head[-2] if head.size > 1 else head[-1]
        k = max(round(0.5 * self._corner_window / step), 1)
        n = st.size
        if n < 2 * k + 2:
            return np.zeros((0, 2))
        if closed:  # the turn across the window wraps around the ring
            lap = 2 * np.pi * np.sign(head[-1] - head[0])  # one full turn per lap
            ext = np.concatenate([head[-k:] - lap, head, head[:k] + lap])
            turn = np.abs(ext[2 * k :] - ext[: -2 * k])
        else:
            turn = np.zeros(n)
            turn[k:-k] = np.abs(head[2 * k :] - head[: -2 * k])
        hot = turn > self._corner_angle
        if closed and hot.all():
            return np.zeros((0, 2))
        out = []
        # Regions of sustained turning, each one corner, at the middle of its peak plateau.
        if closed and hot[0] and hot[-1]:  # a region across the ring's seam: rotate it away
            shift = int(np.argmin(hot))
        else:
            shift = 0
        hr, tr = np.roll(hot, -shift), np.roll(turn, -shift)
        m = np.concatenate([[False], hr, [False]])
        edges = np.flatnonzero(np.diff(m.astype(np.int8)))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            peak = tr[a:b].max()
            top = np.flatnonzero(tr[a:b] >= peak - 1e-3) + a  # the plateau, to 0.06°
            i = (round(0.5 * (top[0] + top[-1])) + shift) % n
            out.append((xs[i], ys[i]))
        return np.asarray(out, dtype=np.float64).reshape(-1, 2)


def survey_from_config(
    survey: dict[str, Any] | None,
) -> RoundedRectangle | SurveyedPolyline | None:
    """The ``survey`` config section as a geometry in NED, or None where there is no survey.

    ``type: rectangle`` (east/north origin and compass heading) gives a :class:`RoundedRectangle`;
    ``type: file`` reads a surveyed polyline or polygon (GeoJSON or CSV, local metres);
    ``type: none`` (the default when a config has no ``survey``) gives None.
    """
    if not survey or survey.get("type", "rectangle") == "none":
        return None
    if survey.get("type", "rectangle") == "file":
        if not survey.get("path"):
            raise ValueError("config key survey.path: needed when survey.type is file")
        if survey.get("crs", "local") == "wgs84" and not survey.get("gnss_origin"):
            raise ValueError(
                "config key survey.gnss_origin: a WGS-84 survey (survey.crs: wgs84) needs the "
                "geodetic origin of the local frame (or ingest.gnss_origin)"
            )
        return SurveyedPolyline(
            survey["path"],
            survey.get("road_width_m"),
            geodetic_origin=survey.get("gnss_origin") if survey.get("crs") == "wgs84" else None,
        )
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
    if not isinstance(survey, RoundedRectangle):
        # A surveyed polyline: along_m is measured along the centreline, in the direction of
        # travel, from its first vertex.
        line = survey.centreline(run["direction"])
        a, b = line.segments()
        seg = np.hypot(*(b - a).T)
        s0 = np.concatenate([[0.0], np.cumsum(seg)])
        if not 0 <= along <= s0[-1]:
            raise ValueError(
                f"start.along_m={along} is beyond the surveyed centreline ({s0[-1]:.1f} m)"
            )
        j = min(int(np.searchsorted(s0, along, side="right")) - 1, seg.size - 1)
        p = a[j] + (along - s0[j]) / seg[j] * (b[j] - a[j])
        d = b[j] - a[j]
        return Pose2D(float(p[0]), float(p[1]), float(np.arctan2(d[1], d[0])))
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


#: The simulator's effects that ``simulation.effects`` switches (all on by default): the fields of
#: :class:`pipeline.sim.effects.Effects`. Each one off is what the λ decomposition measures
#: (issue #16 item 4).
SIM_EFFECTS = tuple(f.name for f in fields(Effects))


def sim_effects(sim: dict[str, Any]) -> dict[str, bool]:
    """``simulation.effects`` with every missing switch on (unknown switches refused)."""
    return asdict(Effects.from_config(sim.get("effects")))


def effect_overrides(sim: dict[str, Any]) -> dict[str, Any]:
    """The one place where ``simulation.effects`` becomes simulator settings.

    ``vehicle``: :class:`~pipeline.sim.vehicle.VehicleParams` fields (sideslip off → no slip
    angle; braking pitch off → no suspension pitch; lean dynamics off → the steady-turn lean
    without rider lag; leaned wheel radius off → the rear wheel rolls on its upright radius).
    ``ideal_sensors``: sensor errors off → a noiseless, aligned IMU and a speed circuit without
    calibration error, jitter, timer quantisation or residual at rest (its pulse counting stays:
    that is the measurement itself). The other effects are the simulator's own
    (:class:`pipeline.sim.effects.Effects`, passed to ``simulate_truth``).
    """
    on = sim_effects(sim)
    vehicle: dict[str, Any] = {}
    if not on["sideslip"]:
        vehicle["sideslip_per_g_rad"] = 0.0
    if not on["braking_pitch"]:
        vehicle["pitch_per_accel_rad"] = 0.0
    return {"vehicle": vehicle, "ideal_sensors": not on["sensor_errors"]}


def vehicle_params(sim: dict[str, Any]):
    from pipeline.sim.vehicle import VehicleParams

    return VehicleParams(
        **{
            "com_height_m": sim["com_height_m"],
            "crown_radius_front_m": sim["crown_radius_front_m"],
            "crown_radius_rear_m": sim["crown_radius_rear_m"],
            "wheel_radius_rear_m": sim["wheel_radius_rear_m"],
            "roll_natural_freq_rad_s": sim["roll_natural_freq_rad_s"],
            "sideslip_per_g_rad": sim["sideslip_per_g_rad"],
            **effect_overrides(sim)["vehicle"],
        }
    )


def tyre_lambda(sim: dict[str, Any], lateral_accel_g: float = 0.3) -> float:
    """λ that the simulated machine's toroidal tyres imply at a given lateral acceleration.

    With a knife-edge tyre sin φ = uω/g holds exactly; with crown radius t the machine leans to
    φ = φ₀ + asin(t sin φ₀/(h − t)) and the gyro reads ω = ψ̇ cos φ, so eq. 2 needs
    λ = g sin φ / (u ω) = sin φ / (tan φ₀ cos φ) = tan φ / tan φ₀ (Cossalter, Motorcycle Dynamics, steady turning with toroidal tyres).
    """
    from pipeline.sim.vehicle import roll_steady_toroidal

    vp = vehicle_params(sim)
    phi = float(
        roll_steady_toroidal(np.array(lateral_accel_g * G), vp.com_height_m, vp.crown_radius_m)
    )
    return float(np.tan(phi) / lateral_accel_g)


def imu_model(sim: dict[str, Any]):
    """The simulator's IMU300CC model with the ``simulation.imu`` overrides (SI inside)."""
    from dataclasses import replace

    from pipeline.sim.imu_sensor import IMU300CC

    m = sim["imu"]
    if effect_overrides(sim)["ideal_sensors"]:
        return IMU300CC.noiseless()
    gyro = replace(
        IMU300CC.gyro,
        turn_on_bias_sigma=float(np.deg2rad(m["gyro_turn_on_bias_deg_s"])),
        bias_instability_sigma=float(np.deg2rad(m["gyro_bias_instability_deg_h"] / 3600.0)),
        bias_instability_tau_s=float(m["gyro_bias_tau_s"]),
        noise_density=float(np.deg2rad(m["gyro_arw_deg_rt_h"] / 60.0)),
        scale_factor_sigma=float(m["gyro_scale_factor_sigma"]),
        cross_axis_sigma=float(m["gyro_cross_axis_sigma"]),
    )
    accel = replace(
        IMU300CC.accel,
        turn_on_bias_sigma=1e-3 * G * m["accel_turn_on_bias_mg"],
        bias_instability_sigma=1e-3 * G * m["accel_bias_instability_mg"],
        noise_density=1e-3 * G * m["accel_vrw_mg_rt_hz"],
    )
    return replace(
        IMU300CC,
        gyro=gyro,
        accel=accel,
        misalignment_sigma_rad=float(np.deg2rad(m["misalignment_deg"])),
    )


def speed_circuit_model(sim: dict[str, Any]):
    """The wheel-speed circuit with the ``simulation.speed_circuit`` settings."""
    from pipeline.sim.wheel_sensor import SpeedCircuitModel

    c = sim["speed_circuit"]
    if effect_overrides(sim)["ideal_sensors"]:
        return SpeedCircuitModel(
            pulses_per_rev=c["pulses_per_rev"],
            calibrated_radius_m=sim["wheel_radius_rear_m"],
            rate_hz=c["rate_hz"],
            window_s=c["window_s"],
            timer_resolution_s=0.0,
            residual_probability=0.0,
        )
    return SpeedCircuitModel(
        pulses_per_rev=c["pulses_per_rev"],
        calibrated_radius_m=sim["wheel_radius_rear_m"],
        rate_hz=c["rate_hz"],
        window_s=c["window_s"],
        residual_probability=c["residual_probability"],
        residual_tau_s=c["residual_tau_s"],
    )
