"""Stage ``model_tracking``: the Basic Algorithm on simulated motorcycles (thesis Section 4).

* Fig. 5: the CDLF model (:mod:`pipeline.sim.cdlf`) weaving at u ≈ 9 m/s with roll up to ±25°.
* Fig. 7: a city block driven at 6 m/s in the turns and 10.5 m/s on the straights with roll up
  to 20° (the thesis used Stevens' ADAMS model; here the lean comes from this package's
  toroidal-tyre vehicle truth, :mod:`pipeline.sim.vehicle`).

Both feed noise-free u and ω₃ into the Basic Algorithm from the true initial pose and compare
the estimated path with the true one.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.core.geometry import RoundedRectangle
from pipeline.core.navigate import Pose2D, navigate_basic
from pipeline.frames import G
from pipeline.sim.route import block_route
from pipeline.sim.tracking import track_cdlf_weave
from pipeline.sim.vehicle import RiderParams, VehicleParams, simulate_truth
from pipeline.stages.registry import Arg, Stage


def track_city_block(lambdas: tuple[float, ...] = (1.0, 1.1), laps: float = 1.0) -> dict[str, Any]:
    """A 120 m × 90 m city block with 10 m kerb radii, 6 → 10.5 m/s, roll up to about 20°."""
    block = RoundedRectangle(120.0, 90.0, 7.0, 12.0)
    route = block_route(
        block,
        "cw",
        laps=laps,
        start_along_m=40.0,
        lane_offset_m=1.5,
        corner_radius_m=12.0,
        transition_m=4.0,
    )
    rider = RiderParams(
        cruise_speed_mps=10.5,
        max_lateral_accel_mps2=np.tan(np.deg2rad(18.0)) * G,
        rest_start_s=0.0,
        rest_end_s=0.0,
        accel_mps2=2.0,
        brake_mps2=3.0,
    )
    truth = simulate_truth(route, VehicleParams(), rider, fs_hz=100.0)
    pose0 = Pose2D(truth.x[0], truth.y[0], truth.psi[0])
    est = {}
    for lam in lambdas:
        nav = navigate_basic(truth.t_ns, truth.speed, truth.gyro[:, 2], pose0, lam=lam)
        err = np.hypot(nav.x - truth.x, nav.y - truth.y)
        est[lam] = {"x": nav.x, "y": nav.y, "pos_err": err, "max_pos_err": float(err.max())}
    moving = truth.speed > 0.5
    return {
        "t": (truth.t_ns - truth.t_ns[0]) * 1e-9,
        "x_true": truth.x,
        "y_true": truth.y,
        "est": est,
        "speed_range_mps": [float(truth.speed[moving].min()), float(truth.speed.max())],
        "max_roll_deg": float(np.rad2deg(np.abs(truth.phi).max())),
        "block": block,
    }


def model_tracking(out_json: str | Path, out_figure: str | Path) -> None:
    from pipeline.report.figures import figure_model_tracking

    weave = track_cdlf_weave()
    city = track_city_block()
    summary = {
        "cdlf_weave": {
            "description": "CDLF model (Appendix A), proportional roll controller, thesis Fig. 5",
            "speed_range_mps": [float(np.min(weave["u"])), float(np.max(weave["u"]))],
            "max_roll_deg": float(np.rad2deg(np.max(np.abs(weave["phi_true"])))),
            "max_position_error_m": {
                f"{lam:g}": e["max_pos_err"] for lam, e in weave["est"].items()
            },
        },
        "city_block": {
            "description": "120 m x 90 m block, toroidal-tyre vehicle truth, thesis Fig. 7",
            "speed_range_mps": city["speed_range_mps"],
            "max_roll_deg": city["max_roll_deg"],
            "max_position_error_m": {
                f"{lam:g}": e["max_pos_err"] for lam, e in city["est"].items()
            },
        },
    }
    Path(out_json).parent.mkdir(parents=True, exist_ok=True)
    Path(out_json).write_text(json.dumps(summary, indent=1, sort_keys=True) + "\n")
    figure_model_tracking(weave, city, out_figure)


STAGES = (
    Stage(
        name="model-tracking",
        help="Basic Algorithm on the CDLF weave and a city block (Figs. 5, 7)",
        outputs=(Arg("--out-json"), Arg("--out-figure")),
        call=lambda a, p: model_tracking(a.out_json, a.out_figure),
    ),
)
