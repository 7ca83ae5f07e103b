"""Vehicle truth along a route: speed profile, yaw, roll, pitch, body rates and specific force.

Roll is the steady-turn balance of a motorcycle with toroidal tyres,
φ_ss = φ₀ + asin(t·sin φ₀ / (h − t)), tan φ₀ = vψ̇/g (Cossalter; reference doc §3), followed by a
second-order rider lag. It is *not* the estimator's sin φ = λuω/g, so the λ that fits best is a
property of the simulated machine (≈ tan φ / tan φ₀), not of the code under test.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import signal

from pipeline.frames import G, rot_nb
from pipeline.sim.route import RoutePath


@dataclass(frozen=True)
class VehicleParams:
    """Machine and rider parameters (SI). Defaults: Sharp–Evangelou–Limebeer GSX-R1000 tyres
    (crown radii 0.06 m front, 0.09 m rear, Cossalter & Lot 2002 via reference doc §2c) and a
    combined centre-of-mass height of 0.55 m."""

    com_height_m: float = 0.55
    crown_radius_front_m: float = 0.06
    crown_radius_rear_m: float = 0.09
    wheel_radius_rear_m: float = 0.32
    wheelbase_m: float = 1.41
    roll_natural_freq_rad_s: float = 5.0
    pitch_per_accel_rad: float = 0.004  # nose-down pitch per m/s² of braking (suspension)
    pitch_natural_freq_rad_s: float = 9.0
    pitch_damping_ratio: float = 0.5
    # Sideslip: the rear tyre runs at a slip angle ≈ a_y / (g · C), C ≈ 11 /rad being the
    # load-normalised cornering stiffness (Sharp 1971, reference doc §2a); the nose points into
    # the turn by that angle while the velocity follows the path.
    sideslip_per_g_rad: float = 0.09
    # Switches for the λ decomposition (``simulation.effects``): without lean dynamics the roll is
    # the steady-turn lean itself (no rider lag); without the leaned wheel radius the rear wheel
    # rolls on its upright radius whatever the lean (the speed circuit then reads the true speed).
    lean_dynamics: bool = True
    leaned_wheel_radius: bool = True

    @property
    def crown_radius_m(self) -> float:
        """Effective crown radius for the lateral shift of the contact line (mean of both tyres)."""
        return 0.5 * (self.crown_radius_front_m + self.crown_radius_rear_m)


@dataclass(frozen=True)
class RiderParams:
    """How the rider drives the route."""

    cruise_speed_mps: float = 8.0
    max_lateral_accel_mps2: float = 0.35 * G
    accel_mps2: float = 1.2
    brake_mps2: float = 2.0
    rest_start_s: float = 15.0
    rest_end_s: float = 15.0
    stops_m: tuple[float, ...] = ()  # distances along the route where the rider stops
    stop_s: float = 5.0  # how long each stop lasts


@dataclass
class Truth:
    """Truth sampled at ``t_ns`` (navigation frame NED, body FRD; see :mod:`pipeline`)."""

    t_ns: NDArray[np.int64]
    x: NDArray
    y: NDArray
    psi: NDArray
    phi: NDArray
    theta: NDArray
    speed: NDArray  # ground speed of the rear contact point [m/s]
    gyro: NDArray  # (n, 3) body rates ω₁, ω₂, ω₃ [rad/s], FRD
    specific_force: NDArray  # (n, 3) f = a − g in FRD [m/s²]
    rolling_radius: NDArray  # rear wheel effective radius r₁ + r₂ cos φ [m] (eq. E.1)

    def take(self, idx: NDArray) -> Truth:
        return Truth(*(getattr(self, f)[idx] for f in self.__dataclass_fields__))


def roll_steady_toroidal(lat_accel: NDArray, h: float, t: float, g: float = G) -> NDArray:
    """Steady-turn roll with toroidal tyres: φ = φ₀ + asin(t sin φ₀ / (h − t)), tan φ₀ = a_y/g."""
    phi0 = np.arctan2(lat_accel, g)
    return phi0 + np.arcsin(t * np.sin(phi0) / (h - t))


def speed_profile(route: RoutePath, rider: RiderParams) -> NDArray:
    """Speed over arc length: cruise, limited by lateral acceleration, braking and acceleration.

    Starts and ends at rest; the forward pass limits acceleration, the backward pass braking.
    """
    k = np.abs(route.kappa)
    # Look ahead: riders slow for the tightest curvature within ±5 m, not the local value.
    win = max(1, round(5.0 / np.median(np.diff(route.s))))
    k_env = np.maximum.reduce([np.roll(k, j) for j in range(-win, win + 1, max(1, win // 10))])
    v = np.minimum(
        rider.cruise_speed_mps, np.sqrt(rider.max_lateral_accel_mps2 / np.maximum(k_env, 1e-9))
    )
    v[0] = 0.0
    v[-1] = 0.0
    for s_stop in rider.stops_m:
        v[min(int(np.searchsorted(route.s, s_stop)), v.size - 1)] = 0.0
    ds = np.diff(route.s)
    for i in range(1, v.size):  # forward: v² ≤ v_prev² + 2 a ds
        v[i] = min(v[i], np.sqrt(v[i - 1] ** 2 + 2 * rider.accel_mps2 * ds[i - 1]))
    for i in range(v.size - 2, -1, -1):  # backward: braking limit
        v[i] = min(v[i], np.sqrt(v[i + 1] ** 2 + 2 * rider.brake_mps2 * ds[i]))
    return v


def _second_order(x: NDArray, fs: float, wn: float, zeta: float) -> NDArray:
    """Causal second-order low-pass with unit DC gain, starting at rest (the rider's lag)."""
    b, a = signal.bilinear([wn**2], [1.0, 2 * zeta * wn, wn**2], fs=fs)
    return signal.lfilter(b, a, x)


def simulate_truth(
    route: RoutePath,
    vehicle: VehicleParams,
    rider: RiderParams,
    *,
    fs_hz: float = 1000.0,
    t0_ns: int = 0,
) -> Truth:
    """Time-parameterise the route and compute attitude, rates and specific force at ``fs_hz``."""
    v_s = speed_profile(route, rider)
    ds = np.diff(route.s)
    # t(s) by the trapezoid rule in 1/v written as 2 ds / (v_i + v_{i+1}): finite from rest.
    t_move = np.concatenate([[0.0], np.cumsum(2 * ds / np.maximum(v_s[1:] + v_s[:-1], 1e-9))])
    s_knots = route.s
    for s_stop in sorted(rider.stops_m):  # dwell at each stop: the clock runs on, s stands still
        j = min(int(np.searchsorted(route.s, s_stop)), route.s.size - 1)  # v_s[j] = 0 there
        k = int(np.searchsorted(s_knots, route.s[j])) + 1
        t_move = np.concatenate(
            [t_move[:k], [t_move[k - 1] + rider.stop_s], t_move[k:] + rider.stop_s]
        )
        s_knots = np.concatenate([s_knots[:k], [s_knots[k - 1]], s_knots[k:]])
    t_total = rider.rest_start_s + t_move[-1] + rider.rest_end_s
    n = int(np.floor(t_total * fs_hz)) + 1
    t = np.arange(n) / fs_hz
    tm = np.clip(t - rider.rest_start_s, 0.0, t_move[-1])
    s = np.interp(tm, t_move, s_knots)
    speed = np.interp(s, route.s, v_s)
    speed[(t < rider.rest_start_s) | (t > rider.rest_start_s + t_move[-1])] = 0.0
    x = np.interp(s, route.s, route.x)
    y = np.interp(s, route.s, route.y)
    psi = np.interp(s, route.s, route.psi)
    kappa = np.interp(s, route.s, route.kappa)
    psi_dot = speed * kappa
    a_long = np.gradient(speed, 1.0 / fs_hz)
    lat = speed * psi_dot
    phi_ss = roll_steady_toroidal(lat, vehicle.com_height_m, vehicle.crown_radius_m)
    # A motorcycle must lean before it can turn (counter-steering): the lateral acceleration
    # follows the roll through the rider's steering, so the roll *leads* φ_ss by the rider's lag.
    # Running the causal lag backwards in time gives exactly that anticipation.
    phi = (
        _second_order(phi_ss[::-1], fs_hz, vehicle.roll_natural_freq_rad_s, 1.0)[::-1]
        if vehicle.lean_dynamics
        else phi_ss
    )
    # Pitch: suspension response to braking and acceleration, plus the static pitch of unequal
    # crown radii (the rear centre drops t_r(1 − cos φ), the front t_f(1 − cos φ)).
    theta_susp = _second_order(
        vehicle.pitch_per_accel_rad * a_long,
        fs_hz,
        vehicle.pitch_natural_freq_rad_s,
        vehicle.pitch_damping_ratio,
    )
    theta = (
        theta_susp
        + (vehicle.crown_radius_rear_m - vehicle.crown_radius_front_m)
        * (1 - np.cos(phi))
        / vehicle.wheelbase_m
    )
    phi_dot = np.gradient(phi, 1.0 / fs_hz)
    theta_dot = np.gradient(theta, 1.0 / fs_hz)
    # The body yaws with the path plus the sideslip angle; the velocity follows the path.
    # The slip builds up through the tyre's relaxation (σ ≈ 0.25 m, a few hundredths of a second
    # at these speeds); a 10 rad/s second-order lag also keeps numerical curvature noise of the
    # rider's wander out of the yaw rate.
    beta = vehicle.sideslip_per_g_rad * _second_order(lat, fs_hz, 10.0, 1.0) / G
    psi_body = psi + beta
    psi_dot = psi_dot + np.gradient(beta, 1.0 / fs_hz)  # body yaw rate from here on
    # Body rates from the Euler rates (eq. D.6).
    w1 = -psi_dot * np.cos(phi) * np.sin(theta) + phi_dot * np.cos(theta)
    w2 = psi_dot * np.sin(phi) + theta_dot
    w3 = psi_dot * np.cos(phi) * np.cos(theta) + phi_dot * np.sin(theta)
    gyro = np.column_stack([w1, w2, w3])
    # Acceleration of the rider's line in NED: tangential a_long, normal v²κ to the right.
    a_n = np.column_stack(
        [
            a_long * np.cos(psi) - lat * np.sin(psi),
            a_long * np.sin(psi) + lat * np.cos(psi),
            np.zeros_like(psi),
        ]
    )
    f_n = a_n - np.array([0.0, 0.0, G])
    r_nb = rot_nb(psi_body, phi, theta)
    f_b = np.einsum("nji,nj->ni", r_nb, f_n)  # R_nbᵀ f
    r_roll = vehicle.wheel_radius_rear_m - vehicle.crown_radius_rear_m * (
        1.0 - (np.cos(phi) if vehicle.leaned_wheel_radius else np.ones_like(phi))
    )
    t_ns = t0_ns + np.round(t * 1e9).astype(np.int64)
    return Truth(t_ns, x, y, psi_body, phi, theta, speed, gyro, f_b, r_roll)
