"""Property-based tests of every contract parser in quad_common.conversions.

The property: any message either parses to values inside the documented
ranges (finite, within :class:`~quad_common.limits.InputLimits` and the
vehicle's masses, in the right frame) or is refused with
:class:`~quad_common.conversions.InvalidMessage` whose text names a field.
Nothing else is ever raised. The numbers drawn mix NaN, infinities, huge
finite values, subnormals, values just around each limit and plausible
ones; frames mix the right one, empty, wrong ones and arbitrary text.
Derandomized, so CI draws the same examples every run.
"""

import math

from geometry_msgs.msg import InertiaStamped, PoseStamped, QuaternionStamped, WrenchStamped
from hypothesis import given, strategies as st
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from quad_common.cdr import encode_odometry
from quad_common.config import load_vehicle
from quad_common.conversions import (InvalidMessage, force_from_msg, mass_estimate_from_msg,
                                     odometry_bytes, odometry_from_bytes, payload_drop_from_msg,
                                     payload_flow_from_msg, pose_from_msg, quaternion_from_msg,
                                     received_stamp_ns, thrust_setpoint_from_msg,
                                     vector3_msg, wrench_command_bytes,
                                     wrench_command_from_bytes, wrench_command_from_msg)
from quad_common.limits import InputLimits
from quad_common.property_testing import (SETTINGS, finite_within, frames, norm, numbers,
                                          refused_or)

VEHICLE = load_vehicle()
LIMITS = InputLimits.for_vehicle(VEHICLE)
#: Every limit a field is compared with, to draw values just inside and outside it.
EDGES = (LIMITS.max_abs_position_m, LIMITS.max_speed_m_s, LIMITS.max_body_rate_rad_s,
         LIMITS.max_thrust_n, LIMITS.max_roll_pitch_torque_n_m, LIMITS.max_yaw_torque_n_m,
         VEHICLE.airframe_mass_kg, VEHICLE.max_takeoff_mass_kg, VEHICLE.max_payload_kg,
         500.0, 5.0, 1.0)
values = numbers(EDGES)
vectors = st.tuples(values, values, values)
quaternions = st.one_of(
    st.tuples(values, values, values, values),
    st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)),
    st.just((0.0, 0.0, 0.0, 1.0)), st.just((0.0, 0.0, 0.0, 0.0)))


def unit(q):
    assert all(math.isfinite(c) for c in q) and abs(norm(q) - 1) < 1e-9


@SETTINGS
@given(frames, frames, vectors, quaternions, vectors, vectors)
def test_odometry(frame, child, position, quaternion, velocity, rates):
    def check(parsed):
        stamp_ns, (p, q, v, w) = parsed
        assert stamp_ns == 7
        finite_within(p, LIMITS.max_abs_position_m)
        unit(q)
        finite_within(v, LIMITS.max_speed_m_s)
        assert norm(v) <= LIMITS.max_speed_m_s
        finite_within(w, LIMITS.max_body_rate_rad_s)
    try:
        data = encode_odometry(7, frame, child, position, quaternion, velocity, rates)
    except (UnicodeEncodeError, ValueError):
        return          # not representable in a message (e.g. a surrogate in the frame)
    parsed = refused_or(check, odometry_from_bytes, data, LIMITS)
    if parsed is not None:
        assert frame in ('world', '') and child in ('base_link', '')


@SETTINGS
@given(st.binary(max_size=400))
def test_odometry_from_arbitrary_bytes(data):
    refused_or(lambda parsed: None, odometry_from_bytes, data, LIMITS, names_field=False)


@SETTINGS
@given(st.integers(0, 400), st.binary(min_size=1, max_size=8))
def test_odometry_from_corrupted_bytes(position, garbage):
    good = odometry_bytes(10, (1, 2, 3), (0, 0, 0, 1), (0.1, 0, 0), (0, 0, 0.2))
    data = good[:position] + garbage + good[position + len(garbage):]
    refused_or(lambda parsed: None, odometry_from_bytes, data, LIMITS, names_field=False)


def wrench(frame, force, torque) -> WrenchStamped:
    msg = WrenchStamped()
    msg.header.frame_id = frame
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = force
    msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = torque
    return msg


@SETTINGS
@given(frames, vectors, vectors)
def test_wrench_command(frame, force, torque):
    def check(u):
        assert 0.0 <= u[0] <= LIMITS.max_thrust_n
        for value, limit in zip(u[1:], LIMITS.max_torque_n_m):
            assert math.isfinite(value) and abs(value) <= limit
    if refused_or(check, wrench_command_from_msg, wrench(frame, force, torque), LIMITS):
        assert frame in ('base_link', '') and force[:2] == (0.0, 0.0)


