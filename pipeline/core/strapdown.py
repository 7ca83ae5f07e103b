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


#: The Complete Algorithm's states, in the order of
#: :func:`pipeline.core.strapdown_kernel.rk4_complete`'s state vector.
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
    from pipeline.core.strapdown_kernel import rk4_complete

    n = t_ns.shape[0]
    if n == 0:
        raise ValueError("the Complete Algorithm needs at least one sample (t_ns is empty)")
    gyro_cols = _three_columns(gyro, n, "gyro")
    accel_cols = _three_columns(accel, n, "accel")
    idx = np.array([j for j, name in enumerate(_STATES) if name in keep], dtype=np.int64)
    out = np.empty((idx.size, n))
    y = rk4_complete(
        t_ns,
        *gyro_cols,
        *accel_cols,
        np.asarray(y0, dtype=np.float64),
        float(g),
        idx,
        out,
    )
    return {_STATES[j]: out[i] for i, j in enumerate(idx)}, [float(v) for v in y]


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
