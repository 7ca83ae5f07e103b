"""Kessler's Refined Algorithm (Flowchart 4, Appendix E): wheel ticks and one frame-fixed gyro.

Inputs: the gyro ω₃(t), sampled fast enough to be "effectively continuous", and the rear-wheel
tick times t_i, each meaning a wheel rotation Φ. Per tick:

1. v_i from E.2 or E.3 with the effective radius R = r₁ + r₂ cos φ (E.1). φ depends on v through
   the roll model, so v is first computed with R(φ = 0) = r₁ + r₂, then φ_i = φ(v_i, ω₃(t_i)),
   R_i and v_i again, and so on. This fixed point contracts by about q = (r₂ sin φ/R)(∂φ/∂v)v =
   (r₂ sin φ/R) tan φ per pass (pendulum), ≈ 0.03 at 18° on a motorcycle tyre: a single pass
   (the minimum, "iterate once") leaves ≈ 1e-4 rad, so passes are repeated until the roll
   changes by less than 1e-12 rad (at most ``_MAX_PASSES``; the count is in ``info``);
2. ψ from ψ̇ = ω₃ sec φ (E.5), integrated trapezoidally at the gyro rate, with φ evaluated at the
   gyro samples from v linearly interpolated between ticks (held before the first / after the
   last speed);
3. position E.4, x = ΣRΦ cos ψ, y = ΣRΦ sin ψ, with each step's distance d_i = R_iΦ laid along
   the arc between ψ_{i−1} and ψ_i (chord d·sinc(Δψ/2) at the mean heading) — E.4 literally,
   made second order; exact on a steady circle.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from pipeline.core.navigate import NavPath, Pose2D, integrate_yaw
from pipeline.core.roll import roll_model
from pipeline.core.velocity import e3_weights

_MAX_PASSES = 20


def _tick_speeds(dt: NDArray, d: NDArray, formula: str) -> NDArray:
    """v at every tick: E.3 where it is defined, E.2 at tick 1, tick 0 holds tick 1's value."""
    v = np.empty(d.shape)
    v[1:] = d[1:] / dt  # E.2
    if formula == "E.3" and d.size >= 3:
        v[2:] = d[2:] * e3_weights(dt[:-1], dt[1:])  # E.3 (as derived; see velocity.py)
    v[0] = v[1]
    return v


def navigate_refined(
    t_ns: NDArray[np.int64],
    omega3: NDArray,
    t_tick_ns: NDArray[np.int64],
    increment_rad: float,
    r1: float,
    r2: float,
    pose0: Pose2D,
    *,
    roll: str = "pendulum",
    roll_params: dict | None = None,
    max_roll: float | None = np.deg2rad(60.0),
    formula: str = "E.3",
) -> NavPath:
    """The Refined Algorithm (Flowchart 4); the path is sampled at the tick times.

    ``t_ns``/``omega3``: gyro ω₃ [rad/s] samples; ``t_tick_ns``: tick times, each a wheel rotation
    ``increment_rad`` (Φ); ``r1``, ``r2``: torus major and minor radii [m] (E.1); ``roll``/
    ``roll_params``: a model of :data:`pipeline.core.roll.ROLL_MODELS` (``max_roll`` as there);
    ``formula``: "E.2" or "E.3". ``pose0`` is the rear contact point's pose at the first tick.
    ``u`` in the result is the contact-point speed v_i, ``phi`` the roll at the ticks.
    """
    if formula not in ("E.2", "E.3"):
        raise ValueError(f"formula must be 'E.2' or 'E.3', got {formula!r}")
    t_ns = np.asarray(t_ns, dtype=np.int64)
    w = np.asarray(omega3, dtype=np.float64)
    tt = np.asarray(t_tick_ns, dtype=np.int64)
    if w.shape != t_ns.shape:
        raise ValueError(f"omega3 {w.shape} must match t_ns {t_ns.shape}")
    if tt.size < 2:
        raise ValueError("navigate_refined needs at least two ticks")
    if tt[0] < t_ns[0] or tt[-1] > t_ns[-1]:
        raise ValueError("tick times must lie within the gyro's time span")
    dt = np.diff(tt) * 1e-9
    if np.any(dt <= 0):
        raise ValueError("tick times must be strictly increasing")
    params = dict(roll_params or {})

    def phi_of(v: NDArray, om: NDArray) -> tuple[NDArray, int]:
        return roll_model(roll, v, om, params, max_roll=max_roll)

    # Times relative to the first gyro sample, as float seconds, for interpolation.
    tg = (t_ns - t_ns[0]) * 1e-9
    tk = (tt - t_ns[0]) * 1e-9
    w_tick = np.interp(tk, tg, w)
    # 1. Speed and roll at the ticks, eq. E.1 with E.2/E.3, iterated to the fixed point.
    v = _tick_speeds(dt, np.full(tt.shape, (r1 + r2) * increment_rad), formula)  # R(φ = 0)
    phi_t = np.zeros(tt.shape)
    n_pass = 0
    while n_pass < _MAX_PASSES:
        n_pass += 1
        phi_new, n_tick = phi_of(v, w_tick)
        radius = r1 + r2 * np.cos(phi_new)  # E.1
        v = _tick_speeds(dt, radius * increment_rad, formula)
        converged = np.max(np.abs(phi_new - phi_t), initial=0.0) < 1e-12
        phi_t = phi_new
        if converged:
            break
    # 2. Yaw: ψ̇ = ω₃ sec φ (E.5) at the gyro rate.
    phi_g, n_gyro = phi_of(np.interp(tg, tk, v), w)
    psi_g = integrate_yaw(t_ns, w / np.cos(phi_g), 0.0)
    psi = np.interp(tk, tg, psi_g)
    psi += pose0.psi - psi[0]
    # 3. Position, eq. E.4 (each distance R_iΦ along the arc from ψ_{i−1} to ψ_i).
    d = radius[1:] * increment_rad
    dpsi = np.diff(psi)
    chord = d * np.sinc(dpsi / (2 * np.pi))
    psi_mid = psi[:-1] + 0.5 * dpsi
    x = pose0.x + np.concatenate([[0.0], np.cumsum(chord * np.cos(psi_mid))])
    y = pose0.y + np.concatenate([[0.0], np.cumsum(chord * np.sin(psi_mid))])
    info = {
        "algorithm": "refined",
        "roll_model": roll,
        "lambda": float(params.get("lam", np.nan)),
        "roll_clipped": int(n_tick + n_gyro),
        "speed_formula": formula,
        "roll_passes": n_pass,
    }
    return NavPath(tt, x, y, psi, phi_t, v, info)
