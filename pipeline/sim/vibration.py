"""Engine and road vibration on the IMU, and the IMU's anti-alias filter before decimation.

The vibration is generated at ``internal_rate_hz`` (default 4 kHz, above every harmonic kept),
added to the rigid-body truth, passed through the IMU's analogue anti-alias filter and only
then sampled at the IMU rate, so whatever the filter lets through above the IMU's Nyquist
frequency aliases as it would in a real unit.

Engine (PRIORS for a four-cylinder four-stroke, e.g. the thesis's BMW K1200; not measured):
crank speed n = u/R · i_gear (overall ratios 11.0, 8.0, 6.4, 5.4, 4.8, 4.4; the rider shifts up
at ``shift_rpm``), idle ``idle_rpm`` at rest. A four-stroke four fires twice per crank turn, so
the fundamental is f₁ = 2n (≈ 40 Hz at idle, 60–150 Hz riding: the 30–200 Hz of issue #16);
harmonics 0.5·f₁ (crank order 1, imbalance), f₁, 2f₁, 3f₁ with relative amplitudes 0.3, 1, 0.5,
0.25, amplitude ∝ (n/3000 rpm)², per-axis amplitudes ``engine_accel_mps2`` (FRD) and
``engine_gyro_rad_s`` at 3000 rpm, random phases per run. Road (PRIOR): white noise band-passed
8–80 Hz (wheel hop ≈ 12 Hz and frame modes), rms ∝ speed, ``road_accel_rms_mps2`` and
``road_gyro_rms_rad_s`` at 10 m/s.

Anti-alias filter (PRIOR, no IMU300CC datasheet figure found): an ``anti_alias_order``-pole
Butterworth low-pass at ``anti_alias_hz`` (default half the 100 Hz output rate, the common
default of current units, e.g. MicroStrain's "−3 dB at half the reporting frequency"),
discretised by the bilinear transform with pre-warping at the rate it runs at.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pipeline.core import iir

GEAR_RATIOS = (11.0, 8.0, 6.4, 5.4, 4.8, 4.4)
ENGINE_ORDERS = ((0.5, 0.3), (1.0, 1.0), (2.0, 0.5), (3.0, 0.25))  # (× firing freq, rel. amp)


@dataclass(frozen=True)
class VibrationParams:
    internal_rate_hz: float = 4000.0
    idle_rpm: float = 1100.0
    shift_rpm: float = 4500.0
    wheel_radius_m: float = 0.32
    engine_accel_mps2: tuple[float, float, float] = (0.4, 0.6, 1.2)
    engine_gyro_rad_s: tuple[float, float, float] = (0.006, 0.004, 0.003)
    road_accel_rms_mps2: tuple[float, float, float] = (0.15, 0.2, 0.6)
    road_gyro_rms_rad_s: tuple[float, float, float] = (0.01, 0.01, 0.004)
    road_band_hz: tuple[float, float] = (8.0, 80.0)
    anti_alias_hz: float = 50.0
    anti_alias_order: int = 2


def engine_rpm(speed: NDArray, p: VibrationParams) -> NDArray:
    """Crank speed [rpm]: the lowest gear above idle that stays under the shift point."""
    wheel_rpm = np.maximum(speed, 0.0) / p.wheel_radius_m * 60.0 / (2 * np.pi)
    rpm = np.full(speed.shape, p.idle_rpm)
    chosen = np.zeros(speed.shape, dtype=bool)
    for ratio in GEAR_RATIOS:
        r = wheel_rpm * ratio
        take = ~chosen & (r <= p.shift_rpm)
        rpm[take] = np.maximum(r[take], p.idle_rpm)
        chosen |= take
    rpm[~chosen] = wheel_rpm[~chosen] * GEAR_RATIOS[-1]
    return rpm


#: The engine harmonics and the road noise's scaling in numpy instead of the compiled loops (the
#: reference the tests compare).
_numpy_form = False

#: High-rate samples generated, filtered and sampled at a time (memory per block ~10 MB).
BLOCK = 1 << 16


def _road_noise_rms(sos: NDArray, fs: float) -> float:
    """Stationary rms of ``sos`` driven by unit white noise: the 2-norm of its impulse response
    (long enough for the 8 Hz band edge to decay below 1e-12 of its peak)."""
    n = int(min(60.0, 200.0 / 8.0) * fs)
    imp = np.zeros(n)
    imp[0] = 1.0
    return float(np.sqrt(np.sum(iir.sosfilt(sos, imp) ** 2)))


class VibrationStream:
    """Engine and road vibration (gyro, accel, (n, 3) FRD each), generated a block at a time.

    Draws, in order: engine phases (4 orders × 6 channels), then road noise (m × 6 per block,
    the same stream as n × 6 at once). The road noise is scaled by its filter's stationary rms,
    so a block's values do not depend on the rest of the run; the firing phase and the filter
    states carry over from block to block.
    """

    def __init__(self, fs: float, p: VibrationParams, rng: np.random.Generator) -> None:
        self.fs, self.p, self.rng = fs, p, rng
        self.amp6 = np.concatenate([p.engine_gyro_rad_s, p.engine_accel_mps2])
        self.rms6 = np.concatenate([p.road_gyro_rms_rad_s, p.road_accel_rms_mps2])
        self.ph0 = rng.uniform(0, 2 * np.pi, (len(ENGINE_ORDERS), 6))
        self.sos = iir.butter_bandpass_sos(2, p.road_band_hz, fs)
        self.zi = np.zeros((self.sos.shape[0], 2, 6))
        self.norm = max(_road_noise_rms(self.sos, fs), 1e-12)
        self.cycles = 0.0  # firing cycles so far (the phase / 2π)

    def block(self, speed: NDArray) -> NDArray:
        """(m, 6) vibration (gyro then accel) at the next m samples, given the speed there."""
        fs, p = self.fs, self.p
        rpm = engine_rpm(speed, p)
        f_fire = 2.0 * rpm / 60.0
        cyc = self.cycles + np.cumsum(f_fire) / fs
        self.cycles = float(cyc[-1])
        phase = 2 * np.pi * cyc  # instantaneous phase of the firing frequency
        amp = (rpm / 3000.0) ** 2
        out = np.zeros((speed.size, 6))
        if _numpy_form:
            for j, (order, rel) in enumerate(ENGINE_ORDERS):
                ok = order * f_fire < 0.45 * fs
                out += (
                    (ok * amp * rel)[:, None]
                    * self.amp6
                    * np.sin(order * phase[:, None] + self.ph0[j])
                )
        else:
            from pipeline.sim.vibration_kernel import add_engine_harmonics

            orders = np.array([o for o, _ in ENGINE_ORDERS])
            rels = np.array([r for _, r in ENGINE_ORDERS])
            add_engine_harmonics(
                out, phase, f_fire, amp, orders, rels, self.amp6, self.ph0, 0.45 * fs
            )
        w, self.zi = iir.sosfilt(
            self.sos, self.rng.standard_normal((speed.size, 6)), axis=0, zi=self.zi
        )
        if _numpy_form:
            out += w * (self.rms6 / self.norm) * (np.maximum(speed, 0.0) / 10.0)[:, None]
        else:
            from pipeline.sim.vibration_kernel import add_road_noise

            add_road_noise(out, w, self.rms6 / self.norm, np.maximum(speed, 0.0) / 10.0)
        return out


def vibration(
    t_s: NDArray, speed: NDArray, p: VibrationParams, rng: np.random.Generator
) -> tuple[NDArray, NDArray]:
    """(gyro, accel) vibration, each (n, 3) FRD, at the uniformly spaced times ``t_s``
    (:class:`VibrationStream` in one block)."""
    out = VibrationStream(1.0 / float(t_s[1] - t_s[0]), p, rng).block(np.asarray(speed, float))
    return out[:, :3], out[:, 3:]


def anti_alias(x: NDArray, fs_hz: float, p: VibrationParams) -> NDArray:
    """The IMU's analogue anti-alias low-pass applied along axis 0 (starting from x[0])."""
    sos = iir.butter_lowpass_sos(p.anti_alias_order, p.anti_alias_hz, fs_hz)
    zi = iir.sosfilt_zi(sos)[:, :, None] * x[0]
    return iir.sosfilt(sos, x, axis=0, zi=zi)[0]


