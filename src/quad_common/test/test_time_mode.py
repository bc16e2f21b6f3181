"""The time mode check: a node commands only in the simulator's mode, decided before flight."""

import pytest

from quad_common.time_mode import MODES, ModeState, TimeModeCheck, refusal_line


def test_nothing_heard_means_not_commanding():
    check = TimeModeCheck('attitude_controller', 'lockstep')
    assert check.state is ModeState.UNKNOWN
    assert not check.commanding
    assert 'no simulator has announced its time mode' in check.waiting_line('/quad/odom')


@pytest.mark.parametrize('mode', MODES)
def test_the_same_mode_commands_and_says_so_once(mode):
    check = TimeModeCheck('position_controller', mode)
    level, line = check.announce(mode)
    assert check.commanding and level == 'info' and f'runs in {mode} mode' in line
    assert check.announce(mode) == ('', '')
    assert check.refusals == 0


def test_the_other_mode_is_refused_with_the_node_and_the_fix():
    check = TimeModeCheck('attitude_controller', 'lockstep')
    level, line = check.announce('realtime')
    assert level == 'error' and not check.commanding
    assert check.state is ModeState.MISMATCHED and check.refusals == 1
    assert line == refusal_line('attitude_controller', 'lockstep', 'realtime')
    assert 'attitude_controller refuses to command' in line
    assert '`--ros-args -p mode:=realtime`' in line
    # Said once, not on every repetition of the latched sample.
    assert check.announce('realtime') == ('', '')
    assert check.refusals == 1


def test_a_simulator_restarted_in_the_right_mode_is_followed():
    check = TimeModeCheck('mass_estimator', 'realtime')
    check.announce('lockstep')
    level, _ = check.announce('realtime')
    assert level == 'info' and check.commanding


def test_once_commanding_a_contradiction_is_logged_and_ignored():
    """Stopping the controllers of a flying vehicle is worse than the mismatch."""
    check = TimeModeCheck('position_controller', 'lockstep')
    check.announce('lockstep')
    level, line = check.announce('realtime')
    assert level == 'warning' and 'ignored' in line
    assert check.commanding and check.refusals == 0


@pytest.mark.parametrize('data', ['', 'LOCKSTEP', 'real time', 'lockstep\n'])
def test_a_malformed_announcement_is_refused_and_changes_nothing(data):
    check = TimeModeCheck('attitude_controller', 'lockstep')
    with pytest.raises(ValueError, match='not one of lockstep, realtime'):
        check.announce(data)
    assert check.state is ModeState.UNKNOWN


def test_an_unknown_own_mode_is_a_programming_error():
    with pytest.raises(ValueError, match='mode must be one of'):
        TimeModeCheck('x', 'fast')
