"""Tests of ``bag_report``: synthetic bags with closed-form signals -> report numbers.

The bags are written with the project's BagWriter (messages serialized with
rclpy), so the whole path bag -> decode -> metrics -> report.json/figures/CLI
is exercised. Signals (t in s, sim time from 0; 500 Hz odometry):

- pose setpoint (1, 1, 1) at t = 0 (stamped zero: "at the next tick");
- x = 0.99 (1 - exp(-t/tau_x)): 1 % steady-state offset, settling tau_x ln 99;
- y = underdamped second order (zeta 0.5, wn 4 rad/s): overshoot
  exp(-pi zeta / sqrt(1 - zeta^2)) = 16.3 %;
- z = 1 - exp(-t/tau_z) + dip, where a 2.5 kg drop at 8 s gives
  dip = a s exp(1 - s), s = (t - 8)/0.5 s: a peak of exactly a at 8.5 s;
- m_hat (fo_ib only) = 25 - 16 exp(-t/1 s), then after the drop converges to
  22.5 kg with tau 0.5 s;
- a circular trajectory 12-18 s; tracking errors (0.03 cos, 0.03 sin, 0.04)
  in its span (RMS exactly 0.05 m) and (1, 1, 1) m outside it;
- over the last second the position is off the reference by (3, 4, 0) mm:
  final position error 5 mm.

Bags written as older ones (no ``/quad/ground_truth/odom``) are judged on
``/quad/odom``; with ``truth=True`` the signals above are the truth and
``/quad/odom`` is what a ``measure`` function makes of them (default: the
same, as under ideal conditions).
"""

import json
import math
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from mcap.reader import make_reader
from geometry_msgs.msg import Transform, Twist
from rclpy.serialization import serialize_message
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from quad_common import topics
from quad_common.conversions import (clock_msg, inertia_msg, ns_to_stamp, odometry_msg,
                                     quaternion_msg, vector3_msg, wrench_msg)
from quad_common.rotations import euler_to_quaternion
from quad_sim.analysis import report as report_mod
from quad_sim.bag.writer import BagWriter
from quad_sim.analysis.report import compare_reports, load_run, main, report_bag

T_END_S = 20.0
T_DROP_S = 8.0
T_TRAJ_S, TRAJ_LEN_S = 12.0, 6.0
OMEGA_TRAJ = 2 * math.pi / TRAJ_LEN_S
ZETA, WN = 0.5, 4.0
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


class Run:
    """Parameters of one synthetic run and the analytic values they imply."""

    def __init__(self, controller, tau_x, tau_z, dip_m, estimate, force=False):
        self.controller, self.tau_x, self.tau_z, self.dip_m = controller, tau_x, tau_z, dip_m
        self.estimate, self.force = estimate, force

    # -- signals (t: array, s) ---------------------------------------------------------
    def reference(self, t):
        ref = np.ones((t.size, 3))
        tau = np.clip(t - T_TRAJ_S, 0.0, TRAJ_LEN_S)
        ref[:, 0] += 0.5 * np.sin(OMEGA_TRAJ * tau)
        ref[:, 1] += 0.5 * (1 - np.cos(OMEGA_TRAJ * tau))
        return ref

    def dip(self, t):
        s = np.clip((t - T_DROP_S) / 0.5, 0.0, None)
        return self.dip_m * s * np.exp(1 - s)

    def position(self, t):
        sigma, wd = ZETA * WN, WN * math.sqrt(1 - ZETA**2)
        p = np.column_stack([
            0.99 * (1 - np.exp(-t / self.tau_x)),
            1 - np.exp(-sigma * t) * (np.cos(wd * t) + sigma / wd * np.sin(wd * t)),
            1 - np.exp(-t / self.tau_z) + self.dip(t)])
        track = t >= T_TRAJ_S
        p[track, :2] = self.reference(t[track])[:, :2]
        p[track, 2] = 1 + self.dip(t[track])
        span = track & (t <= T_TRAJ_S + TRAJ_LEN_S)
        p[span, :2] -= self.tracking(t[span])[:, :2]
        last = t >= T_END_S - 1.0
        p[last, :2] = self.reference(t[last])[:, :2] + [0.003, 0.004]
        return p

    def tracking(self, t):
        tau = t - T_TRAJ_S
        inside = (t >= T_TRAJ_S) & (t <= T_TRAJ_S + TRAJ_LEN_S)
        e = np.ones((t.size, 3))
        e[inside] = np.column_stack([0.03 * np.cos(OMEGA_TRAJ * tau[inside]),
                                     0.03 * np.sin(OMEGA_TRAJ * tau[inside]),
                                     np.full(np.count_nonzero(inside), 0.04)])
        return e

    def true_mass(self, t):
        return np.where(t < T_DROP_S, 25.0, 22.5)

    def mass_estimate(self, t):
        m8 = 25 - 16 * math.exp(-T_DROP_S)
        return np.where(t < T_DROP_S, 25 - 16 * np.exp(-t),
                        22.5 + (m8 - 22.5) * np.exp(-(t - T_DROP_S) / 0.5))

    def euler(self, t):
        return np.column_stack([0.05 * np.sin(t), 0.03 * np.cos(t), np.full(t.size, 0.1)])

    # -- analytic metrics --------------------------------------------------------------
    def expected_step_x(self):
        tau, T = self.tau_x, T_DROP_S
        itae = 0.01 * T**2 / 2 + 0.99 * tau**2 * (1 - math.exp(-T / tau) * (1 + T / tau))
        sse = 0.01 + 0.99 * tau * (math.exp(-6 / tau) - math.exp(-8 / tau)) / 2
        return {'settling_time_s': tau * math.log(99), 'overshoot_pct': 0.0,
                'steady_state_error_m': sse, 'itae_m_s2': itae}

    def expected_mass_after_drop_s(self):
        m8 = 25 - 16 * math.exp(-T_DROP_S)
        return 0.5 * math.log((m8 - 22.5) / (0.02 * 22.5))


