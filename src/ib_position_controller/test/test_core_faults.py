"""A position controller whose output or state turns non-finite does not publish it, nor die.

The node holds its last good setpoints (attitude, thrust, altitude terms),
counts a ``core_fault`` and goes on. The node is built in this process (on
a leased domain); its tick is called directly and the stage made to return
a NaN thrust once, as no validated input could make it, or a NaN written
into the compiled stage's state mid-flight.
"""

import contextlib
import math

import pytest
import rclpy
from geometry_msgs.msg import Vector3Stamped
from rclpy.serialization import deserialize_message

from ib_position_controller.node import PositionControllerNode

HOVER = ((0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@contextlib.contextmanager
def node_publishing_into(lease, thrusts: list):
    """A PositionControllerNode whose thrust setpoints are appended to ``thrusts``."""
    rclpy.init(domain_id=lease.domain_id)
    try:
        node = PositionControllerNode()
        # The node publishes CDR bytes (quad_common.cdr): read them back as the topic's type.
        node.pub_thrust.publish = lambda data: thrusts.append(
            deserialize_message(data, Vector3Stamped).vector.z)
        node.pub_attitude.publish = lambda data: None
        yield node
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_a_non_finite_controller_output_holds_the_last_good_setpoints(lease):
    thrusts = []
    with node_publishing_into(lease, thrusts) as node:
        good_step = node.stage.step
        node.on_tick(0, 0, (HOVER, 20.0))
        node.on_tick(5, 10_000_000, (HOVER, 20.0))
        assert len(thrusts) == 2 and all(math.isfinite(t) and t > 0 for t in thrusts)

        def nan_step(stamp_ns, odometry, mass_kg):
            out = good_step(stamp_ns, odometry, mass_kg)
            return out._replace(command=out.command._replace(thrust_n=math.nan))
        node.stage.step = nan_step
        node.on_tick(10, 20_000_000, (HOVER, 20.0))
        assert thrusts[-1] == thrusts[1]                 # held
        assert node.counters['core_faults'] == 1
        node.stage.step = good_step
        node.on_tick(15, 30_000_000, (HOVER, 20.0))
        assert math.isfinite(thrusts[-1]) and node.counters['core_faults'] == 1


@pytest.mark.parametrize('where', ['d_hat', 'integral', 'reference'])
def test_a_nan_in_the_stage_state_is_reported_reset_and_flown_past(lease, where):
    thrusts = []
    with node_publishing_into(lease, thrusts) as node:
        for k in range(0, 50, 5):
            node.on_tick(k, k * 2_000_000, (HOVER, 20.0))
        row = node.stage.arrays.position[0]
        if where == 'd_hat':
            row.controller.d_hat_n[2] = math.nan
        elif where == 'integral':
            row.controller.integral_m_s[0] = math.nan
        else:
            row.reference.hold_position_m[1] = math.nan
        node.on_tick(50, 100_000_000, (HOVER, 20.0))
        assert node.counters['core_faults'] == 1
        assert thrusts[-1] == thrusts[-2]                # the last good one, held
        node.on_tick(55, 110_000_000, (HOVER, 20.0))     # the kernel reset what was bad
        assert node.counters['core_faults'] == 1
        assert math.isfinite(thrusts[-1]) and len(thrusts) == 12
