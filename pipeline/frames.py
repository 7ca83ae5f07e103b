"""Frame conversions between ROS 2 REP-103 (FLU body, ENU world) and the thesis frames (FRD, NED).

See the package docstring for the conventions themselves.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Standard gravity [m/s²] used everywhere g appears (eq. 2, C.3).
G = 9.80665

#: FLU → FRD for body-frame vectors (and back: the matrix is its own inverse).
FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])


def check_rotation(r: ArrayLike, name: str = "rotation") -> NDArray[np.float64]:
    """Return ``r`` as a 3×3 float array, raising ValueError unless it is a proper rotation."""
    m = np.asarray(r, dtype=np.float64)
    if m.shape == (9,):
        m = m.reshape(3, 3)
    if m.shape != (3, 3):
        raise ValueError(
            f"{name}: expected a 3x3 matrix (or 9 numbers, row-major), got shape {m.shape}"
        )
    if not np.allclose(m @ m.T, np.eye(3), atol=1e-6) or not np.isclose(
        np.linalg.det(m), 1.0, atol=1e-6
    ):
        raise ValueError(
            f"{name}: not a proper rotation (needs R·Rᵀ = I and det R = +1): {m.tolist()}"
        )
    return m


def sensor_to_body_frd(
    vectors: NDArray[np.float64], r_flu_sensor: ArrayLike
) -> NDArray[np.float64]:
    """Rotate (n, 3) sensor-frame vectors into the body FRD frame.

    ``r_flu_sensor`` maps sensor-frame vectors into the vehicle's REP-103 FLU frame (the IMU mounting
    rotation of the config); the FLU → FRD flip follows.
    """
    r = FLU_TO_FRD @ check_rotation(r_flu_sensor, "mounting rotation")
    return np.asarray(vectors, dtype=np.float64) @ r.T


def sensor_to_body_frd_columns(
    vectors: NDArray[np.float64], r_flu_sensor: ArrayLike, *, overwrite: bool = False
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """:func:`sensor_to_body_frd` as three contiguous columns (x, y, z), the layout tables want.

    Each body axis is the sum over the sensor axes in order x, y, z, skipping the exact zeros of
    the rotation, so a ±1 coefficient gives exactly ±x. Why: mounting rotations are nearly
    always axis permutations, so this is one strided pass per column instead of a matrix product
    plus a strided-to-contiguous copy of each column (3x faster on a 200 k-row IMU table), and
    an infinite reading on one axis does not turn the others into NaN (inf · 0).

    ``overwrite=True`` lets a signed axis permutation work in place on ``vectors`` when its
    columns are contiguous (a column-major array, as :func:`pipeline.io.mcap.read_topic`
    returns): the result is then views of ``vectors``, negated where the sign flips.
    """
    r = FLU_TO_FRD @ check_rotation(r_flu_sensor, "mounting rotation")
    v = np.asarray(vectors, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"expected (n, 3) vectors, got shape {v.shape}")
    signed_permutation = bool(np.all((r == 0) | (np.abs(r) == 1))) and bool(
        np.all(np.count_nonzero(r, axis=1) == 1)
    )
    if overwrite and signed_permutation and v.strides[0] == v.itemsize and v.flags.writeable:
        src = [int(np.flatnonzero(r[i])[0]) for i in range(3)]
        for i, j in enumerate(src):
            if r[i, j] < 0:
                np.negative(v[:, j], out=v[:, j])
        return v[:, src[0]], v[:, src[1]], v[:, src[2]]
    cols = []
    for i in range(3):
        # A row of a rotation is a unit vector: never all zero. x · (±1) is exact.
        (j0, *rest) = [j for j in range(3) if r[i, j] != 0.0]
        out = np.multiply(v[:, j0], r[i, j0])
        for j in rest:
            out += r[i, j] * v[:, j]
        cols.append(out)
    return cols[0], cols[1], cols[2]


def enu_to_ned_position(east: ArrayLike, north: ArrayLike) -> tuple[NDArray, NDArray]:
    """Horizontal ENU position → NED (x north, y east)."""
    return np.asarray(north, dtype=np.float64), np.asarray(east, dtype=np.float64)


def enu_yaw_to_ned(yaw_enu: ArrayLike) -> NDArray[np.float64]:
    """ROS yaw (about z-up, from east towards north) → thesis yaw ψ (about z-down, from north to east)."""
    return wrap_angle(np.pi / 2 - np.asarray(yaw_enu, dtype=np.float64))


def ned_yaw_to_enu(psi: ArrayLike) -> NDArray[np.float64]:
    """Inverse of :func:`enu_yaw_to_ned`."""
    return wrap_angle(np.pi / 2 - np.asarray(psi, dtype=np.float64))


def wrap_angle(a: ArrayLike) -> NDArray[np.float64]:
    """Wrap angles to [-π, π)."""
    return (np.asarray(a, dtype=np.float64) + np.pi) % (2 * np.pi) - np.pi


def euler_ned_to_quat_enu_flu(
    psi: ArrayLike, phi: ArrayLike, theta: ArrayLike
) -> NDArray[np.float64]:
    """Thesis Euler angles (yaw ψ, roll φ, pitch θ; eqs. A.1–A.3, D.3) → ROS quaternion (x, y, z, w).

    The quaternion rotates FLU body vectors into ENU world vectors, as ``nav_msgs/Odometry`` expects.
    """
    psi, phi, theta = (np.asarray(a, dtype=np.float64) for a in (psi, phi, theta))
    r_nb = rot_nb(psi, phi, theta)  # FRD body → NED
    ned_to_enu = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    r = ned_to_enu @ r_nb @ FLU_TO_FRD
    return quat_from_matrix(r)


#: Fewest angles :func:`rot_nb` hands to its compiled loop (fewer: numpy, no numba import).
ROT_KERNEL_MIN = 256


def rot_nb(psi: NDArray, phi: NDArray, theta: NDArray) -> NDArray[np.float64]:
    """(…, 3, 3) rotation taking body FRD vectors into NED, for the sequence yaw → roll → pitch.

    Rows of eq. D.4 are the body axes e_i in the E basis, so R_nb = (D.4)ᵀ. Equal 1-D float64
    arrays of at least :data:`ROT_KERNEL_MIN` angles are multiplied by a compiled loop
    (:mod:`pipeline.frames_kernel`: the same doubles, about 7× faster).
    """
    cps, sps = np.cos(psi), np.sin(psi)
    cph, sph = np.cos(phi), np.sin(phi)
    cth, sth = np.cos(theta), np.sin(theta)
    angles = [np.asarray(a) for a in (psi, phi, theta)]
    if (
        angles[0].ndim == 1
        and angles[0].size >= ROT_KERNEL_MIN
        and angles[0].shape == angles[1].shape == angles[2].shape
        and all(a.dtype == np.float64 for a in angles)  # 0 * angle: the sign of a float's zero
    ):
        from pipeline.frames_kernel import rot_nb_rows

        out = np.empty((angles[0].size, 3, 3))
        rot_nb_rows(*angles, cps, sps, cph, sph, cth, sth, out)
        return out
    rz = _stack([[cps, -sps, 0 * psi], [sps, cps, 0 * psi], [0 * psi, 0 * psi, 1 + 0 * psi]])
    rx = _stack([[1 + 0 * phi, 0 * phi, 0 * phi], [0 * phi, cph, -sph], [0 * phi, sph, cph]])
    ry = _stack(
        [[cth, 0 * theta, sth], [0 * theta, 1 + 0 * theta, 0 * theta], [-sth, 0 * theta, cth]]
    )
    return rz @ rx @ ry


def _stack(rows: list[list[NDArray]]) -> NDArray[np.float64]:
    return np.moveaxis(
        np.array([[np.asarray(c, dtype=np.float64) for c in row] for row in rows]), (0, 1), (-2, -1)
    )


def quat_from_matrix(r: NDArray[np.float64]) -> NDArray[np.float64]:
    """(…, 3, 3) rotation matrices → (…, 4) unit quaternions (x, y, z, w), w ≥ 0."""
    r = np.asarray(r, dtype=np.float64)
    w = np.sqrt(np.maximum(0.0, 1.0 + r[..., 0, 0] + r[..., 1, 1] + r[..., 2, 2])) / 2
    x = np.sqrt(np.maximum(0.0, 1.0 + r[..., 0, 0] - r[..., 1, 1] - r[..., 2, 2])) / 2
    y = np.sqrt(np.maximum(0.0, 1.0 - r[..., 0, 0] + r[..., 1, 1] - r[..., 2, 2])) / 2
    z = np.sqrt(np.maximum(0.0, 1.0 - r[..., 0, 0] - r[..., 1, 1] + r[..., 2, 2])) / 2
    x = np.copysign(x, r[..., 2, 1] - r[..., 1, 2])
    y = np.copysign(y, r[..., 0, 2] - r[..., 2, 0])
    z = np.copysign(z, r[..., 1, 0] - r[..., 0, 1])
    q = np.stack([x, y, z, w], axis=-1)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def matrix_from_quat(q: ArrayLike) -> NDArray[np.float64]:
    """(…, 4) quaternions (x, y, z, w) → (…, 3, 3) rotation matrices."""
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return _stack(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_enu_flu_to_euler_ned(q: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
    """ROS orientation (FLU → ENU) → thesis Euler angles (ψ, φ, θ), inverse of the function above."""
    ned_to_enu = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    r_nb = ned_to_enu.T @ matrix_from_quat(q) @ FLU_TO_FRD
    # R_nb = Rz(ψ) Rx(φ) Ry(θ): r21 = sin φ, r20/r22 give θ, r01/r11 give ψ.
    phi = np.arcsin(np.clip(r_nb[..., 2, 1], -1.0, 1.0))
    theta = np.arctan2(-r_nb[..., 2, 0], r_nb[..., 2, 2])
    psi = np.arctan2(-r_nb[..., 0, 1], r_nb[..., 1, 1])
    return psi, phi, theta