FO_IB = Run('fo_ib', tau_x=0.5, tau_z=0.8, dip_m=0.05, estimate=True)
PID = Run('pid', tau_x=1.0, tau_z=1.5, dip_m=0.08, estimate=False, force=True)


def _ns(t_s):
    return int(round(t_s * 1e9))


def _trajectory_msg(offset_ns=0):
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = ns_to_stamp(_ns(T_TRAJ_S) + offset_ns)
    msg.header.frame_id = topics.WORLD_FRAME
    msg.joint_names = ['base_link']
    for tau in np.linspace(0.0, TRAJ_LEN_S, 61):
        point = MultiDOFJointTrajectoryPoint()
        tr, tw = Transform(), Twist()
        tr.translation.x = 1 + 0.5 * math.sin(OMEGA_TRAJ * tau)
        tr.translation.y = 1 + 0.5 * (1 - math.cos(OMEGA_TRAJ * tau))
        tr.translation.z = 1.0
        tr.rotation.w = 1.0
        tw.linear.x = 0.5 * OMEGA_TRAJ * math.cos(OMEGA_TRAJ * tau)
        tw.linear.y = 0.5 * OMEGA_TRAJ * math.sin(OMEGA_TRAJ * tau)
        point.transforms, point.velocities = [tr], [tw]
        sec, nsec = divmod(_ns(tau), 1_000_000_000)
        point.time_from_start = Duration(sec=sec, nanosec=nsec)
        msg.points.append(point)
    return msg


