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
from hypothesis import HealthCheck, given, settings, strategies as st
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from quad_common.conversions import InvalidMessage
from quad_common.limits import MAX_ACCELERATION_M_S2, MAX_SPEED_M_S

from ib_position_controller.conversions import pose_setpoint_from_msg, trajectory_from_msg
from ib_position_controller.reference import ReferenceGenerator, ReferenceParams
from ib_position_controller.stage import InvalidSetpoint, decode_pose, decode_trajectory

SETTINGS = settings(max_examples=300, derandomize=True, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])
REFERENCE = ReferenceGenerator(ReferenceParams())
BOX = ReferenceParams().box

numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True),
    st.floats(-60.0, 60.0),
    st.sampled_from([0.0, -0.0, 5e-324, 30.0, 30.000001, -50.0, -50.000001, 49.99, 1e300,
                     MAX_SPEED_M_S, MAX_SPEED_M_S * 1.0001, MAX_ACCELERATION_M_S2 * 1.0001,
                     math.nan, math.inf, -math.inf]))
frames = st.one_of(st.sampled_from(['world', '', 'base_link', 'map']), st.text(max_size=6))
vectors = st.tuples(numbers, numbers, numbers)
quaternions = st.one_of(st.tuples(numbers, numbers, numbers, numbers),
                        st.just((0.0, 0.0, 0.0, 1.0)), st.just((0.0, 0.0, 0.0, 0.0)))


def refused_or(check, decode):
    try:
        value = decode()
    except (InvalidMessage, InvalidSetpoint) as exc:
        assert ' is ' in str(exc) or ' has ' in str(exc), str(exc)
        return None
    check(value)
    return value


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
    refused_or(check, lambda: decode_pose(*pose_setpoint_from_msg(msg), REFERENCE))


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
            assert math.sqrt(sum(v * v for v in p.velocity_m_s)) <= MAX_SPEED_M_S
            assert math.sqrt(sum(a * a for a in p.acceleration_m_s2)) <= MAX_ACCELERATION_M_S2
            assert math.isfinite(p.yaw_rad)
    if refused_or(check, lambda: decode_trajectory(*trajectory_from_msg(msg), REFERENCE)):
        assert names in ([], ['base_link'])
