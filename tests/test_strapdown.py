"""Complete (Flowchart 2 / C.1) and Simplified (Flowchart 3) algorithms on analytic motions."""

import numpy as np
import pytest
from _campaigns import CONSISTENT_VEHICLE, consistent_block_truth

from pipeline.core.navigate import Pose2D, integrate_position, integrate_yaw, navigate_basic
from pipeline.core.roll import roll_toroidal
from pipeline.core.strapdown import navigate_complete, navigate_simplified, strapdown_complete
from pipeline.core.velocity import speed_from_accel
from pipeline.frames import G


def _time(duration_s: float, fs: float) -> np.ndarray:
    return np.round(np.arange(int(duration_s * fs) + 1) * (1e9 / fs)).astype(np.int64)


def steady_turn_signals(v: float, psi_dot: float, n: int, theta: float = 0.0):
    """Body rates and specific force of a steady, balanced turn (θ = 0 unless given).

    Roll from the thin-tyre balance tan φ = vψ̇/g. Rates from D.6 with φ̇ = θ̇ = 0:
    ω = (−ψ̇ cos φ sin θ, ψ̇ sin φ, ψ̇ cos φ cos θ). Specific force f = a − g in body: in the yawing
    basis a = (0, vψ̇, 0) (centripetal, to the right for ψ̇ > 0) and g = (0, 0, g), rotated into
    the body by roll then pitch (D.2, D.3).
    """
    phi = np.arctan(v * psi_dot / G)
    w = np.array(
        [
            -psi_dot * np.cos(phi) * np.sin(theta),
            psi_dot * np.sin(phi),
            psi_dot * np.cos(phi) * np.cos(theta),
        ]
    )
    f_a = np.array([0.0, v * psi_dot, -G])
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    r_roll = np.array([[1, 0, 0], [0, cf, sf], [0, -sf, cf]])  # {a} → {b} components (D.2)
    r_pitch = np.array([[ct, 0, -st], [0, 1, 0], [st, 0, ct]])  # {b} → {e} components (D.3)
    f_e = r_pitch @ r_roll @ f_a
    return phi, np.tile(w, (n, 1)), np.tile(f_e, (n, 1))


def test_straight_line_constant_acceleration_is_exact():
    t_ns = _time(20.0, 100.0)
    t = t_ns * 1e-9
    a, v0 = 0.8, 3.0
    gyro = np.zeros((t.size, 3))
    accel = np.tile([a, 0.0, -G], (t.size, 1))  # f = a − g: level, accelerating forward
    psi0 = np.deg2rad(30)
    nav = navigate_complete(t_ns, gyro, accel, Pose2D(1.0, 2.0, psi0), v0=v0)
    s = v0 * t + 0.5 * a * t**2
    np.testing.assert_allclose(nav.u, v0 + a * t, atol=1e-9)
    np.testing.assert_allclose(nav.x, 1.0 + s * np.cos(psi0), atol=1e-8)
    np.testing.assert_allclose(nav.y, 2.0 + s * np.sin(psi0), atol=1e-8)
    st = strapdown_complete(t_ns, gyro, accel, Pose2D(0, 0, psi0), v0=v0)
    assert np.max(np.abs(st.v2)) < 1e-12 and np.max(np.abs(st.v3)) < 1e-12
    assert np.max(np.abs(st.phi)) == 0 and np.max(np.abs(st.theta)) == 0


