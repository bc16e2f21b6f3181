"""The rotations of :mod:`quad_common.rotations`, and clipping, compiled for the numba kernels.

The compiled kernels (``fo_attitude_controller.kernel``,
``ib_position_controller.kernel``, ``mass_estimator.kernel`` and
``quad_sim.engine``) mirror the node code float for float. Three functions
here are :mod:`quad_common.rotations`' own, compiled; the two rotations
repeat the Python's float operations in its order (the Python passes
sequences, which numba does not take as they are), and ``clip`` is the
``min(max(...))`` the node code writes inline. So a kernel that calls them
gets exactly the values the node code gets.
"""

from __future__ import annotations


import math

from numba import njit

from quad_common import rotations


#: The node code's own functions, compiled: scalar float math that numba
#: takes as it is, so these have one source.
euler_to_quaternion = njit(cache=True)(rotations.euler_to_quaternion)
quaternion_to_euler = njit(cache=True)(rotations.quaternion_to_euler)
quaternion_to_matrix = njit(cache=True)(rotations.quaternion_to_matrix)


@njit(cache=True)
def rotate_body_to_world(x, y, z, w, vx, vy, vz):
    """``rotate_body_to_world``: R(q) v of a ``base_link`` vector, in ``world``."""
    r = quaternion_to_matrix(x, y, z, w)
    return (r[0][0] * vx + r[0][1] * vy + r[0][2] * vz,
            r[1][0] * vx + r[1][1] * vy + r[1][2] * vz,
            r[2][0] * vx + r[2][1] * vy + r[2][2] * vz)


@njit(cache=True)
def rotate_world_to_body(x, y, z, w, vx, vy, vz):
    """``rotate_world_to_body``: R(q)^T v of a ``world`` vector, in ``base_link``."""
    r = quaternion_to_matrix(x, y, z, w)
    return (r[0][0] * vx + r[1][0] * vy + r[2][0] * vz,
            r[0][1] * vx + r[1][1] * vy + r[2][1] * vz,
            r[0][2] * vx + r[1][2] * vy + r[2][2] * vz)


@njit(cache=True)
def clip(value, low, high):
    """``min(max(value, low), high)`` as Python evaluates it (keeps the sign of a zero)."""
    value = low if low > value else value
    return high if high < value else value


_TWO_PI = 2.0 * math.pi


@njit(cache=True)
def wrap_angle_rad(angle_rad):
    """An angle wrapped to ``(-pi, pi]``, rad: the one wrap of every controller."""
    return math.pi - (math.pi - angle_rad) % _TWO_PI
