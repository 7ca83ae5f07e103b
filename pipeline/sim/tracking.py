"""Tracking the CDLF model with the Basic Algorithm (thesis §4.1, Fig. 5).

The CDLF model (:mod:`pipeline.sim.cdlf`) weaves at u ≈ 9 m/s with the roll alternating to about
±25°. Its forward speed u (of the rear contact point, what a rear-wheel speed sensor reads) and
its body rate ω₃ = ψ̇ cos φ (the gyro about b₃) are fed, noise-free, into
:func:`pipeline.core.navigate.navigate_basic` from the true initial pose, for λ = 1 and λ = 1.1.
The estimate is compared with the path of the rear contact point (the model's x, y states).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pipeline.core.navigate import Pose2D, navigate_basic
from pipeline.sim.cdlf import CDLFParams, gsxr_params, simulate_cdlf, weave_controller


def track_cdlf_weave(
    params: CDLFParams | None = None,
    *,
    t_end: float = 30.0,
    dt: float = 0.002,
    u_ref: float = 9.0,
    amplitude: float = np.deg2rad(25.0),
    period: float = 5.0,
    lambdas: tuple[float, ...] = (1.0, 1.1),
    pose0: Pose2D | None = None,
) -> dict:
    """Run the weave and navigate it with the Basic Algorithm.

    Returns ``t`` [s], ``t_ns``, the true path ``x_true``, ``y_true``, ``psi_true``, ``phi_true``,
    the signals ``u`` and ``omega3``, and for each λ in ``lambdas`` a dict under ``est[λ]`` with
    ``x``, ``y``, ``psi``, ``phi`` (the estimates), ``pos_err`` (|Δposition| against time [m]),
    ``max_pos_err`` and ``final_pos_err`` [m] and ``max_roll_err`` [rad]. ``sim`` holds the full
    simulation output and ``params`` the parameter set used. ``pose0`` (default north at
    the origin) is the true and the navigator's initial pose.
    """
    par = params if params is not None else gsxr_params()
    pose0 = pose0 if pose0 is not None else Pose2D(0.0, 0.0, 0.0)
    ctrl = weave_controller(par, u_ref=u_ref, amplitude=amplitude, period=period)
    x0 = {"x": pose0.x, "y": pose0.y, "psi": pose0.psi, "u": u_ref}
    sim = simulate_cdlf(par, ctrl, t_end, dt, x0)
    t_ns = np.round(sim["t"] * 1e9).astype(np.int64)
    est: dict[float, dict[str, NDArray | float]] = {}
    for lam in lambdas:
        path = navigate_basic(t_ns, sim["u"], sim["omega3"], pose0, lam=lam)
        err = np.hypot(path.x - sim["x"], path.y - sim["y"])
        est[lam] = {
            "x": path.x,
            "y": path.y,
            "psi": path.psi,
            "phi": path.phi,
            "pos_err": err,
            "max_pos_err": float(err.max()),
            "final_pos_err": float(err[-1]),
            "max_roll_err": float(np.max(np.abs(path.phi - sim["phi"]))),
        }
    return {
        "t": sim["t"],
        "t_ns": t_ns,
        "x_true": sim["x"],
        "y_true": sim["y"],
        "psi_true": sim["psi"],
        "phi_true": sim["phi"],
        "u": sim["u"],
        "omega3": sim["omega3"],
        "est": est,
        "distance": float(np.sum(np.hypot(np.diff(sim["x"]), np.diff(sim["y"])))),
        "sim": sim,
        "params": par,
    }
