"""The command line by hand: ``--help`` of every executable, ``scripts/ros2run``'s wrong names.

A node executable's ``--help`` builds the node in an isolated ROS context
(its own leased domain, discovery off) to list what it declares: the test
watches the domain it was started in and requires that no node of it ever
appears there, after checking that a node started normally does appear.
"""

import os
import pty
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest

from quad_common.isolation import RosTestHarness, find_executable

ROOT = Path(__file__).resolve().parents[1]
ROS2RUN = ROOT / 'scripts' / 'ros2run'

#: Node executables -> (node name, parameters their --help must list as "name  type, default").
NODE_EXECUTABLES = {
    ('quad_sim', 'quad_sim_node'): (
        'quad_sim', {'mode': 'string, default "lockstep", one of: lockstep, realtime',
                     'failsafe.missed_ticks': 'integer, default 5, range [1, 1e+06]',
                     'limits.max_flow_rate_kg_s': 'double, default 5.0, range [0, 1000]'}),
    ('fo_attitude_controller', 'attitude_controller_node'): (
        'attitude_controller', {'mode': 'string, default "lockstep"',
                                'setpoint_timeout_s': 'double, default 0.5, range [0, 60]',
                                'nominal_mass_kg': 'double, default 25.0',
                                'fopid.roll_angle.kp': 'double, default'}),
    ('ib_position_controller', 'position_controller_node'): (
        'position_controller', {'controller': 'string, default "ib", one of: ib, pid',
                                'flight_box.max_z_m': 'double, default 30.0'}),
    ('mass_estimator', 'mass_estimator_node'): (
        'mass_estimator', {'method': 'string, default "lyapunov", one of: lyapunov, kalman',
                           'initial_mass_kg': 'double, default 9.0'}),
    ('quad_sim', 'scenario_player'): (
        'scenario_player', {'scenario': 'string, default ""',
                            'match_timeout_s': 'double, default 30.0, range [0.1, 3600]'}),
}
#: Executables with an argparse command line (their --help is argparse's).
ARGPARSE_EXECUTABLES = ('run_scenario', 'bag_info', 'bag_report', 'bag_replay', 'tune_gains',
                        'bag_record', 'make_paper')


@pytest.fixture
def observer(lease):
    harness = RosTestHarness(lease.domain_id, 'cli_test_observer', namespace=None)
    yield harness
    harness.close()


def _graph_nodes(observer) -> set:
    return {name for name, _ in observer.node.get_node_names_and_namespaces()} - {
        'cli_test_observer'}


def _run_watching(observer, lease, command, timeout_s=60.0):
    """Run ``command`` on the lease's domain; its result and every node seen meanwhile."""
    seen = set()
    process = subprocess.Popen(command, env=lease.env(), stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True)
    deadline = time.monotonic() + timeout_s
    while process.poll() is None and time.monotonic() < deadline:
        seen |= _graph_nodes(observer)
        observer.executor.spin_once(timeout_sec=0.02)
    out, err = process.communicate(timeout=5)
    observer.spin_for(0.5)        # discovery traffic still in flight
    return process.returncode, out, err, seen | _graph_nodes(observer)


def test_a_node_run_without_help_is_seen_and_prints_both_summary_lines(lease, observer):
    """Control of the graph check below; at exit a node not on a terminal prints both lines."""
    exe = find_executable('fo_attitude_controller', 'attitude_controller_node')
    process = subprocess.Popen([str(exe)], env=lease.env(), stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True)
    try:
        assert observer.spin_until(lambda: 'attitude_controller' in _graph_nodes(observer), 60)
    finally:
        process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=30)
    assert process.returncode == 0, err
    lines = out.splitlines()
    human = [i for i, line in enumerate(lines) if line.startswith('attitude_controller: ')]
    marker = [i for i, line in enumerate(lines) if line.startswith('QUAD_SUMMARY {')]
    assert len(human) == len(marker) == 1 and human[0] < marker[0], out
    assert lines[human[0]].startswith('attitude_controller: 0 ticks, 0 missed deadlines, '
                                      '0 rejected messages, 0 core faults')
    assert lines[human[0]].endswith(' (lockstep)')


def test_on_a_terminal_a_node_prints_the_human_summary_only(lease, observer):
    exe = find_executable('fo_attitude_controller', 'attitude_controller_node')
    controller, terminal = pty.openpty()
    process = subprocess.Popen([str(exe)], env=lease.env(), stdout=terminal,
                               stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL)
    os.close(terminal)
    try:
        assert observer.spin_until(lambda: 'attitude_controller' in _graph_nodes(observer), 30)
        process.send_signal(signal.SIGINT)
        assert process.wait(30) == 0
    finally:
        if process.poll() is None:
            process.kill()
    text = b''
    while True:
        try:
            chunk = os.read(controller, 4096)
        except OSError:             # EIO: the node closed its side
            break
        if not chunk:
            break
        text += chunk
    os.close(controller)
    text = text.decode(errors='replace')
    assert re.search(r'^attitude_controller: 0 ticks, 0 missed deadlines, 0 rejected '
                     r'messages, 0 core faults', text, re.M), text
    assert 'QUAD_SUMMARY' not in text


