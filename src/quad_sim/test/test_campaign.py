"""Campaigns without a cluster: the spec's checks, the worlds, a chunk's rows, the intervals."""

import math
from pathlib import Path

import numpy as np
import pytest

from quad_common.config import ConfigError, config_dir, load_vehicle
from quad_sim.campaign.flights import flight_figures, fly_chunk
from quad_sim.campaign.spec import load_campaign
from quad_sim.campaign.stats import (binomial_interval, bootstrap_interval, paired_differences,
                                     percentile)
from quad_sim.campaign.worlds import sample_values, sample_world
from quad_sim.conditions import load_conditions
from quad_sim.engine.batch import ROW_MASS, ROW_POSITION, ROW_REFERENCE, ROW_WIDTH, ROW_WRENCH
from quad_sim.scenario import load_scenario

VEHICLE = load_vehicle()

SHORT = """campaign:
  description: a short airdrop for the tests
  scenario: airdrop
  controllers: [fo_ib, pid]
  conditions: realistic
  flights: 6
  seed: 7
  duration_s: 9.0
  sample:
    takeoff_mass_kg: {uniform: [12.0, 25.0]}
    drops.count: {uniform: [1, 2]}
    drops.first_s: {uniform: [5.0, 6.0]}
    drops.every_s: {choice: [1.5, 2.0]}
    plant.inertia_factor: {lognormal: {median: 1.0, sigma: 0.1, min: 0.8, max: 1.2}}
    sensors.noise_scale: {normal: {mean: 1.0, std: 0.2, min: 0.5, max: 1.5}}
    sensors.latency_ticks: {choice: [1, 3]}
"""


def write_spec(tmp_path: Path, text: str) -> Path:
    path = tmp_path / 'spec.yaml'
    path.write_text(text, encoding='utf-8')
    return path


@pytest.fixture
def short(tmp_path):
    return load_campaign(write_spec(tmp_path, SHORT), VEHICLE)


def test_the_shipped_campaigns_load():
    for path in sorted((config_dir() / 'campaigns').glob('*.yaml')):
        spec = load_campaign(path.stem, VEHICLE)
        assert spec.flights >= 500 and {'fo_ib', 'pid'} <= set(spec.controllers), path


def test_worlds_of_gives_the_same_worlds(tmp_path):
    text = """campaign:
  worlds_of: airdrop_robustness
  controllers: [fo_ib, pid_ib]
  flights: 20
"""
    spec = load_campaign(write_spec(tmp_path, text), VEHICLE)
    theirs = load_campaign('airdrop_robustness', VEHICLE)
    assert (spec.scenario, spec.conditions, spec.seed, spec.sample) == (
        theirs.scenario, theirs.conditions, theirs.seed, theirs.sample)
    assert all(sample_values(spec, i) == sample_values(theirs, i) for i in range(20))
    with pytest.raises(ConfigError) as error:
        load_campaign(write_spec(tmp_path, text + '  seed: 3\n'), VEHICLE)
    assert error.value.key == 'campaign.seed' and 'comes from worlds_of' in error.value.problem
    with pytest.raises(ConfigError) as error:
        load_campaign(write_spec(tmp_path, text.replace('airdrop_robustness', 'nowhere')),
                      VEHICLE)
    assert error.value.key == 'campaign.worlds_of' and 'no such campaign' in str(error.value)


def _pid_file(tmp_path: Path, kp_z: float) -> Path:
    """config/pid.yaml with another position kp_z."""
    import yaml
    data = yaml.safe_load((config_dir() / 'pid.yaml').read_text())
    data['/quad/position_controller']['ros__parameters']['pid.kp_z'] = kp_z
    path = tmp_path / f'pid_{kp_z:g}.yaml'
    path.write_text(yaml.safe_dump(data), encoding='utf-8')
    return path


