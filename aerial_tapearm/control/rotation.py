"""Quaternion and rotation helpers for the flight controller (unit quaternions, scalar first: w, x, y, z).

A quaternion ``q`` here is the orientation of the body in the world: it maps body vectors to world
vectors, ``v_world = R(q) @ v_body`` (MuJoCo's ``qpos`` convention for a free joint). Pure numpy.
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
