"""The fast codecs (odometry, clock, rotor speeds, wrench, the 100 Hz outputs) produce and read
rclpy's CDR."""

import math

import pytest
from geometry_msgs.msg import InertiaStamped, QuaternionStamped, Vector3Stamped, WrenchStamped
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from rclpy.serialization import deserialize_message, serialize_message

from quad_common.cdr import (CdrError, decode_inertia_stamped, decode_odometry,
                             decode_quaternion_stamped, decode_vector3_stamped, stamp_ns_of)
from quad_common.conversions import (InvalidMessage, clock_bytes, clock_msg, inertia_bytes,
                                     inertia_msg, mass_estimate_from_msg, odometry_bytes,
                                     odometry_from_bytes,
                                     odometry_from_msg, odometry_msg, quaternion_bytes,
                                     quaternion_from_msg, quaternion_msg, received_stamp_ns,
                                     rotor_speeds_bytes, rotor_speeds_msg, vector3_bytes,
                                     vector3_from_msg, vector3_msg,
                                     wrench_command_bytes, wrench_command_from_bytes,
                                     wrench_command_from_msg, wrench_command_msg)

STATE = (1_234_567_890_123, (1.5, -2.25, 3.0), (0.1, -0.2, 0.3, math.sqrt(1 - 0.14)),
         (0.4, 0.5, -0.6), (0.7, -0.8, 0.9))


def test_bytes_deserialize_to_the_same_message_rclpy_would_send():
    data = odometry_bytes(*STATE)
    reference = odometry_msg(*STATE)
    assert deserialize_message(data, Odometry) == reference
    assert len(data) == len(serialize_message(reference))


def test_decoding_rclpy_bytes_gives_the_message_path_numbers():
    reference = odometry_msg(*STATE)
    stamp_ns, decoded = odometry_from_bytes(serialize_message(reference))
    assert stamp_ns == STATE[0] == stamp_ns_of(serialize_message(reference))
    assert decoded == odometry_from_msg(reference)


def test_bad_bytes_are_refused_with_the_reason():
    data = odometry_bytes(*STATE)
    with pytest.raises(CdrError, match='truncated'):
        decode_odometry(data[:200])
    nan = odometry_bytes(STATE[0], (math.nan, 0.0, 0.0), *STATE[2:])
    with pytest.raises(InvalidMessage, match=r'pose.pose.position\[0\] is nan'):
        odometry_from_bytes(nan)
    with pytest.raises(InvalidMessage, match='encapsulation'):
        odometry_from_bytes(b'\x01\x01' + data[2:])


@pytest.mark.parametrize('time_ns', [0, 2_000_000, 1_234_567_890_123])
def test_clock_bytes_are_the_clock_message(time_ns):
    assert deserialize_message(clock_bytes(time_ns), Clock) == clock_msg(time_ns)
    assert clock_bytes(time_ns) == serialize_message(clock_msg(time_ns))


def test_rotor_speed_bytes_are_the_joint_state_message():
    speeds = (400.0, 401.5, -402.25, 1e-300)
    data = rotor_speeds_bytes(STATE[0], speeds)
    assert deserialize_message(data, JointState) == rotor_speeds_msg(STATE[0], speeds)


@pytest.mark.parametrize('fast, typed, message_type', [
    (vector3_bytes(STATE[0], 'world', (1.5, -2.0, 3.0)),
     vector3_msg(STATE[0], 'world', (1.5, -2.0, 3.0)), Vector3Stamped),
    (quaternion_bytes(STATE[0], 'world', (0.0, 0.0, 0.6, 0.8)),
     quaternion_msg(STATE[0], 'world', (0.0, 0.0, 0.6, 0.8)), QuaternionStamped),
    (inertia_bytes(STATE[0], 'base_link', 25.5), inertia_msg(STATE[0], 'base_link', 25.5),
     InertiaStamped),
])
def test_the_100_hz_outputs_bytes_are_their_typed_messages(fast, typed, message_type):
    assert deserialize_message(fast, message_type) == typed
    reference = serialize_message(typed)
    assert len(fast) == len(reference)
    # Equal but for the padding, which rclpy's serialize_message leaves unzeroed.
    differing = [i for i, (a, b) in enumerate(zip(fast, reference)) if a != b]
    assert all(fast[i] == 0 for i in differing) and len(differing) <= 7


