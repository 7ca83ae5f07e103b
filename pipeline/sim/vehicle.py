"""Vehicle truth along a route: a lean equation of motion, a path-following rider, and the road.

Lean equation of motion (issue #16 item 1)
------------------------------------------
The machine and rider are one rigid body of mass m, centre of mass G, roll radius of gyration
k about G, on toroidal tyres of crown radius t (mean of both), so the cross-section centre C of
the crown sits a height t above the contact point P, directly above it, and G is l = h − t from C
along the lean (Cossalter, *Motorcycle Dynamics* 2nd ed. 2006, §4 steady turning with real
tyres; Kessler 2004 Appendix A, eq. A.17 puts the traction force r_t sin φ from the knife-edge
point). With P moving on the road with lateral acceleration a (horizontal) and the ground
force acting at P, the moment balance about P (d'Alembert, G at (l sin φ, t + l cos φ) from P in
the road's lateral/normal plane) is

    [k² + l(l + t cos φ)] φ̈ = N l sin φ − (t + l cos φ) A − e u ψ̇ cos φ − d ψ̇² sin φ cos φ
                              + t l φ̇² sin φ,                                         (1)

with e = I_e/m the wheels' spin inertia I_e = Σ I_wi/R_i per unit mass (the gyroscopic roll
couple I_e u ψ̇ cos φ of CDLF eq. A.19, Ḣ₁; Cossalter §4), d = (J₃ − J₂)/m the yaw-pitch
inertia difference (A.19's (J₃ − J₂)ψ̇² sin φ cos φ), ψ̇ = uκ the yaw rate of the rear contact
point's path (the simulated x, y: speed u, curvature κ), and, on a road with camber c (right
side low, φ measured from the road normal there, φ_abs = φ + c)

    N = g cos c + a_G sin c,   A = a_G cos c − g sin c  (the effective gravity in the road plane),
    a_G = a − ψ̇² (t sin c + l sin φ_abs)               (G runs on a smaller circle than P: the
                                                        a₂ balance F = mψ̇(u − hψ̇ sin φ) of A.12).

P is below the mass centre, and the mass centre is b ahead of the rear contact point R along
the heading a₁ (A.11's x = P_r + b b₁ − h b₃): P = R + b a₁(ψ), and d²(b a₁)/dt² = bψ̈ a₂ − bψ̇² a₁,
so P's lateral acceleration is the rear path's plus the lever term,

    a = u²κ + bψ̈,   ψ̈ = d(uκ)/dt = u κ̇ + u̇ κ.                                     (2)

At the thesis Fig. 5 weave (ω = 1.26 rad/s, 9 m/s) bψ̈ leads u²κ by 90° and is bω/u ≈ 9 % of
it: without it the roll lags CDLF's by atan(bω/u) ≈ 5°, with it it is in phase
(tests/test_lean_dynamics.py). In a steady turn ψ̈ = 0 and a = u²κ = uψ̇ (the balance of
:func:`roll_steady_balance`, the rider's equilibrium). ψ̈ is not a finite difference of the
route: κ is the steer lag's state, κ̇ = (κ_cmd − κ)/τ_s its own rate, u̇ the schedule's, and the
simulator takes their increment over each step, (u_{i+1}κ_{i+1} − u_iκ_i)/dt, exactly the step
of the yaw rate it integrates into the path (so a path-only check reproduces it).

On a flat road with k = e = 0 and small angles this is (h − t)·h φ̈ ≈ g(h − t)φ − h a, the
inverted pendulum (h − t)φ̈ ≈ g(φ − φ_ss) of the issue; its equilibrium is the toroidal steady
lean tan φ₀ = a/g = l sin φ/(t + l cos φ), i.e. φ = φ₀ + asin(t sin φ₀/(h − t))
(:func:`roll_steady_toroidal`), and with e > 0 the steady roll of CDLF's B₁ = 0
(:func:`pipeline.sim.cdlf.steady_turn`, to the h cos φ vs t + l cos φ height: tested to 0.15°).
The road frame's own roll rate (ċ), the product of inertia J₄ (ψ̈ coupling) and the sideslip's
share of P's motion (b β̈, the body yaw's β below) are neglected; the rider's controller uses
the equilibrium without the ψ̇² terms (its feedback absorbs them).

Rider (path following with preview)
-----------------------------------
The rider's control is the path curvature κ (steer), reached through a steer lag τ_s
(κ̇ = (κ_cmd − κ)/τ_s). Outer loop, after the preview rider models of Sharp (2007, "Motorcycle
steering control by road preview", J. Dyn. Sys. Meas. Control 129) reduced to one preview point:
the wanted lateral acceleration of P is the route's u²κ_r at the preview distance u·T_p ahead
of P, corrected by P's lateral error and its rate (e_y, e_ψ of the rear contact point, Frenet
coordinates about the route; P's error is e_y + b sin e_ψ),

    a_d = u² κ_r(s + b + u T_p) − k_y (e_y + b sin e_ψ) − k_v (u sin e_ψ + b cos e_ψ ė_ψ).

Inner loop, the lean: the steady lean φ_d that a_d needs (inverse of (1)'s equilibrium), then
the drive of (1) the rider wants,

    A_cmd = A_eq(φ) + c₁(φ − φ_d) + c₂ φ̇,   A_eq(φ) = N l sin φ/(t + (l + e) cos φ),

c₁, c₂ placing the linearised lean loop at ω_n, ζ (c₁ = Lω_n²/H, c₂ = 2ζω_n L/H). The rider
steers the rear path's u²κ towards x, the first-order lag of A_cmd (horizontal) over b/u, ẋ =
(u/b)(A_cmd − x): then P's a = x + (b/u)ẋ of (2) is A_cmd (to the steer lag), so the loop stays
where c₁, c₂ put it. Steering on A_cmd directly, the lever term's (b/u)Ȧ_cmd would add
(t + l)(b/u)c₂ to the loop's inertia and lag the rear path behind P by b/u in the path loop, whose
linearised poles then fall to ζ ≈ 0.25 at 8 m/s and go unstable near 1 m/s; tracking P and the
lag x restore the b = 0 loop (ζ ≈ 0.4 down to 1 m/s). In a steady turn x = A_cmd = u²κ. To lean
into a right turn (φ_d > φ) this commands A < A_eq: the path first curves *left* —
counter-steering — the machine falls right and the turn follows. So the lean lead comes out of
(1) and the rider, not out of a filter on a steady lean. The path is the integral of the
vehicle's own κ: it deviates slightly from the route and the rider tracks it (the Frenet
integration below). Below ``feet_down_speed_mps`` the rider holds the machine upright (feet
down) and steers kinematically, towards a_d through the same lag x (its rate floored at that
speed), so the steering command and P's a + bψ̈ have no step where the feet go down or up.

With ``effects.lean_dynamics`` off the rider commands κ without preview, κ_cmd = a_d/u² (on
the rear contact point's errors: no P, no lever term), and the roll is the steady toroidal
lean of the path's a (:func:`roll_steady_balance` without the ψ̇² terms; no dynamics, no lead).

Everything else
---------------
Sideslip (rear slip ≈ a_y/(g C), Sharp 1971), braking pitch, crown-radius pitch, road grade and
camber, the suspension's road-excited heave and pitch modes (:mod:`pipeline.sim.road`), the
rider's lean relative to the frame (frame roll φ_f = φ − μ Δ, Δ the rider's lean relative to
the frame and μ the share of the lean moment his upper body carries), and the IMU's lever arm:
the specific force is d²p_IMU/dt² − g at the IMU's own position p_IMU = p_G + R_nb r, p_G = R +
b a₁ + (t sin c + l sin φ) a₂ + (t cos c + l cos φ) up, the G of (1) and (2) (so it
carries α × r + ω × (ω × r) exactly), resolved in body axes.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from pipeline.frames import G, rot_nb
from pipeline.sim.effects import Effects
from pipeline.sim.route import RoutePath


@dataclass(frozen=True)
class VehicleParams:
    """Machine and rider parameters (SI). Defaults: Sharp–Evangelou–Limebeer GSX-R1000 tyres
    (crown radii 0.06 m front, 0.09 m rear, Cossalter & Lot 2002 via Sharp, Evangelou & Limebeer 2004), a
    combined centre-of-mass height of 0.55 m, and the GSX-R1000 lumped roll radius of gyration
    (√(J₁/m) = 0.35 m) and spin inertia per mass (I_e/m = 0.0154 m) of :func:`cdlf.gsxr_params`."""

    com_height_m: float = 0.55
    crown_radius_front_m: float = 0.06
    crown_radius_rear_m: float = 0.09
    wheel_radius_rear_m: float = 0.32
    wheelbase_m: float = 1.41
    # b: the mass centre's distance ahead of the rear contact point, so the contact point P of
    # (1) below it (GSX-R1000 machine and rider lumped, :func:`cdlf.gsxr_params`: 0.661 m).
    com_ahead_of_rear_m: float = 0.66
    roll_gyration_m: float = 0.35
    spin_inertia_per_mass_m: float = 0.0154
    yaw_pitch_inertia_diff_per_mass_m2: float = -0.0993  # (J₃ − J₂)/m of the lumped GSX-R1000
    roll_natural_freq_rad_s: float = 5.0  # unused since the lean EOM (kept for old configs)
    pitch_per_accel_rad: float = 0.004  # nose-down pitch per m/s² of braking (suspension)
    pitch_natural_freq_rad_s: float = 9.0
    pitch_damping_ratio: float = 0.5
    # Sideslip: the rear tyre runs at a slip angle ≈ a_y / (g · C), C ≈ 11 /rad being the
    # load-normalised cornering stiffness (Sharp 1971); the nose points into
    # the turn by that angle while the velocity follows the path.
    sideslip_per_g_rad: float = 0.09
    # IMU position from the centre of mass, body FRD [m] (PRIOR: under the tank, ahead of and
    # above G).
    imu_lever_arm_m: tuple[float, float, float] = (0.20, 0.0, -0.15)
    # Rider lean relative to the frame, Δ = ratio · φ (lagged): > 0 leans in (hang-off), < 0
    # leans out; μ = share of the lean moment carried by the rider's upper body (PRIOR:
    # 34 kg upper body 0.35 m above the seat against m h = 250 · 0.55 kg m ⇒ μ ≈ 0.09).
    rider_lean_ratio: float = 0.0
    rider_moment_share: float = 0.09
    rider_lean_lag_s: float = 0.3
    # Test hook: the specific force of the contact point's path instead of the IMU's (the
    # pre-#16 kinematic sim), so strapdown consistency tests integrate the same path as x, y.
    imu_on_contact_path: bool = False

    @property
    def crown_radius_m(self) -> float:
        """Effective crown radius for the lateral shift of the contact line (mean of both tyres)."""
        return 0.5 * (self.crown_radius_front_m + self.crown_radius_rear_m)


@dataclass(frozen=True)
class RiderParams:
    """How the rider drives the route (speed schedule and the path-following loop)."""

    cruise_speed_mps: float = 8.0
    max_lateral_accel_mps2: float = 0.35 * G
    accel_mps2: float = 1.2
    brake_mps2: float = 2.0
    rest_start_s: float = 15.0
    rest_end_s: float = 15.0
    stops_m: tuple[float, ...] = ()  # distances along the route where the rider stops
    stop_s: float = 5.0  # how long each stop lasts
    # Path-following loop (see the module docstring). PRIORS chosen for a calm street rider:
    # lean loop ≈ 0.5 Hz, path loop ≈ 0.13 Hz, preview ≈ the lean loop's lag 2ζ/ω_n. The lean
    # loop is critically damped: with ζ = 0.8 the machine overshot upright by 5-13° at every
    # corner exit (leaning the other way), which a street rider does not do; how λ* follows
    # these gains is in the λ study's sensitivity table.
    preview_s: float = 0.5
    lean_natural_freq_rad_s: float = 3.5
    lean_damping_ratio: float = 1.0
    path_natural_freq_rad_s: float = 0.8
    path_damping_ratio: float = 0.9
    steer_lag_s: float = 0.05
    max_curvature_per_m: float = 0.4
    feet_down_speed_mps: float = 1.0
    heading_error_rad: float = 0.0  # start heading minus the route's (the rider corrects it)


@dataclass
class Truth:
    """Truth sampled at ``t_ns`` (navigation frame NED, body FRD; see :mod:`pipeline`).

    ``x, y, z`` are the rear contact point's path (z down: minus the road's elevation);
    ``phi`` is the frame's roll, ``lean`` the centre of mass's lean (what (1) governs), both
    from the vertical; ``lat_accel`` the path's horizontal lateral acceleration u²κ [m/s²];
    ``camber`` the road's camber, ``grade`` its grade angle (uphill positive) [rad].
    """

    t_ns: NDArray[np.int64]
    x: NDArray
    y: NDArray
    psi: NDArray
    phi: NDArray
    theta: NDArray
    speed: NDArray  # ground speed of the rear contact point [m/s]
    gyro: NDArray  # (n, 3) body rates ω₁, ω₂, ω₃ [rad/s], FRD
    specific_force: NDArray  # (n, 3) f = a − g at the IMU, in FRD [m/s²]
    rolling_radius: NDArray  # rear wheel effective radius r₁ + r₂ cos φ [m] (eq. E.1)
    z: NDArray = field(default=None)  # type: ignore[assignment]
    lean: NDArray = field(default=None)  # type: ignore[assignment]
    lat_accel: NDArray = field(default=None)  # type: ignore[assignment]
    camber: NDArray = field(default=None)  # type: ignore[assignment]
    grade: NDArray = field(default=None)  # type: ignore[assignment]
    route_s: NDArray = field(default=None)  # type: ignore[assignment]

    def take(self, idx: NDArray) -> Truth:
        return Truth(
            *(
                None if getattr(self, f) is None else getattr(self, f)[idx]
                for f in self.__dataclass_fields__
            )
        )


def roll_steady_toroidal(lat_accel: NDArray, h: float, t: float, g: float = G) -> NDArray:
    """Steady-turn roll with toroidal tyres: φ = φ₀ + asin(t sin φ₀ / (h − t)), tan φ₀ = a_y/g."""
    phi0 = np.arctan2(lat_accel, g)
    return phi0 + np.arcsin(t * np.sin(phi0) / (h - t))


def roll_steady_balance(
    lat_accel: NDArray | float,
    h: float,
    t: float,
    e: float = 0.0,
    camber: NDArray | float = 0.0,
    g: float = G,
    speed: NDArray | float | None = None,
    d: float = 0.0,
) -> NDArray:
    """Equilibrium of (1): the lean from the vertical at which a steady lateral acceleration
    ``lat_accel`` balances, on a road of camber ``camber``, with spin inertia per mass ``e``.

    Without ``speed`` (ψ̇² terms left out): N l sin φ_r = (t + l cos φ_r) A + e A cos φ_r ⇔
    R sin(φ_r − α) = A t, R = √((Nl)² + (A(l+e))²), α = atan2(A(l + e), N l); returns φ_r + c
    (for e = c = 0 it is :func:`roll_steady_toroidal`). With ``speed`` (ψ̇ = a/u) the full
    balance (1) with a_G and the (J₃ − J₂) term ``d`` is solved by Newton from there.
    """
    a = np.asarray(lat_accel, dtype=np.float64)
    c = np.asarray(camber, dtype=np.float64)
    l_ = h - t
    n_ = g * np.cos(c) + a * np.sin(c)
    a_ = a * np.cos(c) - g * np.sin(c)
    r = np.hypot(n_ * l_, a_ * (l_ + e))
    alpha = np.arctan2(a_ * (l_ + e), n_ * l_)
    phi = alpha + np.arcsin(a_ * t / r) + c
    if speed is None:
        return phi
    u = np.maximum(np.asarray(speed, dtype=np.float64), 1e-6)
    for _ in range(8):
        f = lean_accel(phi - c, 0.0, a, c, h, t, 0.0, e, g, psi_dot=a / u, d=d)
        df = (lean_accel(phi + 1e-7 - c, 0.0, a, c, h, t, 0.0, e, g, psi_dot=a / u, d=d) - f) / 1e-7
        phi = phi - f / df
    return phi


def lean_accel(
    phi_r: NDArray | float,
    phi_dot: NDArray | float,
    lat_accel: NDArray | float,
    camber: NDArray | float,
    h: float,
    t: float,
    k: float,
    e: float,
    g: float = G,
    psi_dot: NDArray | float = 0.0,
    d: float = 0.0,
    gyro_accel: NDArray | float | None = None,
) -> NDArray:
    """φ̈ from the lean equation of motion (1), φ_r the lean from the road normal.

    ``lat_accel`` is a, the lateral acceleration of the contact point P below the mass centre
    (a = a_R + bψ̈ for a rear contact path of acceleration a_R = uψ̇); ``gyro_accel`` is uψ̇ of
    the gyroscopic couple (None: a, as in a steady turn where ψ̈ = 0)."""
    l_ = h - t
    c = np.asarray(camber, dtype=np.float64)
    a = np.asarray(lat_accel, dtype=np.float64)
    a_gyro = a if gyro_accel is None else np.asarray(gyro_accel, dtype=np.float64)
    w2 = np.asarray(psi_dot, dtype=np.float64) ** 2
    s, co = np.sin(phi_r), np.cos(phi_r)
    a_g = a - w2 * (t * np.sin(c) + l_ * np.sin(phi_r + c))
    n_ = g * np.cos(c) + a_g * np.sin(c)
    a_ = a_g * np.cos(c) - g * np.sin(c)
    inertia = k * k + l_ * (l_ + t * co)
    rhs = (
        n_ * l_ * s
        - (t + l_ * co) * a_
        - e * a_gyro * co
        - d * w2 * s * co
        + t * l_ * np.asarray(phi_dot) ** 2 * s
    )
    return rhs / inertia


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
    from pipeline.sim.rider_loop import speed_limit_passes

    # forward v² ≤ v_prev² + 2 a ds, then backward for braking: sequential, so compiled
    v = np.ascontiguousarray(v, dtype=np.float64)
    speed_limit_passes(v, np.diff(route.s), float(rider.accel_mps2), float(rider.brake_mps2), 2.0)
    return v


def _second_order(x: NDArray, fs: float, wn: float, zeta: float) -> NDArray:
    """Causal second-order low-pass with unit DC gain, starting at rest."""
    from pipeline.core import iir

    b, a = iir.bilinear([wn**2], [1.0, 2 * zeta * wn, wn**2], fs)
    return iir.lfilter(b, a, x)


def _first_order(x: NDArray, fs: float, tau: float) -> NDArray:
    a = math.exp(-1.0 / (fs * tau))
    from pipeline.core import iir

    return iir.lfilter([1 - a], [1.0, -a], x)


def _schedule(route: RoutePath, rider: RiderParams, fs_hz: float):
    """The rider's speed schedule: time grid, scheduled arc length and speed."""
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
    return t, s, speed


