"""Strapdown navigation with three gyros and three accelerometers (Appendix D).

Complete Algorithm (Flowchart 2 / C.1): Euler angles (ψ, φ, θ) from the body rates by D.7, the
specific force resolved in the yawing basis {a_i} by D.11, the velocity components v_i (along
{a_i}) by D.12 and the position by integrating v₁a₁ + v₂a₂ in the navigation frame.

Simplified Algorithm (Flowchart 3): D.7 with θ = 0, so φ̇ = ω₁ (roll integrated from the roll-rate
gyro) and ψ̇ = ω₃ sec φ (E.5); the forward speed u is an input (the integrated forward
accelerometer D.26 with the linear adjustment, :func:`pipeline.core.velocity.speed_from_accel`).

Sign convention. Our accelerometer columns are the specific force f = a − g in body FRD (a level
vehicle at rest reads (0, 0, −g)). The thesis's accelerometer signal (D.10, scaled by k/m) is
s = g − ẍ = −f, so every use below starts from s = −f.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pipeline.core.navigate import NavPath, Pose2D, integrate_position, integrate_yaw
from pipeline.core.roll import roll_integrated
from pipeline.frames import G


@dataclass
class StrapdownStates:
    """All states of the Complete Algorithm, one row per sample.

    Euler angles ψ, φ, θ (3-1-2 sequence, D.1–D.3); velocity components v₁, v₂, v₃ of the sensor
    along the yawing basis {a₁ (level forward), a₂ (level right), a₃ = E₃ (down)}; position x
    (north), y (east), z (down) of the sensor.
    """

    t_ns: NDArray[np.int64]
    psi: NDArray
    phi: NDArray
    theta: NDArray
    v1: NDArray
    v2: NDArray
    v3: NDArray
    x: NDArray
    y: NDArray
    z: NDArray


def _complete_rhs(
    state: list[float], w: tuple[float, float, float], s: tuple[float, float, float], g: float
) -> list[float]:
    """Time derivative of (ψ, φ, θ, v₁, v₂, v₃, x, y, z) for body rates w and signal s = −f."""
    psi, phi, theta, v1, v2, v3 = state[:6]
    w1, w2, w3 = w
    s1, s2, s3 = s
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    tf = sf / cf
    # Euler angle rates, eq. D.7.
    psi_d = (-st * w1 + ct * w3) / cf
    phi_d = ct * w1 + st * w3
    theta_d = tf * st * w1 + w2 - tf * ct * w3
    # Accelerometer signal resolved on {a_i}, eq. D.11 (q_i = F_ij s_j).
    q1 = ct * s1 + st * s3
    q2 = sf * st * s1 + cf * s2 - sf * ct * s3
    q3 = -cf * st * s1 + sf * s2 + cf * ct * s3
    # Velocity along the yawing basis, eq. D.12 (ȧ₁ = ψ̇a₂, ȧ₂ = −ψ̇a₁, ȧ₃ = 0).
    v1_d = -q1 + psi_d * v2
    v2_d = -q2 - psi_d * v1
    v3_d = -q3 + g
    # Position: ẋ = v₁a₁ + v₂a₂ + v₃a₃ with a₁ = (cos ψ, sin ψ, 0), a₂ = (−sin ψ, cos ψ, 0) (D.1).
    cp, sp = math.cos(psi), math.sin(psi)
    return [psi_d, phi_d, theta_d, v1_d, v2_d, v3_d, v1 * cp - v2 * sp, v1 * sp + v2 * cp, v3]


def strapdown_complete(
    t_ns: NDArray[np.int64],
    gyro: NDArray,
    accel: NDArray,
    pose0: Pose2D,
    *,
    phi0: float = 0.0,
    theta0: float = 0.0,
    v0: float = 0.0,
    v2_0: float = 0.0,
    v3_0: float = 0.0,
    g: float = G,
) -> StrapdownStates:
    """Integrate the Complete Algorithm (Flowchart C.1) by classical RK4 at the sample rate.

    ``gyro`` (n, 3) holds ω₁, ω₂, ω₃ [rad/s] (FRD), ``accel`` (n, 3) the specific force f = a − g
    [m/s²] (FRD); either may also be a tuple of its three (n,) columns, which spares a long log
    the (n, 3) copies. Inputs are taken as linear between samples (the RK4 mid-step value is the
    mean of the two samples). Initial state: ``pose0`` (x, y, ψ), ``phi0``, ``theta0`` and
    velocity (``v0``, ``v2_0``, ``v3_0``) along {a_i}; z starts at 0.
    """
    t_ns = np.asarray(t_ns, dtype=np.int64)
    y0 = [pose0.psi, phi0, theta0, v0, v2_0, v3_0, pose0.x, pose0.y, 0.0]
    cols, _ = _integrate_complete(t_ns, gyro, accel, y0, g, _STATES)
    return StrapdownStates(t_ns, *(cols[name] for name in _STATES))


#: The Complete Algorithm's states, in the order of :func:`_complete_rhs`.
_STATES = ("psi", "phi", "theta", "v1", "v2", "v3", "x", "y", "z")


def _integrate_complete(
    t_ns: NDArray[np.int64],
    gyro: NDArray | tuple[NDArray, ...],
    accel: NDArray | tuple[NDArray, ...],
    y0: list[float],
    g: float,
    keep: tuple[str, ...],
) -> tuple[dict[str, NDArray], list[float]]:
    """RK4 of :func:`strapdown_complete` from state ``y0``: the histories of the states named in
    ``keep`` (a path needs 5 of the 9; the others cost 8 B per sample each) and the final state."""
    n = t_ns.shape[0]
    gyro_cols = _three_columns(gyro, n, "gyro")
    accel_cols = _three_columns(accel, n, "accel")
    kept = [(j, np.empty(n)) for j, name in enumerate(_STATES) if name in keep]
    for j, col in kept:
        col[0] = y0[j]
    y = y0
    # The loop runs on Python floats (fast scalar math), but a whole (n, 3) array as lists costs
    # ~150 B per sample (and the (n, 9) states as many again): inputs are converted and states
    # stored a block of steps at a time. Each step sees exactly the values it saw before, so the
    # result is bit-identical to one pass over the whole record.
    for a in range(0, n - 1, _RK4_BLOCK):
        b = min(a + _RK4_BLOCK, n - 1)
        rows = _rk4_steps(
            y,
            (np.diff(t_ns[a : b + 1]) * 1e-9).tolist(),
            np.column_stack([c[a : b + 1] for c in gyro_cols]).tolist(),
            # thesis s (D.10) = g − ẍ = −f
            np.column_stack([-c[a : b + 1] for c in accel_cols]).tolist(),
            g,
        )
        block = np.array(rows)
        for j, col in kept:
            col[a + 1 : b + 1] = block[:, j]
        y = rows[-1]
    return {_STATES[j]: col for j, col in kept}, y


def _three_columns(x: NDArray | tuple[NDArray, ...], n: int, name: str) -> tuple[NDArray, ...]:
    """The three (n,) float64 columns of ``x``, an (n, 3) array or a tuple of its columns."""
    if isinstance(x, tuple):
        cols = tuple(np.asarray(c, dtype=np.float64) for c in x)
        if len(cols) != 3 or any(c.shape != (n,) for c in cols):
            raise ValueError(f"{name} must be three ({n},) columns to match t_ns")
        return cols
    x = np.asarray(x, dtype=np.float64)
    if x.shape != (n, 3):
        raise ValueError(f"{name} {x.shape} must be ({n}, 3) to match t_ns")
    return x[:, 0], x[:, 1], x[:, 2]


#: Steps of the Complete Algorithm's RK4 loop converted to Python floats at a time.
_RK4_BLOCK = 4096


def _rk4_steps(
    y: list[float], dt: list[float], w_all: list[list[float]], s_all: list[list[float]], g: float
) -> list[list[float]]:
    """Classical RK4 steps from state ``y`` over ``dt`` (one per step), with the body rates and
    signal s = −f at the ``len(dt) + 1`` samples that bound them; the states after each step."""
    rows = []
    for k, h in enumerate(dt):
        wa, wb = w_all[k], w_all[k + 1]
        sa, sb = s_all[k], s_all[k + 1]
        wm = (0.5 * (wa[0] + wb[0]), 0.5 * (wa[1] + wb[1]), 0.5 * (wa[2] + wb[2]))
        sm = (0.5 * (sa[0] + sb[0]), 0.5 * (sa[1] + sb[1]), 0.5 * (sa[2] + sb[2]))
        k1 = _complete_rhs(y, wa, sa, g)
        k2 = _complete_rhs([a + 0.5 * h * b for a, b in zip(y, k1, strict=True)], wm, sm, g)
        k3 = _complete_rhs([a + 0.5 * h * b for a, b in zip(y, k2, strict=True)], wm, sm, g)
        k4 = _complete_rhs([a + h * b for a, b in zip(y, k3, strict=True)], wb, sb, g)
        y = [
            a + h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
            for a, b1, b2, b3, b4 in zip(y, k1, k2, k3, k4, strict=True)
        ]
        rows.append(y)
    return rows


def navigate_complete(
    t_ns: NDArray[np.int64],
    gyro: NDArray,
    accel: NDArray,
    pose0: Pose2D,
    *,
    phi0: float = 0.0,
    theta0: float = 0.0,
    v0: float = 0.0,
) -> NavPath:
    """The Complete Algorithm (Flowchart 2 / C.1) as a planar path.

    ``accel`` is specific force f = a − g in body FRD (the thesis's s = −f, see module docstring).
    The path's ``u`` is the forward velocity component v₁ (along the level heading a₁), ``phi``
    the integrated roll; pitch and the other velocity components are in
    :func:`strapdown_complete`. Bias makes this diverge within seconds (Section 5.1, D.28).
    """
    t_ns = np.asarray(t_ns, dtype=np.int64)
    y0 = [pose0.psi, phi0, theta0, v0, 0.0, 0.0, pose0.x, pose0.y, 0.0]
    st, end = _integrate_complete(t_ns, gyro, accel, y0, G, ("psi", "phi", "v1", "x", "y"))
    info = {
        "algorithm": "complete",
        "roll_model": "integrated",
        "lambda": float("nan"),
        "roll_clipped": 0,
        "theta_end": float(end[2]),
        "v2_end": float(end[4]),
        "v3_end": float(end[5]),
    }
    return NavPath(t_ns, st["x"], st["y"], st["psi"], st["phi"], st["v1"], info)


def navigate_simplified(
    t_ns: NDArray[np.int64],
    gyro: NDArray,
    u: NDArray,
    pose0: Pose2D,
    *,
    phi0: float = 0.0,
) -> NavPath:
    """The Simplified Algorithm (Flowchart 3).

    D.7 with θ = 0: φ̇ = ω₁ (:func:`pipeline.core.roll.roll_integrated`, trapezoidal) and
    ψ̇ = ω₃ sec φ (E.5), integrated trapezoidally; position x, y = ∫u(cos ψ, sin ψ) dt. ``u`` is
    the forward speed, in the thesis the integrated forward accelerometer D.26 after the linear
    adjustment of Fig. 11 (:func:`pipeline.core.velocity.speed_from_accel`).
    """
    t_ns = np.asarray(t_ns, dtype=np.int64)
    w1, _, w3 = _three_columns(gyro, t_ns.shape[0], "gyro")
    u = np.asarray(u, dtype=np.float64)
    if u.shape != t_ns.shape:
        raise ValueError(f"u {u.shape} must be (n,), n = {t_ns.size}")
    phi, _ = roll_integrated(t_ns, w1, phi0)  # D.7 row 2, θ = 0
    psi_dot = w3 / np.cos(phi)  # D.7 row 1, θ = 0 (E.5)
    psi = integrate_yaw(t_ns, psi_dot, pose0.psi)
    x, y = integrate_position(t_ns, u, psi, pose0.x, pose0.y)
    info = {
        "algorithm": "simplified",
        "roll_model": "integrated",
        "lambda": float("nan"),
        "roll_clipped": 0,
    }
    return NavPath(t_ns, x, y, psi, phi, u, info)
