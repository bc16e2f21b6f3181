"""``run_scenario``'s own logic, without node processes.

- ``--params-file``: merged over the set's file in order, validated like it
  (a bad file names file, node section and key), written as the one file the
  controller nodes read;
- the end of a run: one readable line per node summary, a warning per
  non-zero safety counter, the pass criteria and verdict of the real
  ``report_bag`` (on a synthetic bag), and the exit status they give;
- the progress line and bar.

``fly`` (the processes) is replaced by a stand-in that writes a synthetic
bag; the system tests (``test/``) fly the real thing.
"""

import io
import json

import pytest

from quad_common import topics
from quad_common.config import ConfigError, config_dir, load_schedule, load_vehicle
from quad_common.param_spec import load_node_parameters
from quad_common.summary import summary_line
from quad_sim import orchestrator
from quad_sim.engine.offline import build_controller_set
from quad_sim.orchestrator import (Progress, controller_parameters, command_line_parameters,
                                   safety_warnings)
from quad_sim.scenario import load_scenario
from quad_sim.tuning.output import parameter_file_text

from test_report import FO_IB, SCENARIO_YAML, write_run_bag

VEHICLE = load_vehicle()
SCHEDULE = load_schedule()
SCENARIO = load_scenario('constant_mass', VEHICLE)
ATTITUDE = '/quad/attitude_controller'
SET_FILE = config_dir() / 'fo_ib.yaml'


def gains_file(path, **changes):
    """A ``tune_gains``-style attitude gains file: the set's section with ``changes``."""
    values = load_node_parameters(SET_FILE, ATTITUDE)
    values.update({k.replace('__', '.'): v for k, v in changes.items()})
    path.write_text(parameter_file_text(values, ['attitude_controller_node parameters (fopid)',
                                                 'Use: --params-file <this file>']))
    return path


def command_line(controller_set='fo_ib'):
    return command_line_parameters(SCENARIO, controller_set, 'lockstep', 'lyapunov')


# -- --params-file -----------------------------------------------------------------------
def test_gains_files_merge_over_the_set_in_order_and_the_written_file_is_what_flies(tmp_path):
    first = gains_file(tmp_path / 'a.yaml', fopid__roll_angle__kp=40.0,
                       fopid__pitch_angle__kp=45.0)
    second = tmp_path / 'b.yaml'
    second.write_text(f'{ATTITUDE}:\n  ros__parameters:\n    fopid.roll_angle.kp: 41.5\n')
    merged = controller_parameters('fo_ib', SCENARIO, 'lyapunov', [first, second],
                                   command_line())
    assert merged.sources == (SET_FILE, first, second)
    attitude = merged.nodes['attitude_controller']
    assert attitude['fopid.roll_angle.kp'] == 41.5          # the later file wins
    assert attitude['fopid.pitch_angle.kp'] == 45.0         # from the first
    set_values = load_node_parameters(SET_FILE, ATTITUDE)
    assert attitude['fopid.roll_angle.ki'] == set_values['fopid.roll_angle.ki']   # from the set
    for node in ('position_controller', 'mass_estimator'):    # untouched
        expected = load_node_parameters(SET_FILE, f'/quad/{node}')
        expected.pop('method', None)       # on the estimator's command line (--estimator)
        assert merged.nodes[node] == expected

    written = merged.write(tmp_path / 'params.yaml')
    for node, values in merged.nodes.items():
        assert load_node_parameters(written, f'/quad/{node}') == values
    text = written.read_text()
    assert str(first) in text and str(second) in text
    assert 'method lyapunov' in text and 'nominal_mass_kg 25.0' in text   # said, not set
    # The nodes' code builds from the written file the gains of the merge.
    built = build_controller_set('fo_ib', VEHICLE, SCHEDULE, written, 'lyapunov',
                                 nominal_mass_kg=SCENARIO.initial_mass_kg)
    roll = built.attitude.controller.gains.roll_angle
    assert (roll.kp, roll.ki) == (41.5, set_values['fopid.roll_angle.ki'])


