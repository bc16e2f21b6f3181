"""The flight stage of tune_gains: config, closed-form terms, the objective, the command."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from quad_common.config import ConfigError, config_dir, load_vehicle
from quad_common.param_spec import load_node_parameters

from ib_position_controller.pid_position import PidPositionGains

from quad_sim.analysis.ablation import BY_NAME, NO_ADAPTATION_GAMMA, fly, gains_file
from quad_sim.tuning import cli
from quad_sim.tuning.config import load_tuning_config, with_conditions
from quad_sim.analysis.metrics import detect_drops
from quad_sim.engine import BatchRun, OfflineRun
from quad_sim.scenario import load_scenario
from quad_sim.tuning.flight import FlightObjective, flight_term, hand_set_candidate, \
    heading_steps, ib_equivalent_pid

SHIPPED = config_dir() / 'tuning.yaml'


def _write(tmp_path: Path, edit) -> Path:
    data = yaml.safe_load(SHIPPED.read_text())
    edit(data['tuning']['flight'])
    path = tmp_path / 'tuning.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


def _short(flight: dict) -> None:
    """Two short flights, one noise seed: a drop at 10 s, a path from 0 s."""
    flight['noise_seeds'] = [3]
    flight['ideal_weight'] = 0.0
    flight['settle_s'] = 6.0
    flight['flights'] = [
        {'scenario': 'airdrop', 'duration_s': 12.0, 'term': 'drop_deviation', 'weight': 100.0},
        {'scenario': 'rectangle', 'duration_s': 8.0, 'term': 'path_error', 'weight': 20.0}]


def _range(space, name: str) -> tuple[float, float]:
    k = space.names.index(name)
    return space.lower[k], space.upper[k]


@pytest.fixture(scope='module')
def short_config(tmp_path_factory):
    return load_tuning_config(_write(tmp_path_factory.mktemp('cfg'), _short), load_vehicle())


def test_shipped_flight_section_ties_y_to_x_and_names_node_parameters():
    cfg = load_tuning_config(SHIPPED, load_vehicle()).flight
    assert cfg.conditions == 'realistic' and len(cfg.noise_seeds) >= 2
    fo, pid = cfg.spaces['fo_ib'], cfg.spaces['pid']
    assert 'mass_estimator/lyapunov.gamma' in fo.names
    # One search per set: its attitude cascade with its position loop.
    assert {name.split('/')[0] for name in fo.names} == {
        'attitude_controller', 'position_controller', 'mass_estimator'}
    assert all(name.startswith(('attitude_controller/pid.', 'position_controller/pid.'))
               for name in pid.names)
    assert cfg.ties['fo_ib']['position_controller/ib.c11'] == 'position_controller/ib.c9'
    assert 'position_controller/ib.c11' not in fo.names
    assert cfg.ties['pid']['attitude_controller/pid.pitch_rate.kd'] == \
        'attitude_controller/pid.roll_rate.kd'
    # A gain both cascades have gets the same range in both.
    for leaf in ('roll_angle.kp', 'roll_angle.ki', 'roll_rate.kp', 'roll_rate.kd',
                 'yaw_rate.kp'):
        assert _range(fo, f'attitude_controller/fopid.{leaf}') == \
            _range(pid, f'attitude_controller/pid.{leaf}')
    # Two flights score a path: each keeps its own figure.
    assert [f.label for f in cfg.flights if f.term == 'path_error'] == [
        'path_error/rectangle', 'path_error/spiral']
    assert cfg.ideal_weight > 0


@pytest.mark.parametrize('edit, key', [
    (lambda f: f['flights'][0].update(term='itae'), 'tuning.flight.flights[0].term'),
    (lambda f: f['flights'][0].update(scenario='nowhere'), 'tuning.flight.flights[0].scenario'),
    (lambda f: f['bounds']['pid']['position_controller'].update({'pid.kq_z': [1, 2]}),
     'tuning.flight.bounds.pid.position_controller.pid.kq_z'),
    (lambda f: f['bounds']['fo_ib']['position_controller'].update({'ib.c12': 'ib.c13'}),
     'tuning.flight.bounds.fo_ib.position_controller.ib.c12'),
    (lambda f: f.update(noise_seeds=[1, 1]), 'tuning.flight.noise_seeds'),
    (lambda f: f.update(ideal_weight=-1.0), 'tuning.flight.ideal_weight'),
    (lambda f: f['flights'].append(dict(f['flights'][0])), 'tuning.flight.flights'),
    (lambda f: f['bounds']['pid']['attitude_controller'].update(
        {'pid.roll_rate.mu': [0.1, 1.0]}),
     'tuning.flight.bounds.pid.attitude_controller.pid.roll_rate.mu'),
    (lambda f: f['penalties'].update(max_error_m=0.0), 'tuning.flight.penalties.max_error_m'),
])
def test_a_bad_flight_section_is_refused_naming_the_key(tmp_path, edit, key):
    with pytest.raises(ConfigError) as err:
        load_tuning_config(_write(tmp_path, edit), load_vehicle())
    assert err.value.key == key, str(err.value)


def test_ib_equivalent_pid_is_the_characteristic_polynomial_s_coefficients():
    # s^3 + (c + c') s^2 + (c c' + 1 + sigma) s + sigma c'
    gains = ib_equivalent_pid({'ib.c7': 4.0, 'ib.c8': 20.0, 'ib.sigma_z': 2.0,
                               'ib.c9': 3.0, 'ib.c10': 10.0, 'ib.sigma_x': 2.0})
    assert gains == {'pid.kp_z': 83.0, 'pid.ki_z': 40.0, 'pid.kd_z': 24.0,
                     'pid.kp_xy': 33.0, 'pid.ki_xy': 20.0, 'pid.kd_xy': 13.0}


def test_flight_terms_against_closed_forms():
    t = np.arange(0.0, 20.0 + 1e-9, 0.002)
    held = np.zeros((t.size, 3))
    held[:, 0] = 0.3                                       # |e| = 0.3 m throughout
    sink = np.zeros((t.size, 3))
    sink[:, 2] = np.where(t >= 10.0, -0.02, 0.0)           # z sinks 2 cm at the drop
    drops = [t0 for t0, _, _ in detect_drops(t, np.where(t >= 10.0, 22.5, 25.0))]
    assert drops == [10.0]
    assert flight_term('takeoff_itae', t, held, drops, 8.0) == pytest.approx(
        0.3 * 20.0 ** 2 / 2, rel=1e-9)                       # int t e dt
    assert flight_term('takeoff_itae', t, sink, drops, 8.0) == pytest.approx(
        0.02 * (20.0 ** 2 - 10.0 ** 2) / 2, rel=1e-3)
    assert flight_term('path_error', t, held, drops, 8.0) == pytest.approx(0.3)
    assert flight_term('path_error', t, sink, drops, 8.0) == pytest.approx(
        0.02 * np.sqrt(10.0 / 12.0), rel=1e-3)
    assert flight_term('drop_deviation', t, held, drops, 8.0) == pytest.approx(0.0, abs=1e-12)
    # Measured from the 0.5 s mean at the drop's tick, which holds that tick's sample
    # (1 of 250): the reports' statistic.
    assert flight_term('drop_deviation', t, sink, drops, 8.0) == pytest.approx(
        0.02 * (1.0 - 1.0 / 250.0), rel=1e-9)
    assert flight_term('drop_deviation', t, sink, [], 8.0) == 0.0
    assert flight_term('disturbance_deviation', t, held, drops, 8.0) == pytest.approx(0.3)
    assert flight_term('disturbance_deviation', t, sink, drops, 8.0) == pytest.approx(0.02)
    with pytest.raises(ValueError, match='unknown flight term'):
        flight_term('overshoot', t, held, drops, 8.0)


def test_heading_steps_against_closed_forms():
    t = np.arange(0.0, 12.0 + 1e-9, 0.002)
    tau_s, w_s = 0.4, 4.0
    # The setpoint: 0.5 rad before settle_s (not a step), +0.5 rad at 4 s, -1 rad at 8 s,
    # followed with the first-order lag tau_s: error -step exp(-(t - t_j) / tau_s).
    ref = np.select([t < 2.0, t < 4.0, t < 8.0], [0.5, 0.0, 0.5], -0.5)
    yaw = ref.copy()
    for t_j, step in ((4.0, 0.5), (8.0, -1.0)):
        after = t >= t_j
        yaw[after] -= step * np.exp(-(t[after] - t_j) / tau_s)
    itae, overshoots = heading_steps(t, yaw, ref, 3.0)
    # int_0^W tau |s| exp(-tau / T) dtau = |s| T^2 (1 - exp(-W / T) (1 + W / T)), per step
    one = tau_s ** 2 * (1.0 - np.exp(-w_s / tau_s) * (1.0 + w_s / tau_s))
    assert itae == pytest.approx((0.5 + 1.0) * one, rel=1e-4)     # trapezoids of 2 ms
    assert overshoots == [0.0, 0.0]
    # On the setpoint but 0.1 rad past it on the 0.5 rad step: 20 %; the -1 rad step
    # overshoots downwards by 0.05 rad: 5 %.
    bumped = ref + np.where((t > 5.0) & (t < 6.0), 0.1, 0.0) \
        - np.where((t > 9.0) & (t < 10.0), 0.05, 0.0)
    assert heading_steps(t, bumped, ref, 3.0)[1] == pytest.approx([20.0, 5.0], rel=1e-9)
    # Across +-pi the step is the short way round (+0.283 rad), and so is the error.
    across = np.where(t < 4.0, 3.0, -3.0)
    itae, overshoots = heading_steps(t, np.full(t.size, 3.0), across, 3.0)
    assert itae == pytest.approx((2 * np.pi - 6.0) * 8.0 ** 2 / 2, rel=1e-9)
    assert overshoots == [0.0]


def test_the_current_vector_is_the_shipped_file_and_ties_copy_x_into_y(short_config):
    fo = FlightObjective('fo_ib', short_config)
    x = fo.current_vector()
    shipped = load_node_parameters(config_dir() / 'fo_ib.yaml', '/quad/position_controller')
    values = fo.node_values(x)
    assert values['position_controller']['ib.c8'] == shipped['ib.c8']
    assert values['position_controller']['ib.c12'] == values['position_controller']['ib.c10']
    assert values['mass_estimator']['lyapunov.gamma'] == load_node_parameters(
        config_dir() / 'fo_ib.yaml', '/quad/mass_estimator')['lyapunov.gamma']


def test_a_candidate_s_cost_does_not_depend_on_its_batch(short_config):
    pid = FlightObjective('pid', short_config)
    untuned = PidPositionGains()          # kp 8, ki 0.3, kd 4
    a = hand_set_candidate(pid, {'pid.kp_z': untuned.kp_z, 'pid.ki_z': untuned.ki_z,
                                 'pid.kd_z': untuned.kd_z})
    b = hand_set_candidate(pid, {'pid.kp_z': 83.0, 'pid.ki_z': 40.0, 'pid.kd_z': 24.0})
    together = pid.evaluate(np.stack([a, b])).cost
    swapped = pid.evaluate(np.stack([b, a])).cost
    alone = pid.evaluate(b[None, :]).cost
    assert together[1] == swapped[0] == alone[0]
    assert together[0] == swapped[1]
    # The untuned PID (kp_z 8) sinks far more after the drop than IB-sized gains.
    rows = pid.evaluate(np.stack([a, b]))
    assert rows.terms['drop_deviation'][0] > 3 * rows.terms['drop_deviation'][1]


def test_the_attitude_gains_are_part_of_the_flight(short_config):
    fo = FlightObjective('fo_ib', short_config)
    x = fo.current_vector()
    shipped = load_node_parameters(config_dir() / 'fo_ib.yaml', '/quad/attitude_controller')
    values = fo.node_values(x)['attitude_controller']
    assert values['fopid.roll_angle.ki'] == shipped['fopid.roll_angle.ki']
    assert values['fopid.pitch_rate.mu'] == values['fopid.roll_rate.mu']      # tied
    stiff = x.copy()
    stiff[fo.space.names.index('attitude_controller/fopid.roll_rate.kp')] = 1.5
    rows = fo.evaluate(np.stack([x, stiff]))
    # A 3x stiffer roll rate loop flies another flight: more thrust-to-torque chatter.
    assert rows.cost[0] != rows.cost[1]
    assert rows.chatter_n[1] > rows.chatter_n[0]


def test_ideal_weight_adds_the_same_flights_flown_under_ideal(tmp_path, short_config):
    def edit(flight):
        _short(flight)
        flight['ideal_weight'] = 0.5

    config = load_tuning_config(_write(tmp_path, edit), load_vehicle())
    both = FlightObjective('pid', config)
    realistic = FlightObjective('pid', short_config)
    ideal = FlightObjective('pid', with_conditions(config, 'ideal'))
    x = both.current_vector()[None, :]
    mixed, alone, perfect = both.evaluate(x), realistic.evaluate(x), ideal.evaluate(x)
    assert mixed.cost[0] == alone.cost[0] + 0.5 * perfect.cost[0]
    assert mixed.row(0)['ideal'] == perfect.row(0)
    assert mixed.terms['drop_deviation'][0] == alone.terms['drop_deviation'][0]
    assert perfect.ideal is None          # under ideal, ideal is not flown twice


def _alone(scenario: str, duration_s: float, term: str, weight: float, settle_s: float):
    """An edit flying one flight alone, under ideal conditions."""
    def edit(flight: dict) -> None:
        _short(flight)
        flight['conditions'] = 'ideal'
        flight['settle_s'] = settle_s
        flight['flights'] = [{'scenario': scenario, 'duration_s': duration_s,
                              'term': term, 'weight': weight}]
    return edit


#: The take-off alone, 10 s, settled from 5 s.
_takeoff = _alone('constant_mass', 10.0, 'takeoff_itae', 1.0, 5.0)
#: The heading flight alone.
_heading = _alone('heading', 18.0, 'heading_itae', 10.0, 6.0)


def test_the_requirements_are_priced_as_the_config_says(tmp_path, short_config):
    config = load_tuning_config(_write(tmp_path, _takeoff), load_vehicle())
    flight = config.flight
    fo = FlightObjective('fo_ib', config)
    # The joint run's fo_ib winner: its yaw rate loop (mu 1.23) reverses the
    # yaw torque between +-2 N m every tick on ideal rotors.
    winner = config_dir().parent / 'docs' / 'results' / 'tune_joint' / 'flight_gains_fo_ib.yaml'
    flat = {k: v for node in ('attitude_controller', 'position_controller', 'mass_estimator')
            for k, v in load_node_parameters(winner, f'/quad/{node}').items()}
    chattering = fo.space.vector({dim: flat[dim.split('/', 1)[1]] for dim in fo.space.names})
    rows = fo.evaluate(np.stack([fo.current_vector(), chattering]))
    shipped, tuned = rows.row(0), rows.row(1)
    assert shipped['torque_chatter_n_m'] < 0.1 < 3.5 < tuned['torque_chatter_n_m'] < 4.0 + 1e-6
    for row in (shipped, tuned):
        mass_excess = max(0.0, row.get('mass_error', 0.0) - flight.mass_error_tolerance)
        assert row['cost'] == pytest.approx(
            row['takeoff_itae'] + flight.chatter_per_n * row['chatter_n']
            + flight.torque_chatter_per_n_m * row['torque_chatter_n_m']
            + flight.tilt_limit_per_s * row['tilt_limit_s']
            + flight.overshoot_per_pct * row['overshoot_excess_pct']
            + flight.mass_error_per_unit * mass_excess, rel=1e-12)
    # Held at the take-off mass, an estimate is not scored as one: after the
    # first drop of airdrop m-hat stays at 25 kg against the true 22.5 kg.
    nominal = FlightObjective('fo_ib_nominal', short_config)
    held = nominal.evaluate(nominal.current_vector()[None, :])
    row, short = held.row(0), short_config.flight
    assert row['mass_error'] == pytest.approx(2.5 / 22.5, rel=1e-6)
    assert row['mass_error'] > short.mass_error_tolerance and short.mass_error_per_unit > 0
    assert row['cost'] == pytest.approx(
        100.0 * row['drop_deviation'] + 20.0 * row['path_error']
        + short.chatter_per_n * row['chatter_n']
        + short.torque_chatter_per_n_m * row['torque_chatter_n_m']
        + short.tilt_limit_per_s * row['tilt_limit_s'], rel=1e-12)


def test_a_heading_flight_scores_the_yaw_steps_of_the_flown_vehicle(tmp_path):
    config = load_tuning_config(_write(tmp_path, _heading), load_vehicle())
    flight = config.flight
    for name in ('fo_ib', 'pid'):
        objective = FlightObjective(name, config)
        row = objective.evaluate(objective.current_vector()[None, :]).row(0)
        # The same vehicle flown on its own, scored by heading_steps.
        alone = BatchRun([OfflineRun(load_scenario('heading', load_vehicle()), name,
                                     duration_s=18.0)]).run()
        itae, overshoots = heading_steps(alone.time_s, alone.yaw_rad[0],
                                         alone.attitude_setpoint_rad[0, :, 2], 6.0)
        assert len(overshoots) == 2 and itae > 0.0
        assert row['heading_itae'] == pytest.approx(itae, rel=1e-12)
        excess = sum(max(0.0, pct - flight.max_overshoot_pct) for pct in overshoots)
        assert row['overshoot_excess_pct'] == pytest.approx(excess, rel=1e-12, abs=1e-12)
        mass_excess = max(0.0, row.get('mass_error', 0.0) - flight.mass_error_tolerance)
        assert row['cost'] == pytest.approx(
            10.0 * itae + flight.chatter_per_n * row['chatter_n']
            + flight.torque_chatter_per_n_m * row['torque_chatter_n_m']
            + flight.tilt_limit_per_s * row['tilt_limit_s']
            + flight.overshoot_per_pct * excess + flight.mass_error_per_unit * mass_excess,
            rel=1e-12)


def test_take_off_overshoot_beyond_the_bound_against_a_closed_form(short_config):
    pid = FlightObjective('pid', short_config)
    bound = short_config.flight.max_overshoot_pct
    t = np.arange(0.0, 10.0 + 1e-9, 0.002)
    # Each axis from 0 to 1 m, a damped oscillation about it (39 % overshoot).
    y = 1.0 - np.exp(-t) * np.cos(np.pi * t)
    peak = 100.0 * (np.max(y) - 1.0)
    position = np.stack([y, y, y], axis=1)
    assert pid._overshoot_excess_pct(t, position, np.ones(3)) == pytest.approx(
        3 * max(0.0, peak - bound), rel=1e-6)
    assert pid._overshoot_excess_pct(t, np.minimum(position, 1.0), np.ones(3)) == 0.0


def _short_bound(flight: dict) -> None:
    """The short flights, with a 1 m bound on the error."""
    _short(flight)
    flight['penalties']['max_error_m'] = 1.0


def test_a_diverging_candidate_is_counted_and_costs_the_penalty(tmp_path):
    config = load_tuning_config(_write(tmp_path, _short_bound), load_vehicle())
    pid = FlightObjective('pid', config)
    # Integral gain 400 against a stiffness of 1: the altitude loop is unstable (it
    # limit-cycles between the thrust limits, 1.3-1.4 m RMS off the path, past the 1 m
    # bound).
    bad = hand_set_candidate(pid, {'pid.kp_z': 1.0, 'pid.kd_z': 0.5, 'pid.ki_z': 400.0,
                                   'pid.integral_limit_z_m_s': 16.0})
    row = pid.evaluate(bad[None, :]).row(0)
    flight = config.flight
    assert flight.max_error_m == 1.0
    assert row['diverged'] == 2                        # both flights, the one noise seed
    assert row['drop_deviation'] == row['path_error'] == flight.max_error_m
    assert row['cost'] == pytest.approx(
        2 * flight.diverged + (100.0 + 20.0) * flight.max_error_m
        + flight.tilt_limit_per_s * row['tilt_limit_s'])


def test_tune_gains_flight_stage_writes_loadable_files_and_the_fairness_check(tmp_path,
                                                                              short_config):
    out = tmp_path / 'out'
    code = cli.main(['--stage', 'flight', '--algorithm', 'gwo', '--budget', '30', '--runs',
                     '1', '--jobs', '1', '--quiet', '--config', short_config.source,
                     '--out', str(out)])
    assert code == 0
    data = json.loads((out / 'results.json').read_text())
    assert data['stage'] == 'flight' and set(data['winners']) == {'fo_ib', 'pid'}
    assert 'fairness' in data and isinstance(data['fairness']['holds'], bool)
    # The estimate's error is reported for the set that has one, and only for it.
    assert 0.0 <= data['winners']['fo_ib']['tuned']['mass_error'] < 1.0
    assert 'mass_error' not in data['winners']['pid']['tuned']
    text = (out / 'results.txt').read_text()
    assert 'fairness: the tuned PID' in text
    for controller, winner in data['winners'].items():
        path = out / f'flight_gains_{controller}.yaml'
        sections = {node: load_node_parameters(path, f'/quad/{node}')
                    for node in ('attitude_controller', 'position_controller',
                                 'mass_estimator')}
        # The file is the set's whole file: the cascade it was tuned with, every gain.
        assert sections['attitude_controller']['controller'] == (
            'fopid' if controller == 'fo_ib' else 'pid')
        flat = {k: v for values in sections.values() for k, v in values.items()}
        assert set(winner['parameters']) <= set(flat)
        for name, value in winner['parameters'].items():
            assert flat[name] == pytest.approx(value, rel=1e-5)
        # Re-flying what the file says gives the reported cost.
        objective = FlightObjective(controller, short_config)
        x = objective.space.vector({dim: flat[dim.split('/', 1)[1]]
                                    for dim in objective.space.names})
        assert objective.evaluate(x[None, :]).cost[0] == pytest.approx(
            winner['tuned']['cost'], rel=1e-12)


def test_a_combination_searches_each_node_within_its_parts_ranges(short_config):
    def dims(name):
        space = FlightObjective(name, short_config).space
        return {dim: _range(space, dim) for dim in space.names}

    fo, pid = dims('fo_ib'), dims('pid')
    # FOPI/FOPD attitude (fo_ib's ranges) over the PID position loop (pid's).
    fo_pid = dims('fo_pid')
    assert fo_pid == {d: b for d, b in {**fo, **pid}.items()
                      if d.startswith(('attitude_controller/fopid.', 'position_controller/'
                                       'pid.'))}
    # Held at the take-off mass: no estimator dimension. Kalman: its own, not gamma.
    assert not any(d.startswith('mass_estimator/') for d in dims('pid_ib_nominal'))
    kalman = [d for d in dims('fo_ib_kalman') if d.startswith('mass_estimator/')]
    assert kalman and all(d.startswith('mass_estimator/kalman.') for d in kalman)
    assert 'mass_estimator/lyapunov.gamma' in fo
    assert not any(d.startswith('mass_estimator/kalman.') for d in fo)
    # Ties follow their node: pitch flies roll in every combination.
    assert FlightObjective('pid_ib', short_config).ties[
        'attitude_controller/pid.pitch_angle.kp'] == 'attitude_controller/pid.roll_angle.kp'


def test_tune_gains_tunes_an_ablation_combination_and_the_ablation_flies_its_file(
        tmp_path, short_config):
    out = tmp_path / 'out'
    assert cli.main(['--stage', 'flight', '--controller', 'fo_ib_nominal', '--algorithm',
                     'gwo', '--budget', '10', '--runs', '1', '--jobs', '1', '--quiet',
                     '--config', short_config.source, '--out', str(out)]) == 0
    path = out / 'flight_gains_fo_ib_nominal.yaml'
    assert load_node_parameters(path, '/quad/mass_estimator')['lyapunov.gamma'] == \
        NO_ADAPTATION_GAMMA
    assert load_node_parameters(path, '/quad/attitude_controller')['controller'] == 'fopid'
    combination = BY_NAME['fo_ib_nominal']
    assert gains_file(combination, out) == path and gains_file(BY_NAME['pid'], out) is None
    flown = fly(combination, 'constant_mass', 'ideal', out)
    # m-hat held at the scenario's take-off mass, the file's position gains flown.
    assert np.ptp(flown.mass_estimate_kg) < 1e-6
    assert flown.mass_estimate_kg[0] == pytest.approx(flown.mass_kg[0])
    winner = json.loads((out / 'results.json').read_text())['winners']['fo_ib_nominal']
    assert load_node_parameters(path, '/quad/position_controller')['ib.c7'] == \
        pytest.approx(winner['parameters']['ib.c7'], rel=1e-5)


@pytest.mark.parametrize('controller', ['fopid', 'pid,fopid', 'both,pid', 'ablation,fo_pid'])
def test_a_controller_of_the_other_stage_exits_2(tmp_path, capsys, controller):
    assert cli.main(['--stage', 'flight', '--controller', controller, '--out',
                     str(tmp_path)]) == 2
    assert 'not tuned by the flight stage' in capsys.readouterr().err
