"""mass_estimator.kernel against the estimator stages of real offline runs.

Each case flies an :class:`~quad_sim.engine.OfflineRun`, logging every call
of ``EstimatorStage.step`` and ``EstimatorStage.add_wrench`` with what the
engine takes from its result; the stage is packed before the run, and the
logged calls replayed into the kernel must give the same values (``==``).
(The position controller has one implementation, its kernel: nothing of it
is replayed here.)
"""

import math
import time

import numpy as np
import pytest
from numba import njit

from mass_estimator import kernel as ek
from quad_common.config import load_vehicle
from quad_common.rotations import euler_to_quaternion
from quad_sim.engine import OfflineRun
from quad_sim.scenario import load_scenario


@pytest.fixture(scope='module')
def vehicle():
    return load_vehicle()


def _odom13(odometry) -> np.ndarray:
    return np.array([value for part in odometry for value in part], dtype=float)


def _log_estimator_steps(stage, calls: list) -> None:
    """Wrap ``stage.step`` and ``stage.add_wrench``; append their calls in order.

    (True, stamp, odom13, has terms, terms stamp, z8, B_z, m_hat) for a step,
    (False, stamp, U1, odom13) for a wrench command.
    """
    step, add_wrench = stage.step, stage.add_wrench

    def logged_step(stamp_ns, odometry, terms):
        result = step(stamp_ns, odometry, terms)
        terms_stamp_ns, z8, bracket = (0, 0.0, 0.0) if terms is None else terms[:3]
        calls.append((True, stamp_ns, _odom13(odometry), terms is not None, terms_stamp_ns, z8,
                      bracket, result.mass_kg))
        return result

    def logged_add_wrench(stamp_ns, wrench, odometry=None):
        add_wrench(stamp_ns, wrench, odometry)
        calls.append((False, stamp_ns, float(wrench[0]), _odom13(odometry)))

    stage.step = logged_step
    stage.add_wrench = logged_add_wrench