def _error(tmp_path, text, controller_set='fo_ib'):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ConfigError) as caught:
        controller_parameters(controller_set, SCENARIO, 'lyapunov', [path],
                              command_line(controller_set))
    return path, caught.value


@pytest.mark.parametrize('text, section, key, problem', [
    (f'{ATTITUDE}:\n  ros__parameters:\n    fopid.roll_angle.kpp: 1.0\n',
     f' [{ATTITUDE}]', 'fopid.roll_angle.kpp', 'unknown parameter'),
    (f'{ATTITUDE}:\n  ros__parameters:\n    fopid.roll_angle.kp: -3.0\n',
     f' [{ATTITUDE}]', 'fopid.roll_angle.kp', 'is -3.0; must be in [0, inf)'),
    # In range alone, refused beside another value by the gains: the build blames this file.
    (f'{ATTITUDE}:\n  ros__parameters:\n    fopid.fractional.oustaloup_high_rad_s: 1.0e-4\n',
     f' [{ATTITUDE}]', 'fopid.fractional.oustaloup_high_rad_s',
     'is 0.0001; must be > oustaloup_low_rad_s (0.001) (merged over fo_ib.yaml)'),
    (f'{ATTITUDE}:\n  ros__parameters:\n    setpoint_timeout_s: fast\n',
     f' [{ATTITUDE}]', 'setpoint_timeout_s', ''),
    ('/quad/atitude_controller:\n  ros__parameters:\n    controller: fopid\n',
     '', '/quad/atitude_controller', 'no node of the fo_ib set reads this section'),
    ('/quad/mass_estimator:\n  ros__parameters:\n    method: kalman\n',
     ' [/quad/mass_estimator]', 'method', "set by run_scenario on the node's command line "
     '(--estimator)'),
    (f'{ATTITUDE}:\n  ros__parameters:\n    nominal_mass_kg: 20.0\n',
     f' [{ATTITUDE}]', 'nominal_mass_kg', 'command line'),
    (f'{ATTITUDE}: [unclosed\n', '', '', 'not valid YAML'),
    ('- just a list\n', '', '', 'must map node names to sections'),
])
def test_a_bad_params_file_names_file_section_and_key(tmp_path, text, section, key, problem):
    path, error = _error(tmp_path, text)
    assert error.source == f'{path}{section}'
    assert error.key == key
    assert problem in error.problem


def test_pid_set_has_no_estimator_section(tmp_path):
    path, error = _error(tmp_path, '/quad/mass_estimator:\n  ros__parameters:\n'
                         '    lyapunov.gamma: 10.0\n', 'pid')
    assert (error.source, error.key) == (str(path), '/quad/mass_estimator')
    assert 'no node of the pid set' in error.problem


def test_missing_params_file_is_a_configuration_error(tmp_path):
    with pytest.raises(ConfigError, match='no such parameter file'):
        controller_parameters('fo_ib', SCENARIO, 'lyapunov', [tmp_path / 'nope.yaml'])


def _forbid_flying(*args, **kwargs):
    raise AssertionError('a node would have been started')


