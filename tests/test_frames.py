"""Frame conventions: FLU/ENU ↔ FRD/NED and the signs of a known turn."""

import numpy as np
import pytest

from pipeline.frames import (
    FLU_TO_FRD,
    check_rotation,
    enu_yaw_to_ned,
    euler_ned_to_quat_enu_flu,
    matrix_from_quat,
    ned_yaw_to_enu,
    quat_enu_flu_to_euler_ned,
    rot_nb,
    sensor_to_body_frd,
    sensor_to_body_frd_columns,
)


def test_euler_quaternion_round_trip():
    rng = np.random.default_rng(0)
    psi = rng.uniform(-np.pi, np.pi, 200)
    phi = rng.uniform(-1.2, 1.2, 200)
    theta = rng.uniform(-1.2, 1.2, 200)
    back = quat_enu_flu_to_euler_ned(euler_ned_to_quat_enu_flu(psi, phi, theta))
    np.testing.assert_allclose(np.unwrap(back[0] - psi), 0, atol=1e-12)
    np.testing.assert_allclose(back[1], phi, atol=1e-12)
    np.testing.assert_allclose(back[2], theta, atol=1e-12)


def test_yaw_conventions():
    # Facing east: ROS yaw 0 (x east), thesis ψ = 90° (from north towards east).
    assert enu_yaw_to_ned(0.0) == pytest.approx(np.pi / 2)
    assert ned_yaw_to_enu(np.pi / 2) == pytest.approx(0.0)
    # Facing north: ROS yaw 90°, ψ = 0.
    assert enu_yaw_to_ned(np.pi / 2) == pytest.approx(0.0)


def test_roll_right_side_down_is_positive():
    # Rolling right: the body's right axis (y, FRD) points downwards (+z in NED).
    r = rot_nb(np.array(0.0), np.array(0.3), np.array(0.0))
    right_in_ned = r @ np.array([0.0, 1.0, 0.0])
    assert right_in_ned[2] == pytest.approx(np.sin(0.3))
    # The same attitude from the ROS quaternion: the FLU left axis points up (+z ENU).
    q = euler_ned_to_quat_enu_flu(0.0, 0.3, 0.0)
    left_in_enu = matrix_from_quat(q) @ np.array([0.0, 1.0, 0.0])
    assert left_in_enu[2] == pytest.approx(np.sin(0.3))


def test_right_turn_gyro_signs():
    # A right (clockwise) turn is a negative rotation about ROS z-up and positive about FRD z-down.
    w_flu = np.array([[0.0, 0.0, -0.2]])
    w_frd = sensor_to_body_frd(w_flu, np.eye(3))
    assert w_frd[0, 2] == pytest.approx(0.2)


def test_mounting_rotation_applied_before_flip():
    # An IMU mounted upside down about x (its z points down) reports z-down rates already.
    w_sensor = np.array([[0.0, 0.0, 0.2]])
    w_frd = sensor_to_body_frd(w_sensor, FLU_TO_FRD)
    assert w_frd[0, 2] == pytest.approx(0.2)


def test_check_rotation_rejects_reflection_and_shapes():
    with pytest.raises(ValueError, match="proper rotation"):
        check_rotation(np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match="3x3"):
        check_rotation(np.eye(2))


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q @ np.diag(np.sign(np.diag(r)))
    return q if np.linalg.det(q) > 0 else -q


def test_columns_form_equals_matrix_product():
    rng = np.random.default_rng(7)
    v = rng.normal(size=(500, 3))
    # Axis permutations with signs (the usual mountings) must come out exactly; a general
    # rotation to rounding.
    perm = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    for r, exact in [(np.eye(3), True), (FLU_TO_FRD, True), (perm, True)] + [
        (_random_rotation(rng), False) for _ in range(5)
    ]:
        cols = sensor_to_body_frd_columns(v, r)
        ref = sensor_to_body_frd(v, r)
        for i in range(3):
            assert cols[i].flags.c_contiguous
            if exact:
                assert np.array_equal(cols[i], ref[:, i])
            else:
                np.testing.assert_allclose(cols[i], ref[:, i], rtol=0, atol=1e-14)


def test_columns_form_keeps_other_axes_finite():
    v = np.array([[np.inf, 0.1, 0.2]])
    x, y, z = sensor_to_body_frd_columns(v, np.eye(3))
    assert x[0] == np.inf and y[0] == -0.1 and z[0] == -0.2


def test_columns_form_in_place_for_axis_permutations():
    rng = np.random.default_rng(8)
    perm = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    for r in (np.eye(3), perm):
        v = np.asfortranarray(rng.normal(size=(50, 3)))
        ref = sensor_to_body_frd(v, r)
        cols = sensor_to_body_frd_columns(v, r, overwrite=True)
        for i in range(3):
            assert np.shares_memory(cols[i], v)  # no copy was made
            assert np.array_equal(cols[i], ref[:, i])
    # A general rotation, or a row-major input, is never done in place.
    v = np.asfortranarray(rng.normal(size=(50, 3)))
    before = v.copy()
    r = _random_rotation(rng)
    cols = sensor_to_body_frd_columns(v, r, overwrite=True)
    assert np.array_equal(v, before) and not np.shares_memory(cols[0], v)
