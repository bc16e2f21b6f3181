"""Attitude conversions shared by the plant and the controllers (pure).

Conventions (docs/design.md section 2): ZYX Euler angles (roll phi about x, pitch
theta about y, yaw psi about z), R = Rz(psi) Ry(theta) Rx(phi) maps
``base_link`` (FLU) vectors into ``world`` (ENU); quaternions are in ROS order
(x, y, z, w) and represent the same body-to-world rotation. The third column
of R is the thrust direction of the paper's Eq. (3):
(c phi s theta c psi + s phi s psi, c phi s theta s psi - s phi c psi, c phi c theta).

Plain ``math`` on floats: these run in 500 Hz callbacks and in the offline
engine's inner loop, where numpy's per-call overhead dominates 3-vectors.
"""

from __future__ import annotations

import math


class NotUnitQuaternion(ValueError):
    """A quaternion is not finite or too far from unit norm to be an attitude."""


def unit_quaternion(xyzw, field: str = 'quaternion',
                    tolerance: float = 1e-3) -> tuple[float, float, float, float]:
    """Validate (x, y, z, w) and return it normalised.

    Raises NotUnitQuaternion (naming ``field``) if a component is not finite
    or the norm is off by more than ``tolerance``. The simulator, the nodes
    and the offline engine all decode attitudes through this one function,
    which keeps their arithmetic identical.
    """
    x, y, z, w = (float(c) for c in xyzw)
    for i, c in enumerate((x, y, z, w)):
        if not math.isfinite(c):
            raise NotUnitQuaternion(f'{field}[{i}] is {c} (must be finite)')
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if abs(norm - 1.0) > tolerance:
        raise NotUnitQuaternion(f'{field} has norm {norm:.6g} (must be a unit quaternion)')
    return (x / norm, y / norm, z / norm, w / norm)


def euler_to_quaternion(roll_rad: float, pitch_rad: float,
                        yaw_rad: float) -> tuple[float, float, float, float]:
    """ZYX Euler angles -> unit quaternion (x, y, z, w), body-to-world."""
    cr, sr = math.cos(0.5 * roll_rad), math.sin(0.5 * roll_rad)
    cp, sp = math.cos(0.5 * pitch_rad), math.sin(0.5 * pitch_rad)
    cy, sy = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    return (sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


def quaternion_to_euler(x: float, y: float, z: float,
                        w: float) -> tuple[float, float, float]:
    """Unit quaternion (x, y, z, w) -> ZYX Euler (roll, pitch, yaw), rad.

    Pitch is clamped to [-pi/2, pi/2] at the gimbal-lock singularity rather
    than returning NaN for a numerically slightly non-unit quaternion.
    """
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sin_pitch = 2.0 * (w * y - z * x)
    pitch = math.asin(max(-1.0, min(1.0, sin_pitch)))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def quaternion_to_matrix(x: float, y: float, z: float,
                         w: float) -> tuple[tuple[float, float, float], ...]:
    """Unit quaternion (x, y, z, w) -> 3x3 rotation matrix R (rows), body-to-world."""
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return ((1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)),
            (2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)),
            (2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)))


def rotate_body_to_world(q_xyzw, v_body) -> tuple[float, float, float]:
    """Rotate a ``base_link`` vector into ``world`` by quaternion (x, y, z, w)."""
    r = quaternion_to_matrix(*q_xyzw)
    vx, vy, vz = v_body
    return (r[0][0] * vx + r[0][1] * vy + r[0][2] * vz,
            r[1][0] * vx + r[1][1] * vy + r[1][2] * vz,
            r[2][0] * vx + r[2][1] * vy + r[2][2] * vz)


def rotate_world_to_body(q_xyzw, v_world) -> tuple[float, float, float]:
    """Rotate a ``world`` vector into ``base_link`` (R^T v)."""
    r = quaternion_to_matrix(*q_xyzw)
    vx, vy, vz = v_world
    return (r[0][0] * vx + r[1][0] * vy + r[2][0] * vz,
            r[0][1] * vx + r[1][1] * vy + r[2][1] * vz,
            r[0][2] * vx + r[1][2] * vy + r[2][2] * vz)
