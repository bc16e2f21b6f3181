"""Property-based tests of the position controller's setpoint parsers.

Any pose or trajectory message either decodes (message conversion, then
:func:`~ib_position_controller.stage.decode_pose` /
:func:`~ib_position_controller.stage.decode_trajectory`, as the node does)
to finite values inside the flight box and the plausibility limits, with
strictly increasing times, or is refused with ``InvalidMessage`` /
``InvalidSetpoint`` naming the field. Nothing else is raised.
"""

import math

from geometry_msgs.msg import PoseStamped, Transform, Twist
from hypothesis import given, strategies as st
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from quad_common.conversions import InvalidMessage
from quad_common.limits import MAX_ACCELERATION_M_S2, MAX_SPEED_M_S
from quad_common.property_testing import SETTINGS, frames, norm, numbers, refused_or

from ib_position_controller.conversions import pose_setpoint_from_msg, trajectory_from_msg
from ib_position_controller.reference import ReferenceGenerator, ReferenceParams
from ib_position_controller.stage import InvalidSetpoint, decode_pose, decode_trajectory

REFERENCE = ReferenceGenerator(ReferenceParams())
BOX = ReferenceParams().box
REFUSALS = (InvalidMessage, InvalidSetpoint)
values = numbers((30.0, 50.0, MAX_SPEED_M_S, MAX_ACCELERATION_M_S2), 60.0)
vectors = st.tuples(values, values, values)
quaternions = st.one_of(st.tuples(values, values, values, values),
                        st.just((0.0, 0.0, 0.0, 1.0)), st.just((0.0, 0.0, 0.0, 0.0)))


def inside_box(position):
    for value, (low, high) in zip(position, BOX):
        assert math.isfinite(value) and low <= value <= high, (position, BOX)


@SETTINGS
@given(frames, vectors, quaternions, st.integers(0, 2**40))
def test_pose_setpoint(frame, position, quaternion, stamp_ns):
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = position
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = quaternion

    def check(setpoint):
        inside_box(setpoint.position_m)
        assert math.isfinite(setpoint.yaw_rad) and abs(setpoint.yaw_rad) <= math.pi
    refused_or(check, lambda: decode_pose(*pose_setpoint_from_msg(msg), REFERENCE),
               refusals=REFUSALS)


points = st.lists(st.tuples(st.integers(-2, 20), st.integers(0, 999_999_999), st.booleans(),
                            vectors, quaternions, vectors, vectors), max_size=4)
joint_names = st.one_of(st.just(['base_link']), st.lists(
    st.sampled_from(['base_link', '', 'drone']), max_size=3))


@SETTINGS
@given(frames, joint_names, points)
def test_trajectory_setpoint(frame, names, raw_points):
    msg = MultiDOFJointTrajectory()
    msg.header.frame_id = frame
    msg.joint_names = names
    for sec, nanosec, has_transform, position, quaternion, velocity, acceleration in raw_points:
        point = MultiDOFJointTrajectoryPoint()
        point.time_from_start.sec, point.time_from_start.nanosec = sec, nanosec
        if has_transform:
            transform = Transform()
            t, r = transform.translation, transform.rotation
            t.x, t.y, t.z = position
            r.x, r.y, r.z, r.w = quaternion
            point.transforms = [transform]
        twist, accel = Twist(), Twist()
        twist.linear.x, twist.linear.y, twist.linear.z = velocity
        accel.linear.x, accel.linear.y, accel.linear.z = acceleration
        point.velocities, point.accelerations = [twist], [accel]
        msg.points.append(point)

    def check(setpoint):
        times = [p.time_s for p in setpoint.points]
        assert times and times[0] >= 0 and all(b > a for a, b in zip(times, times[1:]))
        for p in setpoint.points:
            inside_box(p.position_m)
            assert norm(p.velocity_m_s) <= MAX_SPEED_M_S
            assert norm(p.acceleration_m_s2) <= MAX_ACCELERATION_M_S2
            assert math.isfinite(p.yaw_rad)
    if refused_or(check, lambda: decode_trajectory(*trajectory_from_msg(msg), REFERENCE),
                  refusals=REFUSALS):
        assert names in ([], ['base_link'])