def write_run_bag(bag_dir, run, scenario_path=None, custom=None, offset_ns=0, setpoints=True,
                  truth=False, measure=None):
    """Write the synthetic run `run` to a bag directory; return the path.

    `offset_ns` is added to every stamp and log time (a realtime run's epoch stamps).
    Without `setpoints` no setpoint is recorded and the tracking errors are the
    true reference minus the position (as a controller would publish them).
    With `truth` the run's signals go to /quad/ground_truth/odom too, and
    /quad/odom holds ``measure(position, euler, velocity, rates)`` of them
    ((N, 3) arrays each, 500 Hz; default: unchanged).
    """
    from geometry_msgs.msg import PoseStamped
    name = topics.absolute
    types = topics.TOPIC_TYPES
    streams = [topics.CLOCK, name(topics.ODOM), name(topics.TRUE_MASS),
               name(topics.TRUE_DISTURBANCE), name(topics.SETPOINT_POSE),
               name(topics.SETPOINT_TRAJECTORY), name(topics.PAYLOAD_DROP),
               name(topics.ATTITUDE_SETPOINT), name(topics.POSITION_CTRL_ERRORS),
               name(topics.DISTURBANCE_FORCE)]
    if run.estimate:
        streams.append(name(topics.MASS_ESTIMATE))
    if truth:
        streams.append(name(topics.GROUND_TRUTH_ODOM))
    custom_data = {'controller': run.controller, 'missed_deadlines': '0'}
    if scenario_path is not None:
        custom_data['scenario'] = str(scenario_path)
    custom_data.update(custom or {})
    messages = []  # (log time ns, topic, message)

    pose = PoseStamped()
    pose.header.frame_id = topics.WORLD_FRAME  # stamp zero: "at the next tick"
    pose.pose.position.x = pose.pose.position.y = pose.pose.position.z = 1.0
    pose.pose.orientation.w = 1.0
    if setpoints:
        messages.append((0, name(topics.SETPOINT_POSE), pose))
        messages.append((0, name(topics.SETPOINT_TRAJECTORY), _trajectory_msg(offset_ns)))
    messages.append((0, name(topics.PAYLOAD_DROP),
                     inertia_msg(_ns(T_DROP_S) + offset_ns, topics.BODY_FRAME, 2.5)))

    t500 = np.arange(0, _ns(T_END_S) + 1, 2_000_000)
    ts = t500 * 1e-9
    t500 = t500 + offset_ns
    pos, eul = run.position(ts), run.euler(ts)
    vel, rates = np.zeros_like(pos), np.zeros_like(pos)
    measured = (pos, eul, vel, rates) if measure is None else measure(pos, eul, vel, rates)
    for k, t_ns in enumerate(t500):
        messages.append((t_ns, topics.CLOCK, clock_msg(t_ns)))
        mp, me, mv, mr = (a[k] for a in measured)
        messages.append((t_ns, name(topics.ODOM),
                         odometry_msg(t_ns, mp, euler_to_quaternion(*me), mv, mr)))
        if truth:
            messages.append((t_ns, name(topics.GROUND_TRUTH_ODOM),
                             odometry_msg(t_ns, pos[k], euler_to_quaternion(*eul[k]), vel[k],
                                          rates[k])))
    t100 = t500[::5]
    ts = (t100 - offset_ns) * 1e-9
    track, m_hat, eul = run.tracking(ts), run.mass_estimate(ts), run.euler(ts)
    if not setpoints:
        track = run.reference(ts) - run.position(ts)
    for k, t_ns in enumerate(t100):
        messages.append((t_ns, name(topics.POSITION_CTRL_ERRORS),
                         vector3_msg(t_ns, topics.WORLD_FRAME, track[k])))
        messages.append((t_ns, name(topics.ATTITUDE_SETPOINT),
                         quaternion_msg(t_ns, topics.WORLD_FRAME, euler_to_quaternion(*eul[k]))))
        if run.estimate:
            messages.append((t_ns, name(topics.MASS_ESTIMATE),
                             inertia_msg(t_ns, topics.BODY_FRAME, m_hat[k])))
    t50 = t500[::10]
    ts = (t50 - offset_ns) * 1e-9
    mass = run.true_mass(ts)
    for k, t_ns in enumerate(t50):
        f = (5.0, 0.0, 0.0) if run.force and 18.5 <= ts[k] < 18.8 else (0.0, 0.0, 0.0)
        messages.append((t_ns, name(topics.TRUE_MASS),
                         inertia_msg(t_ns, topics.BODY_FRAME, mass[k])))
        messages.append((t_ns, name(topics.TRUE_DISTURBANCE),
                         wrench_msg(t_ns, topics.WORLD_FRAME, f, (0, 0, 0))))
    if run.force:
        for t_s, f in ((18.5, (5.0, 0.0, 0.0)), (18.8, (0.0, 0.0, 0.0))):
            messages.append((0, name(topics.DISTURBANCE_FORCE),
                             wrench_msg(_ns(t_s) + offset_ns, topics.WORLD_FRAME, f,
                                        (0, 0, 0))))
    # The player publishes commands ahead of time: log them at the start of the recording.
    messages = [(t if t else offset_ns, topic, msg) for t, topic, msg in messages]
    messages.sort(key=lambda m: m[0])
    with BagWriter(bag_dir, custom_data=custom_data) as bag:
        for topic in streams:
            bag.add_topic(topic, types[topic])
        for t_ns, topic, msg in messages:
            bag.write(topic, serialize_message(msg), log_time_ns=int(t_ns))
    return Path(bag_dir)


SCENARIO_YAML = textwrap.dedent("""\
    scenario:
      description: synthetic test run
      controller: fo_ib
      duration_s: 20.0
      initial_payload_kg: 16.0
      setpoints:
        - {t_s: 0.0, position_m: [1.0, 1.0, 1.0], yaw_rad: 0.0}
      airdrops: [{t_s: 8.0, mass_kg: 2.5}]
      pass_criteria:
        final_position_error_m: 0.01
        max_altitude_deviation_after_mass_change_m: 0.04
        mass_estimate_error_ratio: 0.02
        path_rms_error_m: 0.06
        max_missed_deadlines: 0
    """)


@pytest.fixture(scope='module')
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp('runs')
    scenario = root / 'synthetic.yaml'
    scenario.write_text(SCENARIO_YAML)
    fo_ib = write_run_bag(root / 'synthetic_fo_ib' / 'bag', FO_IB, scenario)
    pid = write_run_bag(root / 'synthetic_pid' / 'bag', PID, scenario)
    return {'root': root, 'fo_ib': fo_ib, 'pid': pid, 'scenario': scenario}


@pytest.fixture(scope='module')
def fo_ib_report(bags, tmp_path_factory):
    out = tmp_path_factory.mktemp('report_fo_ib')
    return out, report_bag(bags['fo_ib'], out)


