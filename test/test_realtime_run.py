"""A whole run in realtime mode: every node on wall-clock timers, with and without SCHED_FIFO.

Lockstep is what the other system tests fly; this is the mode beside real
hardware (docs/design.md section 4). ``--rt-priority`` puts the 500 Hz nodes under
SCHED_FIFO at P and the 100 Hz ones at P - 1, the recorder and the player
stay normal (``run_scenario``'s docstring);
where this user may not, each node says why and flies on, which is checked
instead.
"""

import re
import statistics

import numpy as np

from quad_common.cdr import stamp_ns_of
from quad_sim.bag import open_bag

from system_helpers import odometry_positions, run_scenario


def test_realtime_run_with_rt_priority_flies_and_schedules_each_node_by_its_rate(tmp_path):
    out = tmp_path / 'out'
    result = run_scenario(out, 'constant_mass', '--mode', 'realtime', '--duration', '6',
                          '--rt-priority', '20', '--no-report', timeout_s=180)
    assert result.returncode == 0, result.stdout + result.stderr
    # The progress line counts the wall time since the simulator was first heard
    # (realtime has no /clock; discovery takes a second or two of the 6 s).
    progress = [float(t) for t in re.findall(r'sim +([0-9.]+) / 6 s', result.stdout)]
    assert progress and 2.0 < max(progress) <= 6.0
    expected = {'quad_sim': 20, 'attitude_controller': 20, 'position_controller': 19,
                'mass_estimator': 19}
    for node, priority in expected.items():
        log = (out / 'logs' / f'{node}.log').read_text(errors='replace')
        if 'running under the normal scheduler' in log:
            assert 'CAP_SYS_NICE' in log      # not permitted here: said, and flown on
        else:
            assert f'threads under SCHED_FIFO priority {priority}' in log, log
    for node in ('bag_recorder', 'scenario_player'):
        assert 'SCHED_FIFO' not in (out / 'logs' / f'{node}.log').read_text(errors='replace')
    # Flown, on wall-clock time: the attitude loop commanded at 500 Hz (its
    # stamps; it starts when discovery lets it, there is no start barrier in
    # realtime) and the vehicle left the ground towards the setpoint.
    stamps = [stamp_ns_of(m.data) for m in open_bag(out / 'bag').messages(
        topics=['/quad/wrench_cmd'])]
    assert len(stamps) > 500
    assert 1.8e6 < statistics.median(b - a for a, b in zip(stamps, stamps[1:])) < 2.2e6
    positions = odometry_positions(out / 'bag')
    assert positions[-1, 3] > 0.5
    assert np.all(np.isfinite(positions))


def test_rt_priority_is_refused_in_lockstep(tmp_path):
    result = run_scenario(tmp_path / 'out', 'constant_mass', '--rt-priority', '20')
    assert result.returncode == 2
    assert '--rt-priority applies to --mode realtime only' in result.stderr
    assert not (tmp_path / 'out').exists()
