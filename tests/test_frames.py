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


def _rotation_angles(n: int, seed: int) -> np.ndarray:
    """(3, n) angles over several scales, with exact zeros, negative zeros and right angles."""
    rng = np.random.default_rng(seed)
    x = rng.normal(0.0, 1.0, (3, n)) * rng.choice([1e-9, 1e-3, 0.3, 3.0, 1e4], (3, n))
    x[rng.random((3, n)) < 0.08] = 0.0
    x[rng.random((3, n)) < 0.05] = -0.0
    x[rng.random((3, n)) < 0.05] = np.pi / 2
    return x


def _fused_chain_rotation(psi: float, phi: float, theta: float) -> np.ndarray:
    """R_z R_x R_y with each element a fused multiply-add chain from +0, in exact arithmetic
    (Fraction) and one rounding per term: the reference of pipeline.frames_kernel."""
    from fractions import Fraction

    def fma(a: float, b: float, c: float) -> float:
        return float(Fraction(a) * Fraction(b) + Fraction(c))  # +0 for an exact zero: as IEEE

    def mul(a: list, b: list) -> list:
        out = [[0.0] * 3 for _ in range(3)]
        for i in range(3):
            for j in range(3):
                s = 0.0
                for q in range(3):
                    s = fma(a[i][q], b[q][j], s)
                out[i][j] = s
        return out

    c, s = float(np.cos(psi)), float(np.sin(psi))
    z, one = 0 * psi, 1 + 0 * psi
    rz = [[c, -s, z], [s, c, z], [z, z, one]]
    c, s = float(np.cos(phi)), float(np.sin(phi))
    z, one = 0 * phi, 1 + 0 * phi
    rx = [[one, z, z], [z, c, -s], [z, s, c]]
    c, s = float(np.cos(theta)), float(np.sin(theta))
    z, one = 0 * theta, 1 + 0 * theta
    ry = [[c, z, s], [z, one, z], [-s, z, c]]
    return np.array(mul(mul(rz, rx), ry))


def test_rot_nb_kernel_is_the_fused_chain_to_the_bit():
    # The compiled loop against an independent exact evaluation of its rule, signed zeros too.
    x = _rotation_angles(600, seed=11)
    got = rot_nb(*x)
    want = np.array([_fused_chain_rotation(*x[:, k]) for k in range(x.shape[1])])
    assert np.array_equal(got.view(np.int64), want.view(np.int64))


def test_rot_nb_kernel_against_numpy(monkeypatch):
    import pipeline.frames as frames

    x = _rotation_angles(5000, seed=12)
    kernel = rot_nb(*x)
    monkeypatch.setattr(frames, "ROT_KERNEL_MIN", 10**9)
    numpy_path = rot_nb(*x)
    # An orthonormal matrix with the stated rows either way; bit for bit where numpy's BLAS
    # fuses its multiply-adds (the module's claim: this probe product tells which it does).
    np.testing.assert_allclose(kernel, numpy_path, rtol=0, atol=4.5e-16)
    np.testing.assert_allclose(
        kernel @ np.swapaxes(kernel, 1, 2), np.broadcast_to(np.eye(3), kernel.shape), atol=4e-15
    )
    # The probe: 1 + (1 + 2^-30)·(-(1 - 2^-30)) is 2^-60 fused, 0 when the product is rounded.
    a = np.array([[1.0, 0.0, 1.0 + 2**-30], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    b = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-(1.0 - 2**-30), 0.0, 1.0]])
    probe = (np.stack([a, a]) @ np.stack([b, b]))[:, 0, 0]
    assert probe[0] in (2.0**-60, 0.0)
    if probe[0] == 2.0**-60:
        assert np.array_equal(kernel.view(np.int64), numpy_path.view(np.int64))
    else:
        assert not np.array_equal(kernel.view(np.int64), numpy_path.view(np.int64))


def test_rot_nb_kernel_small_and_nan_inputs():
    import pipeline.frames as frames

    n = frames.ROT_KERNEL_MIN
    x = _rotation_angles(n, seed=13)
    x[1, 5] = np.nan
    r = rot_nb(*x)
    assert r.shape == (n, 3, 3)
    assert np.isnan(r[5]).all() and np.isfinite(np.delete(r, 5, axis=0)).all()
    # Below the threshold, other shapes and integer angles go through numpy: same rotations.
    short = rot_nb(*x[:, : n - 1])
    np.testing.assert_allclose(short[:5], r[:5], rtol=0, atol=4.5e-16)
    grid = rot_nb(x[0, :6].reshape(2, 3), x[2, :6].reshape(2, 3), x[2, 6:12].reshape(2, 3))
    assert grid.shape == (2, 3, 3, 3)
    ints = rot_nb(np.arange(n), np.zeros(n, int), np.zeros(n, int))
    np.testing.assert_allclose(ints[:, 0, 0], np.cos(np.arange(n)), atol=1e-15)
