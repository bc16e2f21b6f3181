"""The compiled batch engine flies exactly the offline engine's flights.

Every recorded value of :class:`quad_sim.batch.engine.BatchRun` must equal
(``==``, NaN where the reference has NaN) the row :class:`OfflineRun.run`
records for the same scenario: whole paper scenarios with drops, a flow,
disturbance forces and trajectories, both controller sets and both mass
estimators, ideal motors and rotor lag, one vehicle at a time and mixed in one
batch.
"""

import math
from dataclasses import replace

import numpy as np
import pytest

from quad_common.config import load_vehicle
from quad_sim.batch.engine import ROW_WIDTH, BatchRun
from quad_sim.engine import OfflineRun
from quad_sim.scenario import load_scenario


@pytest.fixture(scope='module')
def vehicle():
    return load_vehicle()


def reference_rows(trajectory) -> np.ndarray:
    """An OfflineRun trajectory in the batch's row layout (ROW_* columns)."""
    t = trajectory
    return np.column_stack([t.position_m, t.velocity_m_s, t.quaternion_xyzw,
                            t.body_rates_rad_s, t.mass_kg, t.mass_estimate_kg, t.wrench,
                            t.reference_m, t.disturbance_estimate_n])


def assert_same_flight(rows: np.ndarray, trajectory) -> None:
    expected = reference_rows(trajectory)
    assert expected.shape == rows.shape == (len(trajectory.time_s), ROW_WIDTH)
    same = (rows == expected) | (np.isnan(rows) & np.isnan(expected))
    bad = np.argwhere(~same)
    assert bad.size == 0, (f'{len(bad)} values differ; first at tick {bad[0][0]} column '
                           f'{bad[0][1]}: {rows[tuple(bad[0])]!r} != {expected[tuple(bad[0])]!r}')


@pytest.mark.parametrize('scenario_name, controller_set, estimator', [
    ('constant_mass', 'fo_ib', 'lyapunov'),
    ('airdrop', 'fo_ib', 'lyapunov'),         # six drops of 2.5 kg
    ('spraying', 'fo_ib', 'lyapunov'),        # 16 kg sprayed over 90 s, the tank empties
    ('disturbance', 'fo_ib', 'lyapunov'),     # force steps on x, y, z
    ('spiral', 'fo_ib', 'lyapunov'),          # a trajectory setpoint
    ('airdrop', 'fo_ib', 'kalman'),
    ('constant_mass', 'pid', 'lyapunov'),
    ('rectangle', 'pid', 'lyapunov'),         # a trajectory and drops
])
def test_whole_scenario_equals_the_offline_engine(vehicle, scenario_name, controller_set,
                                                  estimator):
    scenario = load_scenario(scenario_name, vehicle)
    batch = BatchRun([OfflineRun(scenario, controller_set, estimator=estimator,
                                 vehicle=vehicle)])
    flown = batch.run()
    reference = OfflineRun(scenario, controller_set, estimator=estimator,
                           vehicle=vehicle).run()
    np.testing.assert_array_equal(flown.time_s, reference.time_s)
    assert_same_flight(flown.rows[0], reference)
    as_offline = flown.trajectory(0)
    for name in reference.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(as_offline, name), getattr(reference, name),
                                      err_msg=name)


@pytest.mark.parametrize('scenario_name, tau_s', [
    ('constant_mass', 0.02),                  # take-off with lagged rotors
    ('airdrop', 0.05),
])
def test_lagged_rotors_fly_the_offline_engine_s_flight(vehicle, scenario_name, tau_s):
    lagged = replace(vehicle, motor_time_constant_s=tau_s).validate()
    scenario = load_scenario(scenario_name, lagged)
    flown = BatchRun([OfflineRun(scenario, 'fo_ib', vehicle=lagged)]).run()
    assert_same_flight(flown.rows[0], OfflineRun(scenario, 'fo_ib', vehicle=lagged).run())


