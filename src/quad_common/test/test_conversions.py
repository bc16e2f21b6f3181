"""Validation of every contract message the nodes receive (bad input).

Each refusal names the field and the value; each valid message passes with
its numbers unchanged.
"""

import math

import pytest
from geometry_msgs.msg import InertiaStamped, Vector3Stamped

from quad_common import topics
from quad_common.config import load_vehicle
from quad_common.limits import InputLimits
from quad_common.conversions import (InvalidMessage, force_from_msg, mass_estimate_from_msg,
                                     odometry_from_bytes, odometry_bytes, payload_drop_msg,
                                     payload_drop_from_msg, payload_flow_from_msg,
                                     payload_flow_msg, quaternion_from_msg, quaternion_msg,
                                     thrust_setpoint_from_msg, vector3_msg,
                                     wrench_command_from_msg, wrench_command_msg, wrench_msg)

VEHICLE = load_vehicle()
LIMITS = InputLimits.for_vehicle(VEHICLE)
MAX_THRUST_N = VEHICLE.max_thrust_n
NAN, INF = math.nan, math.inf


def refused(parse, *args, match):
    with pytest.raises(InvalidMessage, match=match):
        parse(*args)


# -- wrench command (simulator, Kalman estimator) ----------------------------
def test_wrench_command_accepts_thrust_up_to_the_rotor_limit():
    assert wrench_command_from_msg(wrench_command_msg(0, (245.25, 0.1, -0.2, 0.01)),
                                   LIMITS) == (245.25, 0.1, -0.2, 0.01)
    assert wrench_command_from_msg(wrench_command_msg(0, (MAX_THRUST_N, 0, 0, 0)),
                                   LIMITS)[0] == MAX_THRUST_N


@pytest.mark.parametrize('u, match', [
    ((NAN, 0, 0, 0), r'wrench.force\[2\] is nan'),
    ((100.0, INF, 0, 0), r'wrench.torque\[0\] is inf'),
    ((-1.0, 0, 0, 0), r'wrench.force.z is -1.0 N'),
    ((1e6, 0, 0, 0), r'wrench.force.z is 1000000.0 N \(collective thrust must be in \[0, 490'),
    # l b Omega_max^2 = 28.44 N m about x and y, 2 d Omega_max^2 = 5.87 N m about z
    ((100.0, 28.5, 0, 0), r'wrench.torque.x is 28.5 N m \(the rotors produce at most \+-28.4\)'),
    ((100.0, 0, -1e300, 0), r'wrench.torque.y is -1e\+300 N m'),
    ((100.0, 0, 0, 5.9), r'wrench.torque.z is 5.9 N m \(the rotors produce at most \+-5.87\)'),
])
def test_wrench_command_refuses_non_finite_and_absurd_thrust_and_torque(u, match):
    refused(wrench_command_from_msg, wrench_command_msg(0, u), LIMITS, match=match)


def test_wrench_command_torque_limits_are_what_the_rotors_produce():
    omega2 = VEHICLE.rotor_speed_max_rad_s ** 2
    assert LIMITS.max_roll_pitch_torque_n_m == pytest.approx(
        VEHICLE.arm_length_m * VEHICLE.thrust_coeff_n_s2 * omega2)
    assert LIMITS.max_yaw_torque_n_m == pytest.approx(
        2 * VEHICLE.drag_torque_coeff_n_m_s2 * omega2)
    edge = (100.0, *LIMITS.max_torque_n_m)
    assert wrench_command_from_msg(wrench_command_msg(0, edge), LIMITS) == edge


def test_wrench_command_refuses_wrong_frame_and_lateral_force():
    refused(wrench_command_from_msg, wrench_msg(0, 'world', (0, 0, 100), (0, 0, 0)),
            match=r"header.frame_id is 'world' \(expected base_link\)")
    refused(wrench_command_from_msg, wrench_msg(0, 'base_link', (1, 0, 100), (0, 0, 0)),
            match=r'wrench.force is \(1.0, 0.0, 100.0\)')


# -- thrust and attitude setpoints (attitude controller) --------------------
def test_thrust_setpoint_range_frame_and_direction():
    assert thrust_setpoint_from_msg(vector3_msg(0, 'base_link', (0, 0, 200.0)),
                                    MAX_THRUST_N) == 200.0
    cases = [((0, 0, -5.0), 'base_link', r'vector.z is -5.0 N'),
             ((0, 0, 1e4), 'base_link', r'vector.z is 10000.0 N \(must be in \[0, 490'),
             ((0, 0, NAN), 'base_link', r'vector\[2\] is nan'),
             ((0, 2.0, 100.0), 'base_link', r'vector is \(0.0, 2.0, 100.0\)'),
             ((0, 0, 100.0), 'world', r"header.frame_id is 'world'")]
    for xyz, frame, match in cases:
        refused(thrust_setpoint_from_msg, vector3_msg(0, frame, xyz), MAX_THRUST_N, match=match)


