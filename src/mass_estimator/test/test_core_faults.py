"""A core that fails mid-flight does not take the node with it.

The estimator kernel refuses a step with a non-finite input or state (a
nonzero status, its state and estimate as they were), and the stage raises
``ValueError``; the node must hold the last good m_hat, flag it invalid,
count a ``core_fault`` and go on. The node is built in this process (on a
leased domain) and its tick is called directly.
"""

import math

import rclpy
from geometry_msgs.msg import InertiaStamped, Vector3Stamped
from rclpy.serialization import deserialize_message

from quad_common.config import load_vehicle

from mass_estimator.node import MassEstimatorNode

HOVER = ((0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
G = load_vehicle().gravity_m_s2


def _node():
    node = MassEstimatorNode()
    published, valid = [], []
    # The node publishes CDR bytes (quad_common.cdr): read them back as the topics' types.
    node.pub_mass.publish = lambda data: published.append(
        deserialize_message(data, InertiaStamped).inertia.m)
    node.pub_status.publish = lambda data: valid.append(
        deserialize_message(data, Vector3Stamped).vector.x)
    return node, published, valid


def test_a_refused_estimator_step_holds_the_last_good_estimate(lease):
    rclpy.init(domain_id=lease.domain_id)
    try:
        node, published, valid = _node()
        terms = (0, 0.5, G, 0.0)         # z8 > 0 at hover: m_hat climbs
        node.on_tick(5, 10_000_000, (HOVER, terms))
        node.on_tick(10, 20_000_000, (HOVER, (10_000_000, *terms[1:])))
        assert published[1] > published[0]
        # A NaN z8 (as an overflowing controller would send): the kernel refuses it.
        node.on_tick(15, 30_000_000, (HOVER, (20_000_000, math.nan, G, 0.0)))
        assert published[2] == published[1]              # held
        assert valid[2] == 0.0                            # flagged invalid
        assert node.counters['core_faults'] == 1
        node.on_tick(20, 40_000_000, (HOVER, (30_000_000, *terms[1:])))
        assert published[3] > published[2]               # estimating again
        assert node.summary()['core_faults'] == 1
        node.destroy_node()
    finally:
        rclpy.try_shutdown()


def test_a_nan_in_the_estimator_state_mid_flight_is_held_and_counted(lease):
    rclpy.init(domain_id=lease.domain_id)
    try:
        node, published, valid = _node()
        terms = (0, 0.5, G, 0.0)
        node.on_tick(5, 10_000_000, (HOVER, terms))
        node.on_tick(10, 20_000_000, (HOVER, (10_000_000, *terms[1:])))
        node.stage.record['state']['lyapunov']['mass_kg'] = math.nan
        for k in range(3):
            stamp = 30_000_000 + k * 10_000_000
            node.on_tick(15 + 5 * k, stamp, (HOVER, (stamp - 10_000_000, *terms[1:])))
        assert published[2:] == [published[1]] * 3       # the last good m_hat, finite
        assert valid[2:] == [0.0] * 3
        assert node.summary()['core_faults'] == 3
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