@pytest.mark.parametrize("psi_dot", [0.4, -0.4])  # clockwise (right) and counter-clockwise turns
def test_steady_circle_exact_radius_all_algorithms(psi_dot):
    v, fs, dur = 10.0, 100.0, 60.0
    t_ns = _time(dur, fs)
    t = t_ns * 1e-9
    phi, gyro, accel = steady_turn_signals(v, psi_dot, t.size)
    assert np.sign(phi) == np.sign(psi_dot) and np.sign(gyro[0, 2]) == np.sign(psi_dot)
    assert abs(accel[0, 1]) < 1e-12  # balanced turn: no lateral specific force in the body
    pose0 = Pose2D(5.0, -3.0, np.deg2rad(20))
    radius = v / psi_dot  # signed: centre on the right for ψ̇ > 0
    cx = pose0.x - radius * np.sin(pose0.psi)
    cy = pose0.y + radius * np.cos(pose0.psi)
    psi_true = pose0.psi + psi_dot * t
    x_true = cx + radius * np.sin(psi_true)
    y_true = cy - radius * np.cos(psi_true)
    # Clockwise seen from above (x north up, y east right) for ψ̇ > 0: the centre lies to the
    # right of the initial heading.
    right = np.array([-np.sin(pose0.psi), np.cos(pose0.psi)])
    assert np.sign(np.dot([cx - pose0.x, cy - pose0.y], right)) == np.sign(psi_dot)

    comp = navigate_complete(t_ns, gyro, accel, pose0, phi0=float(phi), v0=v)
    simp = navigate_simplified(t_ns, gyro, np.full(t.size, v), pose0, phi0=float(phi))
    basic = navigate_basic(t_ns, np.full(t.size, v), gyro[:, 2], pose0, lam=1.0, max_roll=None)
    for nav, tol in ((comp, 1e-6), (simp, 1e-9), (basic, 1e-9)):
        np.testing.assert_allclose(nav.psi, psi_true, atol=1e-9)
        np.testing.assert_allclose(np.hypot(nav.x - cx, nav.y - cy), abs(radius), atol=tol)
        np.testing.assert_allclose(nav.x, x_true, atol=tol)
        np.testing.assert_allclose(nav.y, y_true, atol=tol)
        np.testing.assert_allclose(nav.phi, phi, atol=1e-9)
    np.testing.assert_allclose(comp.u, v, atol=1e-8)
    st = strapdown_complete(t_ns, gyro, accel, pose0, phi0=float(phi), v0=v)
    assert np.max(np.abs(st.v2)) < 1e-8 and np.max(np.abs(st.v3)) < 1e-8
    assert np.max(np.abs(st.theta)) < 1e-12


def test_complete_tracks_pitch_in_a_steady_turn():
    v, psi_dot, theta = 8.0, 0.3, np.deg2rad(3.0)  # nose-up pitched sensor, still a level turn
    t_ns = _time(30.0, 100.0)
    phi, gyro, accel = steady_turn_signals(v, psi_dot, t_ns.size, theta)
    st = strapdown_complete(t_ns, gyro, accel, Pose2D(0, 0, 0), phi0=float(phi), theta0=theta, v0=v)
    np.testing.assert_allclose(st.theta, theta, atol=1e-9)
    np.testing.assert_allclose(st.phi, phi, atol=1e-9)
    np.testing.assert_allclose(np.hypot(st.x, st.y - v / psi_dot), v / psi_dot, atol=1e-6)


def test_accelerometer_sign_convention():
    """At rest, level: f = (0, 0, −g) must give zero velocity (the thesis's s = −f = (0, 0, g))."""
    t_ns = _time(10.0, 100.0)
    st = strapdown_complete(
        t_ns, np.zeros((t_ns.size, 3)), np.tile([0, 0, -G], (t_ns.size, 1)), Pose2D(0, 0, 0)
    )
    assert max(np.abs(st.v1).max(), np.abs(st.v3).max(), np.abs(st.x).max()) < 1e-12
    # The opposite sign would be a 2g free fall.
    st_bad = strapdown_complete(
        t_ns, np.zeros((t_ns.size, 3)), np.tile([0, 0, G], (t_ns.size, 1)), Pose2D(0, 0, 0)
    )
    assert st_bad.v3[-1] == pytest.approx(2 * G * 10.0)


@pytest.fixture(scope="module", params=["cw", "ccw"])
def consistent_truth(request):
    """Noise-free, mutually consistent truth around a block: θ ≡ 0 (no suspension pitch, equal
    crown radii) and a fast rider (roll lag negligible), so ω₃ = ψ̇ cos φ holds to the sim's
    numerical accuracy and the toroidal roll model is the machine's own."""
    veh = CONSISTENT_VEHICLE
    truth = consistent_block_truth(request.param, fs_hz=200.0)
    return request.param, veh, truth