# -- one bag -----------------------------------------------------------------------------
def test_report_json_has_the_analytic_step_metrics(fo_ib_report):
    out, report = fo_ib_report
    assert json.loads((out / 'report.json').read_text()) == report
    step = report['step']
    assert step['t_step_s'] == 0.0 and step['t_end_s'] == pytest.approx(T_DROP_S)
    assert step['reference_m'] == [1.0, 1.0, 1.0]
    x = step['axes']['x']
    for key, value in FO_IB.expected_step_x().items():
        assert x[key] == pytest.approx(value, rel=1e-3, abs=1e-6), key
    assert x['settled'] is True
    overshoot_y = 100 * math.exp(-math.pi * ZETA / math.sqrt(1 - ZETA**2))
    assert step['axes']['y']['overshoot_pct'] == pytest.approx(overshoot_y, abs=0.01)
    z = step['axes']['z']
    assert z['settling_time_s'] == pytest.approx(0.8 * math.log(50), abs=1e-3)
    assert z['overshoot_pct'] == 0.0
    assert z['itae_m_s2'] == pytest.approx(0.64 * (1 - 11 * math.exp(-10)), rel=1e-4)


def test_report_json_mass_change_estimate_path_and_final_error(fo_ib_report):
    _, report = fo_ib_report
    (event,) = report['mass_changes']['events']
    assert event['kind'] == 'drop' and event['t_s'] == pytest.approx(T_DROP_S)
    assert (event['mass_before_kg'], event['mass_after_kg']) == (25.0, 22.5)
    assert event['window_end_s'] == pytest.approx(T_DROP_S + 10.0)
    assert event['max_altitude_deviation_m'] == pytest.approx(0.05, abs=1e-4)
    assert event['t_max_s'] == pytest.approx(8.5, abs=0.003)
    # The 0.5 s trailing mean of the dip a s e^(1 - s), s = (t - 8)/0.5 s, peaks where the
    # window's ends are equal, s = e/(e - 1): a [(u + 1) e^(1 - u)] from s to s - 1.
    s_peak = math.e / (math.e - 1)
    low = 0.05 * (s_peak * math.exp(2 - s_peak) - (s_peak + 1) * math.exp(1 - s_peak))
    # Less the take-off's tail e^(-t/0.8), still 2e-5 m there (its mean: the window's middle).
    low -= math.exp(-(T_DROP_S + 0.5 * s_peak - 0.25) / 0.8)
    assert event['max_altitude_deviation_lowpass_m'] == pytest.approx(low, abs=1e-6)
    assert event['t_max_lowpass_s'] == pytest.approx(T_DROP_S + 0.5 * s_peak, abs=0.003)
    assert report['mass_changes']['max_altitude_deviation_lowpass_m'] == \
        event['max_altitude_deviation_lowpass_m']
    assert report['mass_changes']['max_altitude_deviation_m'] == event['max_altitude_deviation_m']
    mass = report['mass_estimate']
    assert mass['from_start']['convergence_time_s'] == pytest.approx(math.log(32), abs=1e-3)
    (after,) = mass['after_changes']
    assert after['convergence_time_s'] == pytest.approx(FO_IB.expected_mass_after_drop_s(),
                                                        abs=1e-3)
    assert mass['final_relative_error'] == pytest.approx(0.0, abs=1e-9)
    assert report['path']['spans_s'] == [[T_TRAJ_S, T_TRAJ_S + TRAJ_LEN_S]]
    assert report['path']['rms_error_m'] == pytest.approx(0.05, abs=1e-9)
    assert report['path']['source'] == 'tracking_errors'
    assert report['final_position_error_m'] == pytest.approx(0.005, abs=1e-6)
    assert report['missed_deadlines'] == 0


def test_report_json_criteria_from_the_scenario_named_in_the_bag(fo_ib_report):
    _, report = fo_ib_report
    assert report['scenario'] == 'synthetic' and report['criteria_source'] == 'bag custom_data'
    status = {c['name']: c['status'] for c in report['criteria']}
    assert status == {'final_position_error_m': 'pass',
                      'max_altitude_deviation_after_mass_change_m': 'fail',  # 0.05 > 0.04
                      'mass_estimate_error_ratio': 'pass', 'path_rms_error_m': 'pass',
                      'max_missed_deadlines': 'pass'}
    assert report['verdict'] == 'fail'
    assert report['label'] == 'fo_ib' and report['controller'] == 'fo_ib'
    assert report['reference_source'] == 'setpoints'
    # An older bag, without the truth: judged on the odometry, and says so.
    assert report['state_source'] == 'odom' and report['measurement'] is None
    assert report['notes'] == ['no /quad/ground_truth/odom in the bag (older bag): the motion '
                               'metrics judge the measured /quad/odom']
    assert set(report) == {'format', 'bag', 'label', 'controller', 'scenario',
                           'criteria_source', 'time_origin_s', 'state_source',
                           'reference_source', 'run', 'step', 'mass_changes',
                           'mass_estimate', 'path', 'final_position_error_m',
                           'missed_deadlines', 'measurement', 'criteria', 'verdict', 'figures',
                           'notes'}


