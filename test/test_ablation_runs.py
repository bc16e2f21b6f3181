"""``run_scenario --controller NAME`` flies an ablation combination as ROS nodes.

The lockstep run of a combination (a shipped set with another attitude
cascade, or with the mass held at its nominal value) must fly the offline
engine's floats of the same combination (``quad_sim.analysis.ablation``),
and its as-flown parameters must say what the name says.
"""

from __future__ import annotations

import pytest
import yaml

from quad_common.config import load_vehicle

from quad_sim.analysis.ablation import COMBINATIONS, overrides_of
from quad_sim.scenario import load_scenario

from system_helpers import largest_engine_difference, run_scenario

BY_NAME = {c.name: c for c in COMBINATIONS}
DURATION_S = 12.0          # airdrop's first drop is at 10 s


@pytest.mark.parametrize('name', ['fo_pid', 'pid_ib_nominal'])
def test_a_combination_flies_the_engine_s_floats_and_its_parameters(name, tmp_path):
    # Its overrides file lives in a directory of its own under TMPDIR, for the run only.
    scratch, run_dir = tmp_path / 'tmp', tmp_path / 'run'
    scratch.mkdir()
    result = run_scenario(run_dir, 'airdrop', '--controller', name, '--duration',
                          str(DURATION_S), '--no-report', env={'TMPDIR': str(scratch)})
    assert result.returncode == 0, f'{result.stdout}\n{result.stderr}'
    left = [p.name for p in scratch.iterdir() if p.name.startswith(f'{name}-')]
    assert left == [], f'the overrides file outlived the run: {left}'
    combination = BY_NAME[name]
    assert f'{name}: the {combination.base_set} set' in result.stdout
    scenario = load_scenario('airdrop', load_vehicle())
    overrides = overrides_of(combination, scenario.initial_mass_kg)
    assert largest_engine_difference(run_dir / 'bag', 'airdrop', combination.base_set,
                                     DURATION_S, estimator=combination.estimator,
                                     overrides=overrides) <= 1e-9
    flown = yaml.safe_load((run_dir / 'params.yaml').read_text())
    attitude = flown['/quad/attitude_controller']['ros__parameters']['controller']
    position = flown['/quad/position_controller']['ros__parameters']['controller']
    assert (attitude, position) == {'fo_pid': ('fopid', 'pid'),
                                    'pid_ib_nominal': ('pid', 'ib')}[name]
    if name == 'pid_ib_nominal':
        estimator = flown['/quad/mass_estimator']['ros__parameters']
        assert estimator['initial_mass_kg'] == scenario.initial_mass_kg
