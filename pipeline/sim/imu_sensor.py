"""IMU sensor model: a Crossbow IMU300CC-100 error model (the wheel sensors are in
:mod:`pipeline.sim.wheel_sensor`).

Every parameter is a continuous-time quantity in SI units; discretisation happens here, exactly.

IMU (per triad, in the IMU's own axes ``s``)
---------------------------------------------
::

    x_s   = C_sb · x_b                                    mounting (nominal · small misalignment)
    y     = (I + diag(k + k_T·ΔT) + M) · x_s               scale factor, its temperature slope,
                                                           cross-axis / non-orthogonality M
          + b₀ + b_T·ΔT                                    turn-on bias, temperature drift
          + b_GM(t)                                        bias instability (1st-order Gauss–Markov)
          + b_RW(t)                                        rate random walk (gyro) / accel. RW
          + w(t)                                           white noise: ARW (gyro) / VRW (accel)
          + G_g · f_s                                      g-sensitivity (gyros only)
    y_out = LSB · clip(round(clip(y, ±FS) / LSB), −2¹⁵, 2¹⁵ − 1)   saturate, 16-bit quantise

with ΔT = T(t) − T_ref. Discretisation at Δt = 1/f_s:

* white noise, density N [unit/√Hz]: σ_k = N·√f_s (an averaging sampler / ideal anti-alias
  filter; the Allan deviation at τ = 1 s then reads N);
* random walk, density K [unit/s/√Hz = unit/√s]: b_k = b_{k−1} + K·√Δt·w_k, b₀ = 0 (an exact
  sampling of a Wiener process; Allan deviation K·√(τ/3));
* Gauss–Markov, steady-state σ and correlation time τ_c: b_k = e^{−Δt/τ_c} b_{k−1} +
  σ√(1 − e^{−2Δt/τ_c}) w_k, started in steady state, so var b_k = σ² at *any* sample rate
  (not the Euler form).

**Bias instability vs IEEE Std 952.** A first-order Gauss–Markov bias has no flat Allan floor; its
Allan deviation peaks at ≈ 0.6183·σ at τ ≈ 1.89·τ_c (the zero-slope point). Read as an IEEE
flicker floor (σ_A = 0.664·B) that is B ≈ 0.931·σ (:func:`gm_equivalent_bias_instability`).

Axes and mounting. Truth is body FRD. ``Imu300ccModel.nominal_r_body_imu`` maps IMU-axis vectors
into FRD (identity: IMU x forward, y right, z down). The actual mounting is
R_b_s = Exp([δ]×)·R_nominal, δ the small misalignment rotation vector (drawn per unit with
σ = ``misalignment_sigma_rad`` per axis, or fixed), and the IMU measures C_sb = R_b_sᵀ.

Temperature. :class:`TemperatureProfile` is a warm-up exponential
T(t) = T_amb + ΔT_rise·(1 − e^{−(t − t₀ + t_on)/τ_w}); it drives both the bias (b_T, unit/°C) and
scale (k_T, 1/°C) coefficients, relative to the calibration temperature ``reference_temp_c``.

Defaults (``GYRO_IMU300CC``, ``ACCEL_IMU300CC``, ``IMU300CC``): ranges, saturation and LSB come from
the Crossbow protocol documents (Crossbow IMU300CC user's manual, scaled-sensor mode: int16 over 1.5× the rated ±100 °/s
and ±2 g, LSB = 1.5·range/2¹⁵). **No IMU300CC datasheet noise/bias figure was found** (crossbow
§5): every error magnitude is a documented *prior*, see the table in each constant's comment and
the report that introduced this module.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from pipeline.frames import G

__all__ = [
    "ACCEL_IMU300CC",
    "GYRO_IMU300CC",
    "IMU300CC",
    "Imu300ccModel",
    "ImuErrorModel",
    "ImuErrors",
    "TemperatureProfile",
    "TriadErrors",
    "apply_triad",
    "corrupt_triad",
    "draw_imu_errors",
    "draw_triad_errors",
    "gauss_markov",
    "gm_equivalent_bias_instability",
    "random_walk",
    "rotvec_to_matrix",
    "simulate_imu",
]

_INT16_MIN, _INT16_MAX = -32768, 32767
_DPS = np.pi / 180.0  # rad/s per °/s


# --------------------------------------------------------------------------------------------
# IMU models
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ImuErrorModel:
    """Error parameters of one sensor triad (gyro: rad/s; accelerometer: m/s²), continuous time.

    The first six fields are the original simple model; all later fields default to "off".
    Sigmas are 1σ of a per-unit (per-run) random draw, see :func:`draw_triad_errors`.
    """

    turn_on_bias_sigma: float  # [unit]
    bias_instability_sigma: float  # Gauss–Markov steady-state σ [unit]
    bias_instability_tau_s: float  # Gauss–Markov correlation time [s]; inf → random constant
    noise_density: float  # white noise [unit/√Hz]: ARW rad/s/√Hz = rad/√s; VRW m/s²/√Hz
    full_scale: float  # saturation ± [unit]
    lsb: float  # quantisation step [unit per count]
    random_walk: float = 0.0  # RRW / accel. random walk [unit/s/√Hz] = [unit/√s]
    scale_factor_sigma: float = 0.0  # per-axis scale-factor error [-]
    cross_axis_sigma: float = 0.0  # each off-diagonal sensitivity (non-orthogonality) [-]
    temp_bias_sigma: float = 0.0  # bias temperature coefficient [unit/°C]
    temp_scale_sigma: float = 0.0  # scale-factor temperature coefficient [1/°C]
    g_sensitivity_sigma: float = 0.0  # gyro only: each element of G_g [rad/s per m/s²]
    reference_temp_c: float = 25.0  # calibration temperature (ΔT = 0 here)
    quantise: bool = True  # round to the LSB (counts are always produced)
    saturate: bool = True

    @property
    def rated_range(self) -> float:
        """The rated range (the int16 spans 1.5× this, crossbow doc §3)."""
        return self.full_scale / 1.5

    def noiseless(self) -> ImuErrorModel:
        """Same ranges and LSB, every random error term zero."""
        return replace(
            self,
            turn_on_bias_sigma=0.0,
            bias_instability_sigma=0.0,
            noise_density=0.0,
            random_walk=0.0,
            scale_factor_sigma=0.0,
            cross_axis_sigma=0.0,
            temp_bias_sigma=0.0,
            temp_scale_sigma=0.0,
            g_sensitivity_sigma=0.0,
        )


#: Crossbow IMU300CC-100 gyro triad. Range/LSB: crossbow doc §3 (±100 °/s rated, int16 over
#: ±150 °/s, LSB 150/2¹⁵ °/s). Everything else is a PRIOR (no IMU300CC datasheet found):
#: turn-on bias 0.5 °/s (uncompensated MEMS rate sensor class; the thesis removes it with the
#: initial-rest mean, Fig. 15); bias instability GM σ 0.005 °/s = 18 °/h with τ_c 300 s (τ_c from
#: Gebre-Egziabher's "CON, e.g. DMU-6X" grade, crossbow §5, whose σ = 180 °/h we treat as an
#: upper bound); ARW 1.5 °/√h; RRW 1e-4 °/s/√s (≈ 22 °/h/√h, keeps the BI hump visible up to
#: ~10³ s); scale factor 0.2 % (factory-calibrated unit; with the thesis's Fig. 15 runs
#: staying on a 7.3 m road for minutes after bias removal alone, a z-gyro scale error of
#: ≳ 0.5 % is implausible, and it takes the simulated Basic Algorithm off the road);
#: cross-axis 1 mrad; 0.002 °/s/°C bias and 100 ppm/°C scale
#: temperature coefficients; g-sensitivity 0.2/3 °/s/g per element (martinling/imusim ADXRS300,
#: 0.2 °/s/g at 3σ).
GYRO_IMU300CC = ImuErrorModel(
    turn_on_bias_sigma=0.5 * _DPS,
    bias_instability_sigma=0.005 * _DPS,
    bias_instability_tau_s=300.0,
    noise_density=1.5 / 60.0 * _DPS,
    full_scale=150.0 * _DPS,
    lsb=150.0 / 32768 * _DPS,
    random_walk=1e-4 * _DPS,
    scale_factor_sigma=0.002,
    cross_axis_sigma=0.001,
    temp_bias_sigma=0.002 * _DPS,
    temp_scale_sigma=1e-4,
    g_sensitivity_sigma=0.2 / 3.0 * _DPS / G,
)

#: Crossbow IMU300CC-100 accelerometer triad. Range/LSB: crossbow doc §3 (±2 g rated, int16 over
#: ±3 g, LSB 3/2¹⁵ g). PRIORS: turn-on bias 10 mg; bias instability GM σ 1.2 mg, τ_c 100 s
#: (Gebre-Egziabher "CON" grade, crossbow §5); VRW 0.5 mg/√Hz (≈ 0.29 m/s/√h); acceleration random
#: walk 1e-5 m/s²/√s; scale factor 0.3 %; cross-axis 1 mrad; 0.1 mg/°C and 100 ppm/°C.
ACCEL_IMU300CC = ImuErrorModel(
    turn_on_bias_sigma=0.01 * G,
    bias_instability_sigma=0.0012 * G,
    bias_instability_tau_s=100.0,
    noise_density=0.0005 * G,
    full_scale=3.0 * G,
    lsb=3.0 * G / 32768,
    random_walk=1e-5,
    scale_factor_sigma=0.003,
    cross_axis_sigma=0.001,
    temp_bias_sigma=1e-4 * G,
    temp_scale_sigma=1e-4,
)


@dataclass(frozen=True)
class TemperatureProfile:
    """Internal IMU temperature: warm-up exponential from power-on (PRIOR values)."""

    ambient_c: float = 20.0
    warmup_rise_c: float = 15.0  # self-heating rise at equilibrium
    warmup_tau_s: float = 600.0
    powered_for_s: float = 0.0  # time since power-on at the first sample

    def __call__(self, t_s: ArrayLike) -> NDArray:
        t = np.asarray(t_s, dtype=np.float64)
        el = t - (t[0] if t.size else 0.0) + self.powered_for_s
        return self.ambient_c + self.warmup_rise_c * (1.0 - np.exp(-el / self.warmup_tau_s))


@dataclass(frozen=True)
class Imu300ccModel:
    """Both triads of an IMU300CC-100 plus its mounting on the frame.

    ``misalignment_rotvec_rad`` (if given) fixes the mounting error δ; otherwise δ is drawn with
    ``misalignment_sigma_rad`` per axis (PRIOR 0.5°: a bracket on a motorcycle frame).
    """

    gyro: ImuErrorModel = GYRO_IMU300CC
    accel: ImuErrorModel = ACCEL_IMU300CC
    misalignment_sigma_rad: float = float(np.deg2rad(0.5))
    misalignment_rotvec_rad: tuple[float, float, float] | None = None
    nominal_r_body_imu: tuple[tuple[float, ...], ...] = ((1.0, 0, 0), (0, 1.0, 0), (0, 0, 1.0))
    temperature: TemperatureProfile = field(default_factory=TemperatureProfile)

    def noiseless(self) -> Imu300ccModel:
        """Ideal unit (ranges/LSB kept), perfectly aligned, at the calibration temperature."""
        return replace(
            self,
            gyro=self.gyro.noiseless(),
            accel=self.accel.noiseless(),
            misalignment_sigma_rad=0.0,
            misalignment_rotvec_rad=None,
        )


#: The default unit.
IMU300CC = Imu300ccModel()


@dataclass(frozen=True)
class TriadErrors:
    """One unit's realisation of the per-unit (constant) errors of a triad."""

    bias: NDArray  # (3,) turn-on bias b₀
    scale: NDArray  # (3,) k
    cross: NDArray  # (3, 3) M, zero diagonal
    temp_bias: NDArray  # (3,) b_T [unit/°C]
    temp_scale: NDArray  # (3,) k_T [1/°C]
    g_sens: NDArray  # (3, 3) G_g (zeros for accelerometers)

    @staticmethod
    def zero() -> TriadErrors:
        z = np.zeros(3)
        return TriadErrors(z, z, np.zeros((3, 3)), z, z, np.zeros((3, 3)))

    def sensitivity(self, delta_t_c: NDArray | float = 0.0) -> NDArray:
        """(n, 3, 3) or (3, 3) matrix I + diag(k + k_T ΔT) + M."""
        dt = np.asarray(delta_t_c, dtype=np.float64)
        d = 1.0 + self.scale + self.temp_scale * dt[..., None]
        m = np.broadcast_to(self.cross, (*dt.shape, 3, 3)).copy()
        idx = np.arange(3)
        m[..., idx, idx] = d
        return m