@pytest.mark.parametrize('q, match', [
    ((0.0, 0.0, 0.0, 0.0), r'quaternion has norm 0 \(must be a unit quaternion\)'),
    ((0.0, 0.0, 0.0, 2.0), r'quaternion has norm 2'),
    ((NAN, 0.0, 0.0, 1.0), r'quaternion\[0\] is nan'),
])
def test_attitude_setpoint_refuses_zero_non_unit_and_nan_quaternions(q, match):
    refused(quaternion_from_msg, quaternion_msg(0, 'world', q), match=match)


def test_attitude_setpoint_frame_and_normalisation():
    refused(quaternion_from_msg, quaternion_msg(0, 'base_link', (0, 0, 0, 1)),
            match=r"header.frame_id is 'base_link' \(expected world\)")
    x, y, z, w = quaternion_from_msg(quaternion_msg(0, 'world', (0, 0, 0, 1.0005)))
    assert (x, y, z, w) == (0.0, 0.0, 0.0, 1.0)


# -- odometry ------------------------------------------------------------------
def test_odometry_refusals_name_the_field():
    good = dict(position_m=(1, 2, 3), quaternion_xyzw=(0, 0, 0, 1), velocity_body_m_s=(0, 0, 0),
                body_rates_rad_s=(0, 0, 0))
    stamp, (position, *_rest) = odometry_from_bytes(odometry_bytes(4, **good))
    assert stamp == 4 and position == (1.0, 2.0, 3.0)
    for field, value, match in [
            ('position_m', (INF, 0, 0), r'pose.pose.position\[0\] is inf'),
            ('quaternion_xyzw', (0, 0, 0, 0), r'pose.pose.orientation has norm 0'),
            ('velocity_body_m_s', (0, NAN, 0), r'twist.twist.linear\[1\] is nan'),
            ('body_rates_rad_s', (0, 0, NAN), r'twist.twist.angular\[2\] is nan')]:
        refused(odometry_from_bytes, odometry_bytes(4, **{**good, field: value}), match=match)


def test_odometry_beyond_what_the_vehicle_can_do_is_refused_with_its_limit():
    # The crash an outside fuzzer found: finite values of 1e300 reached the controllers.
    good = dict(position_m=(1, 2, 3), quaternion_xyzw=(0, 0, 0, 1), velocity_body_m_s=(0, 0, 0),
                body_rates_rad_s=(0, 0, 0))
    edge = dict(position_m=(-1000.0, 1000.0, 0.0), quaternion_xyzw=(0, 0, 0, 1),
                velocity_body_m_s=(30.0, 40.0, 0.0), body_rates_rad_s=(34.9, -34.9, 0.0))
    assert odometry_from_bytes(odometry_bytes(4, **edge), LIMITS)[1][0] == edge['position_m']
    for field, value, match in [
            ('position_m', (0, 0, 1e300), r'pose.pose.position\[2\] is 1e\+300 m \(beyond the '
                                          r'plausible \+-1000 m\)'),
            ('position_m', (-1000.5, 0, 0), r'pose.pose.position\[0\] is -1000.5 m'),
            ('velocity_body_m_s', (30.0, 40.1, 0.0),
             r'twist.twist.linear has norm 50.08 m/s \(beyond the plausible 50 m/s\)'),
            ('body_rates_rad_s', (0, -35.0, 0), r'twist.twist.angular\[1\] is -35 rad/s')]:
        data = odometry_bytes(4, **{**good, field: value})
        refused(odometry_from_bytes, data, LIMITS, match=match)
        odometry_from_bytes(data)       # without limits (a bag reader): finite is enough


# -- mass estimate -------------------------------------------------------------
def estimate(mass_kg, frame='base_link'):
    msg = InertiaStamped()
    msg.header.frame_id = frame
    msg.inertia.m = mass_kg
    return msg


def test_mass_estimate_must_lie_between_airframe_and_maximum_take_off_mass():
    low, high = VEHICLE.airframe_mass_kg, VEHICLE.max_takeoff_mass_kg
    assert mass_estimate_from_msg(estimate(low), low, high) == low
    assert mass_estimate_from_msg(estimate(high), low, high) == high
    refused(mass_estimate_from_msg, estimate(8.99), low, high,
            match=r'inertia.m is 8.99 kg \(must be in \[9, 25\]\)')
    refused(mass_estimate_from_msg, estimate(250.0), low, high, match=r'inertia.m is 250.0 kg')
    refused(mass_estimate_from_msg, estimate(NAN), low, high, match=r'inertia.m is nan')
    refused(mass_estimate_from_msg, estimate(-3.0), low, high, match=r'inertia.m is -3.0')
    refused(mass_estimate_from_msg, estimate(12.0, 'world'), low, high,
            match=r"header.frame_id is 'world'")