def _ride(
    t: NDArray,
    speed: NDArray,
    route: RoutePath,
    camber_s: NDArray,
    vehicle: VehicleParams,
    rider: RiderParams,
    dynamic: bool,
    progress: Callable[[float], None] | None = None,
) -> dict[str, NDArray]:
    """Integrate the rider + lean EOM + Frenet path (semi-implicit Euler at the truth rate, the
    compiled loop of :mod:`pipeline.sim.rider_loop`); ``progress(fraction done)`` every 2¹⁶
    steps (the loop is most of a long run's cost)."""
    from pipeline.sim.rider_loop import loop_constants, ride_block, steady_roll

    n = t.size
    dt = float(t[1] - t[0]) if n > 1 else 1e-3
    # The route on a uniform arc-length grid (index arithmetic instead of np.interp per step).
    ds = 0.05
    sg = np.arange(0.0, route.s[-1] + ds, ds)
    kap_g = np.interp(sg, route.s, route.kappa)
    cam_g = np.interp(sg, route.s, camber_s)
    h, tc = vehicle.com_height_m, vehicle.crown_radius_m
    l_, k2, e = h - tc, vehicle.roll_gyration_m**2, vehicle.spin_inertia_per_mass_m
    big_l, big_h = k2 + l_ * (l_ + tc), tc + l_ + e
    wn, zt = rider.lean_natural_freq_rad_s, rider.lean_damping_ratio
    wo, zo = rider.path_natural_freq_rad_s, rider.path_damping_ratio
    consts = loop_constants(
        dt=dt,
        g=G,
        l_=l_,
        k2=k2,
        e=e,
        dj=vehicle.yaw_pitch_inertia_diff_per_mass_m2,
        b_cg=vehicle.com_ahead_of_rear_m,
        tc=tc,
        c1=big_l * wn * wn / big_h,
        c2=2 * zt * wn * big_l / big_h,
        ky=wo * wo,
        kv=2 * zo * wo,
        tp=rider.preview_s if dynamic else 0.0,
        kmax=rider.max_curvature_per_m,
        tau_s=rider.steer_lag_s,
        v_feet=rider.feet_down_speed_mps,
    )
    # Start at the balance lean of a = 0 on the start's camber: the loop's own inverse of (1)'s
    # equilibrium, run by CPython (py_func) for this one value.
    c0 = float(cam_g[0])
    phi0 = steady_roll.py_func(0.0, c0, G, l_, e, tc)
    # s, e_y, e_ψ, φ, φ̇, κ, x_cmd (rider_loop.STATE)
    state = np.array([0.0, 0.0, float(rider.heading_error_rad), phi0 + c0, 0.0, 0.0, 0.0])
    out = {k: np.empty(n) for k in ("s", "ey", "epsi", "lean", "kappa")}
    spd = np.ascontiguousarray(speed, dtype=np.float64)
    step = 1 << 16
    for i0 in range(0, n, step):
        if progress is not None:
            progress(i0 / n)
        ride_block(
            i0, min(n, i0 + step), spd, kap_g, cam_g, ds, state, consts, dynamic,
            out["s"], out["ey"], out["epsi"], out["lean"], out["kappa"],
        )  # fmt: skip
    if not dynamic:
        del out["lean"]
    return out