def imu_input(
    t_truth_s: NDArray,
    gyro: NDArray,
    f: NDArray,
    speed: NDArray,
    imu_idx: NDArray,
    p: VibrationParams,
    rng: np.random.Generator | None,
) -> tuple[NDArray, NDArray]:
    """What the IMU's sampler sees at the truth samples ``imu_idx``: AA(truth + vibration).

    The rigid-body truth is filtered at its own rate; the vibration (``rng`` None: none) at the
    internal rate, then both are sampled at the IMU times (the filter is linear, so this is
    AA(truth + vibration) sampled).
    """
    fs = 1.0 / float(t_truth_s[1] - t_truth_s[0])
    imu_idx = np.asarray(imu_idx, np.int64)
    # The IMU samples every truth sample (1 kHz): use the filtered arrays, no copy.
    every = imu_idx.size == t_truth_s.size and bool(np.all(np.diff(imu_idx) == 1))
    g = anti_alias(np.asarray(gyro, float), fs, p)
    g = g if every else g[imu_idx]
    a = anti_alias(np.asarray(f, float), fs, p)
    a = a if every else a[imu_idx]
    if rng is None:
        return g, a
    up = max(1, round(p.internal_rate_hz / fs))
    fs_hi = fs * up
    # Generated, filtered and sampled block by block (the filter states carried over), so the
    # high-rate signal is never held whole: at 1 kHz truth it would be 4 × 6 columns per sample.
    gen = VibrationStream(fs_hi, p, rng)
    sos = iir.butter_lowpass_sos(p.anti_alias_order, p.anti_alias_hz, fs_hi)
    zi = None
    n_hi = (t_truth_s.size - 1) * up + 1
    hi_idx = np.asarray(imu_idx, np.int64) * up
    vib = np.empty((hi_idx.size, 6))
    for b0 in range(0, n_hi, BLOCK):
        b1 = min(n_hi, b0 + BLOCK)
        t_hi = t_truth_s[0] + np.arange(b0, b1) / fs_hi
        v = gen.block(np.interp(t_hi, t_truth_s, speed))
        if zi is None:  # as anti_alias: the filter starts settled on the first value
            zi = iir.sosfilt_zi(sos)[:, :, None] * v[0]
        v, zi = iir.sosfilt(sos, v, axis=0, zi=zi)
        lo, hi = np.searchsorted(hi_idx, [b0, b1])
        vib[lo:hi] = v[hi_idx[lo:hi] - b0]
    g += vib[:, :3]  # g, a are this function's own arrays
    a += vib[:, 3:]
    return g, a
