"""Lockstep runs are deterministic, and the offline engine flies the same trajectory.

docs/design.md section 4: two lockstep runs of a scenario record identical
``/quad/odom`` messages (under the default ideal conditions the very bytes of
``/quad/ground_truth/odom``), and the offline engine's trajectory equals the
lockstep ROS run's to floating-point round-off (asserted to 1e-9). The same
run with every node in one process (``run_scenario --compose``) records the
same bag: every topic's messages, bytes and log times.
"""

import json

import numpy as np
import pytest

from quad_common.config import load_vehicle
from quad_common.conversions import odometry_from_msg, stamp_to_ns

from quad_sim.bag import open_bag
from quad_sim.engine.offline import OfflineRun
from quad_sim.scenario import load_scenario

from system_helpers import largest_engine_difference, run_scenario

DURATION_S = 6.0
#: airdrop: a mass step at 10 s would be outside 6 s; `rectangle` has a trajectory
#: and a drop inside the window is not needed: constant_mass covers take-off from
#: the ground, m-hat adaptation and the pose step.
SCENARIO = 'constant_mass'


def odometry_messages(bag_dir, topic='/quad/odom'):
    bag = open_bag(bag_dir)
    return [(m.data, m.deserialize()) for m in bag.messages(topics=[topic])]


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    """Three multi-process runs: the nodes forked from run_scenario's fork server (the
    default); every node's clock on /clock (QUAD_CLOCK_TOPIC=1, as before the clocks
    followed the ticks); every node a process started afresh (QUAD_FORKSERVER=0)."""
    bags = []
    for i, env in enumerate(({}, {'QUAD_CLOCK_TOPIC': '1'}, {'QUAD_FORKSERVER': '0'})):
        out = tmp_path_factory.mktemp(f'run{i}')
        result = run_scenario(out, SCENARIO, '--duration', str(DURATION_S), '--no-report',
                              env=env)
        assert result.returncode == 0, f'{result.stdout}\n{result.stderr}'
        # The fork server says so when it fails and the nodes start afresh.
        assert 'started afresh' not in result.stdout
        bags.append(out / 'bag')
    return bags


@pytest.fixture(scope='module')
def composed_bag(tmp_path_factory):
    out = tmp_path_factory.mktemp('composed')
    result = run_scenario(out, SCENARIO, '--duration', str(DURATION_S), '--no-report',
                          '--compose')
    assert result.returncode == 0, f'{result.stdout}\n{result.stderr}'
    assert 'in one process (node_container)' in result.stdout
    summaries = json.loads((out / 'summaries.json').read_text())
    assert sorted(summaries) == sorted(['bag_recorder', 'quad_sim', 'mass_estimator',
                                        'position_controller', 'attitude_controller',
                                        'scenario_player'])
    assert summaries['quad_sim']['ticks'] == round(DURATION_S / 0.002)
    assert summaries['bag_recorder']['lost_messages'] == 0
    return out / 'bag'


def every_topic(bag_dir):
    """topic -> [(log time ns, bytes)] of every message in the bag."""
    out = {}
    for message in open_bag(bag_dir).messages():
        out.setdefault(message.topic, []).append((message.log_time_ns, bytes(message.data)))
    return out


def assert_same_bag(first, second):
    """Every topic of the two bags has the same messages: bytes and log times."""
    assert sorted(first) == sorted(second)
    for topic, messages in second.items():
        assert first[topic] == messages, topic


def test_the_composed_run_records_the_multi_process_run_s_bag(bags, composed_bag):
    separate, composed = every_topic(bags[0]), every_topic(composed_bag)
    for topic, period_s in (('/quad/odom', 0.002), ('/quad/wrench_cmd', 0.002),
                            ('/quad/mass_estimate', 0.01)):
        assert len(separate[topic]) == round(DURATION_S / period_s) + 1
    assert_same_bag(composed, separate)


def test_a_composed_pid_run_flies_the_offline_engine_s_floats(tmp_path):
    """pid: the position controller waits for no estimate, so its first tick shows
    whether the player's setpoint was in before tick 0 (the composed settle is short)."""
    result = run_scenario(tmp_path, SCENARIO, '--controller', 'pid', '--duration',
                          str(DURATION_S), '--no-report', '--no-fail-on-criteria', '--compose')
    assert result.returncode == 0, f'{result.stdout}\n{result.stderr}'
    assert largest_engine_difference(tmp_path / 'bag', SCENARIO, 'pid', DURATION_S) <= 1e-9


@pytest.fixture(scope='module')
def two_runs(bags):
    return [odometry_messages(bag) for bag in bags[:2]]


def test_under_ideal_conditions_the_odometry_is_the_truth_byte_for_byte(bags, two_runs):
    truth = odometry_messages(bags[0], '/quad/ground_truth/odom')
    assert [data for data, _ in truth] == [data for data, _ in two_runs[0]]


def test_two_lockstep_runs_record_identical_odometry(two_runs):
    first, second = two_runs
    assert len(first) == len(second) == round(DURATION_S / 0.002) + 1
    assert [data for data, _ in first] == [data for data, _ in second]


def test_clocks_on_their_ticks_or_on_the_clock_topic_record_the_same_bag(bags):
    """Whether a node's clock follows its ticks or /clock changes no message."""
    assert_same_bag(every_topic(bags[0]), every_topic(bags[1]))


def test_nodes_forked_or_started_afresh_record_the_same_bag(bags):
    """The fork server (quad_sim.forkserver) saves the imports and changes no message."""
    assert_same_bag(every_topic(bags[0]), every_topic(bags[2]))


@pytest.mark.parametrize('controller_set', ['fo_ib'])
def test_offline_engine_equals_the_lockstep_run(two_runs, controller_set):
    trajectory = OfflineRun(load_scenario(SCENARIO, load_vehicle()), controller_set,
                            duration_s=DURATION_S).run()
    recorded = two_runs[0]
    stamps = np.array([stamp_to_ns(msg.header.stamp) for _, msg in recorded]) * 1e-9
    np.testing.assert_allclose(stamps, trajectory.time_s, rtol=0, atol=1e-12)
    position = np.array([odometry_from_msg(msg)[0] for _, msg in recorded])
    quaternion = np.array([odometry_from_msg(msg)[1] for _, msg in recorded])
    assert np.abs(position - trajectory.position_m).max() <= 1e-9
    # The vehicle really flew: it left the ground and reached the setpoint region.
    assert position[-1, 2] > 0.9
    sign = np.sign(np.sum(quaternion * trajectory.quaternion_xyzw, axis=1))[:, None]
    assert np.abs(quaternion - sign * trajectory.quaternion_xyzw).max() <= 1e-9


#: The PID baseline over each scenario's first events (the fo_ib set's are
#: test_scenarios.py's runs); its criteria are not the point here.
PID_S = {'constant_mass': 6.0, 'airdrop': 12.0, 'spraying': 12.0, 'disturbance': 12.0,
         'rectangle': 14.0, 'spiral': 10.0}


@pytest.mark.parametrize('name', sorted(PID_S))
def test_the_pid_baseline_flies_the_offline_engine_s_floats(name, tmp_path):
    result = run_scenario(tmp_path, name, '--controller', 'pid', '--duration',
                          str(PID_S[name]), '--no-report', '--no-fail-on-criteria')
    assert result.returncode == 0, f'{result.stdout}\n{result.stderr}'
    assert largest_engine_difference(tmp_path / 'bag', name, 'pid', PID_S[name]) <= 1e-9
