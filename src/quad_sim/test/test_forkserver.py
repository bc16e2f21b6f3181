"""quad_sim.forkserver: node processes forked from a pre-imported parent, as real processes."""

import functools
import io
import signal
import subprocess
import sys
import time

import pytest

from quad_common import topics
from quad_common.isolation import RosTestHarness, start_node, stop_with_parent
from quad_sim import forkserver
from quad_sim.forkserver import ForkServer, ForkServerError, NodeLauncher


@pytest.fixture(scope='module')
def server():
    server = ForkServer()
    server.wait_ready()
    yield server
    server.close()


def test_a_forked_node_is_a_node_process_on_its_run_s_domain(lease, server, tmp_path):
    """Its own pid, log, environment (the lease's domain: a harness there sees it) and
    exit code; SIGINT stops it as it stops a node started afresh, summary printed."""
    node = start_node(lease, 'fo_attitude_controller', 'attitude_controller_node', tmp_path,
                      params={'controller': 'pid'}, spawn=server.start)
    harness = RosTestHarness(lease.domain_id, 'fork_watcher')
    try:
        assert harness.spin_until(lambda: harness.node.count_publishers(
            topics.absolute(topics.WRENCH_CMD)) == 1, 30.0), node.log()
        assert node.process.poll() is None
    finally:
        harness.close()
        code = node.stop()
    assert code == 0, node.log()
    log = node.log()
    assert 'pid attitude control at 500 Hz' in log
    assert 'QUAD_SUMMARY' in log            # printed and flushed before the child's _exit


def test_exit_codes_are_those_of_a_process_started_afresh(lease, server, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/quad/attitude_controller:\n  ros__parameters:\n'
                   '    fopid.roll_angle.lambda: 2.5\n')
    for spawn in (server.start, None):
        node = start_node(lease, 'fo_attitude_controller', 'attitude_controller_node',
                          tmp_path, args=['--ros-args', '--params-file', str(bad)],
                          spawn=spawn)
        assert node.process.wait(30) == 2, node.log()
        assert 'roll_angle.lambda' in node.log() and '2.5' in node.log()


def test_a_killed_child_reports_the_signal_and_wait_times_out_like_popen(lease, server,
                                                                         tmp_path):
    node = start_node(lease, 'quad_sim', 'scenario_player', tmp_path,
                      params={'scenario': 'constant_mass', 'match_timeout_s': 60.0},
                      spawn=server.start)
    with pytest.raises(subprocess.TimeoutExpired):
        node.process.wait(0.3)
    node.process.kill()
    assert node.process.wait(10) == -signal.SIGKILL


def test_an_unknown_console_script_is_refused(server, tmp_path):
    with pytest.raises(ForkServerError, match="no console script 'rm_rf'"):
        server.start(['/bin/rm_rf'], {}, tmp_path / 'x.log')


def test_children_die_with_the_server(lease, tmp_path):
    """PR_SET_PDEATHSIG: a run killed with SIGKILL leaves no node flying."""
    server = ForkServer()
    node = start_node(lease, 'quad_sim', 'scenario_player', tmp_path,
                      params={'scenario': 'constant_mass', 'match_timeout_s': 60.0},
                      spawn=server.start)
    assert node.process.poll() is None
    server._process.kill()
    assert node.process.wait(10) == -signal.SIGTERM
    server.close()


def test_a_child_whose_parent_died_before_it_armed_the_signal_ends_itself():
    """The race of a server killed right after a fork: the child ends, not flies on."""
    # Told a parent pid that is not its parent's, as if the real one had died already.
    child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(30)'],
                             preexec_fn=functools.partial(stop_with_parent, 1))
    assert child.wait(10) == -signal.SIGTERM


def test_an_orphan_counts_as_ended_once_it_is_a_zombie():
    """After the server's death its children are init's to reap, seconds later here."""
    child = subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(30)'])
    try:
        assert not forkserver._ended(child.pid)
        child.kill()
        deadline = time.monotonic() + 10
        while not forkserver._ended(child.pid):     # a zombie until reaped below
            assert time.monotonic() < deadline
            time.sleep(0.01)
        assert child.poll() == -signal.SIGKILL      # it was still there to reap
        assert forkserver._ended(child.pid)         # and now it is gone
    finally:
        child.kill()
        child.wait()


def test_the_launcher_starts_afresh_when_told_or_when_the_server_fails(lease, tmp_path,
                                                                      monkeypatch):
    monkeypatch.setenv(forkserver.ENABLE_ENV, '0')
    with NodeLauncher(io.StringIO()) as launcher:
        assert not launcher.forking
        node = start_node(lease, 'quad_sim', 'bag_info', tmp_path, args=['--help'],
                          spawn=launcher.spawn)
        assert isinstance(node.process, subprocess.Popen) and node.process.wait(30) == 0
    monkeypatch.delenv(forkserver.ENABLE_ENV)
    stream = io.StringIO()
    with NodeLauncher(stream) as launcher:
        assert launcher.forking
        launcher._server._process.kill()        # gone before it forked anything
        node = start_node(lease, 'quad_sim', 'bag_info', tmp_path, args=['--help'],
                          spawn=launcher.spawn)
        assert node.process.wait(30) == 0 and not launcher.forking
    assert 'node processes are started afresh' in stream.getvalue()
    assert 'usage' in node.log().lower()


def test_run_scenario_hands_the_orchestrator_a_running_fork_server(monkeypatch):
    """The entry point starts the launcher first (its server imports while the
    orchestrator does) and hands it on."""
    import sys
    from quad_sim import orchestrator, run_scenario
    seen = {}

    def fake_main(argv, launcher):
        seen['forking'] = launcher.forking
        seen['server'] = launcher._server._process.poll()
        return 0
    monkeypatch.setattr(orchestrator, 'main', fake_main)
    monkeypatch.setattr(sys, 'argv', ['run_scenario', 'constant_mass'])
    assert run_scenario.main() == 0
    assert seen == {'forking': True, 'server': None}
