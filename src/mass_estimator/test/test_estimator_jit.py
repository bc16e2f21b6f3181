"""The estimator stage compiled and as plain Python (``NUMBA_DISABLE_JIT=1``) fly alike.

:func:`fly` steps both methods' stages through a short synthetic vertical
flight; :func:`quad_common.jit_testing.call_both_ways` runs it in two fresh
interpreters.
"""

import math
import random

from quad_common.config import load_schedule, load_vehicle
from quad_common.jit_testing import call_both_ways, largest_difference
from quad_common.param_spec import resolve
from quad_common.rotations import euler_to_quaternion, unit_quaternion

from mass_estimator.stage import PARAMETERS, build_estimator_stage


def fly(seconds: float) -> list:
    """[[m_hat, valid, std, rate] per estimator tick] of each method, a 20 kg vehicle.

    (The Lyapunov law's NaN std reads -1, so that the two runs compare.)

    A vertical point mass (1 kHz) under a PD pilot, 500 Hz commands with a
    small tilt, odometry at each tick; the Lyapunov law gets made-up but
    deterministic altitude terms, the filter the commands.
    """
    schedule, vehicle = load_schedule(), load_vehicle()
    g = vehicle.gravity_m_s2
    stages = [build_estimator_stage(resolve(PARAMETERS, {'method': method}, 'test'), vehicle,
                                    schedule) for method in ('lyapunov', 'kalman')]
    rng = random.Random(5)
    every = schedule.estimator_every_ticks
    z, v, mass = 1.0, 0.0, 20.0
    rows = [[], []]
    for k in range(int(round(seconds / schedule.tick_period_s))):
        stamp_ns = schedule.tick_time_ns(k)
        roll, pitch = 0.02 * math.sin(0.3 * k), -0.01
        quaternion = unit_quaternion(euler_to_quaternion(roll, pitch, 0.0))
        velocity_body = (0.0, 0.0, v / (math.cos(roll) * math.cos(pitch)))
        odometry = ((0.0, 0.0, z), quaternion, velocity_body, (0.0, 0.0, 0.0))
        if k % every == 0:
            terms = None if k == 0 else (schedule.tick_time_ns(k - every), 1.0 - z - 0.5 * v,
                                         g + rng.gauss(0.0, 0.3), 0.0)
            for row, stage in zip(rows, stages):
                estimate = stage.step(stamp_ns, odometry, terms)
                row.append([float(x) if math.isfinite(x) else -1.0 for x in estimate])
        thrust = mass * (g + 4.0 * (1.0 - z) - 3.0 * v) * (1.0 + rng.gauss(0.0, 0.02))
        stages[1].add_wrench(stamp_ns, (thrust, 0.0, 0.0, 0.0), odometry)
        for _ in range(2):
            a = (thrust * math.cos(roll) * math.cos(pitch) - 0.25 * v) / mass - g
            v += a * 0.001
            z += v * 0.001
    return rows


def test_compiled_and_plain_python_fly_alike():
    compiled, plain = call_both_ways('test_estimator_jit:fly', 3.0)
    assert len(compiled[0]) == len(compiled[1]) == 300
    assert compiled[1][-1][0] > 19.0          # the filter found the 20 kg
    assert compiled[0][-1][2] == -1.0         # the law has no std
    difference = largest_difference(compiled, plain)
    print(f'\nlargest difference, compiled - plain Python: {difference:.3g}')
    assert difference <= 1e-12
