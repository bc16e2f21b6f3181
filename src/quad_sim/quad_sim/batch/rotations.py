"""The rotations the kernels share, compiled: :mod:`quad_common.rotations`, float for float.

Each function repeats the Python function's float operations in its order,
so a kernel that calls it gets the values the node code gets.
"""

from __future__ import annotations

import math

from numba import njit


@njit(cache=True)
def quaternion_to_euler(x, y, z, w):
    """``quaternion_to_euler``: ZYX (roll, pitch, yaw) of a unit quaternion xyzw, rad.

    The pitch sine is clamped to [-1, 1] as ``max(-1.0, min(1.0, s))`` is.
    """
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sin_pitch = 2.0 * (w * y - z * x)
    sin_pitch = sin_pitch if sin_pitch < 1.0 else 1.0
    sin_pitch = sin_pitch if sin_pitch > -1.0 else -1.0
    pitch = math.asin(sin_pitch)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


@njit(cache=True)
def rotation_matrix(x, y, z, w):
    """``quaternion_to_matrix``: R (body to world) of quaternion xyzw, row-major (9 floats)."""
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return (1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy),
            2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx),
            2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy))