@SETTINGS
@given(frames, vectors, vectors, st.integers(-2**31, 2**31 - 1), st.integers(0, 2**32 - 1))
def test_wrench_command_bytes_parse_like_the_message(frame, force, torque, sec, nanosec):
    """The simulator's raw path (quad_common.cdr) gives the message path's numbers or refusal."""
    msg = wrench(frame, force, torque)
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec

    def message_path(msg):
        return received_stamp_ns(msg.header.stamp), wrench_command_from_msg(msg, LIMITS)

    def outcome(parse, arg):
        try:
            return parse(arg)
        except InvalidMessage as exc:
            return str(exc)
    data = serialize_message(msg)
    # What a typed subscriber gets (the wire drops what follows a NUL in frame_id).
    expected = outcome(message_path, deserialize_message(data, WrenchStamped))
    got = outcome(lambda data: wrench_command_from_bytes(data, LIMITS), data)
    # NaN != NaN: compare the text of both (a refusal names no number twice alike otherwise).
    assert repr(got) == repr(expected)


@SETTINGS
@given(st.integers(0, 60), st.binary(min_size=1, max_size=8))
def test_wrench_command_from_corrupted_bytes(position, garbage):
    good = wrench_command_bytes(10, (245.0, 0.1, -0.1, 0.0))
    data = good[:position] + garbage + good[position + len(garbage):]
    refused_or(lambda parsed: None, wrench_command_from_bytes, data, LIMITS, names_field=False)


@SETTINGS
@given(frames, vectors, vectors)
def test_disturbance_force(frame, force, torque):
    def check(f):
        assert norm(f) <= 500.0
    if refused_or(check, force_from_msg, wrench(frame, force, torque), 500.0):
        assert frame in ('world', '') and not any(torque)


def inertia(frame, mass, com=(0.0, 0.0, 0.0), izz=0.0) -> InertiaStamped:
    msg = InertiaStamped()
    msg.header.frame_id = frame
    msg.inertia.m = mass
    msg.inertia.com.x, msg.inertia.com.y, msg.inertia.com.z = com
    msg.inertia.izz = izz
    return msg


@SETTINGS
@given(frames, values, vectors, values)
def test_mass_estimate(frame, mass, com, izz):
    low, high = VEHICLE.airframe_mass_kg, VEHICLE.max_takeoff_mass_kg

    def check(m):
        assert math.isfinite(m) and low <= m <= high
    if refused_or(check, mass_estimate_from_msg, inertia(frame, mass, com, izz), low, high):
        assert frame in ('base_link', '')


@SETTINGS
@given(frames, values, vectors, values)
def test_payload_drop(frame, mass, com, izz):
    def check(m):
        assert math.isfinite(m) and 0.0 < m <= VEHICLE.max_payload_kg
    refused_or(check, payload_drop_from_msg, inertia(frame, mass, com, izz),
               VEHICLE.max_payload_kg)


@SETTINGS
@given(frames, vectors)
def test_thrust_setpoint(frame, vector):
    def check(thrust):
        assert math.isfinite(thrust) and 0.0 <= thrust <= LIMITS.max_thrust_n
    refused_or(check, thrust_setpoint_from_msg, vector3_msg(0, frame, vector),
               LIMITS.max_thrust_n)


@SETTINGS
@given(frames, quaternions)
def test_attitude_setpoint(frame, quaternion):
    msg = QuaternionStamped()
    msg.header.frame_id = frame
    msg.quaternion.x, msg.quaternion.y, msg.quaternion.z, msg.quaternion.w = quaternion
    refused_or(unit, quaternion_from_msg, msg)


@SETTINGS
@given(frames, vectors, quaternions)
def test_pose(frame, position, quaternion):
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = position
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = quaternion

    def check(parsed):
        p, q = parsed
        assert all(math.isfinite(c) for c in p)
        unit(q)
    refused_or(check, pose_from_msg, msg)


joint_names = st.one_of(st.just(['payload_flow']), st.lists(
    st.sampled_from(['payload_flow', '', 'nozzle']), max_size=3))
flow_points = st.lists(st.tuples(st.lists(values, max_size=2), st.integers(-3, 30),
                                 st.integers(0, 999_999_999)), max_size=4)


@SETTINGS
@given(joint_names, flow_points)
def test_payload_flow(names, points):
    msg = JointTrajectory()
    msg.joint_names = names
    for positions, sec, nanosec in points:
        point = JointTrajectoryPoint(positions=positions)
        point.time_from_start.sec, point.time_from_start.nanosec = sec, nanosec
        msg.points.append(point)

    def check(profile):
        assert profile and names == ['payload_flow']
        times = [t for t, _ in profile]
        assert times[0] >= 0 and all(b > a for a, b in zip(times, times[1:]))
        assert all(math.isfinite(r) and 0.0 <= r <= 5.0 for _, r in profile)
    refused_or(check, payload_flow_from_msg, msg, 5.0)
