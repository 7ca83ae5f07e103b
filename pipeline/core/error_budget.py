"""Error budget of the Refined Algorithm (Appendix E.2–E.3): sensor quality vs. path error.

Sign convention as the thesis's (D.13): actual = predicted + δ, so δx = x − x̂.

Thesis typos found while re-deriving (each derivation is in the function that uses it):

* E.6, second line: sec φ̂ (δφ ψ̂̇ − …) should be sec φ̂ (δφ ψ̂̇ sin φ̂ − δθ ω̂₁ + δω₃), because
  δφ ω̂₃ tan φ̂ sec φ̂ = sec φ̂ · δφ (ψ̂̇ cos φ̂) tan φ̂ = sec φ̂ δφ ψ̂̇ sin φ̂. E.19 inherits it.
* E.9: "− δφ r̂₂ sin δφ" should be "− δφ r̂₂ sin φ̂" (∂(r₂ cos φ)/∂φ = −r₂ sin φ); E.11 and E.20
  have it right.
* E.11, δy: the δψ term should be + Φ(r̂₁ + r̂₂ cos φ̂) δψ cos ψ̂ (δ sin ψ = cos ψ δψ); E.13's
  "δy = Σ −Φ(r̂₁+r̂₂)δψ" carries the sign slip, E.16 (δy = ∫v̂δψ dt) has it right.
* E.12: ∂ψ̇/∂ω₃ = (1 + tan²φ) sec φ = sec³φ, not (1 + tan φ) sec φ.
* E.21: the last term should be t cos ψ̂ / ψ̂̇, not t cos ψ̂ / ψ̂̇² (dimensions: s² vs s³), see
  :func:`circle_error_coefficients`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray


class GyroAllowance(NamedTuple):
    """What E.17 allows the yaw gyro: ∫δω₃ dt over the run [rad] and a constant bias [rad/s]."""

    integrated_rad: float
    bias_rad_s: float
    duration_s: float


def gyro_error_allowed(e_y: float, distance: float, speed: float) -> GyroAllowance:
    """Gyro error allowed for lateral error below ``e_y`` after ``distance`` D at ``speed`` v (E.17).

    With |δψ| < Ct, E.16 gives |δy(t)| < ½vCt²; at t = D/v that is ½CD²/v < e_y, i.e.
    C < 2 e_y v / D² [rad/s], and the integrated error |∫₀^{D/v} δω₃ dt| = C D/v < 2 e_y / D [rad]
    (eq. E.17).
    """
    if distance <= 0 or speed <= 0:
        raise ValueError("distance and speed must be positive")
    return GyroAllowance(2 * e_y / distance, 2 * e_y * speed / distance**2, distance / speed)


def lateral_error_straight(t: NDArray, v: float, bias: float) -> NDArray:
    """Lateral error δy(t) = ½ v C t² on a straight line with a constant yaw-rate error C (E.16).

    δψ = ∫δω₃ dt = Ct (E.14) and δy = ∫ v δψ dt (E.16); for a general error bounded by
    |δψ| < Ct this is the bound on |δy|.
    """
    t = np.asarray(t, dtype=np.float64)
    return 0.5 * v * bias * t**2


def circle_error_coefficients(
    v: float,
    psi_dot: float,
    *,
    phi: float = 0.0,
    r1: float = 1.0,
    r2: float = 0.0,
    d_r1: float = 0.0,
    d_r2: float = 0.0,
    d_phi: float = 0.0,
    d_omega3: float = 0.0,
) -> tuple[float, float]:
    """(A, B) with δx(t) = A sin ψ̂ + B t cos ψ̂ on a steady circle (E.21, re-derived).

    Steady circle at speed v̂, yaw rate ψ̂̇ ≠ 0, roll φ̂, ψ̂(0) = 0 so ψ̂ = ψ̂̇t; the error terms
    δr₁, δr₂, δφ (roll-model error, actual − predicted) and δω₃ (gyro error) are constants.

    * Distance: d = RΦ with R = r₁ + r₂ cos φ, so δd/d̂ = ε = (δr₁ + δr₂ cos φ̂ − δφ r̂₂ sin φ̂) /
      (r̂₁ + r̂₂ cos φ̂) (E.8, E.9).
    * Heading: ψ̇ = ω₃ sec φ (E.5) gives δψ̇ = sec φ̂ (δω₃ + ω̂₃ tan φ̂ δφ)
      = sec φ̂ (δω₃ + ψ̂̇ sin φ̂ δφ) =: K, so δψ = Kt. (E.19 prints ψ̂̇δφ without sin φ̂.)
    * Position: x = ∫v(1+ε) cos(ψ̂ + δψ) dt ⇒ δx = ∫ v̂ε cos ψ̂ dt − ∫ v̂ K t sin ψ̂ dt, and with
      ∫₀ᵗ τ sin(ψ̂̇τ) dτ = sin ψ̂/ψ̂̇² − t cos ψ̂/ψ̂̇:

          δx = (v̂ε/ψ̂̇) sin ψ̂ − v̂K (sin ψ̂/ψ̂̇² − t cos ψ̂/ψ̂̇),

      so A = v̂ε/ψ̂̇ − v̂K/ψ̂̇² and B = v̂K/ψ̂̇. E.21 prints t cos ψ̂/ψ̂̇² (dimensionally wrong).

    Defaults r1 = 1, r2 = 0 make ε = δr₁ a relative distance (scale-factor) error.
    """
    if psi_dot == 0:
        raise ValueError("psi_dot must be non-zero on a circle (use lateral_error_straight)")
    eps = (d_r1 + d_r2 * np.cos(phi) - d_phi * r2 * np.sin(phi)) / (r1 + r2 * np.cos(phi))
    k = (d_omega3 + psi_dot * np.sin(phi) * d_phi) / np.cos(phi)
    a = v * eps / psi_dot - v * k / psi_dot**2
    b = v * k / psi_dot
    return float(a), float(b)


def position_error_circle(t: NDArray, v: float, psi_dot: float, **errors: float) -> NDArray:
    """δx(t) = A sin ψ̂ + B t cos ψ̂, ψ̂ = ψ̂̇t, first order (see :func:`circle_error_coefficients`)."""
    a, b = circle_error_coefficients(v, psi_dot, **errors)
    t = np.asarray(t, dtype=np.float64)
    return a * np.sin(psi_dot * t) + b * t * np.cos(psi_dot * t)


def position_error_circle_bound(t: NDArray, v: float, psi_dot: float, **errors: float) -> NDArray:
    """|δx(t)| < |A| + |B| t on a steady circle (E.22): linear growth.

    ``errors`` are the keywords of :func:`circle_error_coefficients` (phi, r1, r2, d_r1, d_r2,
    d_phi, d_omega3). For δy the same integrals give δy = A(1 − cos ψ̂) + Bt sin ψ̂, so
    |δy| < 2|A| + |B|t: both grow linearly, at the same rate |B|.
    """
    a, b = circle_error_coefficients(v, psi_dot, **errors)
    return abs(a) + abs(b) * np.asarray(t, dtype=np.float64)
