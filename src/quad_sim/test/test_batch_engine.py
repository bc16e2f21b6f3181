"""The compiled engine flies each vehicle of a batch exactly as it flies it alone.

Every recorded value of a mixed :class:`quad_sim.engine.batch.BatchRun`
(scenarios with drops, flows, forces and trajectories, both controller
sets, different gains, fractional methods and memory sizes) must equal
(``==``, NaN where it has NaN) the row of that vehicle's own
``OfflineRun.run()``, a batch of one. That the engine flies the lockstep ROS
run's floats is ``test/test_determinism.py``'s.
"""

import math
from dataclasses import replace

import numpy as np
import pytest

from quad_common.config import load_vehicle
from quad_sim.engine.batch import ROW_WIDTH, BatchRun
from quad_sim.engine.offline import OfflineRun
from quad_sim.scenario import load_scenario


@pytest.fixture(scope='module')
def vehicle():
    return load_vehicle()


def reference_rows(trajectory) -> np.ndarray:
    """An OfflineRun trajectory in the batch's row layout (ROW_* columns)."""
    t = trajectory
    return np.column_stack([t.position_m, t.velocity_m_s, t.quaternion_xyzw,
                            t.body_rates_rad_s, t.mass_kg, t.mass_estimate_kg, t.wrench,
                            t.reference_m, t.disturbance_estimate_n, t.attitude_setpoint_rad,
                            t.thrust_setpoint_n])


def assert_same_flight(rows: np.ndarray, trajectory) -> None:
    expected = reference_rows(trajectory)
    assert expected.shape == rows.shape == (len(trajectory.time_s), ROW_WIDTH)
    same = (rows == expected) | (np.isnan(rows) & np.isnan(expected))
    bad = np.argwhere(~same)
    assert bad.size == 0, (f'{len(bad)} values differ; first at tick {bad[0][0]} column '
                           f'{bad[0][1]}: {rows[tuple(bad[0])]!r} != {expected[tuple(bad[0])]!r}')


def test_a_mixed_batch_flies_each_vehicle_as_alone(vehicle):
    """Different scenarios, sets, gains, fractional methods, sizes and rotors in one batch."""
    duration_s = 14.0
    lagged = replace(vehicle, motor_time_constant_s=0.05).validate()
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
        ('airdrop', 'fo_ib', {}, lagged),               # first-order rotor lag
        ('airdrop', 'fo_ib', {'mass_estimator': {'method': 'kalman'}}),
    ]

    def runs():
        return [OfflineRun(load_scenario(name, airframe[0] if airframe else vehicle),
                           controller_set, duration_s=duration_s,
                           vehicle=airframe[0] if airframe else vehicle, overrides=overrides)
                for name, controller_set, overrides, *airframe in specs]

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
    # The OfflineRun was only copied: it still flies its own, identical flight, again.
    assert_same_flight(first.rows[0], run.run())
    assert_same_flight(first.rows[0], run.run())


def test_the_heading_is_the_trajectory_s_yaw(vehicle):
    """``BatchTrajectory.yaw_rad`` (vectorised) is the ZYX yaw the trajectories hold."""
    flown = BatchRun([OfflineRun(load_scenario('heading', vehicle), name, duration_s=16.0,
                                 vehicle=vehicle) for name in ('fo_ib', 'pid')]).run()
    for i in range(2):
        euler_yaw = flown.trajectory(i).euler_rad[:, 2]
        np.testing.assert_allclose(flown.yaw_rad[i], euler_yaw, rtol=0.0, atol=1e-12)
        # It turned: +0.5 rad from 8 s, -0.5 rad from 13 s.
        at = np.searchsorted(flown.time_s, [12.9, 15.9])
        np.testing.assert_allclose(flown.yaw_rad[i, at], [0.5, -0.5], atol=0.02)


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
