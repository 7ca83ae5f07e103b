"""Stage ``error_analysis``: the sensor budget of eq. E.17 and Monte-Carlo error growth (Appendix E).

* Budget: the yaw-gyro error allowed for a lateral error e_y after a distance D at speed v
  (E.17), as a table over the configured e_y, D and v.
* Monte Carlo: noise-free vehicle truth on a straight line and on a steady circle, the simulated
  IMU300CC gyro (turn-on bias removed as from a rest interval of ``rest_s``, so the residual bias,
  bias instability and angle random walk remain), navigated with the Basic Algorithm. The spread
  of the lateral error on the line grows like t² (E.16) and the position error on the circle like
  t (E.22); the fitted exponents are reported.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.core.error_budget import gyro_error_allowed
from pipeline.core.navigate import Pose2D, navigate_basic
from pipeline.frames import G
from pipeline.sim.imu_sensor import GYRO_IMU300CC, gauss_markov
from pipeline.stages.registry import Arg, Stage


def _gyro_errors(rng: np.random.Generator, n: int, fs: float, rest_s: float) -> np.ndarray:
    """Yaw-gyro error after bias removal: residual of a rest-interval mean, drift, white noise."""
    m = GYRO_IMU300CC
    white = rng.standard_normal(n) * m.noise_density * np.sqrt(fs)
    drift = gauss_markov(rng, n, 1.0 / fs, m.bias_instability_sigma, m.bias_instability_tau_s)
    # The rest-interval mean removes the turn-on bias and the drift at the start, leaving the
    # mean of the noise over the interval (σ = N/√T) plus the drift's change since.
    residual = rng.standard_normal() * m.noise_density / np.sqrt(rest_s)
    return residual + (drift - drift[0]) + white


def monte_carlo(
    n_runs: int,
    duration_s: float,
    seed: int,
    speed: float = 7.0,
    radius: float = 40.0,
    fs: float = 100.0,
    rest_s: float = 15.0,
) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    t = np.arange(int(duration_s * fs) + 1) / fs
    t_ns = np.round(t * 1e9).astype(np.int64)
    u = np.full(t.size, speed)
    psi_dot = speed / radius
    phi = np.arctan(speed * psi_dot / G)  # thin-tyre steady turn, tan φ = uψ̇/g
    w_circle = psi_dot * np.cos(phi)  # eq. 1, so λ = 1 is exact for this truth
    lat = np.empty((n_runs, t.size))
    circ = np.empty((n_runs, t.size))
    true_x = radius * np.sin(psi_dot * t)
    true_y = radius * (1 - np.cos(psi_dot * t))
    for i in range(n_runs):
        e = _gyro_errors(rng, t.size, fs, rest_s)
        line = navigate_basic(t_ns, u, e, Pose2D(0, 0, 0), lam=1.0)
        lat[i] = line.y
        c = navigate_basic(t_ns, u, w_circle + e, Pose2D(0, 0, 0), lam=1.0)
        circ[i] = np.hypot(c.x - true_x, c.y - true_y)
    rms_lat = np.sqrt(np.mean(lat**2, axis=0))
    rms_circ = np.sqrt(np.mean(circ**2, axis=0))
    fit = (t >= 0.2 * duration_s) & (t > 0)
    k_line = float(np.polyfit(np.log(t[fit]), np.log(rms_lat[fit]), 1)[0])
    k_circ = float(np.polyfit(np.log(t[fit]), np.log(rms_circ[fit]), 1)[0])
    return {
        "t": t,
        "rms_lateral_line_m": rms_lat,
        "rms_position_circle_m": rms_circ,
        "exponent_line": k_line,
        "exponent_circle": k_circ,
        "runs": n_runs,
        "speed_mps": speed,
        "radius_m": radius,
        "rest_s": rest_s,
    }


def error_analysis(out_json: str | Path, out_figure: str | Path, params: dict[str, Any]) -> None:
    from pipeline.report.figures import figure_error_growth

    budget = []
    for e_y in params["lateral_error_m"]:
        for d in params["distance_m"]:
            a = gyro_error_allowed(e_y, d, params["speed_mps"])
            budget.append(
                {
                    "lateral_error_m": e_y,
                    "distance_m": d,
                    "speed_mps": params["speed_mps"],
                    "integrated_gyro_error_rad": a.integrated_rad,
                    "constant_bias_deg_s": float(np.rad2deg(a.bias_rad_s)),
                    "constant_bias_deg_h": float(np.rad2deg(a.bias_rad_s) * 3600),
                }
            )
    mc = monte_carlo(params["monte_carlo_runs"], params["duration_s"], params["seed"])
    out = {
        "budget_E17": budget,
        "monte_carlo": {k: v for k, v in mc.items() if not isinstance(v, np.ndarray)},
        "gyro_model": "IMU300CC prior of pipeline.sim.imu_sensor (ARW, Gauss-Markov bias instability), turn-on bias removed over a rest interval",
    }
    Path(out_json).parent.mkdir(parents=True, exist_ok=True)
    Path(out_json).write_text(json.dumps(out, indent=1, sort_keys=True) + "\n")
    figure_error_growth(mc, out_figure)


STAGES = (
    Stage(
        name="error-analysis",
        help="gyro budget of eq. E.17 and Monte-Carlo error growth (Appendix E)",
        outputs=(Arg("--out-json"), Arg("--out-figure")),
        section="error_analysis",
        call=lambda a, p: error_analysis(a.out_json, a.out_figure, p),
    ),
)
