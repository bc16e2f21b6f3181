"""A cascade that fails mid-flight does not take the attitude node with it.

The cascade refuses a non-finite input with ``NonFiniteInputError`` (its
filters unchanged), and a step whose wrench is not finite (a NaN in its
state) with ``NonFiniteOutputError`` (the loops are reset); the node must
publish its last good wrench, count a ``core_fault`` and go on. The node
is built in this process (on a leased domain) and its tick is called
directly, a NaN reaching the core as no validated message could.
"""

import contextlib
import math

import rclpy

from quad_common.conversions import wrench_command_from_bytes

from fo_attitude_controller.node import AttitudeControllerNode

LEVEL = (0.0, 0.0, 0.0, 1.0)


def odometry(roll_rate_rad_s):
    return ((0.0, 0.0, 1.0), LEVEL, (0.0, 0.0, 0.0), (roll_rate_rad_s, 0.0, 0.0))


@contextlib.contextmanager
def attitude_node(lease):
    """The node, built here, and the list of (U1, U2) it publishes."""
    rclpy.init(domain_id=lease.domain_id)
    try:
        node = AttitudeControllerNode()
        published = []
        node.pub_wrench.publish = lambda data: published.append(
            wrench_command_from_bytes(data)[1][:2])
        yield node, published
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


SETPOINT = (0, (0.1, 0.0, 0.0))          # 0.1 rad of roll
THRUST = (0, 200.0)


def test_a_failing_cascade_step_holds_the_last_good_wrench(lease):
    with attitude_node(lease) as (node, published):
        node.on_tick(0, 0, (odometry(0.0), SETPOINT, THRUST))
        node.on_tick(1, 2_000_000, (odometry(0.05), SETPOINT, THRUST))
        good = published[-1]
        assert good[0] == 200.0 and good[1] > 0.0
        node.on_tick(2, 4_000_000, (odometry(math.nan), SETPOINT, THRUST))
        assert published[-1] == good                     # held, not NaN, no exception
        assert node.counters['core_faults'] == 1
        node.on_tick(3, 6_000_000, (odometry(0.05), SETPOINT, THRUST))
        assert all(math.isfinite(v) for v in published[-1]) and published[-1] != good


def test_a_nan_in_the_cascade_state_is_held_counted_and_cleared(lease):
    with attitude_node(lease) as (node, published):
        for k in range(3):
            node.on_tick(k, k * 2_000_000, (odometry(0.05 * k), SETPOINT, THRUST))
        good = published[-1]
        node.stage.record[0].rate[0].d_filt = math.nan        # mid-flight, in the state
        node.on_tick(3, 6_000_000, (odometry(0.15), SETPOINT, THRUST))
        assert published[-1] == good and node.counters['core_faults'] == 1
        node.on_tick(4, 8_000_000, (odometry(0.2), SETPOINT, THRUST))
        assert all(math.isfinite(v) for v in published[-1]) and published[-1] != good
        assert node.counters['core_faults'] == 1