def test_a_sets_own_gains_fly_and_a_bad_file_is_refused(short, tmp_path):
    from quad_common.param_spec import load_node_parameters
    shipped = load_node_parameters(config_dir() / 'pid.yaml', '/quad/position_controller')
    same, other = _pid_file(tmp_path, shipped['pid.kp_z']), _pid_file(tmp_path, 3.0)

    def with_gains(path) -> str:
        return SHORT.replace('  sample:', f'  gains: {{pid: {path}}}\n  sample:')
    scenario, conditions = load_scenario(short.scenario, VEHICLE), load_conditions('ideal')

    def pid_row(spec):
        return next(r for r in fly_chunk(spec, scenario, conditions, [0])
                    if r['controller'] == 'pid')
    base = pid_row(short)
    assert pid_row(load_campaign(write_spec(tmp_path, with_gains(same)), VEHICLE)) == base
    changed = pid_row(load_campaign(write_spec(tmp_path, with_gains(other)), VEHICLE))
    assert changed['settling_z_s'] != base['settling_z_s']
    for path, words in ((_pid_file(tmp_path, -1.0), 'pid.kp_z'),
                        (tmp_path / 'missing.yaml', 'no such parameter file')):
        with pytest.raises(ConfigError) as error:
            load_campaign(write_spec(tmp_path, with_gains(path)), VEHICLE)
        assert error.value.key == 'campaign.gains.pid' and words in str(error.value)
    with pytest.raises(ConfigError) as error:
        load_campaign(write_spec(tmp_path, with_gains(same).replace('{pid:', '{fo_pid:')),
                      VEHICLE)
    assert error.value.key == 'campaign.gains.fo_pid' and 'not one of' in error.value.problem


@pytest.mark.parametrize('edit, key, words', [
    (('  seed: 7', '  seeds: 7'), 'campaign.seeds', 'unknown key'),
    (('takeoff_mass_kg', 'take_off_mass_kg'), 'campaign.sample.take_off_mass_kg',
     'unknown quantity'),
    (('[12.0, 25.0]', '[5.0, 25.0]'), 'campaign.sample.takeoff_mass_kg.uniform',
     "outside takeoff_mass_kg's range [9, 25]"),
    (('drops.count: {uniform: [1, 2]}', 'drops.count: {normal: {mean: 2, std: 1}}'),
     'campaign.sample.drops.count.normal', 'integer: use uniform or choice'),
    (('[1, 3]', '[1, 2.5]'), 'campaign.sample.sensors.latency_ticks.choice', 'an integer'),
    (('[fo_ib, pid]', '[fo_ib, fo_ib]'), 'campaign.controllers', 'distinct'),
    (('[fo_ib, pid]', '[fo_ib, lqr]'), 'campaign.controllers[1]', "unknown set 'lqr'"),
    (('scenario: airdrop', 'scenario: airdrops'), 'campaign.scenario', 'no such scenario'),
    (('std: 0.2, min: 0.5', 'std: -0.2, min: 0.5'), 'campaign.sample.sensors.noise_scale.'
     'normal.std', 'must be >= 0'),
    (('{uniform: [5.0, 6.0]}', '{uniform: [6.0, 5.0]}'), 'campaign.sample.drops.first_s.uniform',
     'low <= high'),
    (('  duration_s: 9.0', '  duration_s: 9.0\n  limits: {max_error_m: -1.0}'),
     'campaign.limits.max_error_m', 'must be in (0, inf)'),
    (('  duration_s: 9.0', '  duration_s: 9.0\n  limits: {max_errors_m: 1.0}'),
     'campaign.limits.max_errors_m', 'unknown parameter'),
])
def test_a_bad_spec_names_its_key(tmp_path, edit, key, words):
    assert edit[0] in SHORT
    with pytest.raises(ConfigError) as error:
        load_campaign(write_spec(tmp_path, SHORT.replace(*edit)), VEHICLE)
    assert error.value.key == key and words in error.value.problem, str(error.value)


def test_a_world_depends_on_the_seed_and_its_index_only(short):
    again = short.with_run_options(flights=1000)
    assert sample_values(short, 4) == sample_values(again, 4)
    assert sample_values(short, 4) != sample_values(short, 5)
    assert sample_values(short, 4) != sample_values(short.with_run_options(seed=8), 4)
    values = [sample_values(short, i) for i in range(200)]
    for name, distribution in short.sample:
        drawn = np.array([v[name] for v in values])
        if distribution.kind == 'choice':
            assert set(drawn) == set(distribution.values), name
        elif distribution.kind == 'uniform':
            assert distribution.values[0] <= drawn.min() and drawn.max() <= \
                distribution.values[1], name
        else:
            assert distribution.low <= drawn.min() and drawn.max() <= distribution.high, name


