"""AttitudeStage: the setpoint watchdog commands level attitude at the hover thrust m_hat g."""

import math

import pytest

from quad_common.config import ConfigError, load_vehicle
from quad_common.param_spec import resolve
from quad_common.rotations import euler_to_quaternion

from fo_attitude_controller.kernel import gl_capacity, stacked
from fo_attitude_controller.parameters import (PARAMETERS, build_attitude_stage,
                                               failsafe_hover_thrust_n)
from fo_attitude_controller.stage import attitude_step

VEHICLE = load_vehicle()
G = VEHICLE.gravity_m_s2
DT_S = 0.002
MS = 1_000_000


def odometry(roll=0.0):
    return ((0.0, 0.0, 1.0), euler_to_quaternion(roll, 0.0, 0.0), (0.0, 0.0, 0.0),
            (0.0, 0.0, 0.0))


def stage_with(**overrides):
    values = resolve(PARAMETERS, {'setpoint_timeout_s': 0.01, **overrides}, 'test')
    stage = build_attitude_stage(values, DT_S)
    stage.set_hover_thrust(failsafe_hover_thrust_n(values, VEHICLE, 'test'))
    return stage


def test_fresh_setpoints_are_followed_stale_ones_give_level_attitude_at_hover_thrust():
    stage = stage_with(nominal_mass_kg=20.0)
    attitude, thrust = (0, (0.2, 0.0, 0.5)), (0, 230.0)
    out = stage.step(5 * MS, odometry(), attitude, thrust)
    assert not out.failsafe and out.wrench[0] == 230.0 and out.wrench[1] > 0.0
    out = stage.step(11 * MS, odometry(roll=0.2), attitude, thrust)   # 11 ms > 10 ms
    assert out.failsafe
    assert out.wrench[0] == pytest.approx(20.0 * G)       # not the last 230 N
    assert out.wrench[1] < 0.0                             # back toward level
    stage.set_hover_thrust(12.5 * G)                       # a new m_hat
    assert stage.step(12 * MS, odometry(), attitude, thrust).wrench[0] == pytest.approx(12.5 * G)
    # No setpoint ever: the same.
    assert stage_with(nominal_mass_kg=9.0).step(0, odometry(), None, None).wrench[0] == \
        pytest.approx(9.0 * G)


def test_nominal_mass_must_be_a_mass_the_vehicle_can_have():
    values = resolve(PARAMETERS, {'nominal_mass_kg': 30.0}, 'test')
    with pytest.raises(ConfigError, match=r'nominal_mass_kg: is 30.0; must be in \[9.0, 25.0\]'):
        failsafe_hover_thrust_n(values, VEHICLE, 'test')


def test_records_padded_to_one_memory_step_as_each_stage_alone():
    gl = stage_with(**{'fopid.fractional.method': 'grunwald_letnikov',
                       'fopid.fractional.gl_memory_s': 0.1})
    stages = [gl, stage_with(), stage_with(controller='pid')]
    assert [gl_capacity(s.record) for s in stages] == [50, 1, 1]
    records = stacked([s.record for s in stages])
    assert gl_capacity(records) == 50
    for k in range(200):
        roll = 0.1 * math.sin(0.05 * k)
        args = (k * 2 * MS, euler_to_quaternion(roll, 0.0, 0.0), (0.3 * roll, -0.1, 0.05),
                (k * 2 * MS, (0.1, 0.0, 0.2)), (k * 2 * MS, 230.0))
        for i, stage in enumerate(stages):
            alone = stage.step(args[0], ((0.0, 0.0, 1.0), args[1], (0.0, 0.0, 0.0), args[2]),
                               args[3], args[4])
            status, failsafe, *wrench = attitude_step(
                records, i, args[0], *args[1], *args[2], True, args[3][0], *args[3][1], True,
                args[4][0], args[4][1])
            assert status == 0 and (tuple(wrench), failsafe) == (alone.wrench, alone.failsafe)
