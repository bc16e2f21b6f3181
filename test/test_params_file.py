"""``run_scenario --params-file``: a tuned attitude gains file reaches the node and flies.

A ``tune_gains``-style file (written by the tuner's own writer, in the format
of ``runs/tune_gains/attitude_gains_fopid.yaml``) with other roll and pitch
angle gains than ``config/fo_ib.yaml`` is flown for 2 s of ``constant_mass``.
The run writes what it flew to ``DIR/params.yaml``, and the recorded flight is
the offline engine's with that file (the nodes' own code, to 1e-9 m), not the
one with the set's gains: the gains reached the attitude controller. At 2 s
the vehicle is still on its way to (1, 1, 1) and m-hat still converging,
so the run also fails the scenario's final position and mass criteria: it
says so and exits 3.
"""

import numpy as np

from quad_common.config import config_dir, load_vehicle
from quad_common.conversions import odometry_from_msg
from quad_common.param_spec import load_node_parameters

from quad_sim.bag import open_bag
from fo_attitude_controller.parameters import PARAMETERS as ATTITUDE_PARAMETERS
from quad_sim.engine.offline import OfflineRun
from quad_sim.scenario import load_scenario
from quad_sim.tuning.output import parameter_file_text

from system_helpers import load_report, run_scenario

DURATION_S = 2.0
ATTITUDE = '/quad/attitude_controller'
TUNED = {'fopid.roll_angle.kp': 40.0, 'fopid.pitch_angle.kp': 45.0}


def test_a_gains_file_is_flown_recorded_and_judged(tmp_path):
    values = load_node_parameters(config_dir() / 'fo_ib.yaml', ATTITUDE)
    defaults = {spec.name: spec.default for spec in ATTITUDE_PARAMETERS}
    assert all(values.get(k, defaults[k]) != v for k, v in TUNED.items())
    values.update(TUNED)
    gains = tmp_path / 'attitude_gains_fopid.yaml'
    gains.write_text(parameter_file_text(values, ['attitude_controller_node parameters (fopid)',
                                                  'Use: --params-file <this file>']))
    out = tmp_path / 'run'
    result = run_scenario(out, 'constant_mass', '--duration', f'{DURATION_S:g}',
                          '--params-file', str(gains))
    assert result.returncode == 3, f'{result.stdout}\n{result.stderr}'
    flown = out / 'params.yaml'
    assert f'then {gains}; as flown: {flown}' in result.stdout
    assert all(load_node_parameters(flown, ATTITUDE)[k] == v for k, v in TUNED.items())

    # The flight is the one of the flown file, and measurably not the set's.
    recorded = np.array([odometry_from_msg(m.deserialize())[0] for m in
                         open_bag(out / 'bag').messages(topics=['/quad/odom'])])
    scenario = load_scenario('constant_mass', load_vehicle())
    predicted = {name: OfflineRun(scenario, 'fo_ib', duration_s=DURATION_S,
                                  params_path=path).run().position_m
                 for name, path in (('flown', flown), ('set', config_dir() / 'fo_ib.yaml'))}
    assert recorded.shape == predicted['flown'].shape
    assert np.abs(recorded - predicted['flown']).max() <= 1e-9
    assert np.abs(recorded - predicted['set']).max() > 1e-3

    # Judged: the report's failed criterion and the verdict, on the console.
    report = load_report(out)
    # At 2 s the vehicle is still climbing, and m-hat still converging (within 2 % from
    # 2.2 s with the shipped gains): both criteria fail, the deadlines' passes.
    failed = {c['name']: c for c in report['criteria'] if c['status'] == 'fail'}
    assert sorted(failed) == ['final_position_error_m', 'mass_estimate_error_ratio'], \
        report['criteria']
    lines = result.stdout.splitlines()
    (line,) = [ln for ln in lines if ln.strip().startswith('final position error ')]
    assert f'{failed["final_position_error_m"]["value"]:.4g} m <= 0.02 m  FAIL' in line
    assert '  verdict: FAIL (2 of 3 criteria failed: final position error, mass estimate ' \
        'error)' in lines, result.stdout
    assert 'completed but failed the pass criteria (exit status 3' in result.stderr