def test_figures_are_non_empty_pngs(fo_ib_report):
    out, report = fo_ib_report
    names = sorted(Path(f).name for f in report['figures'])
    assert names == ['altitude_mass_changes.png', 'attitude.png', 'mass.png', 'path_3d.png',
                     'position.png']  # no disturbance in this run: no Fig. 10
    for rel in report['figures']:
        data = (out / rel).read_bytes()
        assert data[:8] == PNG_MAGIC and len(data) > 10_000


def test_pid_run_has_no_estimate_so_the_mass_criterion_is_not_applicable(bags, tmp_path):
    report = report_bag(bags['pid'], tmp_path, figures=False)
    assert report['mass_estimate'] is None
    (mass,) = [c for c in report['criteria'] if c['name'] == 'mass_estimate_error_ratio']
    assert mass['status'] == 'n/a' and mass['value'] is None
    assert 'no mass estimate' in mass['detail']
    assert report['figures'] == [] and not (tmp_path / 'figures').exists()
    x = report['step']['axes']['x']
    assert x['settling_time_s'] == pytest.approx(PID.expected_step_x()['settling_time_s'],
                                                 abs=1e-3)


def test_explicit_scenario_overrides_the_bag_and_missing_one_is_an_error(bags, tmp_path):
    lenient = tmp_path / 'lenient.yaml'
    lenient.write_text(SCENARIO_YAML.replace('mass_change_m: 0.04', 'mass_change_m: 0.06'))
    report = report_bag(bags['fo_ib'], tmp_path / 'a', scenario=str(lenient), figures=False)
    assert report['criteria_source'] == '--scenario' and report['verdict'] == 'pass'
    assert main([str(bags['fo_ib']), '--out', str(tmp_path / 'b'), '--no-figures',
                 '--scenario', 'no_such_scenario']) == 1


def test_cli_exit_codes_and_check(bags, tmp_path, capsys):
    assert main([str(bags['fo_ib']), '--out', str(tmp_path), '--no-figures']) == 0
    text = capsys.readouterr().out
    assert 'verdict: FAIL' in text and 'settling' in text
    assert (tmp_path / 'report.json').is_file()
    assert main([str(bags['fo_ib']), '--out', str(tmp_path), '--no-figures', '--check',
                 '--force']) == 1


# -- where the CLI writes ----------------------------------------------------------------
def _run_dir_copy(bags, key, run_dir):
    """A copy of a fixture bag in ``run_dir/bag``, as ``run_scenario`` lays a run out."""
    shutil.copytree(bags[key], run_dir / 'bag')
    return run_dir / 'bag'


def test_default_output_is_beside_the_bag_never_over_run_scenarios_report(bags, tmp_path,
                                                                          capsys):
    bag = _run_dir_copy(bags, 'fo_ib', tmp_path / 'cm')
    scenario_report = tmp_path / 'cm' / 'report.json'   # run_scenario's, with node summaries
    scenario_report.write_text('{"max_missed_deadlines": 0}\n')
    assert main([str(bag), '--no-figures']) == 0
    written = tmp_path / 'cm' / 'bag_report' / 'report.json'
    assert json.loads(written.read_text())['verdict'] == 'fail'
    assert f'bag_report: wrote {written}' in capsys.readouterr().out
    assert scenario_report.read_text() == '{"max_missed_deadlines": 0}\n'
    # A file inside the bag directory names the same bag: same default, so it is refused.
    assert main([str(next(bag.glob('*.mcap'))), '--no-figures']) == 2
    assert str(written) in capsys.readouterr().err


def test_default_output_of_two_bags_is_a_comparison_directory_where_both_are(bags, tmp_path,
                                                                             capsys):
    fo_ib = _run_dir_copy(bags, 'fo_ib', tmp_path / 'spiral' / 'fo_ib')
    pid = _run_dir_copy(bags, 'pid', tmp_path / 'spiral' / 'pid')
    assert main([str(fo_ib), str(pid), '--no-figures']) == 0
    out = tmp_path / 'spiral' / 'bag_report_comparison'
    for name in ('report_fo_ib.json', 'report_pid.json', 'comparison.json'):
        assert (out / name).is_file(), name
    assert str(out / 'comparison.json') in capsys.readouterr().out
    assert not (tmp_path / 'spiral' / 'comparison').exists()   # run_scenario's is left alone
    assert main([str(fo_ib), str(pid), '--no-figures']) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert str(out / 'comparison.json') in line and '--force' in line