def test_a_mixed_batch_flies_each_vehicle_as_alone(vehicle):
    """Different scenarios, sets, gains, fractional methods and sizes in one batch."""
    duration_s = 14.0
    attitude = 'attitude_controller'
    specs = [
        ('airdrop', 'fo_ib', {}),
        ('spiral', 'fo_ib', {attitude: {'fopid.roll_angle.lambda': 0.85,
                                        'fopid.pitch_rate.mu': 0.6,
                                        'fopid.fractional.oustaloup_n': 3}}),
        ('constant_mass', 'fo_ib', {attitude: {'fopid.fractional.method': 'grunwald_letnikov',
                                               'fopid.fractional.gl_memory_s': 0.5}}),
        ('disturbance', 'pid', {}),
        ('rectangle', 'pid', {attitude: {'pid.roll_angle.kp': 60.0}}),
    ]

    def runs():
        return [OfflineRun(load_scenario(name, vehicle), controller_set, duration_s=duration_s,
                           vehicle=vehicle, overrides=overrides)
                for name, controller_set, overrides in specs]

    batch = BatchRun(runs())
    flown = batch.run()
    last = batch.run(record=False)
    for i, run in enumerate(runs()):
        reference = run.run()
        assert_same_flight(flown.rows[i], reference)
        np.testing.assert_array_equal(last.rows[i, 0], flown.rows[i, -1])
    np.testing.assert_array_equal(last.time_s, flown.time_s[-1:])


def test_runs_repeat_and_leave_their_objects_untouched(vehicle):
    scenario = load_scenario('airdrop', vehicle)
    run = OfflineRun(scenario, 'fo_ib', duration_s=12.0, vehicle=vehicle)
    batch = BatchRun([run, run])
    first, second = batch.run(), batch.run()
    np.testing.assert_array_equal(first.rows, second.rows)
    np.testing.assert_array_equal(first.rows[0], first.rows[1])
    # The OfflineRun was only packed: it still flies its own, identical flight.
    assert_same_flight(first.rows[0], run.run())


@pytest.mark.parametrize('estimator, field', [('lyapunov', 'mass_kg'), ('kalman', 'variance')])
def test_a_refused_estimator_step_makes_that_vehicle_s_rows_nan(vehicle, estimator, field):
    scenario = load_scenario('constant_mass', vehicle)
    runs = [OfflineRun(scenario, 'fo_ib', duration_s=1.0, vehicle=vehicle, estimator=estimator)
            for _ in range(2)]
    # A NaN in the first vehicle's estimator state (the batch copies the stage's record).
    runs[0].stages.estimator.record['state'][estimator][field] = math.nan
    flown = BatchRun(runs).run()
    assert np.isnan(flown.rows[0]).all()           # refused at tick 0: NaN from there on
    assert np.isfinite(flown.rows[1, :, :14]).all()
    assert_same_flight(flown.rows[1], runs[1].run())


def test_what_the_batch_cannot_fly_is_refused_by_name(vehicle):
    scenario = load_scenario('constant_mass', vehicle)
    with pytest.raises(ValueError, match='at least one'):
        BatchRun([])
    with pytest.raises(ValueError, match='same schedule and duration'):
        BatchRun([OfflineRun(scenario, 'fo_ib', duration_s=2.0, vehicle=vehicle),
                  OfflineRun(scenario, 'fo_ib', duration_s=3.0, vehicle=vehicle)])


def test_a_vehicle_whose_position_tick_fails_records_nan_and_the_others_fly_on(vehicle):
    """A non-finite D_hat (written into the stage before the batch copies it): NaN rows."""
    scenario = load_scenario('constant_mass', vehicle)
    bad = OfflineRun(scenario, 'fo_ib', duration_s=2.0, vehicle=vehicle)
    bad.stages.position.arrays.position[0].controller.d_hat_n[0] = np.nan
    flown = BatchRun([bad, OfflineRun(scenario, 'fo_ib', duration_s=2.0,
                                      vehicle=vehicle)]).run()
    assert np.isnan(flown.rows[0]).all()          # refused at tick 0: nothing flown
    assert_same_flight(flown.rows[1], OfflineRun(scenario, 'fo_ib', duration_s=2.0,
                                                 vehicle=vehicle).run())
