"""A core that fails mid-flight does not take the node with it.

The estimator core refuses a non-finite update with ``ValueError`` (its
state unchanged); the node must hold the last good m_hat, flag it invalid,
count a ``core_fault`` and go on: the next good tick estimates again. The
node is built in this process (on a leased domain) and its tick is called
directly, with one update of the core made to fail as a NaN would make it.
"""

import math

import rclpy

from quad_common.config import load_vehicle

from mass_estimator.node import MassEstimatorNode

HOVER = ((0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def test_a_failing_estimator_update_holds_the_last_good_estimate(lease):
    rclpy.init(domain_id=lease.domain_id)
    try:
        node = MassEstimatorNode()
        published = []
        node.pub_mass.publish = lambda msg: published.append(msg.inertia.m)
        estimator = node.stage.estimator
        good_update = estimator.update
        g = load_vehicle().gravity_m_s2
        terms = (0, 0.5, g, 0.0)         # z8 > 0 at hover: m_hat climbs
        node.on_tick(5, 10_000_000, (HOVER, terms))
        node.on_tick(10, 20_000_000, (HOVER, (10_000_000, *terms[1:])))
        assert published[1] > published[0]

        def nan_update(z8_m_s, bracket_z_m_s2, altitude_m, mass_rate_kg_s=None):
            return good_update(math.nan, bracket_z_m_s2, altitude_m, mass_rate_kg_s)
        estimator.update = nan_update
        node.on_tick(15, 30_000_000, (HOVER, (20_000_000, *terms[1:])))
        assert published[2] == published[1]              # held
        assert node.counters['core_faults'] == 1
        estimator.update = good_update
        node.on_tick(20, 40_000_000, (HOVER, (30_000_000, *terms[1:])))
        assert published[3] > published[2]               # estimating again
        assert node.summary()['core_faults'] == 1
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