@dataclass(frozen=True)
class ImuErrors:
    """One unit: both triads and the mounting rotation R_b_s (IMU axes → body FRD)."""

    gyro: TriadErrors
    accel: TriadErrors
    r_body_imu: NDArray  # (3, 3)


def rotvec_to_matrix(rv: ArrayLike) -> NDArray:
    """Rodrigues: rotation matrix Exp([rv]×)."""
    r = np.asarray(rv, dtype=np.float64)
    th = float(np.linalg.norm(r))
    k = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
    if th < 1e-12:
        return np.eye(3) + k
    k = k / th
    return np.eye(3) + np.sin(th) * k + (1 - np.cos(th)) * (k @ k)


def draw_triad_errors(rng: np.random.Generator, model: ImuErrorModel) -> TriadErrors:
    """Draw one unit's constant errors (fixed draw order, so reproducible from a seed)."""
    bias = rng.standard_normal(3) * model.turn_on_bias_sigma
    scale = rng.standard_normal(3) * model.scale_factor_sigma
    cross = rng.standard_normal((3, 3)) * model.cross_axis_sigma
    np.fill_diagonal(cross, 0.0)
    tb = rng.standard_normal(3) * model.temp_bias_sigma
    ts = rng.standard_normal(3) * model.temp_scale_sigma
    gs = rng.standard_normal((3, 3)) * model.g_sensitivity_sigma
    return TriadErrors(bias, scale, cross, tb, ts, gs)


