"""The shipped scenario files: each loads; airdrop_20kg flies inside the estimator's bounds.

airdrop_20kg is flown on the offline engine (the nodes run the same kernels on
the same schedule) and judged by the report's metrics on its true state.
"""

import numpy as np
import pytest

from quad_common.config import load_vehicle
from quad_sim.analysis import metrics
from quad_sim.analysis.metrics import PoseReference, RunSignals, Series
from quad_sim.scenario import PASS_CRITERIA_KEYS, available_scenarios, load_scenario

VEHICLE = load_vehicle()


@pytest.mark.parametrize('name', available_scenarios())
def test_every_shipped_scenario_loads(name):
    scenario = load_scenario(name, VEHICLE)
    assert set(scenario.pass_criteria) <= PASS_CRITERIA_KEYS


def test_airdrop_20kg_is_airdrop_from_20_kg_and_meets_its_criteria():
    from mass_estimator.config import MassBounds
    from quad_sim.engine import OfflineRun
    heavy, light = load_scenario('airdrop', VEHICLE), load_scenario('airdrop_20kg', VEHICLE)
    assert light.initial_mass_kg == 20.0 and heavy.initial_mass_kg == 25.0
    assert light.program.drops == heavy.program.drops[:4]          # 20 -> 10 kg
    assert light.pass_criteria == heavy.pass_criteria
    bounds = MassBounds()
    masses = 20.0 - 2.5 * np.arange(5)
    assert np.all((masses > bounds.mass_min_kg) & (masses < bounds.mass_max_kg))

    run = OfflineRun(light, 'fo_ib', vehicle=VEHICLE).run()
    t, est = run.time_s, run.mass_estimate_kg
    ok = np.isfinite(est)
    signals = RunSignals(position=Series(t, run.position_m),
                         programs=(PoseReference(0.0, (1.0, 1.0, 1.0)),),
                         true_mass=Series(t, run.mass_kg), mass_estimate=Series(t[ok], est[ok]),
                         state_source=metrics.GROUND_TRUTH)
    result = metrics.analyse_run(signals, light.pass_criteria, missed_deadlines=0)
    assert result.verdict == 'pass', result.criteria
    assert len(result.mass_changes) == 4
    # Inside the bounds an overshoot can show: m_hat reaches the 25 kg bound at take-off.
    assert result.mass_estimate.from_start.peak_overshoot_kg == pytest.approx(5.0, abs=1e-6)


def test_spraying_known_rate_is_spraying_with_the_flow_told_to_the_estimator(tmp_path):
    from quad_common.config import ConfigError
    plain = load_scenario('spraying', VEHICLE)
    known = load_scenario('spraying_known_rate', VEHICLE)
    assert (plain.known_mass_rate, known.known_mass_rate) == ('zero', 'flow')
    assert known.program == plain.program
    assert known.initial_payload_kg == plain.initial_payload_kg
    assert known.duration_s == plain.duration_s and known.pass_criteria == plain.pass_criteria
    bad = tmp_path / 'bad.yaml'
    bad.write_text('scenario:\n  duration_s: 1.0\n  known_mass_rate: sensor\n'
                   '  setpoints:\n    - {t_s: 0.0, position_m: [0.0, 0.0, 1.0]}\n')
    with pytest.raises(ConfigError, match="known_mass_rate: is 'sensor'; must be one of zero, "
                       'flow'):
        load_scenario(str(bad), VEHICLE)