#: Samples per block of simulate_truth's body-frame kinematics.
_BLOCK = 1 << 16


def _blocks(n: int):
    """Slices of ``_BLOCK`` samples covering range(n)."""
    return (slice(a, min(n, a + _BLOCK)) for a in range(0, n, _BLOCK))


def _path_from_curvature(
    route: RoutePath, rider: RiderParams, speed: NDArray, kappa: NDArray, dt: float
) -> tuple[NDArray, NDArray, NDArray]:
    """The path as the integral of the vehicle's own curvature (explicit Euler, as the loop's
    Frenet states): ψ̇ = uκ, (ẋ, ẏ) = u(cos ψ, sin ψ). The Frenet states only steer the rider."""
    step = speed * kappa * dt
    psi_path = (
        route.psi[0] + rider.heading_error_rad + np.concatenate([[0.0], np.cumsum(step[:-1])])
    )
    x = route.x[0] + np.concatenate([[0.0], np.cumsum((speed * np.cos(psi_path))[:-1] * dt)])
    y = route.y[0] + np.concatenate([[0.0], np.cumsum((speed * np.sin(psi_path))[:-1] * dt)])
    return psi_path, x, y


def _frame_roll(lean: NDArray, vehicle: VehicleParams, fx: Effects, fs_hz: float) -> NDArray:
    """Rider lean relative to the frame: Δ = ratio·lean (lagged); frame roll = lean − μΔ."""
    if fx.rider_lean and vehicle.rider_lean_ratio != 0.0:
        delta = vehicle.rider_lean_ratio * _first_order(lean, fs_hz, vehicle.rider_lean_lag_s)
        return lean - vehicle.rider_moment_share * delta
    return lean.copy()


