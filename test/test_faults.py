"""Faults end a run clearly and lose nothing already recorded; bad config fails first.

The documented outcomes (``run_scenario``'s module docstring):

- a node that dies (SIGKILL) or stops answering (SIGSTOP) ends the run with
  exit 1, a message naming it with its last log lines, and a readable bag;
- with ``--restart-on-failure`` the controllers and the estimator are
  restarted and the vehicle flies on; the simulator and the recorder are
  never restarted;
- the scenario player dying after its program was delivered (lockstep) is
  not a failure;
- a killed recorder leaves a bag that ``bag_info --recover`` reads up to its
  last complete chunk;
- a configuration error stops ``run_scenario`` with exit 2, naming file, key
  and problem, before any node is started.
"""

import re
import shutil
import signal
import subprocess
import time

import numpy as np
import pytest
import yaml

from quad_common.config import config_dir, load_schedule
from quad_common.isolation import find_executable

from quad_sim.bag import open_bag

from system_helpers import (kill, load_summaries, node_pid, odometry_positions, pid_alive,
                            run_scenario, start_run_scenario, wait_for_count,
                            wait_until_ticking)

SCHEDULE = load_schedule()
#: constant_mass flies to this point (config/scenarios/constant_mass.yaml).
SETPOINT_M = np.array([1.0, 1.0, 1.0])


def _fly_and_signal(out_dir, node, signum, *args, after_s=1.0, timeout_s=180.0):
    """Start constant_mass, signal ``node`` ``after_s`` after tick 0; (exit code, run log)."""
    run = start_run_scenario(out_dir, 'constant_mass', '--no-report', *args)
    try:
        wait_until_ticking(out_dir)
        time.sleep(after_s)
        pid = node_pid(out_dir, node)
        kill(pid, signum)
        code = run.wait(timeout_s)
    finally:
        if run.poll() is None:
            run.kill()
    return code, (out_dir / 'run.log').read_text(errors='replace'), pid


def _assert_bag_closed_and_readable(bag_dir, min_odometry):
    # Opened strictly: the recorder was stopped cleanly after the failure.
    bag = open_bag(bag_dir)
    assert not bag.recovered
    odom = bag.topics['/quad/odom'].message_count
    assert odom >= min_odometry
    assert sum(1 for _ in bag.messages(topics=['/quad/odom'])) == odom
    return bag


@pytest.mark.parametrize('node', ['quad_sim', 'mass_estimator', 'position_controller',
                                  'attitude_controller'])
def test_killed_node_ends_the_run_naming_it(node, tmp_path):
    code, log, _ = _fly_and_signal(tmp_path, node, signal.SIGKILL, '--duration', '60')
    assert code == 1, log
    assert f'run failed: node {node} exited with code -9' in log
    # Its last log lines are shown (the start-up lines of a node that flew 1 s).
    own_log = (tmp_path / 'logs' / f'{node}.log').read_text().strip().splitlines()
    assert own_log[-1].strip() in log
    _assert_bag_closed_and_readable(tmp_path / 'bag', min_odometry=50)


def test_stopped_node_is_found_silent_and_ends_the_run(tmp_path):
    # SIGSTOP: alive, but answers nothing. The position controller publishes
    # every 5th tick only; the attitude controller, which waits for it, still
    # answers each tick after its deadline and must not be the one blamed.
    code, log, pid = _fly_and_signal(tmp_path, 'position_controller', signal.SIGSTOP,
                                     '--duration', '60', '--silence-timeout', '5')
    assert code == 1, log
    assert ('run failed: node position_controller stopped answering (nothing on '
            '/quad/disturbance_estimate for') in log
    assert not pid_alive(pid)               # the orchestrator killed the stopped process
    _assert_bag_closed_and_readable(tmp_path / 'bag', min_odometry=50)


def test_killed_recorder_ends_the_run_and_bag_info_recovers_the_bag(tmp_path):
    code, log, _ = _fly_and_signal(tmp_path, 'bag_recorder', signal.SIGKILL,
                                   '--duration', '60', after_s=3.0)
    assert code == 1, log
    assert 'run failed: node bag_recorder exited with code -9' in log
    assert f'bag_info --recover {tmp_path / "bag"}' in log
    bag_info = str(find_executable('quad_sim', 'bag_info'))
    # Read strictly, the truncated bag is refused with the reason and the way out.
    strict = subprocess.run([bag_info, str(tmp_path / 'bag')], capture_output=True, text=True,
                            timeout=60)
    assert strict.returncode == 1
    assert 'truncated' in strict.stderr and '--recover' in strict.stderr
    recovered = subprocess.run([bag_info, '--recover', str(tmp_path / 'bag')],
                               capture_output=True, text=True, timeout=60)
    assert recovered.returncode == 0, recovered.stderr
    assert 'recovered damaged bag file' in recovered.stderr
    bag = open_bag(tmp_path / 'bag', recover=True)
    assert bag.recovered
    odom = bag.topics['/quad/odom'].message_count
    # Three wall seconds of flight are more than one chunk: something was kept.
    assert odom > 100
    assert f'Topic: /quad/odom | Type: nav_msgs/msg/Odometry | Count: {odom} |' in \
        recovered.stdout
    # What was kept is whole: no chunk skipped, every tick decodable, from tick 0, and
    # consecutive except for the ticks DDS lost before they reached the recorder.
    # Reliable delivery holds only within the publisher's keep-last history (5,000
    # ticks, 1.3 s of wall time at 3-4x real time): a recorder descheduled for longer
    # on a busy machine never gets what was pushed out, and its bag has a gap in the
    # middle. DDS reports those as lost and the recorder logs each report at once, so
    # a gap it did not report (a chunk lost by the writer or by recovery) still fails.
    assert not [p for r in bag.recovery for p in r.problems if p.startswith('skipped')]
    stamps = odometry_positions(tmp_path / 'bag', recover=True)[:, 0]
    assert stamps[0] == 0.0
    steps = np.diff(stamps) / SCHEDULE.tick_period_s
    assert np.allclose(steps, np.round(steps)) and steps.min() > 0.5, stamps
    missing = int(np.round(steps).sum()) - steps.size
    recorder_log = (tmp_path / 'logs' / 'bag_recorder.log').read_text()
    reported = sum(int(n) for n in re.findall(
        r'(\d+) messages on /quad/odom never reached the recorder', recorder_log))
    assert missing <= reported, (missing, recorder_log)


