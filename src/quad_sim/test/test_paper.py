"""``make paper``'s analysis: numbers against closed forms, verdict rules, files written.

The number functions are checked on synthetic runs whose answers are known
in closed form (a first-order yaw response settles into a 2 % band at
tau ln 50; a damped one overshoots by exp(-pi zeta / sqrt(1 - zeta^2))).
The whole pipeline (bags and reports on disk -> ten figures per conditions
and ``paper.md``) runs through ``make_paper --reuse`` on synthetic bags
(test_report's), so no flight is flown here; ``make paper`` flies them.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace

import numpy as np
import pytest

from quad_sim import paper_cli
from quad_sim.analysis import paper
from quad_sim.analysis.metrics import PoseReference, RunSignals, Series
from quad_sim.analysis.report import RunData, report_bag
from quad_sim.scenario import available_scenarios

from test_report import FO_IB, PID, SCENARIO_YAML, write_run_bag

T = np.arange(0.0, 12.0 + 1e-9, 0.002)
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'


def _run(position=None, yaw=None, yaw_setpoint=None, force_times=(), true_force=None,
         true_mass=None, label='fo_ib') -> RunData:
    position = np.ones((T.size, 3)) if position is None else position
    euler = np.zeros((T.size, 3))
    if yaw is not None:
        euler[:, 2] = yaw
    signals = RunSignals(position=Series(T, position),
                         programs=(PoseReference(0.0, (1.0, 1.0, 1.0)),),
                         true_force=true_force, force_event_times_s=tuple(force_times),
                         true_mass=true_mass)
    setpoint = None
    if yaw_setpoint is not None:
        sp = np.zeros((T.size, 3))
        sp[:, 2] = yaw_setpoint
        setpoint = Series(T, sp)
    return RunData(bag_path=None, label=label, controller=label, scenario=None, custom_data={},
                   time_origin_s=0.0, signals=signals, euler_rad=Series(T, euler),
                   attitude_setpoint_rad=setpoint)


def _first_order(t, t0, start, end, tau):
    return np.where(t < t0, start, end + (start - end) * np.exp(-(t - t0) / tau))


def test_yaw_steps_first_order_settles_at_tau_ln_50():
    tau = 0.3
    setpoint = np.where(T < 2.0, 0.0, np.where(T < 7.0, 0.5, -0.5))
    yaw = _first_order(T, 2.0, 0.0, 0.5, tau)
    after = T >= 7.0
    yaw[after] = _first_order(T[after], 7.0, yaw[after][0], -0.5, tau)
    steps = paper.yaw_steps(_run(yaw=yaw, yaw_setpoint=setpoint))
    assert [round(s['t_s'], 3) for s in steps] == [2.0, 7.0]
    assert steps[0]['step_rad'] == pytest.approx(0.5)
    assert steps[1]['step_rad'] == pytest.approx(-1.0, abs=1e-6)
    for s in steps:
        assert s['settling_time_s'] == pytest.approx(tau * math.log(50), abs=0.003)
        assert s['overshoot_pct'] == pytest.approx(0.0, abs=1e-9)


def test_yaw_step_overshoot_of_a_damped_response():
    zeta, wn = 0.4, 8.0
    wd = wn * math.sqrt(1 - zeta**2)
    tau = np.clip(T - 2.0, 0.0, None)
    yaw = 0.5 * (1 - np.exp(-zeta * wn * tau) * (np.cos(wd * tau)
                                                 + zeta / math.sqrt(1 - zeta**2)
                                                 * np.sin(wd * tau)))
    steps = paper.yaw_steps(_run(yaw=yaw, yaw_setpoint=np.where(T < 2.0, 0.0, 0.5)))
    expected = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    assert len(steps) == 1
    assert steps[0]['overshoot_pct'] == pytest.approx(expected, rel=1e-3)


def test_attitude_settling_of_a_decaying_roll_is_tau_ln_of_the_peak_over_the_band():
    tau, peak_deg = 0.5, 20.0
    run = _run()
    run.euler_rad.values[:, 0] = np.radians(peak_deg) * np.exp(-T / tau)
    run.euler_rad.values[:, 1] = np.radians(2.0) * (T > 11.0)    # leaves the band, stays out
    att = paper.attitude_settling(run)
    assert att['roll']['peak_deg'] == pytest.approx(peak_deg)
    assert att['roll']['settling_s'] == pytest.approx(
        tau * math.log(peak_deg / paper.ATTITUDE_BAND_DEG), abs=0.002)
    assert att['pitch'] == {'peak_deg': pytest.approx(2.0), 'settling_s': None}


def test_no_attitude_setpoint_means_no_yaw_steps():
    assert paper.yaw_steps(_run()) == []


def test_force_recovery_is_tau_ln_of_the_peak_over_the_band():
    tau, peak = 0.4, 0.05
    position = np.ones((T.size, 3))
    position[:, 0] += np.where(T < 3.0, 0.0, peak * np.exp(-(T - 3.0) / tau))
    position[:, 1] += np.where(T < 8.0, 0.0, -0.02 * np.exp(-(T - 8.0) / tau))
    force = Series(T, np.zeros((T.size, 3)))
    rec = paper.force_recovery(_run(position=position, force_times=(3.0, 8.0),
                                    true_force=force))
    assert rec['x']['peak_m'] == pytest.approx(peak)
    assert rec['x']['recovery_s'] == pytest.approx(tau * math.log(peak / 0.01), abs=0.003)
    assert rec['y']['peak_m'] == pytest.approx(0.02)
    assert rec['y']['recovery_s'] == pytest.approx(tau * math.log(2.0), abs=0.003)
    assert rec['z'] == {'peak_m': 0.0, 'recovery_s': 0.0}


def test_force_recovery_is_none_when_an_interval_ends_outside_the_band():
    position = np.ones((T.size, 3))
    position[:, 2] += np.where(T < 3.0, 0.0, 0.03)     # never comes back
    rec = paper.force_recovery(_run(position=position, force_times=(3.0,)))
    assert rec['z']['recovery_s'] is None


def test_drop_residuals_average_the_second_before_the_next_drop():
    mass = Series(T[::10], np.where(T[::10] < 4.0, 25.0, np.where(T[::10] < 8.0, 22.5, 20.0)))
    position = np.ones((T.size, 3))
    position[:, 2] -= np.where(T < 4.0, 0.0, np.where(T < 8.0, 0.004, 0.02))
    residuals = paper.drop_residuals(_run(position=position, true_mass=mass))
    assert residuals == pytest.approx([0.004, 0.02], abs=1e-4)


def test_mass_tracking_is_over_the_flow_with_the_true_mass_interpolated():
    """m = 25 - 0.5 (t - 4) from t = 4 s, sampled at 50 Hz; m̂ at 100 Hz is m plus an
    error of 0.2 kg before the flow (not counted) and 0.01 (t - 4) kg after it: RMS over
    [4, 12] s is 0.08 / sqrt(3) kg, max 0.08 kg."""
    from quad_sim.plant.payload import FlowProfile
    t_true = np.arange(0.0, 12.0 + 1e-9, 0.02)
    t_est = np.arange(0.0, 12.0 + 1e-9, 0.01)

    def mass(t):
        return 25.0 - 0.5 * np.clip(t - 4.0, 0.0, None)
    est = mass(t_est) + np.where(t_est < 4.0, 0.2, 0.01 * (t_est - 4.0))
    run = _run(true_mass=Series(t_true, mass(t_true)))
    run = replace(run, signals=replace(run.signals, mass_estimate=Series(t_est, est),
                                       flows=(FlowProfile.constant(4.0, 0.5),)))
    rms, worst = paper.mass_tracking(run)
    assert worst == pytest.approx(0.08, abs=1e-12)
    # The mean of a sampled ramp's square: sum (0.01 k h)^2 / (n + 1), h = 0.01 s, n = 800.
    n = 800
    expected = math.sqrt(sum((1e-4 * k) ** 2 for k in range(n + 1)) / (n + 1))
    assert rms == pytest.approx(expected, rel=1e-9)
    assert rms == pytest.approx(0.08 / math.sqrt(3), rel=2e-3)
    assert paper.mass_tracking(_run(true_mass=Series(t_true, mass(t_true)))) is None


def test_every_figure_comes_from_a_flown_scenario_that_is_shipped():
    assert {scenario for scenario, _, _ in paper.FIGURES.values()} <= set(paper.SCENARIOS)
    assert set(paper.SCENARIOS) <= set(available_scenarios())
    assert len(paper.FIGURES) == 10


def test_verdict_words():
    claim = paper.Claim('c', 'p', 'r', {'ideal': '', 'realistic': ''},
                        {'ideal': True, 'realistic': False})
    assert paper.verdict(claim) == 'holds under `ideal` only'
    assert paper.verdict(replace(claim, holds={'ideal': True, 'realistic': True})) == 'holds'
    assert paper.verdict(replace(claim, holds={'ideal': False, 'realistic': False})) \
        == 'does not hold'


# -- the pipeline on synthetic bags ------------------------------------------------------
@pytest.fixture(scope='module')
def paper_root(tmp_path_factory):
    """A ``make_paper --out`` tree whose every scenario and conditions holds the synthetic
    fo_ib and pid runs (bags and reports), as if flown."""
    root = tmp_path_factory.mktemp('paper')
    scenario = root / 'synthetic.yaml'
    scenario.write_text(SCENARIO_YAML)
    made = {}
    for name, run in (('fo_ib', FO_IB), ('pid', PID)):
        d = root / 'source' / name
        write_run_bag(d / 'bag', run, scenario)
        made[name] = (d, json.dumps(report_bag(d / 'bag', d, figures=False)))
    for s in paper.SCENARIOS:
        for cond in paper.CONDITIONS:
            for name in paper.sets_of(s):
                source, report = made[name]
                d = paper.flight_dir(root, s, cond) / name
                d.mkdir(parents=True)
                (d / 'bag').symlink_to(source / 'bag')
                (d / 'report.json').write_text(report)
    return root


def test_make_paper_reuse_writes_ten_figures_per_conditions_and_paper_md(paper_root, capsys):
    assert paper_cli.main(['--out', str(paper_root), '--reuse']) == 0
    out = capsys.readouterr().out
    assert out.count('kept (--reuse)') == len(paper.SCENARIOS) * len(paper.CONDITIONS)
    assert re.search(r'wrote 20 figures and .*paper\.md in \d+:\d\d', out)
    for cond in paper.CONDITIONS:
        for name in paper.FIGURES:
            path = paper.figure_dir(paper_root, cond) / name
            assert path.read_bytes()[:8] == PNG_MAGIC, path
    text = (paper_root / 'paper.md').read_text()
    # Every image and link of paper.md points at a file or directory that exists.
    for target in re.findall(r'\]\(([^)]+)\)', text):
        assert (paper_root / target).exists(), target
    assert len(re.findall(r'^\| (?!the paper|---)', text, flags=re.M)) >= len(paper.ERRATA)


def test_claims_table_measures_the_synthetic_runs(paper_root):
    flights = paper.load_flights(paper_root)
    rows = {c.claim: c for c in paper.claims(flights)}
    settles = next(c for c in rows.values() if 'settles faster' in c.claim)
    # The synthetic x steps are first order, tau 0.5 s (fo_ib) and 1.0 s (pid): 2 % settling
    # at tau ln 99 (a 0.99 step). Their y responses are the same curve: a tie is not
    # "faster", so the claim does not hold on these runs.
    text = settles.measured['ideal']
    assert text.startswith(f'x/y/z {0.5 * math.log(99):.2f}/')
    assert f'vs PID {1.0 * math.log(99):.2f}/' in text
    assert settles.holds == {'ideal': False, 'realistic': False}
    drop = next(c for c in rows.values() if 'less than 0.01 m' in c.claim)
    # The synthetic dip is 5 cm: the paper's < 1 cm does not hold, and says so.
    assert drop.holds == {'ideal': False, 'realistic': False}
    assert paper.verdict(drop) == 'does not hold'
    text = paper.paper_markdown(flights)
    for claim in rows.values():
        assert claim.claim in text


def test_a_missing_run_is_named(tmp_path):
    with pytest.raises(paper.PaperError,
                       match=r'constant_mass-ideal/fo_ib: no report\.json \(was constant_mass '
                       r'flown under ideal\?\)'):
        paper.load_flights(tmp_path)


def test_a_corrupt_bag_is_one_clear_error_line(paper_root, tmp_path, capsys):
    """A tree whose first bag is garbage: exit 1, the message names the file, no traceback."""
    for s in paper.SCENARIOS:
        for cond in paper.CONDITIONS:
            for name in paper.sets_of(s):
                d = paper.flight_dir(tmp_path, s, cond) / name
                d.mkdir(parents=True)
                source = paper.flight_dir(paper_root, s, cond) / name
                (d / 'report.json').write_text((source / 'report.json').read_text())
                (d / 'bag').symlink_to(source / 'bag')
    first = paper.flight_dir(tmp_path, paper.SCENARIOS[0], paper.CONDITIONS[0]) / 'fo_ib'
    (first / 'bag').unlink()
    (first / 'bag').mkdir()
    (first / 'bag' / 'bag_0.mcap').write_bytes(b'not an mcap file')
    assert paper_cli.main(['--out', str(tmp_path), '--reuse']) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('make_paper: error: '), err
    assert 'constant_mass-ideal/fo_ib/bag' in err[0]