@pytest.mark.parametrize('package,executable', list(NODE_EXECUTABLES))
@pytest.mark.parametrize('flag', ['--help', '-h'])
def test_node_help_lists_the_declared_parameters_and_starts_no_node(lease, observer, package,
                                                                    executable, flag):
    node_name, parameters = NODE_EXECUTABLES[package, executable]
    code, out, err, seen = _run_watching(
        observer, lease, [str(find_executable(package, executable)), flag])
    assert code == 0, err
    assert seen == set(), seen
    assert out.startswith(f'usage: {executable} [-h] [--ros-args'), out
    assert f'{executable} --ros-args -p NAME:=VALUE' in out
    assert f'{executable} --ros-args --params-file FILE' in out
    assert f'  /quad/{node_name}:\n    ros__parameters:' in out
    about = out.split('\n\n')[1]
    assert about.startswith(f'{executable}: '), about     # the module docstring's summary
    for name, text in parameters.items():
        assert re.search(rf'^  {re.escape(name)}  {re.escape(text)}', out, re.M), name
    listed = re.findall(r'^  ([a-z_][a-z0-9_.]*)  [a-z ]+, default ', out, re.M)
    assert 'use_sim_time' not in listed             # rclpy's own, set from `mode`
    assert len(listed) == len(set(listed)) >= len(parameters)
    assert 'QUAD_SUMMARY' not in out and not err.strip(), err


@pytest.mark.parametrize('executable', ARGPARSE_EXECUTABLES)
def test_argparse_executables_have_help_too(lease, observer, executable):
    code, out, err, seen = _run_watching(
        observer, lease, [str(find_executable('quad_sim', executable)), '--help'])
    assert code == 0, err
    assert out.startswith(f'usage: {executable} '), out
    assert '-h, --help' in out
    assert seen == set() and 'QUAD_SUMMARY' not in out


# -- scripts/ros2run ---------------------------------------------------------------------
def _ros2run(*args):
    return subprocess.run([str(ROS2RUN), *args], capture_output=True, text=True, timeout=60,
                          stdin=subprocess.DEVNULL)


def _listing(stderr: str) -> dict:
    """The "  package: executables" lines of ros2run's message."""
    return {m.group(1): m.group(2).split() for m in re.finditer(
        r'^  ([a-z_]+): (.*)$', stderr, re.M)}


def test_ros2run_wrong_package_lists_the_packages_and_suggests_the_closest():
    result = _ros2run('quadsim', 'run_scenario')
    assert result.returncode == 2 and result.stdout == ''
    lines = result.stderr.splitlines()
    assert lines[0].startswith("ros2run: no package 'quadsim' is built")
    assert lines[1] == 'ros2run: did you mean: scripts/ros2run quad_sim run_scenario'
    listing = _listing(result.stderr)
    installed = {p.parent.name for p in (ROOT / 'install').glob('*/share/*/package.xml')}
    assert set(listing) == installed
    for package, names in listing.items():
        lib = ROOT / 'install' / package / 'lib' / package
        assert names == (sorted(p.name for p in lib.iterdir()) if lib.is_dir() else ['(none)'])
    assert 'run_scenario' in listing['quad_sim']
    assert listing['fo_attitude_controller'] == ['attitude_controller_node']


def test_ros2run_wrong_executable_suggests_the_closest_or_its_package():
    result = _ros2run('quad_sim', 'run_scenarios', '--help')
    assert result.returncode == 2
    lines = result.stderr.splitlines()
    assert lines[0].startswith("ros2run: package 'quad_sim' has no executable 'run_scenarios'")
    assert lines[1] == 'ros2run: did you mean: scripts/ros2run quad_sim run_scenario'
    assert 'run_scenario' in _listing(result.stderr)['quad_sim']
    # An executable of another package: that package is the suggestion.
    result = _ros2run('quad_sim', 'attitude_controller_node')
    assert result.returncode == 2
    assert ('ros2run: did you mean: scripts/ros2run fo_attitude_controller '
            'attitude_controller_node') in result.stderr.splitlines()
    # Nothing close: no suggestion, only the listing.
    result = _ros2run('quad_sim', 'xyzzy')
    assert result.returncode == 2 and 'did you mean' not in result.stderr
    assert 'quad_sim' in _listing(result.stderr)