def test_out_dir_is_honoured_and_an_existing_report_is_refused_unless_forced(bags, tmp_path,
                                                                           capsys):
    out = tmp_path / 'mine'
    assert main([str(bags['pid']), '--out', str(out), '--no-figures']) == 0
    assert (out / 'report.json').is_file()
    assert not (bags['pid'].parent / 'bag_report').exists()
    capsys.readouterr()
    (out / 'report.json').write_text('{"an": "earlier report"}\n')
    assert main([str(bags['pid']), '--out', str(out), '--no-figures']) == 2
    captured = capsys.readouterr()
    (line,) = captured.err.strip().splitlines()
    assert line == (f'bag_report: {out / "report.json"} exists; pass --force to overwrite it '
                    '(or --out DIR)')
    assert captured.out == ''                               # refused before any analysis
    assert (out / 'report.json').read_text() == '{"an": "earlier report"}\n'
    assert main([str(bags['pid']), '--out', str(out), '--no-figures', '--force']) == 0
    assert json.loads((out / 'report.json').read_text())['verdict'] == 'fail'
    # Two bags: each report_<label>.json is protected too, not only comparison.json.
    cmp_out = tmp_path / 'cmp'
    cmp_out.mkdir()
    (cmp_out / 'report_pid.json').write_text('{}')
    assert main([str(bags['fo_ib']), str(bags['pid']), '--out', str(cmp_out),
                 '--no-figures']) == 2
    assert str(cmp_out / 'report_pid.json') in capsys.readouterr().err
    assert not (cmp_out / 'comparison.json').exists()


def test_realtime_epoch_stamps_are_shifted_to_start_at_zero(fo_ib_report, tmp_path):
    """A realtime run stamps with wall-clock time: the metrics must not depend on it."""
    epoch_ns = 1_716_301_636_000_000_000
    bag = write_run_bag(tmp_path / 'rt' / 'bag', FO_IB, offset_ns=epoch_ns)
    run = load_run(bag)
    assert run.time_origin_s == pytest.approx(epoch_ns * 1e-9)
    assert run.signals.position.t_s[0] == 0.0
    report = report_bag(bag, tmp_path / 'out', figures=False)
    _, sim = fo_ib_report
    assert report['step']['t_step_s'] == 0.0
    assert report['mass_changes']['events'][0]['t_s'] == pytest.approx(T_DROP_S)
    for key in ('settling_time_s', 'itae_m_s2'):
        assert report['step']['axes']['x'][key] == pytest.approx(
            sim['step']['axes']['x'][key], rel=1e-6)
    assert report['path']['rms_error_m'] == pytest.approx(0.05, abs=1e-9)


def test_without_recorded_setpoints_the_reference_comes_from_tracking_errors(tmp_path):
    bag = write_run_bag(tmp_path / 'r' / 'bag', FO_IB, setpoints=False)
    report = report_bag(bag, tmp_path / 'o', figures=False)
    assert report['reference_source'] == 'tracking_errors'
    assert any('rebuilt from odometry + tracking errors' in n for n in report['notes'])
    step = report['step']
    assert step['source'] == 'start' and step['t_step_s'] == 0.0
    assert step['t_end_s'] == pytest.approx(T_DROP_S)
    assert step['reference_m'] == pytest.approx([1.0, 1.0, 1.0])
    for key, value in FO_IB.expected_step_x().items():
        assert step['axes']['x'][key] == pytest.approx(value, rel=1e-3, abs=1e-6), key
    event = report['mass_changes']['events'][0]
    assert event['max_altitude_deviation_m'] == pytest.approx(0.05, abs=1e-4)
    assert report['final_position_error_m'] == pytest.approx(0.005, abs=1e-6)
    assert report['path'] is None    # a trajectory's span is not known without its message


# -- truth and measurement --------------------------------------------------------------
LATENCY_TICKS = 3
#: Noise of the synthetic odometry per channel group: position m, attitude rad,
#: velocity m/s, body rates rad/s; and a bias on z, m.
SIGMA = {'position': 0.005, 'attitude': 0.002, 'velocity': 0.02, 'rates': 0.01}
BIAS_Z_M = 0.02


def _noisy_delayed(pos, eul, vel, rates):
    """odom(k) = truth(k - 3) + seeded Gaussian noise (+ a z bias); the first ticks hold."""
    rng = np.random.default_rng(11)
    k = np.maximum(np.arange(len(pos)) - LATENCY_TICKS, 0)

    def noisy(a, sigma):
        return a[k] + rng.normal(0.0, sigma, a.shape)
    mp = noisy(pos, SIGMA['position'])
    mp[:, 2] += BIAS_Z_M
    return (mp, noisy(eul, SIGMA['attitude']), noisy(vel, SIGMA['velocity']),
            noisy(rates, SIGMA['rates']))