def draw_imu_errors(rng: np.random.Generator, model: Imu300ccModel) -> ImuErrors:
    """Draw one unit: gyro errors, accelerometer errors (no g-sensitivity), mounting."""
    g = draw_triad_errors(rng, model.gyro)
    a = draw_triad_errors(rng, replace(model.accel, g_sensitivity_sigma=0.0))
    rv = rng.standard_normal(3) * model.misalignment_sigma_rad
    if model.misalignment_rotvec_rad is not None:
        rv = np.asarray(model.misalignment_rotvec_rad, dtype=np.float64)
    r = rotvec_to_matrix(rv) @ np.asarray(model.nominal_r_body_imu, dtype=np.float64)
    return ImuErrors(g, a, r)


def gauss_markov(
    rng: np.random.Generator, n: int, dt: float, sigma: float, tau: float, shape: tuple = ()
) -> NDArray:
    """First-order Gauss–Markov sequence, exactly discretised, started in steady state.

    x_k = φ x_{k−1} + σ√(1 − φ²) w_k, φ = e^{−Δt/τ}; var x_k = σ² for every k and Δt.
    ``tau = inf`` gives a random constant.
    """
    phi = float(np.exp(-dt / tau)) if np.isfinite(tau) else 1.0
    q = sigma * np.sqrt(max(1.0 - phi**2, 0.0))
    w = rng.standard_normal((n, *shape)) * q
    if n:
        w[0] = rng.standard_normal(shape) * sigma
    from pipeline.core import iir

    return iir.lfilter([1.0], [1.0, -phi], w, axis=0)


