"""Analytic cases of the Basic and No-roll algorithms."""

import numpy as np
import pytest

from pipeline.core.navigate import Pose2D, navigate_basic, navigate_noroll
from pipeline.frames import G


def _const(n=6001, dt=0.01):
    return np.arange(n, dtype=np.int64) * int(dt * 1e9)


@pytest.mark.parametrize("omega", [0.35, -0.35])
@pytest.mark.parametrize("lam", [1.0, 1.1])
def test_steady_circle_has_exact_radius(omega, lam):
    t = _const()
    u = np.full(t.size, 7.0)
    w = np.full(t.size, omega)
    pose0 = Pose2D(10.0, -5.0, 0.4)
    nav = navigate_basic(t, u, w, pose0, lam=lam)
    phi = np.arcsin(lam * 7.0 * omega / G)  # eq. 2
    psi_dot = omega / np.cos(phi)  # eq. 1
    radius = 7.0 / abs(psi_dot)
    # Centre: a radius to the right (right turn) or left of the initial heading.
    side = np.sign(omega)
    cx = pose0.x + side * radius * -np.sin(pose0.psi)
    cy = pose0.y + side * radius * np.cos(pose0.psi)
    r = np.hypot(nav.x - cx, nav.y - cy)
    np.testing.assert_allclose(r, radius, rtol=1e-9)
    np.testing.assert_allclose(nav.phi, phi, rtol=1e-12)
    np.testing.assert_allclose(nav.psi[-1], pose0.psi + psi_dot * 60.0, rtol=1e-9)


def test_noroll_circle_radius_is_u_over_omega():
    t = _const()
    nav = navigate_noroll(t, np.full(t.size, 7.0), np.full(t.size, 0.35), Pose2D(0, 0, 0))
    cx, cy = 0.0, 7.0 / 0.35  # heading north, turning right: centre to the east
    np.testing.assert_allclose(np.hypot(nav.x - cx, nav.y - cy), 20.0, rtol=1e-9)


def test_right_and_left_turns_have_the_right_signs():
    t = _const(1001)
    u = np.full(t.size, 7.0)
    right = navigate_basic(t, u, np.full(t.size, 0.2), Pose2D(0, 0, 0))
    left = navigate_basic(t, u, np.full(t.size, -0.2), Pose2D(0, 0, 0))
    # Heading north and turning right ends up east (y > 0) with yaw increasing and positive roll.
    assert right.y[-1] > 0 and right.psi[-1] > 0 and np.all(right.phi > 0)
    assert left.y[-1] < 0 and left.psi[-1] < 0 and np.all(left.phi < 0)


def test_straight_line():
    t = _const(1001)
    nav = navigate_basic(t, np.full(t.size, 5.0), np.zeros(t.size), Pose2D(1.0, 2.0, np.pi / 2))
    np.testing.assert_allclose(nav.y[-1], 2.0 + 50.0, rtol=1e-12)
    np.testing.assert_allclose(nav.x, 1.0, atol=1e-9)


def test_se2_policy_aligns_the_path_to_the_reference():
    from pipeline.stages.navigate import align_to_reference

    t = _const(3001)
    u = np.full(t.size, 7.0)
    u[:500] = 0.0  # at rest for the first 5 s
    w = np.where(np.arange(t.size) > 1500, 0.2, 0.0)
    ref = navigate_basic(t, u, w, Pose2D(10.0, 20.0, 0.3))
    # The same motion from a wrong start pose: rotated by 3°, shifted by (2, −1) m.
    nav = navigate_basic(t, u, w, Pose2D(12.0, 19.0, 0.3 + np.deg2rad(3)))
    info = align_to_reference(nav, {"t_ns": ref.t_ns, "x_m": ref.x, "y_m": ref.y}, 10.0)
    np.testing.assert_allclose(nav.x, ref.x, atol=1e-6)
    np.testing.assert_allclose(nav.y, ref.y, atol=1e-6)
    np.testing.assert_allclose(nav.psi, ref.psi, atol=1e-9)
    assert info["yaw_rad"] == pytest.approx(-np.deg2rad(3))
    assert info["samples"] == 1001  # 10 s of motion from the first moving sample, at 100 Hz
