"""Roll from dynamics (issue #16 item 1): the lean balance, counter-steering, and CDLF.

The lean equation of motion is restated here from its derivation (moment balance about the
contact point of a rigid body on a toroidal tyre, pipeline/sim/vehicle.py eq. (1)), and the
lateral acceleration is taken from the simulated *path* (finite differences of x, y), not from
the simulator's internals.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from pipeline.frames import G
from pipeline.sim import cdlf
from pipeline.sim.effects import Effects
from pipeline.sim.road import RoadProfile
from pipeline.sim.route import RoutePath
from pipeline.sim.vehicle import (
    RiderParams,
    VehicleParams,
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
    dx, dy = np.diff(x), np.diff(y)
    psi = np.unwrap(np.arctan2(dy, dx))
    u = np.hypot(dx, dy) * fs
    a = np.zeros_like(x)
    a[:-2] = u[:-1] * np.diff(psi) * fs
    return a


def _residual(lean, camber, a, speed, vp: VehicleParams, fs=FS):
    """[k² + l(l + t cos φ)] φ̈ − {N l sin φ − (t + l cos φ) A − e a cos φ − d ψ̇² sin φ cos φ
    + t l φ̇² sin φ}, φ from the road normal, ψ̇ = a/u, a_G = a − ψ̇²(t sin c + l sin φ_abs),
    N = g cos c + a_G sin c, A = a_G cos c − g sin c; per unit g·l (dimensionless)."""
    h, t = vp.com_height_m, vp.crown_radius_m
    l_, k, e = h - t, vp.roll_gyration_m, vp.spin_inertia_per_mass_m
    d = vp.yaw_pitch_inertia_diff_per_mass_m2
    phr = lean - camber
    phd = np.gradient(phr, 1 / fs)
    phdd = np.zeros_like(phr)
    phdd[1:-1] = (phr[2:] - 2 * phr[1:-1] + phr[:-2]) * fs**2
    w2 = (a / np.maximum(speed, 1e-6)) ** 2
    a_g = a - w2 * (t * np.sin(camber) + l_ * np.sin(lean))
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
    a = _path_lateral_accel(tr.x, tr.y)
    m = _moving(tr)
    res = _residual(tr.lean, tr.camber, a, tr.speed, vp)[m]
    gravity_term = np.abs(np.sin(tr.lean - tr.camber)[m]).max()
    assert gravity_term > 0.3  # the run does lean (> 17°)
    assert np.abs(res).max() < 1e-4
    # The pre-#16 roll: the steady lean run backwards through a 5 rad/s second-order filter.
    ss = roll_steady_toroidal(a, vp.com_height_m, vp.crown_radius_m)
    b, aa = signal.bilinear([25.0], [1.0, 10.0, 25.0], fs=FS)
    old = signal.lfilter(b, aa, ss[::-1])[::-1]
    res_old = _residual(old, np.zeros_like(old), a, tr.speed, vp)[m]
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