def test_a_world_is_its_draws(short):
    scenario = load_scenario(short.scenario, VEHICLE)
    conditions = load_conditions(short.conditions)
    world = sample_world(short, 3, scenario, conditions, VEHICLE)
    v = world.values
    assert world.scenario.initial_mass_kg == pytest.approx(v['takeoff_mass_kg'])
    drops = world.scenario.program.drops
    assert len(drops) == v['drops.count']
    assert drops[0].t_s == v['drops.first_s']
    assert [d.t_s - drops[0].t_s for d in drops] == pytest.approx(
        [k * v['drops.every_s'] for k in range(len(drops))])
    assert world.conditions.sensors.seed == v['noise_seed']
    assert world.conditions.sensors.latency_ticks == v['sensors.latency_ticks']
    assert world.conditions.plant.inertia_y_factor == v['plant.inertia_factor']
    assert world.conditions.sensors.position_noise_m == pytest.approx(
        conditions.sensors.position_noise_m * v['sensors.noise_scale'])
    assert world.conditions.actuators == conditions.actuators   # not sampled: the base's


def test_releases_beyond_the_payload_are_cut(tmp_path):
    text = SHORT.replace('{uniform: [12.0, 25.0]}', '{choice: [12.0]}').replace(
        'drops.count: {uniform: [1, 2]}', 'drops.count: {choice: [4]}\n'
        '    drops.mass_kg: {choice: [1.25]}')
    spec = load_campaign(write_spec(tmp_path, text), VEHICLE)
    world = sample_world(spec, 0, load_scenario('airdrop', VEHICLE), load_conditions('ideal'),
                         VEHICLE)
    payload = 12.0 - VEHICLE.airframe_mass_kg
    assert [d.mass_kg for d in world.scenario.program.drops] == pytest.approx(
        [1.25, 1.25, payload - 2.5])
    assert world.released_kg == pytest.approx(payload)


def test_force_and_flow_scales(tmp_path):
    forces = load_campaign(write_spec(tmp_path, SHORT.replace('scenario: airdrop',
                                                              'scenario: disturbance').replace(
        '  sample:', '  sample:\n    disturbance.scale: {choice: [2.0]}\n'
        '    disturbance.delay_s: {choice: [1.5]}')), VEHICLE)
    base = load_scenario('disturbance', VEHICLE)
    world = sample_world(forces, 0, base, load_conditions('ideal'), VEHICLE)
    assert [(f.t_s, f.force_n) for f in world.scenario.program.forces] == [
        (f.t_s + 1.5, tuple(2.0 * c for c in f.force_n)) for f in base.program.forces]
    flow = load_campaign(write_spec(tmp_path, SHORT.replace('scenario: airdrop',
                                                            'scenario: spraying').replace(
        '  sample:', '  sample:\n    flow.scale: {choice: [1.5]}')), VEHICLE)
    base = load_scenario('spraying', VEHICLE)
    world = sample_world(flow, 0, base, load_conditions('ideal'), VEHICLE)
    (scaled,), (shipped,) = world.scenario.program.flows, base.program.flows
    assert scaled.points_kg_s == tuple((t, 1.5 * r) for t, r in shipped.points_kg_s)
    # 1.5 x 16 kg would be sprayed: the tank holds the sampled payload, which is what leaves.
    assert world.released_kg == pytest.approx(world.scenario.initial_payload_kg)