def random_walk(
    rng: np.random.Generator, n: int, dt: float, density: float, shape: tuple = ()
) -> NDArray:
    """Sampled Wiener process b(kΔt), b(0) = 0, with increments of σ = density·√Δt."""
    w = rng.standard_normal((n, *shape)) * (density * np.sqrt(dt))
    if n:
        w[0] = 0.0
    return np.cumsum(w, axis=0)


def gm_equivalent_bias_instability(sigma: float) -> float:
    """IEEE-952 bias instability B read off the zero-slope point of a GM bias's Allan curve.

    The GM Allan deviation peaks at 0.6183·σ (τ ≈ 1.89 τ_c); B = peak / 0.664.
    """
    return 0.6183 * sigma / 0.664


#: Samples per block where a per-sample (3, 3) matrix is needed.
_BLOCK = 1 << 16


def apply_triad(
    rng: np.random.Generator,
    truth: NDArray,
    fs_hz: float,
    model: ImuErrorModel,
    errors: TriadErrors,
    *,
    delta_t_c: NDArray | float = 0.0,
    specific_force: NDArray | None = None,
) -> tuple[NDArray, NDArray, NDArray]:
    """Apply ``model`` with constant errors ``errors`` to an (n, 3) truth in the triad's axes.

    Returns ``(y_out, y_analog, counts)``: the output (quantised unless ``model.quantise`` is
    False), the saturated pre-quantisation value, and the int16 counts round(y/LSB).
    Random draws, in order: Gauss–Markov (n, 3), random walk (n, 3), white noise (n, 3).
    """
    x = np.asarray(truth, dtype=np.float64)
    n = x.shape[0]
    dt = 1.0 / fs_hz
    dtc = np.broadcast_to(np.asarray(delta_t_c, dtype=np.float64), (n,))
    if n == 0 or bool(np.all(dtc == dtc[0])):
        y = x @ errors.sensitivity(float(dtc[0]) if n else 0.0).T
    else:
        # Per-sample sensitivity (temperature varies): (n, 3, 3) matrices a block at a time, so
        # a long log never holds them all.
        y = np.empty((n, 3))
        for a in range(0, n, _BLOCK):
            b = min(n, a + _BLOCK)
            y[a:b] = np.einsum("nij,nj->ni", errors.sensitivity(dtc[a:b]), x[a:b])
    # Terms added in place, one (n, 3) temporary at a time (the same sums, in the same order).
    y += errors.bias
    y += errors.temp_bias * dtc[:, None]
    y += gauss_markov(rng, n, dt, model.bias_instability_sigma, model.bias_instability_tau_s, (3,))
    y += random_walk(rng, n, dt, model.random_walk, (3,))
    white = rng.standard_normal((n, 3))
    white *= model.noise_density * np.sqrt(fs_hz)
    y += white
    del white
    if specific_force is not None:
        y += np.asarray(specific_force, dtype=np.float64) @ errors.g_sens.T
    if model.saturate:
        np.clip(y, -model.full_scale, model.full_scale, out=y)
    counts = np.clip(np.rint(y / model.lsb), _INT16_MIN, _INT16_MAX).astype(np.int16)
    out = counts * model.lsb if model.quantise else y
    return out, y, counts