def test_restart_on_failure_restarts_each_controller_and_the_vehicle_flies_on(tmp_path):
    """Kill the position controller, the estimator, stop the attitude controller, kill the player.

    The scenario player is not restarted, and its death after it delivered
    the program (lockstep: before tick 0) is not a failure, with or without
    ``--restart-on-failure``.

    A restarted process used to receive nothing over Fast DDS shared memory
    now and then after its predecessor was killed (Fast DDS 2.14, these
    wheels; eProsima/Fast-DDS#5053): it took the dead process's participant
    id and, with it, its shared-memory port. Each restart now has an id of
    its own (``quad_common.isolation.restart_profile``; checked below). Should
    a restart still hear nothing, the orchestrator finds it silent and
    restarts it again, which is the recovery this test requires; so a node
    may have been restarted more than once, and a position controller
    restarted again after the player died has no setpoint to fly to (it
    holds where it is).
    """
    duration_s = 8.0
    run = start_run_scenario(tmp_path, 'constant_mass', '--no-report', '--duration',
                             str(duration_s), '--restart-on-failure', '--silence-timeout', '4')
    log_path = tmp_path / 'run.log'
    faults = [('position_controller', signal.SIGKILL), ('mass_estimator', signal.SIGKILL),
              ('attitude_controller', signal.SIGSTOP)]
    try:
        wait_until_ticking(tmp_path)
        time.sleep(1.0)
        for count, (node, signum) in enumerate(faults, start=1):
            kill(node_pid(tmp_path, node), signum)
            assert wait_for_count(log_path, '; restarted (1 of at most 3)', count, 60.0), \
                log_path.read_text()
            # Let the restarted node rejoin and the simulator fly on a little.
            time.sleep(2.0)
        kill(node_pid(tmp_path, 'scenario_player'), signal.SIGKILL)
        code = run.wait(300)
    finally:
        if run.poll() is None:
            run.kill()
    log = log_path.read_text()
    assert code == 0, log
    assert 'node position_controller exited with code -9' in log
    assert 'node mass_estimator exited with code -9' in log
    assert 'node attitude_controller stopped answering (nothing on /quad/wrench_cmd' in log
    restarts = {}
    counters = load_summaries(tmp_path)
    for node, _ in faults:
        restarts[node] = counters[node]['restarts']
        assert 1 <= restarts[node] <= 3, counters[node]
        assert f'WARNING: {node}: was restarted {restarts[node]} time' in log, log
        last = (tmp_path / 'logs' / f'{node}.restart-{restarts[node]}.log').read_text()
        assert 'QUAD_SUMMARY' in last                       # it ran to the end of the run
    # Every restart took a Fast DDS participant id of its own.
    ids = [re.search(r'<participantID>(\d+)</participantID>', path.read_text()).group(1)
           for path in sorted((tmp_path / 'logs').glob('*.restart-*.fastdds.xml'))]
    assert len(ids) == sum(restarts.values()) and len(set(ids)) == len(ids), ids
    assert 'note: scenario_player exited with code -9' in log
    # Before it died, the player sent the restarted position controller its setpoint again.
    assert 'new subscriber on /quad/setpoint/pose: sent its 1 stamped setpoints again' in \
        (tmp_path / 'logs' / 'scenario_player.log').read_text()
    flew_to_setpoint = restarts['position_controller'] == 1
    if flew_to_setpoint:
        assert counters['position_controller']['setpoints_applied'] == 1

    ticks = round(duration_s / SCHEDULE.tick_period_s)
    bag = _assert_bag_closed_and_readable(tmp_path / 'bag', min_odometry=ticks + 1)
    # The simulator never stopped: every tick was flown and recorded (the
    # commands of the ticks the dead controllers missed were held, not sent).
    for topic in ('/clock', '/quad/odom'):
        assert bag.topics[topic].message_count == ticks + 1, topic
    assert bag.topics['/quad/wrench_cmd'].message_count < ticks + 1
    positions = odometry_positions(tmp_path / 'bag')
    t, xyz = positions[:, 0], positions[:, 1:]
    # The vehicle recovered: back at its setpoint at the end, and it never fell
    # after its climb (the restarted estimator starts from the last estimate);
    # or, with the position controller restarted after the player died (above),
    # it holds its altitude in the air.
    late = xyz[t >= 2.0, 2]
    if flew_to_setpoint:
        assert np.linalg.norm(xyz[-1] - SETPOINT_M) < 0.05, xyz[-1]
        assert late.min() > 0.94, late.min()    # 0.9500 m with the shipped gains
    else:
        assert late.min() > 0.1 and late.max() - late.min() < 0.1, (late.min(), late.max())


