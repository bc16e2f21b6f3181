"""A position controller whose output turns non-finite does not publish it, nor die.

The node holds its last good setpoints (attitude, thrust, altitude terms),
counts a ``core_fault`` and goes on. The node is built in this process (on
a leased domain); its tick is called directly and the stage made to return
a NaN thrust once, as no validated input could make it.
"""

import math

import rclpy

from ib_position_controller.node import PositionControllerNode

HOVER = ((0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def test_a_non_finite_controller_output_holds_the_last_good_setpoints(lease):
    rclpy.init(domain_id=lease.domain_id)
    try:
        node = PositionControllerNode()
        thrusts = []
        node.pub_thrust.publish = lambda msg: thrusts.append(msg.vector.z)
        node.pub_attitude.publish = lambda msg: None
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
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
