"""Navigation algorithms: from forward speed u and the yaw-axis gyro ω₃ to a planar path.

Basic (Flowchart 1): sin φ = λuω/g (eq. 2), ψ̇ = ω/cos φ (eqs. 1, 3), x, y = ∫u(cos ψ, sin ψ).
No-roll: ψ̇ = ω, the roll-blind baseline that wanders off the road (Fig. 1).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from pipeline.core.roll import FUSED_ROLL_MODELS, roll_fused, roll_model, roll_pendulum


@dataclass(frozen=True)
class Pose2D:
    """Initial pose in the navigation frame: x north [m], y east [m], yaw ψ [rad] (NED)."""

    x: float
    y: float
    psi: float


@dataclass
class NavPath:
    """A navigated path, one row per input sample (the canonical ``path`` table)."""

    t_ns: NDArray[np.int64]
    x: NDArray[np.float64]
    y: NDArray[np.float64]
    psi: NDArray[np.float64]
    phi: NDArray[np.float64]
    u: NDArray[np.float64]
    info: dict = field(default_factory=dict)


#: Steps integrated at a time: a long record's step temporaries (8 B per sample each, a dozen
#: of them) are bounded by the block instead of growing with the record.
_STEP_BLOCK = 65_536


def _blocks(n: int) -> range:
    """Starts of the blocks of the n − 1 steps between n samples."""
    return range(0, max(n - 1, 0), _STEP_BLOCK)


def _accumulate(step: NDArray, out: NDArray, a: int) -> None:
    """``out[..., a+1 : a+1+m]`` = running sum of ``step`` (m steps) continued from ``out[..., a]``.

    The additions are those of one ``np.cumsum`` over the whole record (s_k = s_{k−1} + step_k,
    the first sum being the first step itself), so a record summed block by block is
    bit-identical to one summed at once.
    """
    if a:
        step[..., 0] += out[..., a]
    np.cumsum(step, axis=-1, out=out[..., a + 1 : a + 1 + step.shape[-1]])


def integrate_yaw(t_ns: NDArray[np.int64], psi_dot: NDArray, psi0: float) -> NDArray:
    """ψ(t) = ψ₀ + ∫ψ̇ dt by the trapezoidal rule along the last axis."""
    t_ns = np.asarray(t_ns, dtype=np.int64)
    out = np.empty(np.shape(psi_dot), dtype=np.float64)
    out[..., 0] = 0.0
    n = out.shape[-1]
    for a in _blocks(n):
        b = min(a + _STEP_BLOCK, n - 1) + 1  # samples a .. b − 1 bound the block's steps
        dt = np.diff(t_ns[a:b]) * 1e-9
        _accumulate(0.5 * (psi_dot[..., a + 1 : b] + psi_dot[..., a : b - 1]) * dt, out, a)
    out += psi0  # in place: a long record holds one copy of ψ, not two
    return out


def integrate_position(
    t_ns: NDArray[np.int64], u: NDArray, psi: NDArray, x0: float, y0: float
) -> tuple[NDArray, NDArray]:
    """x, y = x₀, y₀ + ∫u (cos ψ, sin ψ) dt, integrating each step as a circular arc.

    Within a step the speed is the mean of its ends and ψ changes linearly, so the displacement is
    d·sinc(Δψ/2)·(cos ψ̄, sin ψ̄): exact on a steady circle, second order in general.
    """
    t_ns = np.asarray(t_ns, dtype=np.int64)
    x = np.empty(np.shape(psi), dtype=np.float64)
    y = np.empty(np.shape(psi), dtype=np.float64)
    x[..., 0] = 0.0
    y[..., 0] = 0.0
    n = x.shape[-1]
    for a in _blocks(n):
        b = min(a + _STEP_BLOCK, n - 1) + 1  # samples a .. b − 1 bound the block's steps
        dt = np.diff(t_ns[a:b]) * 1e-9
        d = 0.5 * (u[..., a + 1 : b] + u[..., a : b - 1]) * dt
        dpsi = np.diff(psi[..., a:b], axis=-1)
        psi_mid = psi[..., a : b - 1] + 0.5 * dpsi
        chord = d * np.sinc(dpsi / (2 * np.pi))  # np.sinc(x) = sin(πx)/(πx)
        for out, trig in ((x, np.cos), (y, np.sin)):
            step = trig(psi_mid)
            step *= chord
            _accumulate(step, out, a)
    x += x0
    y += y0
    return x, y


def yaw_rate_basic(u: NDArray, omega: NDArray, lam: float | NDArray, max_roll: float | None):
    """Roll φ (eq. 2) and yaw rate ψ̇ = ω / cos φ (eq. 1 solved for ψ̇, i.e. eq. 3)."""
    phi, n_clipped = roll_pendulum(u, omega, lam, max_roll=max_roll)
    return phi, omega / np.cos(phi), n_clipped


def navigate_basic(
    t_ns: NDArray[np.int64],
    u: NDArray,
    omega: NDArray,
    pose0: Pose2D,
    *,
    lam: float = 1.1,
    max_roll: float | None = np.deg2rad(60.0),
    roll: str = "pendulum",
    roll_params: dict | None = None,
    roll_rate: NDArray | None = None,
) -> NavPath:
    """Kessler's Basic Algorithm (Flowchart 1) from speed ``u`` [m/s] and yaw gyro ``omega`` [rad/s].

    ``roll`` picks the roll model φ(u, ω) (:data:`pipeline.core.roll.ROLL_MODELS`); the thesis's
    is the pendulum of eq. 2 with λ = ``lam``; other models take ``roll_params`` and no λ. The
    fused models (:data:`pipeline.core.roll.FUSED_ROLL_MODELS`) also take the roll-rate gyro
    ω₁ (``roll_rate``) and use λ = ``lam`` in their pendulum.
    """
    u = np.asarray(u, dtype=np.float64)
    omega = np.asarray(omega, dtype=np.float64)
    if roll in FUSED_ROLL_MODELS:
        if roll_rate is None:
            raise ValueError(f"roll model {roll!r} needs the roll-rate gyro (roll_rate)")
        prm = {**(roll_params or {})}
        if prm.get("base", "pendulum") == "pendulum":
            prm.setdefault("lam", lam)
        phi, n_clipped = roll_fused(roll, t_ns, u, omega, roll_rate, prm, max_roll=max_roll)
        psi_dot = omega / np.cos(phi)  # eq. 1 solved for ψ̇
    elif roll == "pendulum":
        phi, psi_dot, n_clipped = yaw_rate_basic(u, omega, lam, max_roll)
    else:
        phi, n_clipped = roll_model(roll, u, omega, roll_params or {}, max_roll=max_roll)
        psi_dot = omega / np.cos(phi)  # eq. 1 solved for ψ̇
    psi = integrate_yaw(t_ns, psi_dot, pose0.psi)
    x, y = integrate_position(t_ns, u, psi, pose0.x, pose0.y)
    info = {
        "algorithm": "basic",
        "roll_model": roll,
        **(
            {"crossover_hz": float((roll_params or {}).get("crossover_hz", 0.1))}
            if roll in FUSED_ROLL_MODELS
            else {}
        ),
        "lambda": float(lam) if roll in ("pendulum", *FUSED_ROLL_MODELS) else float("nan"),
        "roll_clipped": n_clipped,
    }
    return NavPath(np.asarray(t_ns, dtype=np.int64), x, y, psi, phi, u, info)


def navigate_noroll(t_ns: NDArray[np.int64], u: NDArray, omega: NDArray, pose0: Pose2D) -> NavPath:
    """The roll-blind baseline ψ̇ = ω (Fig. 1): the path that wanders off the road."""
    u = np.asarray(u, dtype=np.float64)
    omega = np.asarray(omega, dtype=np.float64)
    psi = integrate_yaw(t_ns, omega, pose0.psi)
    x, y = integrate_position(t_ns, u, psi, pose0.x, pose0.y)
    info = {"algorithm": "noroll", "roll_model": "none", "lambda": float("nan"), "roll_clipped": 0}
    return NavPath(np.asarray(t_ns, dtype=np.int64), x, y, psi, np.zeros_like(u), u, info)
