"""Message <-> plain-number conversions specific to the position controller.

The contract conversions (odometry, pose, vectors, quaternions) live once in
:mod:`quad_common.conversions`; this module adds what only this package
needs: the raw values of the pose and trajectory setpoints (after the frame
and message-structure checks), the mass estimate, and the output messages.
The setpoint values themselves (finite, unit quaternion, flight box, timing)
are validated by :mod:`ib_position_controller.stage`, which the offline
engine runs too. Every ``*_from_msg`` function raises
:class:`~quad_common.conversions.InvalidMessage`, whose text starts with the
message field and names the value.
"""

from __future__ import annotations

from typing import Sequence

from builtin_interfaces.msg import Duration
from geometry_msgs.msg import InertiaStamped, PoseStamped, Transform, Twist
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from quad_common.conversions import (InvalidMessage, ns_to_stamp, quaternion_bytes,
                                     received_stamp_ns, require_frame, vector3_bytes)
from quad_common.conversions import mass_estimate_from_msg as _mass_estimate_from_msg
from quad_common.rotations import euler_to_quaternion
from quad_common.topics import BODY_FRAME, WORLD_FRAME

from ib_position_controller.backstepping import AltitudeTerms
from ib_position_controller.reference import TrajectoryPoint


# -- inputs ----------------------------------------------------------------
def mass_estimate_from_msg(msg: InertiaStamped, vehicle) -> float:
    """Validated m_hat (kg) of a ``/quad/mass_estimate`` in ``base_link``.

    Refused (InvalidMessage) unless it lies in the ``vehicle``'s [airframe,
    maximum take-off] mass: the bounds the estimator projects onto.
    """
    return _mass_estimate_from_msg(msg, vehicle.airframe_mass_kg, vehicle.max_takeoff_mass_kg)


def _xyz(v) -> tuple:
    return (v.x, v.y, v.z)


def _xyzw(q) -> tuple:
    return (q.x, q.y, q.z, q.w)


def pose_setpoint_from_msg(msg: PoseStamped) -> tuple:
    """(stamp_ns, position (3,), orientation (x, y, z, w)) of a pose setpoint in ``world``.

    Only the frame is checked here; the values are returned as they are in
    the message for :meth:`~ib_position_controller.stage.PositionStage.queue_pose`.
    """
    require_frame('header.frame_id', msg.header.frame_id, (WORLD_FRAME,))
    return (received_stamp_ns(msg.header.stamp), _xyz(msg.pose.position),
            _xyzw(msg.pose.orientation))


def _linear(twists) -> tuple:
    """``twists[0].linear``, or zeros when the list is empty (no feed-forward)."""
    return _xyz(twists[0].linear) if twists else (0.0, 0.0, 0.0)


def trajectory_from_msg(msg: MultiDOFJointTrajectory) -> tuple:
    """(stamp_ns, points) of a trajectory setpoint in ``world`` (first joint = the vehicle).

    Per point: ``(time_from_start_s, transforms[0].translation,
    transforms[0].rotation (x, y, z, w), velocities[0].linear,
    accelerations[0].linear)``, the feed-forward zero when its list is empty,
    as :meth:`~ib_position_controller.stage.PositionStage.queue_trajectory`
    takes them. Checked here: the frame, the joint names (the one joint is
    the vehicle, ``base_link``; empty is taken as that), that every point has
    a transform, and that no ``time_from_start`` is negative.
    """
    require_frame('header.frame_id', msg.header.frame_id, (WORLD_FRAME,))
    if list(msg.joint_names) not in ([], [BODY_FRAME]):
        raise InvalidMessage(f'joint_names is {list(msg.joint_names)} (expected '
                             f'[{BODY_FRAME!r}], or empty: the one joint is the vehicle)')
    points = []
    for i, point in enumerate(msg.points):
        if not point.transforms:
            raise InvalidMessage(f'points[{i}].transforms is empty (need the vehicle pose)')
        if point.time_from_start.sec < 0:
            raise InvalidMessage(f'points[{i}].time_from_start.sec is '
                                 f'{point.time_from_start.sec} (must be >= 0)')
        transform = point.transforms[0]
        points.append((point.time_from_start.sec + point.time_from_start.nanosec * 1e-9,
                       _xyz(transform.translation), _xyzw(transform.rotation),
                       _linear(point.velocities), _linear(point.accelerations)))
    return received_stamp_ns(msg.header.stamp), tuple(points)


# -- setpoint messages (tests; the pose's builder is quad_common's) -----------
def _duration(time_s: float) -> Duration:
    sec, nanosec = divmod(int(round(time_s * 1e9)), 1_000_000_000)
    return Duration(sec=sec, nanosec=nanosec)


def trajectory_msg(time_ns: int, points: Sequence[TrajectoryPoint],
                   joint_name: str = BODY_FRAME) -> MultiDOFJointTrajectory:
    """``/quad/setpoint/trajectory`` in ``world`` starting at ``time_ns``."""
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = ns_to_stamp(time_ns)
    msg.header.frame_id = WORLD_FRAME
    msg.joint_names = [joint_name]
    for point in points:
        transform = Transform()
        t, q = transform.translation, transform.rotation
        t.x, t.y, t.z = (float(c) for c in point.position_m)
        q.x, q.y, q.z, q.w = euler_to_quaternion(0.0, 0.0, point.yaw_rad)
        velocity, acceleration = Twist(), Twist()
        velocity.linear.x, velocity.linear.y, velocity.linear.z = (
            float(c) for c in point.velocity_m_s)
        acceleration.linear.x, acceleration.linear.y, acceleration.linear.z = (
            float(c) for c in point.acceleration_m_s2)
        msg.points.append(MultiDOFJointTrajectoryPoint(
            transforms=[transform], velocities=[velocity], accelerations=[acceleration],
            time_from_start=_duration(point.time_s)))
    return msg


# -- outputs ---------------------------------------------------------------
def attitude_setpoint_bytes(time_ns: int, attitude_rpy_rad: Sequence[float]) -> bytes:
    """``/quad/attitude_setpoint``: ZYX (roll, pitch, yaw) rad -> quaternion in ``world``."""
    return quaternion_bytes(time_ns, WORLD_FRAME, euler_to_quaternion(*attitude_rpy_rad))


def thrust_setpoint_bytes(time_ns: int, thrust_n: float) -> bytes:
    """``/quad/thrust_setpoint``: (0, 0, U1) N in ``base_link``."""
    return vector3_bytes(time_ns, BODY_FRAME, (0.0, 0.0, thrust_n))


def altitude_terms_bytes(time_ns: int, terms: AltitudeTerms) -> bytes:
    """``/quad/position_controller/altitude_terms``: (z8 m/s, B_z m/s^2, z7 m), ``world``."""
    return vector3_bytes(time_ns, WORLD_FRAME, (terms.z8_m_s, terms.bracket_z_m_s2, terms.z7_m))


def tracking_errors_bytes(time_ns: int, errors_m: Sequence[float]) -> bytes:
    """``/quad/position_controller/tracking_errors``: (z9, z11, z7) m, ``world``."""
    return vector3_bytes(time_ns, WORLD_FRAME, errors_m)


def disturbance_estimate_bytes(time_ns: int, force_n: Sequence[float]) -> bytes:
    """``/quad/disturbance_estimate``: D_hat (x, y, z) N, ``world``."""
    return vector3_bytes(time_ns, WORLD_FRAME, force_n)