def _queue_extra_setpoints(stage) -> None:
    """Setpoints that change mid-run: poses (yaw across +-pi), trajectories, a refused one."""
    def pose(t_s, position_m, yaw_rad):
        stage.queue_pose(int(round(t_s * 1e9)), position_m,
                         euler_to_quaternion(0.0, 0.0, yaw_rad), -1)

    def trajectory(t_s, points):
        stage.queue_trajectory(int(round(t_s * 1e9)), [
            (t, p, euler_to_quaternion(0.0, 0.0, yaw), v, a) for t, p, v, a, yaw in points], -1)

    pose(1.0, (2.0, 0.5, 1.5), 3.0)
    pose(1.5, (1.5, 1.0, 1.2), -3.0)
    # First point after the start: the reference at the start is prepended.
    trajectory(2.0, [(0.5, (1.0, 1.5, 1.0), (0.5, 0.0, 0.1), (0.0, 0.1, 0.0), 3.1),
                     (1.0, (1.5, 2.0, 1.2), (0.0, 0.5, 0.0), (0.1, 0.0, 0.0), -3.1),
                     (1.7, (2.0, 1.0, 1.4), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), -2.0)])
    # Replaces that one mid-way (its prepended knot samples the old program).
    trajectory(3.0, [(0.2, (1.0, 1.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.5),
                     (0.9, (1.2, 0.8, 1.1), (0.2, 0.1, 0.0), (0.0, 0.0, 0.0), 0.0)])
    # Starts at its first point (no prepended knot), then holds its last one.
    trajectory(4.2, [(0.0, (0.8, 0.9, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0),
                     (0.3, (1.0, 1.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.2)])


def _flown(vehicle, scenario, controller_set, duration_s, extra_setpoints=False,
           overrides=None, estimator='lyapunov'):
    """(packed estimator or None, number of position steps, estimator calls)."""
    run = OfflineRun(load_scenario(scenario, vehicle), controller_set, duration_s=duration_s,
                     vehicle=vehicle, overrides=overrides, estimator=estimator)
    if extra_setpoints:
        _queue_extra_setpoints(run.stages.position)
    estimator = run.stages.estimator
    packed_estimator = None if estimator is None else ek.pack_estimator(estimator)
    estimator_calls = []
    if estimator is not None:
        _log_estimator_steps(estimator, estimator_calls)
    run.run()
    position_steps = int(round(duration_s / run.schedule.tick_period_s)) // \
        run.schedule.position_every_ticks
    return packed_estimator, position_steps, estimator_calls


def _replay_estimator(params, state, calls) -> None:
    steps = 0
    for call in calls:
        if call[0]:
            stamp_ns, odom13, has_terms, terms_ns, z8, bracket, mass_kg = call[1:]
            assert ek.estimator_step(params, state, stamp_ns, odom13, has_terms, terms_ns, z8,
                                     bracket) == mass_kg, stamp_ns
            steps += 1
        else:
            ek.estimator_add_wrench(params, state, *call[1:])
    return steps


CASES = [
    ('constant_mass', 'fo_ib', 5.0, True, 'lyapunov'),
    ('airdrop', 'fo_ib', 12.0, False, 'lyapunov'),      # a 2.5 kg drop at 10 s
    ('disturbance', 'fo_ib', 12.0, False, 'lyapunov'),  # a force step on x at 10 s
    ('spiral', 'fo_ib', 11.0, False, 'lyapunov'),       # helix trajectory from 8 s
    ('rectangle', 'fo_ib', 8.0, False, 'lyapunov'),     # rectangle trajectory from 5 s
    ('constant_mass', 'fo_ib', 5.0, True, 'kalman'),
    ('airdrop', 'fo_ib', 12.0, False, 'kalman'),
    ('constant_mass', 'pid', 5.0, True, None),
]


@pytest.mark.parametrize('scenario, controller_set, duration_s, extra, estimator', CASES)
def test_kernels_replay_the_stages(vehicle, scenario, controller_set, duration_s, extra,
                                   estimator):
    packed_estimator, position_steps, estimator_calls = _flown(
        vehicle, scenario, controller_set, duration_s, extra, estimator=estimator or 'lyapunov')
    if packed_estimator is not None:
        assert _replay_estimator(*packed_estimator, estimator_calls) == position_steps


def test_two_vehicles_in_one_batch(vehicle):
    """Differently configured vehicles side by side in 2-D arrays, each row its own run."""
    ib_estimator, _, ib_estimator_calls = _flown(
        vehicle, 'constant_mass', 'fo_ib', 5.0, extra_setpoints=True)
    slow_estimator, _, slow_estimator_calls = _flown(
        vehicle, 'airdrop', 'fo_ib', 5.0, overrides={'mass_estimator': {'lyapunov.gamma': 10.0}})
    estimator_params, estimator_state = (np.stack(arrays) for arrays in
                                         zip(ib_estimator, slow_estimator))
    assert estimator_params[0, ek.EP_GAMMA] != estimator_params[1, ek.EP_GAMMA]
    for row, calls in enumerate((ib_estimator_calls, slow_estimator_calls)):
        _replay_estimator(estimator_params[row], estimator_state[row], calls)


def test_refusals(vehicle):
    run = OfflineRun(load_scenario('constant_mass', vehicle), 'fo_ib', duration_s=0.01,
                     vehicle=vehicle, estimator='kalman')
    run.run()
    with pytest.raises(ValueError, match='holding no wrench command'):
        ek.pack_estimator(run.stages.estimator)
    odom13 = np.zeros(13)
    odom13[6] = 1.0
    odom13[7] = math.nan
    params, state = ek.pack_estimator(OfflineRun(load_scenario('constant_mass', vehicle),
                                                 'fo_ib', vehicle=vehicle).stages.estimator)
    with pytest.raises(ValueError, match='non-finite'):      # as LyapunovMassEstimator.update
        ek.estimator_step(params, state, 0, odom13, True, 0, math.inf, 9.81)
    params, state = ek.pack_estimator(OfflineRun(
        load_scenario('constant_mass', vehicle), 'fo_ib', vehicle=vehicle,
        estimator='kalman').stages.estimator)
    odom13[7] = 0.0
    ek.estimator_add_wrench(params, state, 10, 245.0, odom13)
    with pytest.raises(ValueError, match='increasing stamp order'):   # the window replaces
        ek.estimator_add_wrench(params, state, 10, 245.0, odom13)
    with pytest.raises(ValueError, match='outside the period'):       # the window keeps it
        ek.estimator_step(params, state, 10, odom13, False, 0, 0.0, 0.0)


@njit
def _estimator_loop(params, state, stamps, odometry, has_terms, terms_ns, z8, bracket):
    total = 0.0
    for k in range(stamps.size):
        total += ek.estimator_step(params, state, stamps[k], odometry[k], has_terms[k],
                                   terms_ns[k], z8[k], bracket[k])
    return total


def test_microbenchmark(vehicle):
    """Prints us per step of one vehicle (compiled loop over the logged inputs)."""
    (est_params, est_state), _, est_calls = _flown(vehicle, 'constant_mass', 'fo_ib', 5.0, True)
    est_calls = [c[1:] for c in est_calls if c[0]]
    stamps = np.array([c[0] for c in est_calls], dtype=np.int64)
    odometry = np.array([c[1] for c in est_calls])
    has_terms = np.array([c[2] for c in est_calls])
    terms_ns = np.array([c[3] for c in est_calls], dtype=np.int64)
    z8 = np.array([c[4] for c in est_calls])
    bracket = np.array([c[5] for c in est_calls])
    started = time.perf_counter()
    _estimator_loop(est_params, est_state.copy(), stamps[:1], odometry[:1], has_terms[:1],
                    terms_ns[:1], z8[:1], bracket[:1])
    compile_s = time.perf_counter() - started
    repeats = 200
    started = time.perf_counter()
    for _ in range(repeats):
        _estimator_loop(est_params, est_state.copy(), stamps, odometry, has_terms, terms_ns, z8,
                        bracket)
    estimator_us = (time.perf_counter() - started) / (repeats * stamps.size) * 1e6
    print(f'\nestimator_step {estimator_us:.3f} us per step in a compiled loop; driver loop '
          f'compiled in {compile_s:.2f} s')