@pytest.fixture(scope='module')
def noisy_report(tmp_path_factory):
    root = tmp_path_factory.mktemp('noisy')
    bag = write_run_bag(root / 'bag', FO_IB, truth=True, measure=_noisy_delayed)
    return report_bag(bag, root / 'out', figures=False)


def test_with_ground_truth_the_motion_metrics_judge_the_truth(noisy_report, fo_ib_report):
    """Noisy, delayed odometry; the same truth as the clean bag: the same motion metrics."""
    report = noisy_report
    _, clean = fo_ib_report
    assert report['state_source'] == 'ground_truth' and report['notes'] == []
    for axis in ('x', 'y', 'z'):
        for key in ('settling_time_s', 'overshoot_pct', 'steady_state_error_m', 'itae_m_s2'):
            assert report['step']['axes'][axis][key] == pytest.approx(
                clean['step']['axes'][axis][key], rel=1e-9, abs=1e-12), (axis, key)
    (event,), (clean_event,) = report['mass_changes']['events'], clean['mass_changes']['events']
    for key in ('max_altitude_deviation_m', 'max_altitude_deviation_lowpass_m'):
        assert event[key] == pytest.approx(clean_event[key], rel=1e-9)
    assert report['final_position_error_m'] == pytest.approx(0.005, abs=1e-6)
    # Path against the truth (reference - true position: the x/y offset 0.03 m and the
    # dip's tail on z), not the controller's tracking errors against what it measured.
    assert report['path']['source'] == 'ground_truth'
    assert report['path']['rms_error_m'] == pytest.approx(0.03, abs=1e-4)
    summary = report_mod.format_summary(report)
    assert 'state judged: true state (/quad/ground_truth/odom)' in summary


def test_measurement_finds_the_latency_and_the_noise(noisy_report):
    m = noisy_report['measurement']
    assert m['latency_ticks'] == LATENCY_TICKS and m['latency_ms'] == pytest.approx(6.0)
    assert m['tick_s'] == pytest.approx(0.002)
    n = m['samples']
    assert n == round(T_END_S / 0.002) + 1 - LATENCY_TICKS    # the first 3 have no truth
    groups = {'position_m': 'position', 'attitude_rad': 'attitude',
              'velocity_m_s': 'velocity', 'body_rates_rad_s': 'rates'}
    for key, name in groups.items():
        for channel, stats in m[key].items():
            sigma = SIGMA[name]
            assert stats['std'] == pytest.approx(sigma, rel=0.03), (key, channel)
            bias = BIAS_Z_M if (key, channel) == ('position_m', 'z') else 0.0
            assert stats['mean'] == pytest.approx(bias, abs=4 * sigma / math.sqrt(n)), \
                (key, channel)
    rms = m['rms_by_latency']
    assert len(rms) == 26 and min(rms) == rms[LATENCY_TICKS]
    line = next(ln for ln in report_mod.format_summary(noisy_report).splitlines()
                if ln.startswith('measurement:'))
    assert line.startswith('measurement: latency 3 ticks (6 ms); odom(k) - truth(k - 3): ')
    assert 'x/y/z mean' in line and 'roll/pitch/yaw' in line


def test_under_ideal_conditions_the_measurement_is_zero(tmp_path):
    bag = write_run_bag(tmp_path / 'bag', FO_IB, truth=True)
    report = report_bag(bag, tmp_path / 'out', figures=False)
    m = report['measurement']
    assert report['state_source'] == 'ground_truth'
    assert m['latency_ticks'] == 0 and m['latency_ms'] == 0.0 and m['rms_by_latency'][0] == 0.0
    for key in ('position_m', 'velocity_m_s', 'attitude_rad', 'body_rates_rad_s'):
        assert all(c['mean'] == 0.0 and c['std'] == 0.0 for c in m[key].values()), key


