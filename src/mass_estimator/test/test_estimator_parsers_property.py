"""Property-based tests of the estimator's input parsers.

Any altitude-terms or wrench message either parses to finite values within
the documented limits (the altitude terms' overflow guard, the rotors'
thrust and torques) in the right frame, or is refused with
``InvalidMessage`` naming the field; nothing else is raised.
"""


from geometry_msgs.msg import WrenchStamped
from hypothesis import given, strategies as st

from quad_common.config import load_vehicle
from quad_common.conversions import vector3_msg
from quad_common.limits import MAX_ABS_ALTITUDE_TERM, InputLimits
from quad_common.property_testing import SETTINGS, finite_within, frames, numbers, refused_or

from mass_estimator.conversions import (altitude_terms_from_msg,
                                        wrench_command_with_stamp_from_msg)

LIMITS = InputLimits.for_vehicle(load_vehicle())
values = numbers((MAX_ABS_ALTITUDE_TERM, LIMITS.max_thrust_n, *LIMITS.max_torque_n_m), 100.0)
vectors = st.tuples(values, values, values)


@SETTINGS
@given(frames, vectors)
def test_altitude_terms(frame, vector):
    def check(sample):
        finite_within((sample.z8_m_s, sample.bracket_z_m_s2, sample.z7_m),
                      MAX_ABS_ALTITUDE_TERM)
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
        for torque, limit in zip(torques, LIMITS.max_torque_n_m):
            finite_within((torque,), limit)
    refused_or(check, wrench_command_with_stamp_from_msg, msg, LIMITS)