def test_bad_params_file_exits_2_before_any_node_starts(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(orchestrator, 'fly', _forbid_flying)
    path = tmp_path / 'bad.yaml'
    path.write_text(f'{ATTITUDE}:\n  ros__parameters:\n    fopid.roll_angle.kpp: 1.0\n')
    code = orchestrator.main(['constant_mass', '--params-file', str(path),
                              '--out', str(tmp_path / 'out')])
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith(f'run_scenario: configuration error: {path} [{ATTITUDE}]: '
                          'fopid.roll_angle.kpp: unknown parameter')


def test_params_file_with_compare_is_refused(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(orchestrator, 'fly', _forbid_flying)
    path = gains_file(tmp_path / 'gains.yaml')
    with pytest.raises(SystemExit) as caught:
        orchestrator.main(['airdrop', '--compare', '--params-file', str(path)])
    assert caught.value.code == 2
    assert '--params-file cannot be used with --compare' in capsys.readouterr().err


# -- --conditions -------------------------------------------------------------------------
def test_unknown_conditions_exit_2_naming_them_before_any_node_starts(tmp_path, monkeypatch,
                                                                     capsys):
    monkeypatch.setattr(orchestrator, 'fly', _forbid_flying)
    code = orchestrator.main(['constant_mass', '--conditions', 'realistik',
                              '--out', str(tmp_path / 'out')])
    assert code == 2
    err = capsys.readouterr().err
    assert err.startswith('run_scenario: configuration error: --conditions realistik: ')
    assert 'no such conditions (shipped: ideal, realistic)' in err


def test_a_bad_conditions_file_names_file_and_key(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(orchestrator, 'fly', _forbid_flying)
    path = tmp_path / 'windy.yaml'
    path.write_text('conditions:\n  sensors:\n    position_noise_m: -1.0\n')
    assert orchestrator.main(['constant_mass', '--conditions', str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and 'position_noise_m' in err


def test_the_simulator_gets_the_conditions_a_file_as_an_absolute_path(tmp_path, monkeypatch):
    def sim_params(conditions):
        plans = orchestrator.plan_run(SCENARIO, 'fo_ib', 'lockstep', 1.0, tmp_path / 'bag',
                                      'lyapunov', conditions=conditions)
        (recorder,) = [p for p in plans if p.name == 'bag_recorder']
        (sim,) = [p for p in plans if p.name == 'quad_sim']
        assert f'{topics.GROUND_TRUTH_ODOM}=1' in sim.params['start_barrier.subscribers']
        return sim.params['conditions'], recorder.args[-1]
    assert sim_params('ideal') == ('ideal', 'conditions=ideal')
    assert sim_params('realistic') == ('realistic', 'conditions=realistic')
    path = tmp_path / 'mine.yaml'
    path.write_text((config_dir() / 'conditions' / 'realistic.yaml').read_text())
    monkeypatch.chdir(tmp_path)
    assert sim_params('mine.yaml') == (str(path), 'conditions=mine')

def test_a_known_flow_rate_wires_the_estimator_to_the_player(tmp_path):
    """``known_mass_rate: flow``: the estimator takes /quad/payload/flow, waits for its
    publisher before it reports ready, and the player waits for it as a third subscriber."""
    def plans_of(name, controller_set):
        plans = orchestrator.plan_run(load_scenario(name, VEHICLE), controller_set, 'lockstep',
                                      1.0, tmp_path / 'bag', 'lyapunov')
        return {p.name: p.params for p in plans}
    known = plans_of('spraying_known_rate', 'fo_ib')
    assert known['mass_estimator']['mass_rate_from_flow'] is True
    assert f'{topics.PAYLOAD_FLOW}=1' in known['mass_estimator']['start_barrier.publishers']
    assert known['scenario_player']['subscribers'] == [f'{topics.PAYLOAD_FLOW}=3']
    plain = plans_of('spraying', 'fo_ib')
    assert 'mass_rate_from_flow' not in plain['mass_estimator']
    assert 'subscribers' not in plain['scenario_player']
    pid = plans_of('spraying_known_rate', 'pid')          # no estimator: nothing changes
    assert 'mass_estimator' not in pid and 'subscribers' not in pid['scenario_player']


def test_lockstep_nodes_count_the_player_s_program_in(tmp_path):
    """The position controller reports ready once it has the scenario's setpoints (an
    estimator told the flows, once it has those), so the barrier settles 0.1 s only."""
    def plans_of(name, controller_set='fo_ib', mode='lockstep'):
        plans = orchestrator.plan_run(load_scenario(name, VEHICLE), controller_set, mode,
                                      1.0, tmp_path / 'bag', 'lyapunov')
        return {p.name: p.params for p in plans}
    airdrop = load_scenario('airdrop', VEHICLE)
    poses = sum(isinstance(s, orchestrator.PoseSetpoint) for s in airdrop.program.setpoints)
    assert poses >= 1
    for controller_set in ('fo_ib', 'pid'):
        params = plans_of('airdrop', controller_set)
        assert params['position_controller']['start_barrier.received'] == [
            f'{topics.SETPOINT_POSE}={poses}']
        assert params['quad_sim']['start_barrier.settle_s'] == orchestrator.SETTLE_S == 0.1
    known = plans_of('spraying_known_rate')
    flows = len(load_scenario('spraying_known_rate', VEHICLE).program.flows)
    assert known['mass_estimator']['start_barrier.received'] == [f'{topics.PAYLOAD_FLOW}={flows}']
    assert 'start_barrier.received' not in plans_of('spraying')['mass_estimator']
    # Realtime: the player publishes each setpoint on its time, after tick 0.
    assert 'start_barrier.received' not in plans_of('airdrop', mode='realtime')[
        'position_controller']


def test_report_and_directory_name_the_conditions(synthetic, tmp_path, monkeypatch, capsys):
    scenario, flown = synthetic
    monkeypatch.chdir(tmp_path)
    assert orchestrator.main([str(scenario), '--conditions', 'realistic',
                              '--no-fail-on-criteria']) == 0
    # Ideal keeps runs/<scenario>; other conditions do not overwrite it.
    assert flown == [('fo_ib', orchestrator.Path('runs/synthetic-realistic'))]
    report = json.loads((tmp_path / 'runs/synthetic-realistic/report.json').read_text())
    assert report['conditions']['name'] == 'realistic'
    assert report['conditions']['description'].startswith('RTK GNSS')


# -- the end of a run --------------------------------------------------------------------
SUMMARIES = {
    'bag_recorder': {'node': 'bag_recorder', 'bag': '/x/bag', 'closed': True,
                     'log_time': 'stamp', 'messages': 8113,
                     'topics': {'/clock': 1501, '/quad/payload/drop': 0}, 'wall_s': 4.673,
                     'cpu_s': 0.534},
    'quad_sim': {'node': 'quad_sim', 'mode': 'lockstep', 'ticks': 10000, 'missed_deadlines': 0,
                 'rejected_messages': 3, 'late_events': 0, 'saturated_ticks': 12,
                 'failsafe_activations': 2, 'failsafe_ticks': 150, 'wall_ticking_s': 9.5,
                 'late_inputs': 0, 'sim_time_s': 20.0, 'final_mass_kg': 22.5},
    'position_controller': {'node': 'position_controller', 'mode': 'lockstep', 'ticks': 2001,
                            'missed_deadlines': 1, 'rejected_messages': 0, 'core_faults': 1,
                            'geofence_breaches': 1, 'time_mode_refusals': 0,
                            'setpoints_applied': 1, 'restarts': 1},
    # Without the counters someone else's version of a node may not have.
    'attitude_controller': {'node': 'attitude_controller', 'mode': 'lockstep', 'ticks': 10001,
                            'time_mode_refusals': 4},
    'scenario_player': {'node': 'scenario_player', 'scenario': 'synthetic', 'published': 2,
                        'total': 2, 'resent_setpoints': 0},
}


#: As flown by the stand-in: no missed deadline, so that only the bag decides the verdict.
FLOWN = {**SUMMARIES, 'position_controller': {**SUMMARIES['position_controller'],
                                              'missed_deadlines': 0}}


def test_summary_lines_read_as_sentences_not_json():
    lines = {name: summary_line(name, s) for name, s in SUMMARIES.items()}
    assert lines['quad_sim'] == (
        'quad_sim: 10000 ticks, 0 missed deadlines, 3 rejected messages, 0 late events, '
        'saturated 12 ticks, failsafe 2 activations, failsafe for 150 ticks, ticked for '
        '9.50 s of wall time, 0 late inputs, to sim time 20.00 s, final mass 22.50 kg')
    assert lines['bag_recorder'] == ('bag_recorder: bag closed, 8113 messages, on 1 of 2 '
                                     'topics, 4.67 s of wall time, 0.53 s of CPU')
    assert lines['scenario_player'] == ('scenario_player: published 2 of 2 commands, '
                                        '0 setpoints resent')
    # A counter this module has no words for still reads: count, then its name.
    assert '1 geofence breaches' in lines['position_controller']
    assert summary_line('n', {'new_counter': 7, 'lag_s': 0.25}) == 'n: 7 new counter, lag 0.25 s'
    for line in lines.values():
        assert '{' not in line and '_' not in line.split(': ', 1)[1]


def test_every_non_zero_safety_counter_is_a_warning_with_numbers_and_units(tmp_path):
    warnings = safety_warnings(SUMMARIES, SCHEDULE, tmp_path)
    by_node = {}
    for line in warnings:
        assert line.startswith('WARNING: ')
        by_node.setdefault(line.split(': ')[1], []).append(line)
    sim = ' '.join(by_node['quad_sim'])
    dt = SCHEDULE.tick_period_s
    assert 'the land failsafe took over 2 times' in sim
    assert f'150 ticks ({150 * dt:.3f} s of sim time)' in sim
    assert f'the rotors saturated on 12 ticks ({12 * dt:.3f} s of sim time)' in sim
    assert 'refused 3 invalid messages' in sim
    assert f'see {tmp_path / "quad_sim"}.log' in sim
    assert len(by_node['quad_sim']) == 3        # failsafe ticks said with the activations
    position = ' '.join(by_node['position_controller'])
    assert f'missed 1 deadline: an input it waits for did not come within ' \
           f'{SCHEDULE.deadline_timeout_s:g} s of wall time' in position
    assert 'non-finite value 1 time' in position
    assert 'the vehicle left the flight box 1 time' in position
    assert 'was restarted 1 time' in position
    assert len(by_node['position_controller']) == 4       # time_mode_refusals 0: nothing
    assert by_node['attitude_controller'] == [
        'WARNING: attitude_controller: refused to command 4 times because its time mode '
        "differs from the simulator's (lockstep or realtime); see "
        f'{tmp_path / "attitude_controller"}.log']
    assert 'bag_recorder' not in by_node and 'scenario_player' not in by_node
    clean = {'quad_sim': {**SUMMARIES['quad_sim'], 'rejected_messages': 0, 'saturated_ticks': 0,
                          'failsafe_activations': 0, 'failsafe_ticks': 0}}
    assert safety_warnings(clean, SCHEDULE) == []


def test_messages_the_recorder_never_got_are_a_warning():
    recorder = {**SUMMARIES['bag_recorder'], 'lost_messages': 1117}
    assert safety_warnings({'bag_recorder': recorder}, SCHEDULE) == [
        'WARNING: bag_recorder: 1117 messages never reached it: their publishers dropped them '
        'from their keep-last history before the recorder took them, so the bag has gaps (its '
        'log names the topics)']


@pytest.fixture()
def synthetic(tmp_path, monkeypatch):
    """A scenario file and ``fly`` replaced by writing the synthetic fo_ib bag."""
    scenario = tmp_path / 'synthetic.yaml'
    scenario.write_text(SCENARIO_YAML)
    flown = []

    def fly(scenario_, controller_set, mode, duration_s, out_dir, *args, **kwargs):
        flown.append((controller_set, out_dir))
        out_dir.mkdir(parents=True, exist_ok=True)
        write_run_bag(out_dir / 'bag', FO_IB, scenario)
        return json.loads(json.dumps(FLOWN))

    monkeypatch.setattr(orchestrator, 'fly', fly)
    return scenario, flown


def test_failed_criteria_are_printed_from_the_report_and_exit_3(synthetic, tmp_path, capsys):
    scenario, flown = synthetic
    out = tmp_path / 'out'
    assert orchestrator.main([str(scenario), '--out', str(out)]) == 3
    captured = capsys.readouterr()
    assert flown == [('fo_ib', out)]
    report = json.loads((out / 'report.json').read_text())
    assert report['node_summaries'] == FLOWN
    assert report['verdict'] == 'fail'
    lines = captured.out.splitlines()
    # Each criterion of the report on a line: label, value and bound with units, status.
    labels = {'final_position_error_m': 'final position error',
              'max_altitude_deviation_after_mass_change_m': 'altitude deviation after mass '
              'change', 'mass_estimate_error_ratio': 'mass estimate error',
              'path_rms_error_m': 'path RMS error', 'max_missed_deadlines': 'missed deadlines'}
    assert [c['name'] for c in report['criteria']] == list(labels)
    for c in report['criteria']:
        (line,) = [ln for ln in lines if ln.strip().startswith(labels[c['name']] + ' ')]
        fields = line.split()
        if c['name'] == 'mass_estimate_error_ratio':
            assert f'{100 * c["value"]:.4g} % <= {100 * c["threshold"]:g} %' in ' '.join(fields)
        elif c['name'] == 'max_missed_deadlines':
            assert f'{c["value"]:.0f} <= 0' in ' '.join(fields)
        else:
            assert f'{c["value"]:.4g} m <= {c["threshold"]:g} m' in ' '.join(fields)
        assert c['status'].upper() in fields
    assert '  verdict: FAIL (1 of 5 criteria failed: altitude deviation after mass change)' \
        in lines
    assert any(ln.startswith('  WARNING: quad_sim: the rotors saturated on 12 ticks')
               for ln in lines)
    assert '  quad_sim: 10000 ticks, 0 missed deadlines, 3 rejected messages' in captured.out
    assert 'failed the pass criteria (exit status 3' in captured.err


def test_no_fail_on_criteria_exits_0_and_says_why(synthetic, tmp_path, capsys):
    scenario, _ = synthetic
    assert orchestrator.main([str(scenario), '--out', str(tmp_path / 'o'),
                              '--no-fail-on-criteria']) == 0
    out = capsys.readouterr().out
    assert 'verdict: FAIL' in out
    assert 'note: fo_ib failed the pass criteria; exit status 0 (--no-fail-on-criteria)' in out


def test_passed_criteria_exit_0(synthetic, tmp_path, capsys):
    scenario, _ = synthetic
    scenario.write_text(SCENARIO_YAML.replace('mass_change_m: 0.04', 'mass_change_m: 0.06'))
    assert orchestrator.main([str(scenario), '--out', str(tmp_path / 'o')]) == 0
    assert '  verdict: PASS (5 of 5 criteria passed)' in capsys.readouterr().out.splitlines()


def test_no_report_has_no_verdict_and_exits_0(synthetic, tmp_path, capsys):
    scenario, flown = synthetic
    out = tmp_path / 'o'
    assert orchestrator.main([str(scenario), '--out', str(out), '--no-report']) == 0
    text = capsys.readouterr().out
    assert len(flown) == 1 and not (out / 'report.json').exists()
    assert '  verdict: none (--no-report: no report, so the pass criteria were not checked)' \
        in text.splitlines()
    assert 'pass criteria of' not in text


def test_help_lists_the_exit_codes(capsys):
    with pytest.raises(SystemExit):
        orchestrator.main(['--help'])
    out = capsys.readouterr().out
    for code in (0, 1, 2, 3, 130):
        assert f'\n  {code:<4} ' in out


# -- progress ----------------------------------------------------------------------------
class Clock:
    def __init__(self):
        self.now = 1000.0

    def __call__(self):
        return self.now


class Terminal(io.StringIO):
    def isatty(self):
        return True


def _fly(progress, clock, steps, start_moving=1.0, rtf=0.5, step_s=0.2):
    """``update`` every ``step_s`` of wall time; sim time runs at ``rtf`` from ``start_moving``."""
    for k in range(steps + 1):
        clock.now = 1000.0 + k * step_s
        progress.update(max(0.0, (k * step_s - start_moving) * rtf))


def test_progress_off_a_terminal_is_a_line_per_second_with_rtf_and_eta(monkeypatch):
    clock = Clock()
    monkeypatch.setattr(orchestrator.time, 'monotonic', clock)
    out = io.StringIO()
    progress = Progress(4.0, out)
    _fly(progress, clock, 25)                      # 5 s of wall time, updated at 5 Hz
    lines = out.getvalue().splitlines()
    assert '\r' not in out.getvalue()
    assert len(lines) == 6                         # at 0, 1, 2, 3, 4, 5 s
    assert lines[0] == '  sim    0.00 / 4 s | wall    0.0 s | real-time factor   --  | ETA --'
    # At 5 s: sim 2 s, moving at 0.5 since it first moved: 2 s of sim left take 4 s.
    assert lines[-1] == '  sim    2.00 / 4 s | wall    5.0 s | real-time factor  0.50 | ETA 4.0 s'


def test_progress_on_a_terminal_is_a_bar_redrawn_in_place(monkeypatch):
    clock = Clock()
    monkeypatch.setattr(orchestrator.time, 'monotonic', clock)
    out = Terminal()
    progress = Progress(4.0, out)
    _fly(progress, clock, 25)
    text = out.getvalue()
    assert '\n' not in text                        # one line, rewritten
    frames = text.split('\r')[1:]
    assert len(frames) == 26                       # every 0.2 s
    assert frames[-1].startswith('  [############............]  50 %  sim 2.00 / 4 s  '
                                 'real-time factor  0.50  ETA 4.0 s')
    progress.newline()                             # other output on its own line
    assert out.getvalue().endswith('\n')
    clock.now += 4.0
    progress.update(4.0, force=True)
    last = out.getvalue().split('\r')[-1]
    assert last.startswith('  [########################] 100 %') and last.endswith('\n')


def test_a_shorter_bar_overwrites_all_of_the_longer_one(monkeypatch):
    clock = Clock()
    monkeypatch.setattr(orchestrator.time, 'monotonic', clock)
    out = Terminal()
    progress = Progress(100.0, out)
    for now, sim in ((1000.0, 0.0), (1001.0, 0.1), (1002.0, 0.2), (1003.0, 99.0)):
        clock.now = now
        progress.update(sim)
    frames = out.getvalue().split('\r')[1:]
    assert 'ETA 16 min 38 s' in frames[2]          # 99.8 s of sim left at 0.1
    assert 'ETA 0.0 s' in frames[3]
    assert len(frames[3].rstrip()) < len(frames[2])
    assert len(frames[3]) == len(frames[2])        # padded over what was there


@pytest.mark.parametrize('conditions', ['ideal', 'realistic'])
def test_the_comparison_table_is_headed_with_its_conditions(synthetic, tmp_path, capsys,
                                                            conditions):
    scenario, flown = synthetic
    out = tmp_path / 'o'
    assert orchestrator.main([str(scenario), '--compare', '--conditions', conditions,
                              '--out', str(out), '--no-fail-on-criteria']) == 0
    assert [s for s, _ in flown] == ['fo_ib', 'pid']
    text = capsys.readouterr().out
    heading = f'under {conditions} conditions ('
    assert text.count(heading) == 1
    table = (out / 'comparison' / 'table.md').read_text()
    assert text[text.index(heading):].splitlines()[1:3] == table.splitlines()[:2]
