"""The compiled attitude stage and the same source as plain Python (NUMBA_DISABLE_JIT=1).

:func:`fly` flies a short closed loop (a rigid body per axis, small angles)
through :class:`AttitudeStage` for each controller kind, with a stretch of
stale setpoints (the failsafe), and steps each fractional operator kind
alone; the two interpreters must agree to the last bits.
"""

import math

from quad_common.jit_testing import call_both_ways, largest_difference
from quad_common.param_spec import resolve
from quad_common.rotations import euler_to_quaternion

from fo_attitude_controller.fractional import make_operator
from fo_attitude_controller.parameters import PARAMETERS, build_attitude_stage

KINDS = {
    'fopid': {},
    # A short memory keeps the plain-Python run quick.
    'fopid_gl': {'fopid.fractional.method': 'grunwald_letnikov',
                 'fopid.fractional.gl_memory_s': 0.1},
    'pid': {'controller': 'pid', 'pid.roll_angle.kd': 0.05, 'pid.anti_windup.mode':
            'back_calculation'},
}
INERTIA_KG_M2 = (0.0625, 0.0625, 0.1125)
DT_S = 0.002


def fly(ticks: int) -> list:
    """Per kind, per tick: the wrench and the failsafe flag; then operator outputs."""
    out = []
    for overrides in KINDS.values():
        stage = build_attitude_stage(resolve(PARAMETERS, {'setpoint_timeout_s': 0.05,
                                                          **overrides}, 'test'), DT_S)
        stage.set_hover_thrust(200.0)
        rpy, rates = [0.05, -0.02, 3.1], [0.3, 0.0, -0.2]
        for k in range(ticks):
            stamp_ns = k * 2_000_000
            sp_ns = stamp_ns if k < ticks // 2 or k > 3 * ticks // 4 else ticks // 2 * 2_000_000
            odometry = ((0.0, 0.0, 1.0), euler_to_quaternion(*rpy), (0.0, 0.0, 0.0),
                        tuple(rates))
            result = stage.step(stamp_ns, odometry, (sp_ns, (0.1, -0.05, -3.1)),
                                (sp_ns, 230.0))
            out.append(list(result.wrench) + [float(result.failsafe)])
            for axis in range(3):
                rates[axis] += DT_S * result.wrench[axis + 1] / INERTIA_KG_M2[axis]
                rpy[axis] += DT_S * rates[axis]
            rpy[2] = math.remainder(rpy[2], 2.0 * math.pi)
    for order, method in ((-0.7, 'oustaloup'), (1.4, 'oustaloup'),
                          (-0.5, 'grunwald_letnikov'), (-1.0, 'oustaloup')):
        op = make_operator(order, DT_S, method, gl_memory_samples=40)
        out.append([op.step(math.sin(0.1 * k)) for k in range(ticks)])
    return out


def test_compiled_and_plain_python_fly_the_same():
    compiled, plain = call_both_ways('test_jit_and_plain_python:fly', 400)
    assert len(compiled) == 3 * 400 + 4
    difference = largest_difference(compiled, plain)
    print(f'largest difference compiled vs NUMBA_DISABLE_JIT=1: {difference!r}')
    assert difference <= 1e-12
    # The flights did something: torques, and the failsafe over the stale stretch.
    assert any(row[4] == 1.0 for row in compiled[:400]) and compiled[0][4] == 0.0
    assert max(abs(row[1]) for row in compiled[:400]) > 0.01