# -- configuration errors ---------------------------------------------------

def _config_copy(tmp_path):
    copy = tmp_path / 'config'
    shutil.copytree(config_dir(), copy)
    return copy


def _edit(path, old, new):
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))


def _malformed_yaml(config):
    path = config / 'fo_ib.yaml'
    path.write_text(path.read_text() + '\n/quad/mass_estimator: [unclosed\n')
    return path, '', 'not valid YAML'


def _set_gain(path, key, value):
    """``key: value`` in the attitude section: replaced where the file lists it, else added."""
    text = path.read_text()
    line = re.compile(rf'^(\s*){re.escape(key)}: .*$', re.MULTILINE)
    if line.search(text):
        path.write_text(line.sub(rf'\g<1>{key}: {value}', text, count=1))
    else:
        _edit(path, 'controller: fopid', f'controller: fopid\n    {key}: {value}')


def _invalid_value(config):
    path = config / 'fo_ib.yaml'
    _set_gain(path, 'fopid.roll_angle.kp', '-3.0')
    return (f'{path} [/quad/attitude_controller]', 'fopid.roll_angle.kp',
            'is -3.0; must be in [0, inf)')


def _duplicate_key(config):
    path = config / 'fo_ib.yaml'
    _set_gain(path, 'fopid.roll_angle.kp', '9.0')
    _edit(path, 'controller: fopid', 'controller: fopid\n    fopid.roll_angle.kp: 1.0')
    return path, '', "found the key 'fopid.roll_angle.kp' twice (lines "


def _unknown_parameter(config):
    path = config / 'fo_ib.yaml'
    _edit(path, 'controller: fopid', 'controller: fopid\n    fopid.roll_angle.kpp: 1.0')
    return f'{path} [/quad/attitude_controller]', 'fopid.roll_angle.kpp', 'unknown parameter'


def _missing_vehicle_key(config):
    path = config / 'vehicle.yaml'
    text = path.read_text()
    path.write_text('\n'.join(line for line in text.splitlines()
                              if not line.lstrip().startswith('arm_length_m:')) + '\n')
    return path, 'vehicle.arm_length_m', 'missing required key'


@pytest.mark.parametrize('break_config', [_malformed_yaml, _invalid_value, _duplicate_key,
                                          _unknown_parameter, _missing_vehicle_key])
def test_configuration_error_fails_before_any_node_starts(break_config, tmp_path):
    config = _config_copy(tmp_path)
    source, key, problem = break_config(config)
    out = tmp_path / 'out'
    result = run_scenario(out, 'constant_mass', '--duration', '1',
                          env={'QUAD_CONFIG_DIR': str(config)})
    assert result.returncode == 2, result.stderr
    message = result.stderr.strip().splitlines()
    assert message[0].startswith(f'run_scenario: configuration error: {source}: {key}'), \
        result.stderr
    assert problem in result.stderr
    assert 'Traceback' not in result.stderr
    assert not out.exists()          # no bag, no logs: no node was started


def test_scenario_typo_names_the_file_and_key(tmp_path):
    source = yaml.safe_load((config_dir() / 'scenarios' / 'airdrop.yaml').read_text())
    source['scenario']['airdorps'] = source['scenario'].pop('airdrops')
    path = tmp_path / 'typo.yaml'
    path.write_text(yaml.safe_dump(source))
    result = run_scenario(tmp_path / 'out', str(path), '--duration', '1')
    assert result.returncode == 2
    assert f'{path}: scenario.airdorps: unknown key' in result.stderr
    assert not (tmp_path / 'out').exists()      # nothing started


def test_unknown_scenario_lists_the_available_ones(tmp_path):
    result = run_scenario(tmp_path / 'out', 'airdorp', '--duration', '1')
    assert result.returncode == 2
    assert "no such scenario 'airdorp'" in result.stderr and 'airdrop' in result.stderr
    assert not (tmp_path / 'out').exists()


def test_silence_timeout_shorter_than_the_deadline_is_refused(tmp_path):
    result = run_scenario(tmp_path / 'out', 'constant_mass', '--silence-timeout', '1')
    assert result.returncode == 2
    assert ('--silence-timeout: 1 s must exceed schedule.deadline_timeout_s (2 s)'
            in result.stderr)
    assert not (tmp_path / 'out').exists()