# -- two bags ----------------------------------------------------------------------------
def test_two_bags_write_reports_comparison_and_overlaid_figures(bags, tmp_path, capsys):
    out = tmp_path / 'cmp'
    assert main([str(bags['fo_ib']), str(bags['pid']), '--out', str(out)]) == 0
    text = capsys.readouterr().out
    for name in ('report_fo_ib.json', 'report_pid.json', 'comparison.json'):
        assert (out / name).is_file()
    comparison = json.loads((out / 'comparison.json').read_text())
    assert comparison['labels'] == ['fo_ib', 'pid']
    assert comparison['table'] in text
    header = comparison['table'].splitlines()[0]
    assert 'fo_ib' in header and 'pid' in header and 'better' in header
    rows = {r['metric']: r for r in comparison['rows']}
    for metric in ('settling time x (s)', 'overshoot y (%)', 'ITAE z (m s^2)',
                   'max altitude deviation after mass change (m)', 'path RMS error (m)',
                   'final position error (m)', 'mass estimate final error (%)', 'verdict'):
        assert metric in rows and metric in comparison['table']
    assert rows['settling time x (s)']['best'] == 'fo_ib'          # tau 0.5 s vs 1 s
    assert rows['max altitude deviation after mass change (m)']['best'] == 'fo_ib'
    assert rows['mass estimate final error (%)']['cells'][1] == 'n/a'
    assert rows['mass estimate final error (%)']['best'] == ''      # pid has no estimate
    assert rows['path RMS error (m)']['best'] == '='                # same tracking errors
    figures = sorted(p.name for p in (out / 'figures').glob('*.png'))
    assert 'disturbance.png' in figures and 'position.png' in figures  # the pid run has a force


def test_compare_reports_api_table_is_a_markdown_pipe_table(bags, tmp_path):
    reports = [report_bag(bags[k], tmp_path / k, figures=False) for k in ('fo_ib', 'pid')]
    table = compare_reports(reports, ['IB+FO', 'PID'])
    lines = table.splitlines()
    assert lines[0].startswith('| metric') and 'IB+FO' in lines[0] and 'PID' in lines[0]
    assert set(lines[1]) <= set('|-:')
    assert len({len(line) for line in lines}) == 1  # padded: columns line up in a terminal
    assert any(line.startswith('| settling time x (s)') and 'IB+FO' in line for line in lines)
    with pytest.raises(ValueError):
        compare_reports(reports[:1], ['IB+FO'])


def test_identical_labels_are_made_unique_from_the_directory_names(bags, tmp_path, capsys):
    other = write_run_bag(tmp_path / 'second_fo_ib' / 'bag', FO_IB)
    assert main([str(bags['fo_ib']), str(other), '--out', str(tmp_path / 'o'),
                 '--no-figures']) == 0
    names = sorted(p.name for p in (tmp_path / 'o').glob('report_*.json'))
    assert names == ['report_fo_ib_second_fo_ib.json', 'report_fo_ib_synthetic_fo_ib.json']


# -- bad input ---------------------------------------------------------------------------
def _run_cli(*args):
    return subprocess.run([sys.executable, '-m', 'quad_sim.analysis.report', *map(str, args)],
                          capture_output=True, text=True, timeout=120)


def test_corrupt_bag_exits_1_with_one_clear_line(bags, tmp_path):
    bad = tmp_path / 'bad' / 'bag'
    write_run_bag(bad, PID)
    mcap = next(bad.glob('*.mcap'))
    # Damage the middle of the middle chunk (the bytes between chunks are message
    # indexes, which reading by chunk does not need: damage there is no loss).
    with mcap.open('rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    chunk = chunks[len(chunks) // 2]
    middle = chunk.chunk_start_offset + chunk.chunk_length // 2
    data = bytearray(mcap.read_bytes())
    data[middle:middle + 64] = b'\0' * 64
    mcap.write_bytes(bytes(data))
    result = _run_cli(bad, '--out', tmp_path / 'out', '--no-figures')
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('bag_report: error: ')
    assert str(mcap) in lines[0]
    assert 'Traceback' not in result.stderr
    assert not (tmp_path / 'out' / 'report.json').exists()


def test_missing_bag_and_bag_without_odometry_exit_1(tmp_path, capsys):
    assert main([str(tmp_path / 'nope')]) == 1
    assert 'does not exist' in capsys.readouterr().err
    with BagWriter(tmp_path / 'empty') as bag:
        bag.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        bag.write('/clock', serialize_message(clock_msg(0)), log_time_ns=0)
    assert main([str(tmp_path / 'empty'), '--out', str(tmp_path / 'o')]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count('\n') == 0 and '/quad/odom' in err


def test_bag_scenario_that_cannot_be_loaded_is_a_note_not_an_error(tmp_path):
    bag = write_run_bag(tmp_path / 'r' / 'bag', PID, custom={'scenario': 'no_such_scenario'})
    report = report_bag(bag, tmp_path / 'o', figures=False)
    assert report['criteria'] == [] and report['verdict'] == 'n/a'
    assert any('no_such_scenario' in n for n in report['notes'])


def test_metrics_module_is_pure():
    """The math imports neither rclpy nor messages nor the bag reader.

    docs/design.md section 1: pure math apart from ROS glue.
    """
    code = ('import sys, quad_sim.analysis.metrics; '
            'print(sorted(m for m in sys.modules if m.startswith(("rclpy", "quad_sim.bag")) '
            'or m.endswith("_msgs")))')
    result = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                            timeout=60, check=True)
    assert result.stdout.strip() == '[]'
    assert report_mod.metrics.analyse_run is not None
