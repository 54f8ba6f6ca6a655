"""Quaternion and rotation helpers for the flight controller (unit quaternions, scalar first: w, x, y, z).

A quaternion ``q`` here is the orientation of the body in the world: it maps body vectors to world
vectors, ``v_world = R(q) @ v_body`` (MuJoCo's ``qpos`` convention for a free joint). Pure numpy.

The ``*_t`` functions at the end are plain-float versions of the same operations (tuples of Python
floats in and out, no numpy) for the flight controller's hot path, where numpy's per-call overhead on
3- and 4-vectors dominates; they compute the same formulas, so they agree with the numpy versions to
rounding (the order of a few sums may differ by an ulp).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray


def cross3(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Cross product of two 3-vectors (much faster than ``np.cross`` on single vectors)."""
    a0, a1, a2 = (float(x) for x in np.asarray(a).reshape(3))
    b0, b1, b2 = (float(x) for x in np.asarray(b).reshape(3))
    return np.array([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0])


def quat_normalize(q: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternion (w, x, y, z), shape (4,)."""
    q = np.array(q, dtype=float)
    if q.ndim == 1:
        return q / math.sqrt(q.dot(q))  # what np.linalg.norm computes for a vector, without its overhead
    return q / np.linalg.norm(q)


def quat_multiply(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Hamilton product a * b (apply b first, then a), shape (4,)."""
    aw, ax, ay, az = np.asarray(a, dtype=float)
    bw, bx, by, bz = np.asarray(b, dtype=float)
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quat_conjugate(q: ArrayLike) -> NDArray[np.float64]:
    """Conjugate (the inverse of a unit quaternion), shape (4,)."""
    w, x, y, z = np.asarray(q, dtype=float)
    return np.array([w, -x, -y, -z])


def quat_canonical(q: ArrayLike) -> NDArray[np.float64]:
    """The same rotation with w >= 0, shape (4,)."""
    q = np.asarray(q, dtype=float)
    return -q if q[0] < 0.0 else q


def quat_to_matrix(q: ArrayLike) -> NDArray[np.float64]:
    """Rotation matrix R (world from body) of a unit quaternion, shape (3, 3)."""
    w, x, y, z = quat_normalize(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(r: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternion (w >= 0) of a rotation matrix, shape (4,) (Shepperd's method)."""
    m = np.asarray(r, dtype=float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    return quat_canonical(quat_normalize(q))


def quat_from_two_vectors(u: ArrayLike, v: ArrayLike) -> NDArray[np.float64]:
    """Shortest rotation taking direction u to direction v, shape (4,).

    For (nearly) opposite vectors it returns a half turn about an axis normal to u.
    """
    u = np.asarray(u, dtype=float) / np.linalg.norm(u)
    v = np.asarray(v, dtype=float) / np.linalg.norm(v)
    c = float(u @ v)
    if c < -1.0 + 1e-9:
        axis = cross3(u, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = cross3(u, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return np.array([0.0, *axis])
    return quat_normalize(np.array([1.0 + c, *cross3(u, v)]))


def tilt_rad(q: ArrayLike) -> float:
    """Angle between the body z axis and the world z axis, rad."""
    return math.acos(max(-1.0, min(1.0, float(quat_to_matrix(q)[2, 2]))))


def yaw_rad(q: ArrayLike) -> float:
    """Heading of the body x axis projected on the world x-y plane, rad (about world +z)."""
    r = quat_to_matrix(q)
    return math.atan2(r[1, 0], r[0, 0])


# ---- plain-float versions (tuples of floats), for the controller's hot path ------------------------

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


def cross3_t(a0: float, a1: float, a2: float, b0: float, b1: float, b2: float) -> Vec3:
    """Cross product (a0, a1, a2) x (b0, b1, b2), as :func:`cross3`."""
    return (a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0)


def quat_normalize_t(w: float, x: float, y: float, z: float) -> Quat:
    """Unit quaternion, as :func:`quat_normalize`."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    return (w / n, x / n, y / n, z / n)


def quat_multiply_t(a: Quat, b: Quat) -> Quat:
    """Hamilton product a * b, as :func:`quat_multiply`."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_conj_multiply_canonical_t(a: Quat, b: Quat) -> Quat:
    """``quat_canonical(quat_multiply(quat_conjugate(a), b))`` in one step."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    w = aw * bw + ax * bx + ay * by + az * bz
    x = aw * bx - ax * bw - ay * bz + az * by
    y = aw * by + ax * bz - ay * bw - az * bx
    z = aw * bz - ax * by + ay * bx - az * bw
    return (-w, -x, -y, -z) if w < 0.0 else (w, x, y, z)


def quat_z_axis_t(w: float, x: float, y: float, z: float) -> Vec3:
    """Third column of :func:`quat_to_matrix` (the body z axis in the world), normalizing the quaternion first."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return (2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y))


def quat_to_matrix_t(w: float, x: float, y: float, z: float) -> tuple[Vec3, Vec3, Vec3]:
    """Rows of :func:`quat_to_matrix`, normalizing the quaternion first."""
    n = math.sqrt(w * w + x * x + y * y + z * z)
    w, x, y, z = w / n, x / n, y / n, z / n
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def columns_to_quat_t(x: Vec3, y: Vec3, z: Vec3) -> Quat:
    """:func:`matrix_to_quat` of the matrix with columns x, y, z (unit, w >= 0)."""
    m00, m10, m20 = x
    m01, m11, m21 = y
    m02, m12, m22 = z
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    w, qx, qy, qz = quat_normalize_t(*q)
    return (-w, -qx, -qy, -qz) if w < 0.0 else (w, qx, qy, qz)


def quat_from_two_vectors_t(u: Vec3, v: Vec3) -> Quat:
    """Shortest rotation taking direction u to direction v, as :func:`quat_from_two_vectors`."""
    u0, u1, u2 = u
    v0, v1, v2 = v
    n = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    u0, u1, u2 = u0 / n, u1 / n, u2 / n
    n = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
    v0, v1, v2 = v0 / n, v1 / n, v2 / n
    c = u0 * v0 + u1 * v1 + u2 * v2
    if c < -1.0 + 1e-9:
        a = cross3_t(u0, u1, u2, 1.0, 0.0, 0.0)
        if math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]) < 1e-6:
            a = cross3_t(u0, u1, u2, 0.0, 1.0, 0.0)
        n = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
        return (0.0, a[0] / n, a[1] / n, a[2] / n)
    return quat_normalize_t(1.0 + c, u1 * v2 - u2 * v1, u2 * v0 - u0 * v2, u0 * v1 - u1 * v0)