def test_complete_simplified_basic_agree_on_consistent_signals(consistent_truth):
    direction, veh, tr = consistent_truth
    assert np.max(np.abs(tr.theta)) == 0
    sign = 1 if direction == "cw" else -1
    assert np.rad2deg(sign * tr.phi).max() > 15  # right turns lean right, left turns left
    # The path-following rider's small corrections after a corner lean the other way by ≈ 1°.
    assert np.rad2deg(sign * tr.phi).min() > -2.0
    pose0 = Pose2D(tr.x[0], tr.y[0], tr.psi[0])
    comp = navigate_complete(tr.t_ns, tr.gyro, tr.specific_force, pose0, phi0=tr.phi[0])
    simp = navigate_simplified(tr.t_ns, tr.gyro, tr.speed, pose0, phi0=tr.phi[0])
    phi_b, n = roll_toroidal(tr.speed, tr.gyro[:, 2], veh.com_height_m, veh.crown_radius_m)
    assert n == 0
    psi_b = integrate_yaw(tr.t_ns, tr.gyro[:, 2] / np.cos(phi_b), pose0.psi)  # Flowchart 1
    xb, yb = integrate_position(tr.t_ns, tr.speed, psi_b, pose0.x, pose0.y)
    paths = {"complete": (comp.x, comp.y), "simplified": (simp.x, simp.y), "basic": (xb, yb)}
    # Tolerance 0.25 m over the ≈ 560 m lap (observed: ≤ 0.07 m complete, ≤ 0.02 m simplified,
    # ≤ 0.05 m basic with the toroidal model; the residue is the simulator's own finite
    # differences at 200 Hz).
    for name, (x, y) in paths.items():
        assert np.max(np.hypot(x - tr.x, y - tr.y)) < 0.25, name
    names = list(paths)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            (xa, ya), (xb2, yb2) = paths[a], paths[b]
            assert np.max(np.hypot(xa - xb2, ya - yb2)) < 0.25, (a, b)
    assert np.max(np.abs(comp.u - tr.speed)) < 0.02
    # The turn direction comes out right: heading changes by ±2π over the lap.
    assert (comp.psi[-1] - comp.psi[0]) == pytest.approx(sign * 2 * np.pi, abs=0.01)
    # The matching roll model matters: the thin-tyre pendulum (λ = 1) is metres off.
    basic_pend = navigate_basic(tr.t_ns, tr.speed, tr.gyro[:, 2], pose0, lam=1.0)
    assert np.max(np.hypot(basic_pend.x - tr.x, basic_pend.y - tr.y)) > 2.0


def test_simplified_with_speed_from_accelerometer(consistent_truth):
    _, _, tr = consistent_truth
    rest = tr.speed == 0
    u = speed_from_accel(tr.t_ns, tr.specific_force[:, 0] + 0.03, rest)  # 0.03 m/s² bias
    assert np.max(np.abs(u - tr.speed)) < 0.02
    pose0 = Pose2D(tr.x[0], tr.y[0], tr.psi[0])
    simp = navigate_simplified(tr.t_ns, tr.gyro, u, pose0, phi0=tr.phi[0])
    assert np.max(np.hypot(simp.x - tr.x, simp.y - tr.y)) < 1.0


def test_compiled_rk4_is_its_source_run_by_cpython(monkeypatch):
    """The compiled Complete Algorithm loop (pipeline.core.strapdown_kernel) gives the doubles
    its own source gives under CPython (Python floats and libm's sin/cos): the compiled form
    replaced a Python loop of the same arithmetic, and a difference would change every
    Complete path. Strided (n, 3) columns and separate contiguous columns alike."""
    from pipeline.core import strapdown_kernel as k

    rng = np.random.default_rng(11)
    n = 400
    t_ns = np.cumsum(rng.integers(9_000_000, 11_000_000, n)).astype(np.int64)
    gyro = rng.normal(0.0, 0.4, (n, 3))
    accel = rng.normal(0.0, 1.5, (n, 3)) + np.array([0.0, 0.0, -G])
    y0 = np.array([0.3, 0.1, 0.02, 7.0, 0.1, -0.05, 1.0, 2.0, 0.0])
    keep = np.arange(9, dtype=np.int64)
    for cols in ((*gyro.T, *accel.T), tuple(np.ascontiguousarray(c) for c in (*gyro.T, *accel.T))):
        out_c = np.empty((9, n))
        end_c = k.rk4_complete(t_ns, *cols, y0, G, keep, out_c)
        with monkeypatch.context() as m:
            m.setattr(k, "_complete_rhs", k._complete_rhs.py_func)
            out_py = np.empty((9, n))
            end_py = k.rk4_complete.py_func(t_ns, *cols, y0, G, keep, out_py)
        np.testing.assert_array_equal(out_c, out_py)
        np.testing.assert_array_equal(end_c, end_py)
    assert np.ptp(out_c[0]) > 0.1 and np.ptp(out_c[6]) > 1.0  # it turned and moved
    # The states kept are the rows asked for, in that order.
    out2 = np.empty((2, n))
    k.rk4_complete(t_ns, *cols, y0, G, np.array([7, 1], dtype=np.int64), out2)
    np.testing.assert_array_equal(out2, out_c[[7, 1]])
    # No sample: refused with a message, not a write past an empty array.
    with pytest.raises(ValueError, match="at least one sample"):
        strapdown_complete(t_ns[:0], gyro[:0], accel[:0], Pose2D(0.0, 0.0, 0.0))
