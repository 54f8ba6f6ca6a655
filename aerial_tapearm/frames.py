"""Every frame convention and conversion of the project, in one place.

Frames:
- arm plane (2-D): y along the undeflected arm, away from the base; x across; theta > 0 turns the
  distal section from +y towards +x. The paper's kinematics live here.
- arm base frame (3-D, MuJoCo body ``arm_base``): the arm extends along -z; the arm plane is its x-z
  plane, so arm-plane (x, y) is base (x, 0, -y) and the pinch hinge axis is -y.
- MuJoCo world: ENU-like, z up. The autopilot boundary (NED/FRD) is added here when the MAVLink
  bridge needs it.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

# Axis of the arm in the arm base frame, and the axis about which positive theta turns.
ARM_AXIS_BASE = (0.0, 0.0, -1.0)
BEND_AXIS_BASE = (0.0, -1.0, 0.0)


def arm_plane_to_base(x_m: ArrayLike, y_m: ArrayLike) -> NDArray[np.float64]:
    """Arm-plane point(s) (x, y) to the arm base frame, m. Returns shape (..., 3)."""
    x = np.asarray(x_m, dtype=float)
    y = np.asarray(y_m, dtype=float)
    return np.stack(np.broadcast_arrays(x, np.zeros_like(x), -y), axis=-1)


def base_to_arm_plane(p_base_m: ArrayLike) -> NDArray[np.float64]:
    """Arm base frame point(s), shape (..., 3), to arm-plane (x, y), m. Drops the out-of-plane y."""
    p = np.asarray(p_base_m, dtype=float)
    return np.stack([p[..., 0], -p[..., 2]], axis=-1)


def quat_wxyz_to_xyzw(q_wxyz: ArrayLike) -> tuple[float, float, float, float]:
    """Quaternion order (w, x, y, z) -- MuJoCo, the controller -- to (x, y, z, w) -- ROS messages."""
    w, x, y, z = (float(v) for v in np.asarray(q_wxyz, dtype=float).reshape(4))
    return x, y, z, w


def quat_xyzw_to_wxyz(q_xyzw: ArrayLike) -> tuple[float, float, float, float]:
    """Quaternion order (x, y, z, w) -- ROS messages -- to (w, x, y, z)."""
    x, y, z, w = (float(v) for v in np.asarray(q_xyzw, dtype=float).reshape(4))
    return w, x, y, z
