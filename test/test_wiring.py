"""The start barrier counts every subscriber a node's outputs really have.

Each lockstep node reports ready once each of its outputs has the number of
matched subscribers ``orchestrator.wiring`` gives it, the recorder included.
A count below the real one lets a node start publishing before the recorder
matched it, and the bag then lacks that topic's first messages (a CI run
lost the first 149 ``/quad/mass_estimate`` messages so: the attitude
controller's failsafe subscription had not been counted). This test flies
runs, joins their ROS domain once they tick and compares, for every topic a
node of the plan waits on, the subscribers the ROS graph shows with the
count it waits for.
"""

from __future__ import annotations

import re
import signal
from pathlib import Path

import pytest

from quad_common import topics
from quad_common.config import load_vehicle
from quad_common.isolation import RosTestHarness

from quad_sim.orchestrator import plan_run
from quad_sim.scenario import load_scenario

from system_helpers import start_run_scenario, wait_for_file_text, wait_until_ticking


def _domain_of(out_dir) -> int:
    assert wait_for_file_text(out_dir / 'run.log', 'nodes on ROS domain', 120.0), \
        (out_dir / 'run.log').read_text()
    return int(re.search(r'nodes on ROS domain (\d+)',
                         (out_dir / 'run.log').read_text()).group(1))


def barrier_counts(controller_set: str, estimator: str) -> dict[str, int]:
    """Every topic a node of the run's plan waits on, with the subscriber count it waits for.

    The ticked nodes' outputs (``start_barrier.subscribers``) and the
    simulator's recorded outputs and odometry.
    """
    scenario = load_scenario('constant_mass', load_vehicle())
    plans = plan_run(scenario, controller_set, 'lockstep', 60.0, Path('unused'), estimator)
    counts = {}
    for plan in plans:
        for entry in plan.params.get('start_barrier.subscribers', []):
            topic, count = entry.rsplit('=', 1)
            counts[topics.absolute(topic)] = int(count)
        if 'start_barrier.odom_subscribers' in plan.params:
            counts[topics.absolute(topics.ODOM)] = plan.params['start_barrier.odom_subscribers']
    return counts


@pytest.mark.parametrize('controller_set, estimator', [
    ('fo_ib', 'lyapunov'), ('fo_ib', 'kalman'), ('pid', 'lyapunov')])
def test_every_barrier_counts_all_the_subscribers_of_its_topic(tmp_path, controller_set,
                                                               estimator):
    expected = barrier_counts(controller_set, estimator)
    assert topics.absolute(topics.MASS_ESTIMATE) in expected or controller_set == 'pid'
    run = start_run_scenario(tmp_path, 'constant_mass', '--controller', controller_set,
                             '--estimator', estimator, '--duration', '60', '--no-report')
    probe = None
    try:
        domain = _domain_of(tmp_path)
        wait_until_ticking(tmp_path)
        probe = RosTestHarness(domain, 'wiring_probe')

        def observed() -> dict[str, int]:
            return {topic: probe.node.count_subscribers(topic) for topic in expected}

        # The probe needs a moment to discover the run; it subscribes to nothing.
        probe.spin_until(lambda: all(observed()[t] >= n for t, n in expected.items()), 20.0)
        probe.spin_for(1.0)
        seen = observed()
        # /clock: the recorder's two (the recorded topic and its own sim-time clock)
        # and the orchestrator's watcher, no more: a lockstep node's clock follows
        # its own ticks (quad_common.node_base.TickedNode), none subscribes /clock.
        clock = topics.absolute(topics.CLOCK)
        assert seen.pop(clock) == expected.pop(clock) + 1
        assert seen == expected
    finally:
        if probe is not None:
            probe.close()
        if run.poll() is None:
            run.send_signal(signal.SIGINT)
            try:
                run.wait(60)
            except Exception:
                run.kill()
                run.wait()
