"""The road under the simulated machine: grade, camber, roughness, and the suspension's response.

* **Grade and camber per side** of the surveyed block (config ``simulation.road``): grade in %
  along the side in the survey's clockwise direction (uphill positive), camber in % as the cross
  slope falling towards the block's *outside* (a crowned street's near lane). A rider sees
  +grade clockwise and −grade counter-clockwise; camber is "right side low" (c > 0) for a
  counter-clockwise rider (the outside is on his right) and c < 0 clockwise. Both are blended
  across the corners over ``blend_m``. Grades that do not close around the block (L(g₀ + g₂) +
  W(g₁ + g₃) ≠ 0) are shifted by a common amount so the elevation closes.
* **Roughness**: an ISO 8608 displacement PSD G_d(n) = G_d(n₀)(n/n₀)^−2, n₀ = 0.1 cycle/m
  (class A: G_d(n₀) = 16·10⁻⁶ m³, class B 64·10⁻⁶), realised as a random-phase sum for
  0.01 ≤ n < 10 cycle/m (ISO 8608:2016; the same form as Sharp's road preview studies). It
  belongs to the road, not to the ride: the profile is a function of the position σ along the
  block's centreline, periodic over its perimeter P (harmonics n_k = k/P only), and a route
  sample sees z(σ) at its foot point on the centreline, so every lap (and either direction)
  rides over the same bumps. One profile across the road's width (both wheel tracks and lanes
  alike): the simplification of a single-track road input.
* **Suspension modes** (PRIORS, a sports motorcycle): heave f_h = 1.5 Hz and pitch f_p = 2.0 Hz,
  ζ = 0.35, each a base-excited mode with transmissibility (2ζωs + ω²)/(s² + 2ζωs + ω²), heave
  driven by the mean of the wheels' road inputs, pitch by their difference over the wheelbase
  (front wheel ``wheelbase`` ahead of the rear).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from pipeline.core import iir
from pipeline.core.geometry import RoundedRectangle
from pipeline.sim.route import RoutePath


@dataclass(frozen=True)
class RoadProfile:
    """Road quantities on a route's arc-length samples ``s`` (SI, radians)."""

    s: NDArray
    grade: NDArray  # uphill positive, in the direction of travel [rad]
    camber: NDArray  # road surface roll, right side low positive [rad]
    elevation: NDArray  # [m]
    roughness: NDArray  # road-surface displacement about the mean surface [m]
    heave_hz: float = 1.5
    pitch_hz: float = 2.0
    damping_ratio: float = 0.35

    def suspension_response(
        self, s_t: NDArray, fs_hz: float, wheelbase_m: float
    ) -> tuple[NDArray, NDArray]:
        """(heave [m, up], pitch [rad, nose up]) of the sprung mass along ``s_t`` (time samples)."""
        z_r = np.interp(s_t, self.s, self.roughness)
        z_f = np.interp(s_t + wheelbase_m, self.s, self.roughness)

        def mode(x: NDArray, f: float) -> NDArray:
            w, z = 2 * np.pi * f, self.damping_ratio
            b, a = iir.bilinear([2 * z * w, w * w], [1.0, 2 * z * w, w * w], fs_hz)
            return iir.lfilter(b, a, x - x[0]) + x[0]

        return mode(0.5 * (z_r + z_f), self.heave_hz), mode(
            (z_f - z_r) / wheelbase_m, self.pitch_hz
        )


def flat_road(route: RoutePath) -> RoadProfile:
    z = np.zeros_like(route.s)
    return RoadProfile(route.s, z, z, z, z)


ISO8608_N0 = 0.1  # reference spatial frequency n₀ [cycle/m] (ISO 8608)


@dataclass(frozen=True)
class PeriodicProfile:
    """A road profile z(σ) periodic over ``period_m``, sampled at ``z.size`` points per period."""

    period_m: float
    z: NDArray

    def __call__(self, sigma: NDArray) -> NDArray:
        """z at positions ``sigma`` [m] (any real values; linear interpolation, wrapped)."""
        grid = np.arange(self.z.size) * (self.period_m / self.z.size)
        return np.interp(np.mod(sigma, self.period_m), grid, self.z, period=self.period_m)


