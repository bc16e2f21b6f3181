"""A short closed-loop flight through the position stage, for the JIT / no-JIT comparison.

Test helper: :func:`fly` is called in a fresh interpreter by
``quad_common.jit_testing.call_both_ways`` and returns plain lists.
"""

from __future__ import annotations

import math

from quad_common.config import load_schedule, load_vehicle
from quad_common.param_spec import resolve
from quad_common.rotations import euler_to_quaternion, rotate_world_to_body

from ib_position_controller.stage import PARAMETERS, build_position_stage


def _point(t_s, position, yaw_rad=0.0, velocity=(0.0, 0.0, 0.0)):
    return (t_s, position, euler_to_quaternion(0.0, 0.0, yaw_rad), velocity, (0.0, 0.0, 0.0))


def fly(controller: str, ticks: int = 400) -> list:
    """Fly ``controller`` (``ib`` or ``pid``) for ``ticks`` controller ticks; the outputs.

    A point mass (the attitude follows its setpoint at once, 25 kg) takes
    off, flies two poses (yaw across +-pi), a trajectory whose first point
    is later than its start, a second one replacing it mid-way, and a
    geofence-style hold. Returns, per tick, the attitude setpoint, U1,
    D_hat, tracking errors and reference position.
    """
    schedule, vehicle = load_schedule(), load_vehicle()
    dt = schedule.tick_period_s * schedule.position_every_ticks
    stage = build_position_stage(resolve(PARAMETERS, {'controller': controller}, 'jit'),
                                 vehicle, dt)
    ns = int(round(dt * 1e9))
    stage.queue_pose(0, (0.5, 0.0, 1.0), euler_to_quaternion(0.0, 0.0, 3.0), -1)
    stage.queue_pose(80 * ns, (0.0, 0.5, 1.2), euler_to_quaternion(0.0, 0.0, -3.0), -1)
    stage.queue_trajectory(150 * ns, [_point(0.5, (0.5, 0.5, 1.0), 0.5, (0.3, 0.0, 0.0)),
                                      _point(1.2, (1.0, 0.2, 1.3), -2.0)], -1)
    stage.queue_trajectory(180 * ns, [_point(0.3, (0.8, 0.8, 1.0), 3.1),
                                      _point(0.9, (1.0, 1.0, 1.1), -3.1)], -1)
    mass, g = 25.0, vehicle.gravity_m_s2
    position, velocity = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    rpy = (0.0, 0.0, 0.0)
    rows = []
    for k in range(ticks):
        if k == 300:
            stage.hold((0.2, 0.3, 1.0), 0.4)
        quaternion = euler_to_quaternion(*rpy)
        odometry = (tuple(position), quaternion,
                    rotate_world_to_body(quaternion, velocity), (0.0, 0.0, 0.0))
        out = stage.step(k * ns, odometry, mass if k > 0 else None)
        command = out.command
        rows.append([*command.attitude_setpoint_rpy_rad, command.thrust_n,
                     *command.disturbance_estimate_n, *command.tracking_errors_m,
                     *out.reference.position_m])
        rpy = command.attitude_setpoint_rpy_rad
        roll, pitch, yaw = rpy
        direction = (math.cos(yaw) * math.sin(pitch) * math.cos(roll)
                     + math.sin(yaw) * math.sin(roll),
                     math.sin(yaw) * math.sin(pitch) * math.cos(roll)
                     - math.cos(yaw) * math.sin(roll),
                     math.cos(pitch) * math.cos(roll))
        for i in range(3):
            acceleration = direction[i] * command.thrust_n / mass - (g if i == 2 else 0.0)
            velocity[i] += acceleration * dt
            position[i] += velocity[i] * dt
        if position[2] < 0.0:
            position[2], velocity[2] = 0.0, max(velocity[2], 0.0)
    return rows