# -- payload and disturbance events (simulator) ------------------------------
def test_payload_drop_range():
    payload = VEHICLE.max_payload_kg
    assert payload_drop_from_msg(payload_drop_msg(0, 2.5), payload) == 2.5
    assert payload_drop_from_msg(payload_drop_msg(0, payload), payload) == payload
    refused(payload_drop_from_msg, payload_drop_msg(0, -1.0), payload,
            match=r'inertia.m is -1.0 \(must be >= 0\)')
    refused(payload_drop_from_msg, payload_drop_msg(0, 0.0), payload,
            match=r'inertia.m is 0.0 \(a drop must release > 0 kg\)')
    refused(payload_drop_from_msg, payload_drop_msg(0, 40.0), payload,
            match=r"inertia.m is 40.0 kg \(more than the vehicle's whole payload, 16 kg\)")
    refused(payload_drop_from_msg, payload_drop_msg(0, INF), payload, match=r'inertia.m is inf')
    msg = payload_drop_msg(0, 1.0)
    msg.inertia.com.y = NAN
    refused(payload_drop_from_msg, msg, payload, match=r'inertia.com\[1\] is nan')
    msg = payload_drop_msg(0, 1.0)
    msg.header.frame_id = 'world'
    refused(payload_drop_from_msg, msg, payload, match=r"header.frame_id is 'world'")


def test_payload_flow_rate_limit_and_times():
    assert payload_flow_from_msg(payload_flow_msg(0, [(0.0, 0.1), (2.0, 0.3)]), 5.0) == \
        [(0.0, 0.1), (2.0, 0.3)]
    refused(payload_flow_from_msg, payload_flow_msg(0, [(0.0, 9.0)]), 5.0,
            match=r'points\[0\].positions\[0\] is 9.0 kg/s \(must be in \[0, 5\]\)')
    refused(payload_flow_from_msg, payload_flow_msg(0, [(0.0, -0.1)]), 5.0,
            match=r'points\[0\].positions\[0\] is -0.1 kg/s')
    refused(payload_flow_from_msg, payload_flow_msg(0, [(0.0, 0.1), (1.0, NAN)]), 5.0,
            match=r'points\[1\].positions\[0\] is nan')
    refused(payload_flow_from_msg, payload_flow_msg(0, [(1.0, 0.1), (1.0, 0.2)]), 5.0,
            match=r'points\[1\].time_from_start is 1.0 s \(times must increase\)')
    msg = payload_flow_msg(0, [(0.0, 0.1)])
    msg.points[0].time_from_start.sec = -2
    refused(payload_flow_from_msg, msg, 5.0, match=r'points\[0\].time_from_start is -2.0 s')
    msg = payload_flow_msg(0, [(0.0, 0.1)])
    msg.joint_names = ['nozzle']
    refused(payload_flow_from_msg, msg, 5.0, match=r"joint_names is \['nozzle'\]")


def test_disturbance_force_limit_frame_and_torque():
    assert force_from_msg(wrench_msg(0, 'world', (10, -20, 5), (0, 0, 0)), 500.0) == \
        (10.0, -20.0, 5.0)
    refused(force_from_msg, wrench_msg(0, 'world', (3e3, 4e3, 0), (0, 0, 0)), 500.0,
            match=r'wrench.force has magnitude 5000 N \(limit 500 N\)')
    refused(force_from_msg, wrench_msg(0, 'world', (NAN, 0, 0), (0, 0, 0)), 500.0,
            match=r'wrench.force\[0\] is nan')
    refused(force_from_msg, wrench_msg(0, 'world', (1, 0, 0), (0, 0, 1)), 500.0,
            match=r'wrench.torque is \(0.0, 0.0, 1.0\)')
    refused(force_from_msg, wrench_msg(0, 'base_link', (1, 0, 0), (0, 0, 0)), 500.0,
            match=r"header.frame_id is 'base_link' \(expected world\)")


def test_vector3_defaults_are_the_message_defaults():
    # A message built field by field in a terminal has an empty frame: the contract's.
    msg = Vector3Stamped()
    msg.vector.z = 10.0
    assert thrust_setpoint_from_msg(msg, MAX_THRUST_N) == 10.0
    assert topics.BODY_FRAME == 'base_link'