def iso8608_periodic_profile(
    period_m: float,
    rng: np.random.Generator,
    gd_n0_m3: float,
    n_min: float = 0.01,
    n_max: float = 10.0,
    oversample: int = 4,
) -> PeriodicProfile:
    """A random road profile with displacement PSD G_d(n) = G_d(n₀)(n/n₀)^−2 (ISO 8608), periodic
    over ``period_m``: z(σ) = Σ_k √(2 G_d(n_k) Δn) cos(2π n_k σ + θ_k), n_k = k/P, Δn = 1/P, for
    n_min ≤ n_k < n_max, so var z = Σ G_d(n_k) Δn ≈ ∫ G_d dn. Draws: one uniform phase θ_k per
    harmonic kept, lowest first. Sampled (inverse FFT) ``oversample`` times finer than the
    Nyquist rate of n_max, so the linear interpolation of :class:`PeriodicProfile` keeps the PSD
    to a few per cent below n_max/2 (its attenuation is ≈ sinc⁴(n Δσ)).
    """
    if period_m <= 0:
        raise ValueError("iso8608_periodic_profile: period_m must be positive")
    nfft = 1 << int(np.ceil(np.log2(2 * oversample * n_max * period_m)))
    if gd_n0_m3 <= 0:
        return PeriodicProfile(float(period_m), np.zeros(nfft))
    dn = 1.0 / period_m
    k = np.arange(1, nfft // 2)
    n = k * dn
    k = k[(n >= n_min) & (n < n_max)]
    n = k * dn
    amp = np.sqrt(2 * gd_n0_m3 * (n / ISO8608_N0) ** -2 * dn)
    ph = rng.uniform(0, 2 * np.pi, k.size)
    spec = np.zeros(nfft // 2 + 1, dtype=complex)
    spec[k] = amp * np.exp(1j * ph) * nfft / 2  # irfft: z_j = Σ amp cos(2π n_k σ_j + θ_k)
    return PeriodicProfile(float(period_m), np.fft.irfft(spec, nfft))


def centreline_position(route: RoutePath, survey: RoundedRectangle) -> tuple[NDArray, float]:
    """(σ, P): each route sample's foot point on the block's centreline, as the distance along
    it clockwise from the survey's first corner [m], and the centreline's length P."""
    line = survey.centreline("cw")
    _, along = line.cross_track_error(route.x, route.y)
    return along, line.length_m()


def block_road(
    route: RoutePath,
    direction: str,
    survey: RoundedRectangle,
    spec: dict[str, Any],
    rng: np.random.Generator,
) -> RoadProfile:
    """Grade, camber and roughness of the block along a block route (``route.side`` needed).

    The roughness is the block's one periodic profile (:func:`iso8608_periodic_profile` over
    the centreline's length, drawn from ``rng``) at each sample's :func:`centreline_position`.
    """
    if route.side is None:
        raise ValueError("block_road needs a block route (RoutePath.side)")
    length_m, width_m = survey.length_m, survey.width_m
    g = np.asarray(spec.get("grade_pct", [0, 0, 0, 0]), dtype=np.float64) / 100.0
    c = np.asarray(spec.get("camber_pct", [0, 0, 0, 0]), dtype=np.float64) / 100.0
    # Close the elevation: L(g0 + g2) + W(g1 + g3) = 0 after a common shift.
    lens = np.array([length_m, width_m, length_m, width_m])
    g = g - float(lens @ g) / float(lens.sum())
    sign = 1.0 if direction == "cw" else -1.0
    grade_s = np.arctan(sign * g[route.side])
    camber_s = np.arctan(-sign * c[route.side])
    blend = float(spec.get("blend_m", 15.0))
    ds = float(np.median(np.diff(route.s)))
    w = max(1, round(blend / ds))
    ker = np.ones(w) / w
    grade_s = np.convolve(np.pad(grade_s, (w // 2, w - 1 - w // 2), mode="edge"), ker, "valid")
    camber_s = np.convolve(np.pad(camber_s, (w // 2, w - 1 - w // 2), mode="edge"), ker, "valid")
    elev = np.concatenate(
        [[0.0], np.cumsum(np.tan(0.5 * (grade_s[1:] + grade_s[:-1])) * np.diff(route.s))]
    )
    sigma, perimeter = centreline_position(route, survey)
    profile = iso8608_periodic_profile(perimeter, rng, float(spec.get("roughness_gd_n0_m3", 16e-6)))
    rough = profile(sigma)
    return RoadProfile(
        route.s,
        grade_s,
        camber_s,
        elev,
        rough,
        heave_hz=float(spec.get("heave_hz", 1.5)),
        pitch_hz=float(spec.get("pitch_hz", 2.0)),
        damping_ratio=float(spec.get("suspension_damping_ratio", 0.35)),
    )
