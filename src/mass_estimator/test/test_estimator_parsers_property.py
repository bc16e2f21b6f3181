"""Property-based tests of the estimator's input parsers.

Any altitude-terms or wrench message either parses to finite values within
the documented limits (the altitude terms' overflow guard, the rotors'
thrust and torques) in the right frame, or is refused with
``InvalidMessage`` naming the field; nothing else is raised.
"""

import math

from geometry_msgs.msg import WrenchStamped
from hypothesis import HealthCheck, given, settings, strategies as st

from quad_common.config import load_vehicle
from quad_common.conversions import InvalidMessage, vector3_msg
from quad_common.limits import MAX_ABS_ALTITUDE_TERM, InputLimits

from mass_estimator.conversions import (altitude_terms_from_msg,
                                        wrench_command_with_stamp_from_msg)

SETTINGS = settings(max_examples=300, derandomize=True, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])
LIMITS = InputLimits.for_vehicle(load_vehicle())
numbers = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True),
    st.floats(-100.0, 100.0),
    st.sampled_from([0.0, -0.0, 5e-324, MAX_ABS_ALTITUDE_TERM, -MAX_ABS_ALTITUDE_TERM * 1.0001,
                     LIMITS.max_thrust_n, LIMITS.max_thrust_n * 1.0001,
                     LIMITS.max_roll_pitch_torque_n_m, LIMITS.max_yaw_torque_n_m * 1.0001,
                     1e300, -1e300, math.nan, math.inf]))
frames = st.one_of(st.sampled_from(['world', 'base_link', '', 'map']), st.text(max_size=6))
vectors = st.tuples(numbers, numbers, numbers)


def refused_or(check, parse, *args):
    try:
        value = parse(*args)
    except InvalidMessage as exc:
        assert ' is ' in str(exc) or ' has ' in str(exc), str(exc)
        return None
    check(value)
    return value


@SETTINGS
@given(frames, vectors)
def test_altitude_terms(frame, vector):
    def check(sample):
        for value in (sample.z8_m_s, sample.bracket_z_m_s2, sample.z7_m):
            assert math.isfinite(value) and abs(value) <= MAX_ABS_ALTITUDE_TERM
    if refused_or(check, altitude_terms_from_msg, vector3_msg(3, frame, vector)):
        assert frame in ('world', '')


@SETTINGS
@given(frames, vectors, vectors)
def test_wrench_command(frame, force, torque):
    msg = WrenchStamped()
    msg.header.frame_id = frame
    msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = force
    msg.wrench.torque.x, msg.wrench.torque.y, msg.wrench.torque.z = torque

    def check(parsed):
        _, (u1, *torques) = parsed
        assert 0.0 <= u1 <= LIMITS.max_thrust_n
        assert all(math.isfinite(t) and abs(t) <= lim
                   for t, lim in zip(torques, LIMITS.max_torque_n_m))
    refused_or(check, wrench_command_with_stamp_from_msg, msg, LIMITS)