def _pitch(
    phi: NDArray,
    speed: NDArray,
    s: NDArray,
    route: RoutePath,
    road,
    vehicle: VehicleParams,
    fx: Effects,
    fs_hz: float,
) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Pitch θ and the road's grade, elevation and heave along the ride (``road`` None: flat).

    Pitch: suspension response to braking and acceleration, the static pitch of unequal crown
    radii (the rear centre drops t_r(1 − cos φ), the front t_f(1 − cos φ)), the road's grade and
    its road-excited pitch mode.
    """
    a_long = np.gradient(speed, 1.0 / fs_hz)
    theta = (
        (vehicle.crown_radius_rear_m - vehicle.crown_radius_front_m)
        * (1 - np.cos(phi))
        / vehicle.wheelbase_m
    )
    if fx.braking_pitch:
        theta = theta + _second_order(
            vehicle.pitch_per_accel_rad * a_long,
            fs_hz,
            vehicle.pitch_natural_freq_rad_s,
            vehicle.pitch_damping_ratio,
        )
    if road is not None:
        grade = np.interp(s, route.s, road.grade)
        elev = np.interp(s, route.s, road.elevation)
        heave, pitch_mode = road.suspension_response(s, fs_hz, vehicle.wheelbase_m)
        theta = theta + grade + pitch_mode
    else:
        grade = np.zeros_like(s)
        elev = np.zeros_like(s)
        heave = np.zeros_like(s)
    return theta, grade, elev, heave


def _body_rates(psi_body: NDArray, phi: NDArray, theta: NDArray, fs_hz: float) -> NDArray:
    """Body rates (n, 3) FRD from the Euler rates (eq. D.6)."""
    phi_dot = np.gradient(phi, 1.0 / fs_hz)
    theta_dot = np.gradient(theta, 1.0 / fs_hz)
    psi_dot = np.gradient(np.unwrap(psi_body), 1.0 / fs_hz)
    gyro = np.empty((psi_body.size, 3))
    gyro[:, 0] = -psi_dot * np.cos(phi) * np.sin(theta) + phi_dot * np.cos(theta)
    gyro[:, 1] = psi_dot * np.sin(phi) + theta_dot
    gyro[:, 2] = psi_dot * np.cos(phi) * np.cos(theta) + phi_dot * np.sin(theta)
    return gyro


def _specific_force_at_imu(
    x: NDArray,
    y: NDArray,
    z: NDArray,
    psi_path: NDArray,
    psi_body: NDArray,
    phi: NDArray,
    theta: NDArray,
    off_lat: NDArray,
    off_up: NDArray,
    vehicle: VehicleParams,
    fx: Effects,
    dt: float,
) -> NDArray:
    """Specific force (n, 3) in body axes at the IMU.

    Positions in NED: the rear contact point (x, y, z), the contact point P below the mass
    centre b ahead of it along the path's heading (the P of (1), so G's acceleration here is
    the one the lean balance uses: a + bψ̈ laterally, −bψ̇² along), centre of mass G (``off_lat``
    and ``off_up``: t along the road normal to the crown centre, l along the lean; heave of the
    sprung mass), the IMU at R_nb r from G. Built a block of samples at a time: R_nb and its
    temporaries (~6 × 72 B a sample) are never held for the whole run, which is what bounds the
    simulator's memory on long runs.
    """
    n = x.size
    arm = np.asarray(vehicle.imu_lever_arm_m, dtype=float)
    lever = fx.lever_arm and not vehicle.imu_on_contact_path
    b_com = vehicle.com_ahead_of_rear_m
    p_imu = np.empty((n, 3))  # becomes the specific force in NED, then in body axes
    for sl in _blocks(n):
        if vehicle.imu_on_contact_path:
            p_imu[sl] = np.column_stack([x[sl], y[sl], z[sl]])
            continue
        cps, sps = np.cos(psi_path[sl]), np.sin(psi_path[sl])
        p_imu[sl, 0] = x[sl] + b_com * cps - off_lat[sl] * sps
        p_imu[sl, 1] = y[sl] + b_com * sps + off_lat[sl] * cps
        p_imu[sl, 2] = z[sl] - off_up[sl]
        if lever:
            p_imu[sl] += rot_nb(psi_body[sl], phi[sl], theta[sl]) @ arm
    for k in range(3):  # f = p̈ − g (NED, g down), one axis at a time
        p_imu[:, k] = np.gradient(np.gradient(p_imu[:, k], dt), dt)
    p_imu[:, 2] -= G
    f_b = p_imu
    for sl in _blocks(n):
        f_b[sl] = np.einsum("nji,nj->ni", rot_nb(psi_body[sl], phi[sl], theta[sl]), p_imu[sl])
    return f_b


def simulate_truth(
    route: RoutePath,
    vehicle: VehicleParams,
    rider: RiderParams,
    *,
    fs_hz: float = 1000.0,
    t0_ns: int = 0,
    effects: Effects | None = None,
    road=None,
    progress: Callable[[float], None] | None = None,
) -> Truth:
    """Drive the route: the rider's speed schedule, the lean EOM and path loop, then attitude,
    body rates and specific force at the IMU, all at ``fs_hz``.

    ``road`` is a :class:`pipeline.sim.road.RoadProfile` on ``route.s`` (None: flat and smooth).
    ``progress(fraction)`` is called along the rider's loop (for a job's progress line).
    """
    fx = effects or Effects()
    t, _s_sched, speed = _schedule(route, rider, fs_hz)
    zeros_s = np.zeros_like(route.s)
    use_road = road is not None and fx.road
    camber_s = road.camber if use_road else zeros_s
    ride = _ride(t, speed, route, camber_s, vehicle, rider, fx.lean_dynamics, progress)
    s = ride["s"]
    dt = 1.0 / fs_hz
    psi_path, x, y = _path_from_curvature(route, rider, speed, ride["kappa"], dt)
    lat = speed**2 * ride["kappa"]
    camber = np.interp(s, route.s, camber_s)
    h, tc = vehicle.com_height_m, vehicle.crown_radius_m
    e = vehicle.spin_inertia_per_mass_m
    if fx.lean_dynamics:
        lean = ride["lean"]
    else:
        # The steady toroidal lean (with the wheel gyroscopes e and camber; no ψ̇² terms):
        # for e = c = 0 exactly :func:`roll_steady_toroidal`.
        lean = roll_steady_balance(lat, h, tc, e, camber)
    phi = _frame_roll(lean, vehicle, fx, fs_hz)
    theta, grade, elev, heave = _pitch(
        phi, speed, s, route, road if use_road else None, vehicle, fx, fs_hz
    )
    # The body yaws with the path plus the sideslip angle; the velocity follows the path.
    # The slip builds up through the tyre's relaxation (σ ≈ 0.25 m, a few hundredths of a second
    # at these speeds); a 10 rad/s second-order lag keeps it smooth.
    if fx.sideslip:
        beta = vehicle.sideslip_per_g_rad * _second_order(lat, fs_hz, 10.0, 1.0) / G
    else:
        beta = np.zeros_like(lat)
    psi_body = psi_path + beta
    del beta
    gyro = _body_rates(psi_body, phi, theta, fs_hz)
    z = -elev
    del elev
    off_lat = tc * np.sin(camber) + (h - tc) * np.sin(lean)
    off_up = tc * np.cos(camber) + (h - tc) * np.cos(lean) + heave
    del heave
    f_b = _specific_force_at_imu(
        x, y, z, psi_path, psi_body, phi, theta, off_lat, off_up, vehicle, fx, dt
    )
    del off_lat, off_up
    if fx.leaned_wheel_radius:
        r_roll = (
            vehicle.wheel_radius_rear_m
            - vehicle.crown_radius_rear_m
            + vehicle.crown_radius_rear_m * np.cos(phi - camber)
        )
    else:
        r_roll = np.full_like(phi, vehicle.wheel_radius_rear_m)
    t_ns = t0_ns + np.round(t * 1e9).astype(np.int64)
    return Truth(
        t_ns,
        x,
        y,
        psi_body,
        phi,
        theta,
        speed,
        gyro,
        f_b,
        r_roll,
        z=z,
        lean=lean,
        lat_accel=lat,
        camber=camber,
        grade=grade,
        route_s=s,
    )
