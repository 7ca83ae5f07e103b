"""Wheel sensors: the rear-wheel speed circuit and wheel ticks (the IMU is in
:mod:`pipeline.sim.imu_sensor`).

Speed
-----
:func:`wheel_speed_circuit` models Coaplen's wheel-speed circuit (thesis §5.3, Fig. 16; circuit
details are in report [8], which we do not have, so the circuit is a modelling assumption): N
pulses per rear-wheel revolution, timestamped by a counter of finite resolution; each output
sample (fixed rate) is R₀·Φ·(number of pulse periods)/(their duration) over the pulses in a short
window (at least the last period). The wheel turns at v/ρ(φ) with ρ = r₁ + r₂ cos φ (eq. E.1),
so with a fixed calibrated radius R₀ (upright) the signal reads v·R₀/ρ(φ): high while leaned.
No pulse for ``timeout_s`` → the circuit reports 0; but at a stop the circuit *sometimes*
(probability ``residual_probability`` per stop; Fig. 16 caption) holds the last speed and lets
it decay, v(t) = v_hold·exp(−(t − t_last − timeout)/τ_decay), until it falls below
``residual_floor_mps`` (then 0) or the wheel moves again.

:func:`wheel_tick_times` gives the exact times at which the wheel angle θ_w(t) = ∫ v/ρ dt crosses
successive multiples of Φ (the thesis's t_i, Appendix E).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.interpolate import PchipInterpolator

from pipeline.core import iir

__all__ = [
    "SPEED_CIRCUIT_DEFAULT",
    "SpeedCircuitModel",
    "SpeedSensorModel",
    "wheel_angle",
    "wheel_speed",
    "wheel_speed_circuit",
    "wheel_tick_times",
]


# --------------------------------------------------------------------------------------------
# Wheel angle and ticks
# --------------------------------------------------------------------------------------------


def _wheel_rate(t_s: NDArray, speed: NDArray, rolling_radius: NDArray) -> PchipInterpolator:
    t = np.asarray(t_s, dtype=np.float64)
    om = np.maximum(np.asarray(speed, dtype=np.float64), 0.0) / np.broadcast_to(
        np.asarray(rolling_radius, dtype=np.float64), t.shape
    )
    # PCHIP is shape-preserving: ω ≥ 0 at the samples → ω(t) ≥ 0, so θ_w(t) is monotone.
    return PchipInterpolator(t, om, extrapolate=False)


def wheel_angle(t_s: ArrayLike, speed: ArrayLike, rolling_radius: ArrayLike) -> PchipInterpolator:
    """θ_w(t) = ∫ v/ρ dt (rad, θ_w(t₀) = 0) as a piecewise quartic (exact integral of PCHIP ω)."""
    return _wheel_rate(
        np.asarray(t_s), np.asarray(speed), np.asarray(rolling_radius)
    ).antiderivative()


def wheel_tick_times(
    t_s: ArrayLike,
    speed: ArrayLike,
    rolling_radius: ArrayLike,
    increment_rad: float,
    *,
    theta0_rad: float = 0.0,
    rng: np.random.Generator | None = None,
    jitter_s: float = 0.0,
    resolution_s: float = 0.0,
) -> NDArray:
    """Times t_i at which the rear wheel has turned by θ₀ + i·Φ, i = 1, 2, … (Appendix E).

    ω_w = v/ρ (ρ = r₁ + r₂ cos φ, eq. E.1, the ``rolling_radius`` samples) is interpolated by
    PCHIP and integrated exactly; each crossing is solved by safeguarded Newton iteration to
    |Δt| < 1e-12 s. Against the continuous truth the error is that of the PCHIP interpolant of
    ω (O(h³) locally): with 1 kHz samples of a smooth ride it is ≪ 1 µs (tested).
    ``theta0_rad`` ∈ [0, Φ) is the wheel angle past the last tick at t₀. Optional timing
    jitter (Gaussian σ ``jitter_s``, needs ``rng``) and counter resolution (floor to
    ``resolution_s``) are applied afterwards, then the times are sorted.
    """
    t = np.asarray(t_s, dtype=np.float64)
    om = _wheel_rate(t, np.asarray(speed), np.asarray(rolling_radius))
    th = om.antiderivative()
    knots = th(t)
    knots[0] = 0.0
    total = float(knots[-1])
    n_ticks = int(np.floor((total + theta0_rad) / increment_rad + 1e-12))
    target = np.arange(1, n_ticks + 1) * increment_rad - theta0_rad
    target = target[target > 0]
    if target.size == 0:
        return np.zeros(0)
    k = np.clip(np.searchsorted(knots, target, side="left") - 1, 0, t.size - 2)
    lo, hi = t[k].copy(), t[k + 1].copy()
    # Start from linear interpolation of θ within the interval.
    dth = knots[k + 1] - knots[k]
    frac = np.where(dth > 0, (target - knots[k]) / np.where(dth > 0, dth, 1.0), 1.0)
    x = lo + frac * (hi - lo)
    from pipeline.sim.wheel_tick_kernel import newton_crossings

    c_th, c_om = np.ascontiguousarray(th.c), np.ascontiguousarray(om.c)
    newton_crossings(t, c_th, c_om, target, x, lo, hi, k.astype(np.int64), 60)
    if jitter_s > 0:
        if rng is None:
            raise ValueError("jitter_s needs rng")
        x = x + rng.standard_normal(x.size) * jitter_s
    if resolution_s > 0:
        x = np.floor(x / resolution_s) * resolution_s
    return np.sort(x)


# --------------------------------------------------------------------------------------------
# Speed
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class SpeedSensorModel:
    """The simple speed model (kept for :func:`wheel_speed`): scale error, lag, noise, step."""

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
    """Simple measured speed at the truth rate: v·R₀/ρ(φ)·(1 + k), lagged, noisy and quantised.

    Zero whenever the wheel is at rest. See :func:`wheel_speed_circuit` for the pulse circuit.
    """
    scale = 1.0 + rng.standard_normal() * model.scale_error_sigma
    v = speed * nominal_radius / rolling_radius * scale
    a = np.exp(-1.0 / (fs_hz * model.lag_s))
    v = iir.lfilter([1 - a], [1.0, -a], v)
    v = v + rng.standard_normal(v.size) * model.noise_sigma_mps
    v = np.round(v / model.resolution_mps) * model.resolution_mps
    v[speed <= 0.0] = 0.0
    return np.maximum(v, 0.0)


@dataclass(frozen=True)
class SpeedCircuitModel:
    """Coaplen's rear-wheel speed circuit (all PRIORS; report [8] was not available).

    ``calibrated_radius_m`` None → the upright radius max ρ (= r₁ + r₂). ``pulses_per_rev``
    48 is a typical ABS tone-ring count (BMW K1200 value unverified).
    """

    pulses_per_rev: int = 48
    calibrated_radius_m: float | None = None
    calibration_error_sigma: float = 0.0  # relative error of R₀ drawn per run [-]
    rate_hz: float = 50.0  # output sample rate
    window_s: float = 0.05  # pulse periods averaged over this window (at least one period)
    timer_resolution_s: float = 1e-6  # pulse time-stamping counter resolution
    jitter_s: float = 0.0  # pulse timing jitter σ (sensor/edge noise)
    timeout_s: float = 0.3  # no pulse for this long → "stopped"
    residual_probability: float = 0.5  # chance that a stop shows the residual ("sometimes")
    residual_tau_s: float = 1.5  # decay time constant of the residual
    residual_floor_mps: float = 0.02  # residual below this reads 0
    resolution_mps: float = 0.0  # output quantisation (0: none)

    @property
    def increment_rad(self) -> float:
        return 2.0 * np.pi / self.pulses_per_rev


SPEED_CIRCUIT_DEFAULT = SpeedCircuitModel()


def wheel_speed_circuit(
    rng: np.random.Generator,
    t_s: ArrayLike,
    speed: ArrayLike,
    rolling_radius: ArrayLike,
    model: SpeedCircuitModel = SPEED_CIRCUIT_DEFAULT,
    *,
    t0_theta_rad: float | None = None,
) -> tuple[NDArray, NDArray]:
    """Speed signal of the pulse circuit: ``(t_out_s, v_out)`` at ``model.rate_hz``.

    1. Pulse times: :func:`wheel_tick_times` with Φ = 2π/N (initial wheel phase uniform in
       [0, Φ) unless ``t0_theta_rad``), jitter, then floored to ``timer_resolution_s``.
    2. At each output time t: pulses p_i..p_j with p_j the last pulse ≤ t and p_i the first
       ≥ t − window (i ≤ j − 1): v = R₀Φ·(j − i)/(p_j − p_i) (eq. E.2 averaged, R₀ fixed).
    3. t − p_j > timeout: 0, or, for a stop drawn to show the residual,
       v_hold·exp(−(t − p_j − timeout)/τ) until it drops below the floor.
    Random draws in order: calibration error, initial phase, jitter, one uniform per stop.
    """
    t = np.asarray(t_s, dtype=np.float64)
    rho = np.broadcast_to(np.asarray(rolling_radius, dtype=np.float64), t.shape)
    r0 = float(np.max(rho)) if model.calibrated_radius_m is None else model.calibrated_radius_m
    r0 *= 1.0 + rng.standard_normal() * model.calibration_error_sigma
    phi_inc = model.increment_rad
    th0 = rng.uniform(0.0, phi_inc) if t0_theta_rad is None else float(t0_theta_rad)
    p = wheel_tick_times(t, speed, rho, phi_inc, theta0_rad=th0)
    if model.jitter_s > 0:
        p = np.sort(p + rng.standard_normal(p.size) * model.jitter_s)
    if model.timer_resolution_s > 0:
        p = np.floor(p / model.timer_resolution_s) * model.timer_resolution_s
    t_out = t[0] + np.arange(int(np.floor((t[-1] - t[0]) * model.rate_hz + 1e-9)) + 1) / (
        model.rate_hz
    )
    v = np.zeros(t_out.size)
    j = np.searchsorted(p, t_out, side="right") - 1  # last pulse ≤ t
    i = np.searchsorted(p, t_out - model.window_s, side="left")
    i = np.minimum(i, j - 1)
    ok = i >= 0
    dur = np.where(ok, p[np.maximum(j, 0)] - p[np.maximum(i, 0)], 1.0)
    ok &= dur > 0
    v[ok] = r0 * phi_inc * (j[ok] - i[ok]) / dur[ok]
    since = np.where(j >= 0, t_out - p[np.maximum(j, 0)], np.inf)
    stale = since > model.timeout_s
    # Stops: pulse gaps longer than the timeout (and the run's end), in time order.
    gaps = np.flatnonzero(np.diff(p) > model.timeout_s) if p.size else np.zeros(0, int)
    stop_pulse = np.concatenate([gaps, [p.size - 1]]) if p.size else np.zeros(0, int)
    residual = rng.uniform(size=stop_pulse.size) < model.residual_probability
    # v just before going stale is the held value (the last fresh output).
    v_fresh = np.where(stale, np.nan, v)
    v_out = np.where(stale, 0.0, v)
    for sp, res in zip(stop_pulse.tolist(), residual.tolist(), strict=True):
        if not res:
            continue
        sel = stale & (j == sp)
        if not sel.any():
            continue
        prior = np.flatnonzero((j == sp) & ~stale)
        if prior.size == 0:
            continue
        v_hold = v_fresh[prior[-1]]
        dec = v_hold * np.exp(-(since[sel] - model.timeout_s) / model.residual_tau_s)
        v_out[sel] = np.where(dec >= model.residual_floor_mps, dec, 0.0)
    if model.resolution_mps > 0:
        v_out = np.round(v_out / model.resolution_mps) * model.resolution_mps
    return t_out, v_out
