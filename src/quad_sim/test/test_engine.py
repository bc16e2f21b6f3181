"""The offline engine's helpers."""

import numpy as np

from quad_common.config import load_vehicle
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