def test_a_flights_row_does_not_depend_on_its_chunk(short):
    scenario = load_scenario(short.scenario, VEHICLE)
    conditions = load_conditions(short.conditions)
    together = fly_chunk(short, scenario, conditions, [0, 1, 2])
    alone = fly_chunk(short, scenario, conditions, [1])
    pick = [r for r in together if r['flight'] == 1]
    assert len(pick) == len(alone) == 2

    def same(a, b):
        return a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b))
    for a, b in zip(pick, alone):
        assert a.keys() == b.keys()
        assert all(same(a[k], b[k]) for k in a), {k: (a[k], b[k]) for k in a
                                                   if not same(a[k], b[k])}
    fo_ib = next(r for r in together if r['controller'] == 'fo_ib')
    pid = next(r for r in together if r['controller'] == 'pid')
    assert fo_ib['sample.takeoff_mass_kg'] == pid['sample.takeoff_mass_kg']   # paired
    assert not fo_ib['failed'] and math.isfinite(fo_ib['mass_peak_error_pct'])
    assert 0.0 <= fo_ib['mass_final_error_pct'] <= fo_ib['mass_peak_error_pct']
    assert math.isnan(pid['mass_peak_error_pct']) and math.isnan(pid['mass_final_error_pct'])
    assert 0.0 < fo_ib['mass_change_deviation_m'] < 0.2


def _hover_rows(t, z):
    rows = np.zeros((t.size, ROW_WIDTH))
    rows[:, ROW_POSITION] = [1.0, 1.0, 1.0]
    rows[:, ROW_POSITION.start + 2] = z
    rows[:, ROW_REFERENCE] = [1.0, 1.0, 1.0]
    rows[:, ROW_MASS] = 20.0
    rows[:, ROW_MASS + 1] = 20.0
    rows[:, ROW_WRENCH.start] = 20.0 * VEHICLE.gravity_m_s2   # hover U1: within the limits
    return rows


@pytest.mark.parametrize('z_at_8s, failure', [(1.0, ''), (0.02, 'ground_strike'),
                                              (3.5, 'flight_box'), (math.nan, 'diverged')])
def test_failures_are_named(short, z_at_8s, failure):
    world = sample_world(short, 0, load_scenario('airdrop', VEHICLE), load_conditions('ideal'),
                         VEHICLE)
    t = np.arange(0.0, 9.0, 0.002)
    z = np.where(t >= 8.0, z_at_8s, 1.0)
    out = flight_figures(short, world, t, _hover_rows(t, z), VEHICLE, True)
    assert out['failure'] == failure and out['failed'] == bool(failure)
    if not failure:
        assert out['saturated_s'] == 0.0 and out['final_error_m'] == pytest.approx(0.0)


def test_binomial_interval_is_clopper_pearson():
    # k = 0 and k = n have closed forms: 1 - (alpha/2)^(1/n) and (alpha/2)^(1/n).
    none = binomial_interval(0, 20)
    assert none.value == 0.0 and none.low == 0.0
    assert none.high == pytest.approx(1.0 - 0.025 ** (1.0 / 20))
    every = binomial_interval(20, 20)
    assert every.low == pytest.approx(0.025 ** (1.0 / 20)) and every.high == 1.0
    half = binomial_interval(5, 10)
    assert half.low == pytest.approx(0.187086, abs=1e-6)       # the textbook value
    assert half.high == pytest.approx(0.812914, abs=1e-6)


def test_bootstrap_and_paired_differences():
    rng = np.random.default_rng(0)
    constant = bootstrap_interval(np.full(50, 3.0), np.mean, rng)
    assert (constant.value, constant.low, constant.high, constant.n) == (3.0, 3.0, 3.0, 50)
    x = rng.normal(10.0, 1.0, 400)
    mean = bootstrap_interval(np.append(x, np.nan), np.mean, rng)
    assert mean.n == 400 and mean.low < 10.0 < mean.high
    assert mean.high - mean.low == pytest.approx(2 * 1.96 / math.sqrt(400), rel=0.2)
    p95 = bootstrap_interval(x, percentile(95.0), rng)
    assert p95.low < 10.0 + 1.645 < p95.high
    a, b = x - 0.5, x
    diff = paired_differences(a, b, rng)
    assert diff.mean.value == pytest.approx(-0.5) and diff.a_better == 1.0 and diff.n == 400
    assert paired_differences(np.full(3, np.nan), b[:3], rng) is None