def test_wrench_bytes_are_the_command_message_and_read_back_alike():
    u = (245.25, 0.125, -0.5, 1e-3)
    data = wrench_command_bytes(STATE[0], u)
    reference = wrench_command_msg(STATE[0], u)
    assert deserialize_message(data, WrenchStamped) == reference
    # rclpy's own bytes (unzeroed padding, trailing alignment) read back to the same numbers.
    assert wrench_command_from_bytes(serialize_message(reference)) == \
        (received_stamp_ns(reference.header.stamp), wrench_command_from_msg(reference)) == \
        (STATE[0], u)


def test_bad_wrench_bytes_are_refused_with_the_reason():
    data = wrench_command_bytes(STATE[0], (245.0, 0.0, 0.0, 0.0))
    with pytest.raises(InvalidMessage, match='truncated WrenchStamped'):
        wrench_command_from_bytes(data[:40])
    with pytest.raises(InvalidMessage, match='encapsulation'):
        wrench_command_from_bytes(b'\x01\x01' + data[2:])
    with pytest.raises(InvalidMessage, match=r'wrench.force.z is -1.0 N'):
        wrench_command_from_bytes(wrench_command_bytes(STATE[0], (-1.0, 0.0, 0.0, 0.0)))


def test_the_100_hz_inputs_decode_to_views_the_validators_read_like_the_messages():
    stamp = STATE[0]
    vector = vector3_msg(stamp, 'world', (1.5, -2.0, 3.0))
    quaternion = quaternion_msg(stamp, 'world', (0.0, 0.0, 0.6, 0.8))
    inertia = inertia_msg(stamp, 'base_link', 25.5)
    # rclpy's own bytes (unzeroed padding) and this codec's read the same.
    for data in (serialize_message(vector), vector3_bytes(stamp, 'world', (1.5, -2.0, 3.0))):
        view = decode_vector3_stamped(data)
        assert vector3_from_msg(view, ('world',)) == vector3_from_msg(vector, ('world',))
        assert received_stamp_ns(view.header.stamp) == stamp
    for data in (serialize_message(quaternion), quaternion_bytes(stamp, 'world',
                                                                 (0.0, 0.0, 0.6, 0.8))):
        assert quaternion_from_msg(decode_quaternion_stamped(data)) == \
            quaternion_from_msg(quaternion)
    for data in (serialize_message(inertia), inertia_bytes(stamp, 'base_link', 25.5)):
        assert mass_estimate_from_msg(decode_inertia_stamped(data), 9.0, 40.0) == \
            mass_estimate_from_msg(inertia, 9.0, 40.0) == 25.5


def test_views_are_refused_like_the_messages_and_bad_bytes_with_the_reason():
    wrong_frame = decode_vector3_stamped(vector3_bytes(STATE[0], 'map', (1.0, 2.0, 3.0)))
    with pytest.raises(InvalidMessage, match="frame_id is 'map'"):
        vector3_from_msg(wrong_frame, ('world',))
    nan_mass = decode_inertia_stamped(inertia_bytes(STATE[0], 'base_link', math.nan))
    with pytest.raises(InvalidMessage, match='inertia.m'):
        mass_estimate_from_msg(nan_mass, 9.0, 40.0)
    data = quaternion_bytes(STATE[0], 'world', (0.0, 0.0, 0.0, 1.0))
    with pytest.raises(CdrError, match='truncated QuaternionStamped'):
        decode_quaternion_stamped(data[:30])
    with pytest.raises(CdrError, match='not little-endian CDR'):
        decode_inertia_stamped(b'\x00\x00\x00\x00' + data[4:])