def corrupt_triad(
    rng: np.random.Generator,
    truth: NDArray,
    fs_hz: float,
    model: ImuErrorModel,
    *,
    specific_force: NDArray | None = None,
) -> NDArray:
    """Apply ``model`` to an (n, 3) truth sampled at ``fs_hz`` (simple per-triad helper).

    Draws a unit (:func:`draw_triad_errors`) and applies every per-triad term at the calibration
    temperature; no mounting misalignment, and g-sensitivity only if ``specific_force`` is given.
    """
    errors = draw_triad_errors(rng, model)
    return apply_triad(rng, truth, fs_hz, model, errors, specific_force=specific_force)[0]


def _uniform_rate(t_s: NDArray) -> float:
    t = np.asarray(t_s, dtype=np.float64)
    if t.size < 2:
        raise ValueError("need at least two sample times")
    d = np.diff(t)
    dt = float(np.median(d))
    if dt <= 0 or np.max(np.abs(d - dt)) > 1e-6 * dt + 1e-9:
        raise ValueError("simulate_imu needs uniformly spaced sample times")
    return 1.0 / dt


def simulate_imu(
    rng: np.random.Generator,
    t_s: ArrayLike,
    gyro_true_frd: ArrayLike,
    f_true_frd: ArrayLike,
    model: Imu300ccModel = IMU300CC,
    temperature_c: ArrayLike | None = None,
    *,
    errors: ImuErrors | None = None,
) -> tuple[NDArray, NDArray, NDArray, dict[str, NDArray]]:
    """Simulate the IMU at uniformly spaced times ``t_s`` from body-FRD truth.

    Returns ``(gyro_meas, accel_meas, temperature_c, counts)`` in the IMU's own axes (rad/s,
    m/s², °C). ``counts`` holds the raw words for a serial capture — ``"gyro"``, ``"accel"``
    (int16 (n, 3)), ``"temperature"`` (uint16 (n,), inverse of the 44.44 °C/V formula) — and,
    for checking, ``"gyro_analog"`` / ``"accel_analog"`` (saturated, pre-quantisation values)
    and ``"gyro_true_imu"`` / ``"f_true_imu"`` (noise-free truth in IMU axes).
    ``errors`` fixes the unit (default: drawn from ``rng`` first, :func:`draw_imu_errors`).
    Draw order: unit, accelerometer noise, gyro noise.
    """
    from pipeline.io.crossbow import quantise_temperature  # local: io imports nothing from sim

    t = np.asarray(t_s, dtype=np.float64)
    fs = _uniform_rate(t)
    if errors is None:
        errors = draw_imu_errors(rng, model)
    c_sb = errors.r_body_imu.T
    w_s = np.asarray(gyro_true_frd, dtype=np.float64) @ c_sb.T
    f_s = np.asarray(f_true_frd, dtype=np.float64) @ c_sb.T
    temp = model.temperature(t) if temperature_c is None else np.asarray(temperature_c, float)
    temp = np.broadcast_to(temp, t.shape).astype(np.float64)
    acc, acc_an, acc_c = apply_triad(
        rng, f_s, fs, model.accel, errors.accel, delta_t_c=temp - model.accel.reference_temp_c
    )
    gyr, gyr_an, gyr_c = apply_triad(
        rng,
        w_s,
        fs,
        model.gyro,
        errors.gyro,
        delta_t_c=temp - model.gyro.reference_temp_c,
        specific_force=f_s,
    )
    counts = {
        "gyro": gyr_c,
        "accel": acc_c,
        "temperature": quantise_temperature(temp),
        "gyro_analog": gyr_an,
        "accel_analog": acc_an,
        "gyro_true_imu": w_s,
        "f_true_imu": f_s,
    }
    return gyr, acc, temp, counts
