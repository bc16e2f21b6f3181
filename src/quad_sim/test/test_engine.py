"""The offline engine's helpers."""

import numpy as np
import pytest

from quad_common.config import ConfigError, load_vehicle
from quad_sim.engine.offline import OfflineRun, run_many
from quad_sim.scenario import load_scenario


def test_run_many_flies_each_vehicle_like_one_run():
    vehicle = load_vehicle()
    scenario = load_scenario('constant_mass', vehicle)
    finals = run_many([scenario, scenario], 'fo_ib', duration_s=1.0, vehicle=vehicle)
    one = OfflineRun(scenario, 'fo_ib', duration_s=1.0, vehicle=vehicle).run()
    assert finals.shape == (2, 3)
    np.testing.assert_array_equal(finals[0], one.position_m[-1])
    np.testing.assert_array_equal(finals[1], one.position_m[-1])
    assert one.position_m[-1][2] > 0.05                   # climbing towards 1 m


def test_the_engine_refuses_a_from_the_commanded_flows():
    """Eq. (33)'s a from /quad/payload/flow is the node's: the engine says so, not a = 0."""
    vehicle = load_vehicle()
    with pytest.raises(ConfigError, match='fly it with run_scenario') as info:
        OfflineRun(load_scenario('spraying_known_rate', vehicle), 'fo_ib')
    assert info.value.key == 'scenario.known_mass_rate'
    OfflineRun(load_scenario('spraying_known_rate', vehicle), 'pid')   # no estimator: flies
    with pytest.raises(ConfigError, match='fly it with run_scenario') as info:
        OfflineRun(load_scenario('spraying', vehicle), 'fo_ib',
                   overrides={'mass_estimator': {'mass_rate_from_flow': True}})
    assert info.value.key == 'mass_rate_from_flow'
