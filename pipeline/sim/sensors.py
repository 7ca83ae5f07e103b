"""Sensor models: a Crossbow-class MEMS IMU and the wheel-speed circuit.

IMU (per axis, continuous-time parameters, discretised exactly):
truth → + turn-on bias + Gauss–Markov bias instability + white noise (angle / velocity random
walk) → saturate → quantise to the IMU300CC's 16-bit scaled-mode LSB (1.5·range/2¹⁵).
The Gauss–Markov state is propagated with x_k = e^{−Δt/τ} x_{k−1} + σ√(1 − e^{−2Δt/τ}) w_k, so
its steady-state standard deviation is σ at any sample rate (unlike the Euler form, reference
doc §5).

Speed: the rear-wheel pulse circuit measures wheel rotation, so it reads v·R₀/ρ(φ): high while
leaned, because the rolling radius ρ(φ) = r₁ + r₂ cos φ (eq. E.1) shrinks with lean.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import signal

from pipeline.frames import G


@dataclass(frozen=True)
class ImuErrorModel:
    """Error parameters of one sensor triad, in SI units (rad/s or m/s²)."""

    turn_on_bias_sigma: float
    bias_instability_sigma: float
    bias_instability_tau_s: float
    noise_density: float  # white noise [unit/√Hz]: ARW in rad/s/√Hz, VRW in m/s²/√Hz
    full_scale: float  # saturation
    lsb: float  # quantisation step


#: Crossbow IMU300CC-100 class gyro (±100 °/s rated, int16 over 1.5× range). Noise figures are
#: priors, not datasheet values (none was found; see reference doc crossbow §5).
GYRO_IMU300CC = ImuErrorModel(
    turn_on_bias_sigma=np.deg2rad(0.5),
    bias_instability_sigma=np.deg2rad(0.005),  # 18 °/h in-run
    bias_instability_tau_s=300.0,
    noise_density=np.deg2rad(1.5 / 60.0),  # ARW 1.5 °/√h
    full_scale=np.deg2rad(150.0),
    lsb=np.deg2rad(150.0 / 32768),
)
ACCEL_IMU300CC = ImuErrorModel(
    turn_on_bias_sigma=0.01 * G,
    bias_instability_sigma=0.0012 * G,
    bias_instability_tau_s=100.0,
    noise_density=0.0005 * G,
    full_scale=3.0 * G,
    lsb=3.0 * G / 32768,
)


def gauss_markov(
    rng: np.random.Generator, n: int, dt: float, sigma: float, tau: float, shape: tuple = ()
) -> NDArray:
    """First-order Gauss–Markov sequence, exactly discretised, started in steady state."""
    phi = np.exp(-dt / tau)
    q = sigma * np.sqrt(1.0 - phi**2)
    w = rng.standard_normal((n, *shape)) * q
    w[0] = rng.standard_normal(shape) * sigma
    return signal.lfilter([1.0], [1.0, -phi], w, axis=0)


def corrupt_triad(
    rng: np.random.Generator, truth: NDArray, fs_hz: float, model: ImuErrorModel
) -> NDArray:
    """Apply ``model`` to an (n, 3) truth signal sampled at ``fs_hz``."""
    n = truth.shape[0]
    dt = 1.0 / fs_hz
    bias = rng.standard_normal(3) * model.turn_on_bias_sigma
    drift = gauss_markov(
        rng, n, dt, model.bias_instability_sigma, model.bias_instability_tau_s, (3,)
    )
    white = rng.standard_normal((n, 3)) * model.noise_density * np.sqrt(fs_hz)
    y = np.clip(truth + bias + drift + white, -model.full_scale, model.full_scale)
    return np.round(y / model.lsb) * model.lsb


@dataclass(frozen=True)
class SpeedSensorModel:
    """The wheel-speed circuit: scale error, lag, noise and resolution of the speed signal."""

    rate_hz: float = 50.0
    scale_error_sigma: float = 0.003
    lag_s: float = 0.05
    noise_sigma_mps: float = 0.02
    resolution_mps: float = 0.01


def wheel_speed(
    rng: np.random.Generator,
    speed: NDArray,
    rolling_radius: NDArray,
    nominal_radius: float,
    fs_hz: float,
    model: SpeedSensorModel,
) -> NDArray:
    """Measured speed at the truth rate: v·R₀/ρ(φ)·(1 + k), lagged, noisy and quantised.

    Zero whenever the wheel is at rest: the pulse circuit sees no pulses.
    """
    scale = 1.0 + rng.standard_normal() * model.scale_error_sigma
    v = speed * nominal_radius / rolling_radius * scale
    a = np.exp(-1.0 / (fs_hz * model.lag_s))
    v = signal.lfilter([1 - a], [1.0, -a], v)
    v = v + rng.standard_normal(v.size) * model.noise_sigma_mps
    v = np.round(v / model.resolution_mps) * model.resolution_mps
    v[speed <= 0.0] = 0.0
    return np.maximum(v, 0.0)
