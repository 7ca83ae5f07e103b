"""Roll from dynamics (issue #16 item 1): the lean balance, counter-steering, and CDLF.

The lean equation of motion is restated here from its derivation (moment balance about the
contact point of a rigid body on a toroidal tyre, pipeline/sim/vehicle.py eq. (1)), and the
lateral acceleration is taken from the simulated *path* (finite differences of x, y), not from
the simulator's internals.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy import signal
from scipy.integrate import solve_bvp

from pipeline.frames import G
from pipeline.sim import cdlf
from pipeline.sim.effects import Effects
from pipeline.sim.road import RoadProfile
from pipeline.sim.route import RoutePath
from pipeline.sim.vehicle import (
    RiderParams,
    VehicleParams,
    lean_accel,
    roll_steady_balance,
    roll_steady_toroidal,
    simulate_truth,
)

FS = 1000.0


def _route(straight_m: float = 100.0, radius_m: float = 20.0, turn_m: float = 80.0, ds=0.05):
    """Straight, a 5 m clothoid, then a right arc of ``radius_m``."""
    s = np.arange(0.0, straight_m + 5.0 + turn_m, ds)
    k = np.clip((s - straight_m) / 5.0, 0.0, 1.0) / radius_m
    psi = np.concatenate([[0.0], np.cumsum(0.5 * (k[1:] + k[:-1]) * ds)])
    mid = 0.5 * (psi[1:] + psi[:-1])
    x = np.concatenate([[0.0], np.cumsum(np.cos(mid) * ds)])
    y = np.concatenate([[0.0], np.cumsum(np.sin(mid) * ds)])
    return RoutePath(s, x, y, psi, k)


def _block_like(n_turns: int = 4, ds: float = 0.05) -> RoutePath:
    """Straights and alternating-radius right/left corners (a busy route for the residual)."""
    ks = []
    for j in range(n_turns):
        ks += [np.zeros(round(40 / ds)), np.full(round(15 / ds), (-1) ** j / (12.0 + 4 * j))]
    k = np.concatenate([*ks, np.zeros(round(40 / ds))])
    s = np.arange(k.size) * ds
    psi = np.concatenate([[0.0], np.cumsum(0.5 * (k[1:] + k[:-1]) * ds)])
    mid = 0.5 * (psi[1:] + psi[:-1])
    x = np.concatenate([[0.0], np.cumsum(np.cos(mid) * ds)])
    y = np.concatenate([[0.0], np.cumsum(np.sin(mid) * ds)])
    return RoutePath(s, x, y, psi, k)


def _path_lateral_accel(x, y, fs=FS):
    """Lateral acceleration of the path, right positive, from its positions alone: u_k times the
    turn rate of its chords, u_k = |p_{k+1} − p_k|·fs, ψ_k = direction of p_{k+1} − p_k."""
    return _path_kinematics(x, y, fs)[0]


def _path_kinematics(x, y, fs=FS):
    """The path's lateral acceleration a = uψ̇ (as above) and its heading's second derivative
    ψ̈, both from its positions alone: ψ̇_k = (ψ_{k+1} − ψ_k)·fs, ψ̈_k = (ψ̇_{k+1} − ψ̇_k)·fs."""
    dx, dy = np.diff(x), np.diff(y)
    psi = np.unwrap(np.arctan2(dy, dx))
    u = np.hypot(dx, dy) * fs
    psi_dot = np.diff(psi) * fs
    a = np.zeros_like(x)
    a[:-2] = u[:-1] * psi_dot
    psi_ddot = np.zeros_like(x)
    psi_ddot[:-3] = np.diff(psi_dot) * fs
    return a, psi_ddot


def _residual(lean, camber, a, speed, vp: VehicleParams, fs=FS, psi_ddot=0.0):
    """[k² + l(l + t cos φ)] φ̈ − {N l sin φ − (t + l cos φ) A − e uψ̇ cos φ − d ψ̇² sin φ cos φ
    + t l φ̇² sin φ}, φ from the road normal, per unit g·l (dimensionless).

    ``a`` is the path's (the rear contact point's) lateral acceleration uψ̇, ψ̇ = a/u. The
    contact point P of the balance sits below the mass centre, b ahead of the rear contact
    point: P = R + b a₁(ψ) has the lateral acceleration a_P = a + bψ̈ (d²(b a₁)/dt² =
    bψ̈ a₂ − bψ̇² a₁), so a_G = a_P − ψ̇²(t sin c + l sin φ_abs), N = g cos c + a_G sin c and
    A = a_G cos c − g sin c; the gyroscopic couple stays e uψ̇ cos φ (CDLF's A.19)."""
    h, t = vp.com_height_m, vp.crown_radius_m
    l_, k, e = h - t, vp.roll_gyration_m, vp.spin_inertia_per_mass_m
    d = vp.yaw_pitch_inertia_diff_per_mass_m2
    a_p = a + vp.com_ahead_of_rear_m * psi_ddot
    phr = lean - camber
    phd = np.gradient(phr, 1 / fs)
    phdd = np.zeros_like(phr)
    phdd[1:-1] = (phr[2:] - 2 * phr[1:-1] + phr[:-2]) * fs**2
    w2 = (a / np.maximum(speed, 1e-6)) ** 2
    a_g = a_p - w2 * (t * np.sin(camber) + l_ * np.sin(lean))
    n_ = G * np.cos(camber) + a_g * np.sin(camber)
    a_ = a_g * np.cos(camber) - G * np.sin(camber)
    lhs = (k**2 + l_ * (l_ + t * np.cos(phr))) * phdd
    rhs = (
        n_ * l_ * np.sin(phr)
        - (t + l_ * np.cos(phr)) * a_
        - e * a * np.cos(phr)
        - d * w2 * np.sin(phr) * np.cos(phr)
        + t * l_ * phd**2 * np.sin(phr)
    )
    return (lhs - rhs) / (G * l_)


def _moving(tr, lo=2.0):
    m = tr.speed > lo
    m[:50] = m[-50:] = False
    return m


@pytest.mark.parametrize("camber_deg", [0.0, 3.0])
def test_lean_balance_residual_along_a_run(camber_deg: float) -> None:
    """The simulated lean obeys the balance law; a lean that merely leads the steady lean (the
    old backward filter) does not, by two orders of magnitude."""
    route = _block_like()
    c = np.deg2rad(camber_deg)
    z = np.zeros_like(route.s)
    road = RoadProfile(route.s, z, np.full_like(z, c), z, z)
    vp = VehicleParams()
    tr = simulate_truth(
        route,
        vp,
        RiderParams(cruise_speed_mps=8.0, max_lateral_accel_mps2=0.4 * G),
        fs_hz=FS,
        road=road,
    )
    a, psi_ddot = _path_kinematics(tr.x, tr.y)
    m = _moving(tr)
    m[-3:] = False
    res = _residual(tr.lean, tr.camber, a, tr.speed, vp, psi_ddot=psi_ddot)[m]
    gravity_term = np.abs(np.sin(tr.lean - tr.camber)[m]).max()
    assert gravity_term > 0.3  # the run does lean (> 17°)
    assert np.abs(res).max() < 1e-4
    # The contact point below the mass centre is not the rear tyre's: without bψ̈ (the path's
    # own acceleration driving the balance, as before this correction) the run leaves a residual
    # of the order of the lever term b|ψ̈|(t + l)/(g l).
    res_rear = _residual(tr.lean, tr.camber, a, tr.speed, vp)[m]
    lever = vp.com_ahead_of_rear_m * np.abs(psi_ddot[m]).max() * vp.com_height_m
    assert np.abs(res_rear).max() > 0.5 * lever / (G * (vp.com_height_m - vp.crown_radius_m))
    assert np.abs(res_rear).max() > 100 * np.abs(res).max()
    # The pre-#16 roll: the steady lean run backwards through a 5 rad/s second-order filter.
    ss = roll_steady_toroidal(a, vp.com_height_m, vp.crown_radius_m)
    b, aa = signal.bilinear([25.0], [1.0, 10.0, 25.0], fs=FS)
    old = signal.lfilter(b, aa, ss[::-1])[::-1]
    res_old = _residual(old, np.zeros_like(old), a, tr.speed, vp, psi_ddot=psi_ddot)[m]
    assert np.abs(res_old).max() > 100 * np.abs(res).max()


def test_lean_lead_comes_from_counter_steer() -> None:
    """Entering a right turn the machine leans right before the yaw rate goes right, and the path
    first curves left (yaw rate and curvature the wrong way): the counter-steer. The kinematic
    variant (lean_dynamics off) shows neither."""
    route = _route()
    rider = RiderParams(cruise_speed_mps=8.0, max_lateral_accel_mps2=0.5 * G, rest_start_s=1.0)
    tr = simulate_truth(route, VehicleParams(), rider, fs_hz=FS)
    t = (tr.t_ns - tr.t_ns[0]) * 1e-9
    w3 = tr.gyro[:, 2]
    # Steady state of the turn: the lean the balance wants for the path's lateral acceleration.
    i_lean = np.flatnonzero(tr.lean > np.deg2rad(1.0))[0]
    i_yaw = np.flatnonzero(w3 > 0.05)[0]
    assert t[i_yaw] - t[i_lean] > 0.1  # lean leads the yaw rate by more than 0.1 s
    before = slice(i_lean - 2000, i_yaw)
    assert w3[before].min() < -0.01  # the yaw rate first goes the wrong way (left)
    assert tr.lat_accel[before].min() < -0.1  # the path curves left: counter-steer
    # and the lean leads the route's steady lean: it is already up while the route is straight
    s_turn = 100.0
    i_route = np.flatnonzero(tr.route_s > s_turn)[0]
    assert tr.lean[i_route] > np.deg2rad(1.0)
    kin = simulate_truth(
        route, VehicleParams(), rider, fs_hz=FS, effects=Effects(lean_dynamics=False)
    )
    assert kin.gyro[:, 2].min() > -1e-3
    j_lean = np.flatnonzero(kin.lean > np.deg2rad(1.0))[0]
    j_yaw = np.flatnonzero(kin.gyro[:, 2] > 0.05)[0]
    assert abs(t[j_yaw] - t[j_lean]) < 0.1


def test_steady_turn_lean_matches_cdlf() -> None:
    """The lean EOM's steady turn against the CDLF model of Appendix A (rigid body, wheel
    gyroscopes, tyre forces; pipeline/sim/cdlf.py steady_turn) at the same speed and yaw rate,
    common crown radius, the GSX-R1000 inertias: within 0.3° up to 0.35 g (the rest is CDLF's
    knife-edge mass-centre height h cos φ against the torus's t + (h − t) cos φ, ≈ 1 % of the
    lever arm). At 0.2 g, within 0.1°, where leaving out the wheel gyroscopes is off by > 0.25°
    and leaving out the mass centre's smaller turning circle by > 0.05°."""
    t = 0.075
    par = cdlf.gsxr_params(r_rt=t, r_ft=t)
    e, d = par.I_e / par.m, (par.J3 - par.J2) / par.m
    for u, ay in ((6.0, 0.1 * G), (8.0, 0.2 * G), (8.0, 0.35 * G), (12.0, 0.3 * G)):
        ref = cdlf.steady_turn(par, u, ay / u)["phi"]
        ours = float(roll_steady_balance(ay, par.h, t, e, speed=u, d=d))
        assert abs(ours - ref) < np.deg2rad(0.3), (u, ay, np.rad2deg(ours - ref))
    u, ay = 8.0, 0.2 * G
    ref = cdlf.steady_turn(par, u, ay / u)["phi"]
    assert abs(float(roll_steady_balance(ay, par.h, t, e, speed=u, d=d)) - ref) < np.deg2rad(0.1)
    no_gyro = float(roll_steady_balance(ay, par.h, t, 0.0, speed=u, d=d))
    assert abs(no_gyro - ref) > np.deg2rad(0.25)
    assert abs(float(roll_steady_balance(ay, par.h, t, e)) - ref) > np.deg2rad(0.05)


def test_simulated_steady_arc_settles_on_the_balance() -> None:
    """In the constant-radius part of a turn the simulated lean settles on the equilibrium of the
    balance (the CDLF-checked steady lean), not on a filtered or shifted value."""
    route = _route(radius_m=25.0, turn_m=150.0)
    vp = VehicleParams()
    rider = RiderParams(cruise_speed_mps=8.0, max_lateral_accel_mps2=0.5 * G, rest_start_s=1.0)
    tr = simulate_truth(route, vp, rider, fs_hz=FS)
    a = _path_lateral_accel(tr.x, tr.y)
    arc = (tr.route_s > 165.0) & (tr.route_s < 220.0) & (tr.speed > 7.9)
    assert arc.sum() > 1000
    eq = roll_steady_balance(
        a[arc],
        vp.com_height_m,
        vp.crown_radius_m,
        vp.spin_inertia_per_mass_m,
        speed=tr.speed[arc],
        d=vp.yaw_pitch_inertia_diff_per_mass_m2,
    )
    assert np.abs(tr.lean[arc] - eq).max() < np.deg2rad(0.2)
    # and the path's lateral acceleration is the route's, u²/R, to 2 %
    np.testing.assert_allclose(a[arc], 8.0**2 / 25.0, rtol=0.02)


def test_contact_point_lever_term_is_smooth_on_a_clothoid_entry() -> None:
    """The lever term bψ̈ that the simulator adds to the lean's drive is a real part of it at a
    corner entry, and smooth: no spike from differencing the route's curvature.

    ψ̈ is taken from the simulated path's positions alone (third differences of its chords'
    heading). At constant speed ψ̈ = uκ̇ with κ̇ = (κ_cmd − κ)/τ_s (the steer lag), so per sample
    it moves by (dt/τ_s)(uκ̇_cmd − ψ̈): with the rider's command continuous along a clothoid,
    at most of the order of 2 dt/τ_s = 4 % of its peak. A finite difference of the route's
    piecewise-linear curvature would jump by the order of the peak itself.
    """
    rider = RiderParams(cruise_speed_mps=8.0, max_lateral_accel_mps2=0.5 * G, rest_start_s=1.0)
    vp = VehicleParams()
    tr = simulate_truth(_route(), vp, rider, fs_hz=FS)
    a, psi_ddot = _path_kinematics(tr.x, tr.y)
    cruise = np.abs(tr.speed - 8.0) < 1e-9
    cruise = cruise & np.roll(cruise, -4) & np.roll(cruise, 4)  # off the speed changes
    cruise[:10] = cruise[-10:] = False
    peak = np.abs(psi_ddot[cruise]).max()
    assert vp.com_ahead_of_rear_m * peak > 0.1 * np.abs(a[cruise]).max()
    step = np.abs(np.diff(psi_ddot))[cruise[:-1] & cruise[1:]]
    assert step.max() < 2 * (1.0 / FS) / rider.steer_lag_s * peak
    # Nor a step where the feet go down and up (a stop on the straight, below and above
    # feet_down_speed_mps): the steering command stays continuous across the switch, so P's
    # lateral acceleration at walking pace stays of the order of the small path corrections
    # there, far below the rider's cornering limit (a command step through the steer lag would
    # give bψ̈ ≈ b u Δκ_cmd/τ_s, metres per second squared).
    stop = simulate_truth(_route(), vp, replace(rider, stops_m=(50.0,)), fs_hz=FS)
    a, psi_ddot = _path_kinematics(stop.x, stop.y)
    slow = (stop.speed > 0.3) & (stop.speed < 3.0)
    slow[-5:] = False
    assert (stop.speed[slow] < rider.feet_down_speed_mps).any()
    a_p = a + vp.com_ahead_of_rear_m * psi_ddot
    assert np.abs(a_p[slow]).max() < 0.2 * rider.max_lateral_accel_mps2


# --------------------------------------------------------------------------------------------
# Against CDLF through the weave of thesis Fig. 5 (§4.1): a sinusoidal roll of ±25° at 9 m/s
# with a 5 s period, the CDLF model of Appendix A (pipeline/sim/cdlf.py) steered by its roll
# controller. A common crown radius (A.22/A.23's r_t) so both models share one t.
# --------------------------------------------------------------------------------------------

WEAVE_T = 0.075
WEAVE_PERIOD = 5.0
WEAVE_DT = 0.005  # RK4; the fastest CDLF mode (tyre relaxation σ/u ≈ 0.03 s) is well resolved


@pytest.fixture(scope="module")
def weave():
    """CDLF's weave (4 s ramp-in, then 3 periods) and its trajectory seen as a *path*: the
    lateral accelerations of its ground points, from their positions alone (second differences).

    CDLF's kinematics are the knife-edge's (x = P_r + b b₁ − h b₃, eq. A.11) with the tyre forces
    at T_i = P_i + r_t sin φ a₂ (A.17), so its real contact point below the mass centre is
    q_G = P_r + b a₁ + r_t sin φ a₂: that is the point P of vehicle.py's eq. (1). q_R = P_r +
    r_t sin φ a₂ is the rear tyre's contact point, whose path the campaign simulator drives.
    """
    par = cdlf.gsxr_params(r_rt=WEAVE_T, r_ft=WEAVE_T)
    sim = cdlf.simulate_cdlf(
        par, cdlf.weave_controller(par, period=WEAVE_PERIOD), 20.0, WEAVE_DT, {"u": 9.0}
    )
    psi, phi = sim["psi"], sim["phi"]
    a1 = np.column_stack([np.cos(psi), np.sin(psi)])
    a2 = np.column_stack([-np.sin(psi), np.cos(psi)])
    p_r = np.column_stack([sim["x"], sim["y"]])
    q_r = p_r + WEAVE_T * np.sin(phi)[:, None] * a2
    q_g = q_r + par.b * a1

    def lateral(q):
        acc = np.gradient(np.gradient(q, WEAVE_DT, axis=0), WEAVE_DT, axis=0)
        return np.einsum("ni,ni->n", acc, a2)

    # The rear contact point's path alone, as the campaign simulator knows its own: heading χ
    # of its velocity, speed, χ̇ and χ̈ (CDLF's tyres slip, so χ = ψ + β, β the rear path's
    # slip angle against the body's heading).
    v = np.gradient(q_r, WEAVE_DT, axis=0)
    chi = np.unwrap(np.arctan2(v[:, 1], v[:, 0]))
    chi_dot = np.gradient(chi, WEAVE_DT)
    path = {
        "u": np.hypot(v[:, 0], v[:, 1]),
        "chi": chi,
        "chi_dot": chi_dot,
        "chi_ddot": np.gradient(chi_dot, WEAVE_DT),
    }
    return {"par": par, "sim": sim, "a_g": lateral(q_g), "a_r": lateral(q_r), "path": path}


def _fundamental(t, x, w):
    """Amplitude and phase of x at ω = w (least squares on sin, cos and a constant; over whole
    periods, orthogonal to the harmonics)."""
    basis = np.column_stack([np.sin(w * t), np.cos(w * t), np.ones_like(t)])
    cs = np.linalg.lstsq(basis, x, rcond=None)[0]
    return float(np.hypot(cs[0], cs[1])), float(np.arctan2(cs[1], cs[0]))


def _weave_lean_terms(par):
    h, t = par.h, WEAVE_T
    return h, t, h - t, par.J1 / par.m, par.I_e / par.m, (par.J3 - par.J2) / par.m


def test_lean_eom_residual_on_the_cdlf_weave(weave) -> None:
    """Eq. (1) of vehicle.py evaluated on CDLF's (u, ψ̇, φ, φ̇, φ̈) and its contact point's
    lateral acceleration leaves a residual of < 3 % of the gravity term g l sin φ, and that
    residual is exactly what the two models' differences predict.

    Rewriting CDLF's roll balance (Ḣ₁ of A.19 = M₁ of A.18, F_f + F_r and N_f + N_r from the a₂
    and a₃ balances of A.12) in the lateral acceleration a of its real contact point q_G gives

        (k² + h l) φ̈ = g l s − h c (a − l ψ̇² s) − e u ψ̇ c − d ψ̇² s c − j₄ c ψ̈,  j₄ = J₄/m,

    against eq. (1)'s (k² + l(l + t c)) φ̈ = g l s − (t + l c)(a − l ψ̇² s) − e u ψ̇ c − d ψ̇² s c
    + t l φ̇² s (its gyroscopic couple is A.19's e u ψ̇ c; a, of the point below the mass centre,
    is uψ̇ + bψ̈ + the slip's v̇, which the simulator drives). So (1)'s residual on CDLF is

        R = − l t (1 − c) φ̈ + t (1 − c)(a − l ψ̇² s) − j₄ c ψ̈ − t l φ̇² s:

    CDLF keeps the knife-edge mass-centre height h cos φ where the torus has t + l cos φ
    (t(1 − cos φ) ≈ 8 mm at 27°, the largest term: t(1 − cos φ)/(l cos φ) ≈ 2 % of the gravity
    moment) and (1) has no product of inertia J₄ (GSX-R1000 J₄/m ≈ −0.004 m², ≤ 0.2 %) — 3 %
    bounds their sum. A sign or factor error in (1) would leave a residual of the order of its
    terms; so does the gyroscopic couple taken as e a c (the pre-#16-fix form: e bψ̈ ≈ 0.4 %,
    resolved by the finite-difference check below).
    """
    par, sim = weave["par"], weave["sim"]
    h, t, l_, k2, e, d = _weave_lean_terms(par)
    tt, phi, phid, u, psid = sim["t"], sim["phi"], sim["phi_dot"], sim["u"], sim["psi_dot"]
    phdd = np.gradient(phid, WEAVE_DT)
    psdd = np.gradient(psid, WEAVE_DT)
    a = weave["a_g"]
    s, c = np.sin(phi), np.cos(phi)
    steady = (tt > 6.0) & (tt < 19.5)  # ramped in; off the finite-difference ends
    inertia = k2 + l_ * (l_ + t * c)

    def eom(a_p, gyro):
        return lean_accel(
            phi, phid, a_p, 0.0, h, t, np.sqrt(k2), e, psi_dot=psid, d=d, gyro_accel=gyro
        )

    res = inertia * (phdd - eom(a, u * psid))
    scale = np.abs(G * l_ * s)[steady].max()
    assert np.rad2deg(np.abs(phi[steady]).max()) > 24.0  # the weave does lean to ±25°
    assert np.abs(res[steady]).max() < 0.03 * scale
    predicted = (
        -l_ * t * (1 - c) * phdd
        + t * (1 - c) * (a - l_ * psid**2 * s)
        - par.J4 / par.m * c * psdd
        - t * l_ * phid**2 * s
    )
    # What is left is the finite differences' error, O((ω dt)²/12) ≈ 2e-4 for the harmonics up
    # to ~10 rad/s that the weave's roll controller excites.
    assert np.abs((res - predicted)[steady]).max() < 1e-3 * scale
    # The gyroscopic couple on the contact point's a instead of uψ̇ adds exactly e c (uψ̇ − a).
    res_ea = inertia * (phdd - eom(a, a))
    assert np.abs((res_ea - predicted + e * c * (u * psid - a))[steady]).max() < 1e-3 * scale
    assert np.abs((res_ea - res)[steady]).max() > 2e-3 * scale
    # The rear tyre's contact point is not the point below the mass centre: its acceleration
    # lacks bψ̈ (b ω/u ≈ 9 % of a at the weave), which (1) does not absorb; with bψ̈ added (the
    # simulator's drive: q_G = q_R + b a₁, so its lateral acceleration is q_R's + bψ̈) the
    # residual is again the models' difference.
    res_rear = inertia * (phdd - eom(weave["a_r"], u * psid))
    assert np.abs(res_rear[steady]).max() > 0.05 * scale
    res_lever = inertia * (phdd - eom(weave["a_r"] + par.b * psdd, u * psid))
    assert np.abs((res_lever - predicted)[steady]).max() < 1e-3 * scale


def test_lean_eom_predicts_cdlf_weave_roll(weave) -> None:
    """The roll eq. (1) gives for CDLF's contact-point path: amplitude within 3 % and phase
    within 0.5° of CDLF's at the weave frequency; the steady lean is 1 + Lω²/(g l) ≈ 13 % too
    large.

    Eq. (1) is an inverted pendulum (unstable, time constant √(L/(g l)) ≈ 0.29 s), so it is not
    integrated forward from an initial state: its bounded response to CDLF's lateral
    acceleration is the two-point boundary-value solution pinned to CDLF's roll at the ends of
    a 15 s window (an error at either end dies out as e^(−|Δt|/0.29 s): < 1e-4 three seconds in).
    Tolerances from the neglected terms of the residual test, R ≤ 3 % of the gravity term, and
    the stiffness g l + Lω² > g l they act against: the in-phase part (knife-edge height, ≈ 2 %)
    moves the amplitude by < 3 %; the quadrature part (J₄ψ̈ and e bψ̈ are ψ̈-like, 90° ahead of
    the roll, ≤ 0.5 % of the gravity term) turns the phase by < 0.005 rad ≈ 0.3°, so 0.5°.
    """
    par, sim = weave["par"], weave["sim"]
    h, t, l_, k2, e, d = _weave_lean_terms(par)
    tt, phi, u = sim["t"], sim["phi"], sim["u"]
    w = 2 * np.pi / WEAVE_PERIOD
    fit = (tt >= 8.0) & (tt <= 18.0)  # two whole periods, ≥ 3 s from the pinned ends
    ref_amp, ref_ph = _fundamental(tt[fit], phi[fit], w)
    amp, ph = _weave_bvp_roll(weave, weave["a_g"])
    assert abs(amp / ref_amp - 1.0) < 0.03, amp / ref_amp
    assert abs(ph - ref_ph) < np.deg2rad(0.5), np.rad2deg(ph - ref_ph)
    # Without the dynamics the roll would be the steady lean of the same acceleration, too large
    # by the pendulum's 1 + Lω²/(g l) at ω (L = k² + l h): the weave does test the dynamics.
    steady_amp, _ = _fundamental(
        tt[fit], roll_steady_balance(weave["a_g"], h, t, e, speed=u, d=d)[fit], w
    )
    gain = 1.0 + (k2 + l_ * h) * w**2 / (G * l_)
    assert abs(steady_amp / ref_amp / gain - 1.0) < 0.03
    assert steady_amp / ref_amp > 1.08


def test_campaign_lean_model_matches_cdlf_weave_roll(weave) -> None:
    """The campaign simulator's lean model on CDLF's rear contact path — driven, as
    simulate_truth drives it, by that path alone: a = uχ̇ (χ the path's heading) plus the lever
    term bχ̈ for the point below the mass centre, gyroscopic couple e uχ̇ — rolls like CDLF:
    amplitude within 3 % and phase within 0.5° + the slip allowance below at the weave frequency.
    Without bχ̈ (the simulator before this term) it lags by atan(bω/u) ≈ 5.3°.

    Why bψ̈ (thesis Appendix A, eq. A.11: the mass centre is b ahead of the rear contact along
    a₁): the ground force of the roll balance acts at the point P below the mass centre, P =
    R + b a₁(ψ), so P's lateral acceleration is the rear path's a_R + bψ̈ (d²(b a₁)/dt² = bψ̈ a₂
    − bψ̇² a₁). At the weave's ω, ψ̈ leads ψ̇ by 90°, so P's acceleration leads the rear path's by
    atan(bψ̈/a_R) = atan(bω/u), and the roll with it.

    The tolerance: the bounds of test_lean_eom_predicts_cdlf_weave_roll (3 %, 0.5°) for the
    terms (1) leaves out, plus what the path-only drive misses on a slipping CDLF. Its heading χ
    is the body's ψ plus the rear slip angle β, so bχ̈ = bψ̈ + bβ̈, an extra drive of amplitude
    ≤ bω²|β| (and e uβ̇ in the gyroscopic term), turning the phase by at most
    (t + l)(b ω² + e ω u)|β| / ((g l + L ω²)|φ|) against the pendulum's stiffness (rad).
    """
    par, sim = weave["par"], weave["sim"]
    _h, t, l_, k2, e, _d = _weave_lean_terms(par)
    path = weave["path"]
    tt, phi, u = sim["t"], sim["phi"], sim["u"]
    w = 2 * np.pi / WEAVE_PERIOD
    fit = (tt >= 8.0) & (tt <= 18.0)
    ref_amp, ref_ph = _fundamental(tt[fit], phi[fit], w)
    a_rear = path["u"] * path["chi_dot"]
    drive = a_rear + par.b * path["chi_ddot"]
    amp, ph = _weave_bvp_roll(weave, drive, gyro=a_rear, psi_dot=path["chi_dot"])
    slip_amp, _ = _fundamental(tt[fit], (path["chi"] - sim["psi"])[fit], w)
    big_l = k2 + l_ * (l_ + t)
    slip_allowance = (
        (t + l_)
        * (par.b * w**2 + e * w * float(np.mean(u[fit])))
        * slip_amp
        / ((G * l_ + big_l * w**2) * ref_amp)
    )
    assert slip_allowance < np.deg2rad(0.2)  # CDLF's slip is small: the test still has teeth
    assert abs(amp / ref_amp - 1.0) < 0.03, amp / ref_amp
    assert abs(ph - ref_ph) < np.deg2rad(0.5) + slip_allowance, np.rad2deg(ph - ref_ph)
    # The rear path's own acceleration alone lags CDLF's roll by the lead bχ̈ gives.
    _, ph_rear = _weave_bvp_roll(weave, a_rear, gyro=a_rear, psi_dot=path["chi_dot"])
    lag = ref_ph - ph_rear
    assert abs(lag - np.arctan(par.b * w / np.mean(u[fit]))) < np.deg2rad(1.0), np.rad2deg(lag)
    assert lag > 5 * abs(ph - ref_ph)


def _weave_bvp_roll(weave, a_p, gyro=None, psi_dot=None):
    """Amplitude and phase at the weave frequency of eq. (1)'s bounded roll for the drive a_p
    (the contact point's lateral acceleration), pinned to CDLF's roll at 5 s and 19.95 s."""
    par, sim = weave["par"], weave["sim"]
    h, t, _l, k2, e, d = _weave_lean_terms(par)
    tt, phi, u = sim["t"], sim["phi"], sim["u"]
    gyro = a_p if gyro is None else gyro
    psi_dot = a_p / u if psi_dot is None else psi_dot
    w = 2 * np.pi / WEAVE_PERIOD
    fit = (tt >= 8.0) & (tt <= 18.0)
    ta, tb = 5.0, 19.95

    def rhs(ti, y):
        ai, gi, pi = (np.interp(ti, tt, x) for x in (a_p, gyro, psi_dot))
        ddot = lean_accel(y[0], y[1], ai, 0.0, h, t, np.sqrt(k2), e, psi_dot=pi, d=d, gyro_accel=gi)
        return np.vstack([y[1], ddot])

    def bc(ya, yb):
        return np.array([ya[0] - np.interp(ta, tt, phi), yb[0] - np.interp(tb, tt, phi)])

    mesh = np.linspace(ta, tb, 600)
    guess = np.zeros((2, mesh.size))  # upright: the solution owes nothing to CDLF's roll
    sol = solve_bvp(rhs, bc, mesh, guess, tol=1e-6, max_nodes=20000)
    assert sol.status == 0, sol.message
    return _fundamental(tt[fit], sol.sol(tt[fit])[0], w)
