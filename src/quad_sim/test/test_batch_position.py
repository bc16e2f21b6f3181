"""ib_position_controller.kernel and mass_estimator.kernel against the stages of real offline runs.

Each case flies an :class:`~quad_sim.engine.OfflineRun`, logging every call
of ``PositionStage.step``, ``EstimatorStage.step`` and
``EstimatorStage.add_wrench`` with what the engine takes from its result;
the stages are packed before the run, and the logged calls replayed into
the kernels must give the same values (``==``).
"""

import math
import time

import numpy as np
import pytest
from numba import njit

from ib_position_controller import kernel as pk
from ib_position_controller.stage import InvalidSetpoint
from mass_estimator import kernel as ek
from quad_common.config import load_schedule, load_vehicle
from quad_common.rotations import euler_to_quaternion
from quad_sim.engine import OfflineRun, build_controller_set
from quad_sim.scenario import load_scenario


@pytest.fixture(scope='module')
def vehicle():
    return load_vehicle()


def _odom13(odometry) -> np.ndarray:
    return np.array([value for part in odometry for value in part], dtype=float)


def _odometry(odom13: np.ndarray) -> tuple:
    """odom13 -> the engine's (position, quaternion, body velocity, body rates) tuples."""
    values = odom13.tolist()
    return tuple(values[0:3]), tuple(values[3:7]), tuple(values[7:10]), tuple(values[10:13])


def _log_position_steps(stage, calls: list) -> None:
    """Wrap ``stage.step``: append (stamp, odom13, has mass, mass, expected out)."""
    step = stage.step

    def logged(stamp_ns, odometry, mass_estimate_kg):
        result = step(stamp_ns, odometry, mass_estimate_kg)
        command = result.command
        rpy = command.attitude_setpoint_rpy_rad
        terms = command.altitude_terms
        z_terms = (math.nan,) * 3 if terms is None else (terms.z8_m_s, terms.bracket_z_m_s2,
                                                         terms.z7_m)
        expected = np.array((*rpy, command.thrust_n, float(terms is not None), *z_terms,
                             *command.tracking_errors_m, *command.disturbance_estimate_n))
        calls.append((stamp_ns, _odom13(odometry), mass_estimate_kg is not None,
                      0.0 if mass_estimate_kg is None else mass_estimate_kg, expected))
        return result

    stage.step = logged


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
    pending = stage.pending_setpoints
    with pytest.raises(InvalidSetpoint, match='outside the flight box'):
        pose(3.5, (1.0, 1.0, 40.0), 0.0)
    assert stage.pending_setpoints == pending        # refused when queued, never applied


def _flown(vehicle, scenario, controller_set, duration_s, extra_setpoints=False,
           overrides=None, estimator='lyapunov'):
    """(packed position, packed estimator or None, position calls, estimator calls)."""
    run = OfflineRun(load_scenario(scenario, vehicle), controller_set, duration_s=duration_s,
                     vehicle=vehicle, overrides=overrides, estimator=estimator)
    if extra_setpoints:
        _queue_extra_setpoints(run.stages.position)
    packed = pk.pack_position(run.stages.position)
    estimator = run.stages.estimator
    packed_estimator = None if estimator is None else ek.pack_estimator(estimator)
    position_calls, estimator_calls = [], []
    _log_position_steps(run.stages.position, position_calls)
    if estimator is not None:
        _log_estimator_steps(estimator, estimator_calls)
    run.run()
    return packed, packed_estimator, position_calls, estimator_calls


def _replay_position(arrays, calls) -> None:
    out = np.empty(pk.POSITION_OUT_SIZE)
    for stamp_ns, odom13, has_mass, mass_kg, expected in calls:
        pk.position_step(*arrays, stamp_ns, odom13, has_mass, mass_kg, out)
        assert np.array_equal(out, expected, equal_nan=True), (stamp_ns, out - expected)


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
    packed, packed_estimator, position_calls, estimator_calls = _flown(
        vehicle, scenario, controller_set, duration_s, extra, estimator=estimator or 'lyapunov')
    assert len(position_calls) == int(round(duration_s * 100))
    _replay_position(packed, position_calls)
    if packed_estimator is not None:
        assert _replay_estimator(*packed_estimator, estimator_calls) == len(position_calls)


@pytest.mark.parametrize('controller_set', ['fo_ib', 'pid'])
def test_first_odometry_outside_the_box_is_clipped(vehicle, controller_set):
    """Without setpoints the stage holds the first odometry clipped to the box (x 0 -> 0.5)."""
    _, _, calls, _ = _flown(vehicle, 'constant_mass', controller_set, 2.0)
    stage = build_controller_set(controller_set, vehicle, load_schedule(),
                                 nominal_mass_kg=25.0, overrides={
                                     'position_controller': {'flight_box.min_x_m': 0.5}}).position
    packed = pk.pack_position(stage)
    out = np.empty(pk.POSITION_OUT_SIZE)
    for stamp_ns, odom13, has_mass, mass_kg, _ in calls:
        command = stage.step(stamp_ns, _odometry(odom13), mass_kg if has_mass else None).command
        pk.position_step(*packed, stamp_ns, odom13, has_mass, mass_kg, out)
        assert out[pk.O_THRUST] == command.thrust_n
        assert out[pk.O_ROLL:pk.O_YAW + 1].tolist() == list(command.attitude_setpoint_rpy_rad)
        assert out[pk.O_ERRORS:pk.O_ERRORS + 3].tolist() == list(command.tracking_errors_m)
    assert packed.state[pk.S_HOLD_POSITION] == 0.5


def test_two_vehicles_in_one_batch(vehicle):
    """Differently configured vehicles side by side in 2-D arrays, each row its own run."""
    ib, ib_estimator, ib_calls, ib_estimator_calls = _flown(
        vehicle, 'constant_mass', 'fo_ib', 5.0, extra_setpoints=True)
    pid, _, pid_calls, _ = _flown(vehicle, 'spiral', 'pid', 9.0)
    _, slow_estimator, _, slow_estimator_calls = _flown(
        vehicle, 'airdrop', 'fo_ib', 5.0, overrides={'mass_estimator': {'lyapunov.gamma': 10.0}})
    batch = pk.stack_positions([ib, pid])
    assert batch.state.shape[0] == 2 and batch.setpoint_ns.shape[1] == 6
    estimator_params, estimator_state = (np.stack(arrays) for arrays in
                                         zip(ib_estimator, slow_estimator))
    assert estimator_params[0, ek.EP_GAMMA] != estimator_params[1, ek.EP_GAMMA]
    out = np.empty((2, pk.POSITION_OUT_SIZE))
    for k in range(len(ib_calls)):
        for row, calls in enumerate((ib_calls, pid_calls)):
            stamp_ns, odom13, has_mass, mass_kg, expected = calls[k]
            pk.position_step(*(a[row] for a in batch), stamp_ns, odom13, has_mass, mass_kg,
                             out[row])
            assert np.array_equal(out[row], expected, equal_nan=True), (row, stamp_ns)
    for row, calls in enumerate((ib_estimator_calls, slow_estimator_calls)):
        _replay_estimator(estimator_params[row], estimator_state[row], calls)


def test_refusals(vehicle):
    run = OfflineRun(load_scenario('constant_mass', vehicle), 'fo_ib', duration_s=0.01,
                     vehicle=vehicle, estimator='kalman')
    packed = pk.pack_position(run.stages.position)
    run.run()
    with pytest.raises(ValueError, match='not stepped'):
        pk.pack_position(run.stages.position)
    with pytest.raises(ValueError, match='holding no wrench command'):
        ek.pack_estimator(run.stages.estimator)
    odom13 = np.zeros(13)
    odom13[6] = 1.0
    odom13[7] = math.nan
    with pytest.raises(ValueError, match='non-finite'):      # as check_inputs
        pk.position_step(*packed, 0, odom13, True, 25.0, np.empty(pk.POSITION_OUT_SIZE))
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
def _replay_loop(params, state, setpoint_ns, setpoint_values, points, stamps, odometry,
                 has_masses, masses, out):
    for k in range(stamps.size):
        pk.position_step(params, state, setpoint_ns, setpoint_values, points, stamps[k],
                         odometry[k], has_masses[k], masses[k], out)


@njit
def _estimator_loop(params, state, stamps, odometry, has_terms, terms_ns, z8, bracket):
    total = 0.0
    for k in range(stamps.size):
        total += ek.estimator_step(params, state, stamps[k], odometry[k], has_terms[k],
                                   terms_ns[k], z8[k], bracket[k])
    return total


def test_microbenchmark(vehicle):
    """Prints us per step of one vehicle (compiled loop over the logged inputs)."""
    packed, (est_params, est_state), calls, est_calls = _flown(vehicle, 'constant_mass',
                                                               'fo_ib', 5.0, True)
    stamps = np.array([c[0] for c in calls], dtype=np.int64)
    odometry = np.array([c[1] for c in calls])
    has_masses = np.array([c[2] for c in calls])
    masses = np.array([c[3] for c in calls])
    est_calls = [c[1:] for c in est_calls if c[0]]
    has_terms = np.array([c[2] for c in est_calls])
    terms_ns = np.array([c[3] for c in est_calls], dtype=np.int64)
    z8 = np.array([c[4] for c in est_calls])
    bracket = np.array([c[5] for c in est_calls])
    out = np.empty(pk.POSITION_OUT_SIZE)
    started = time.perf_counter()
    _replay_loop(packed.params, packed.state.copy(), *packed[2:], stamps[:1], odometry[:1],
                 has_masses[:1], masses[:1], out)
    _estimator_loop(est_params, est_state.copy(), stamps[:1], odometry[:1], has_terms[:1],
                    terms_ns[:1], z8[:1], bracket[:1])
    compile_s = time.perf_counter() - started
    repeats = 200
    started = time.perf_counter()
    for _ in range(repeats):
        _replay_loop(packed.params, packed.state.copy(), *packed[2:], stamps, odometry,
                     has_masses, masses, out)
    position_us = (time.perf_counter() - started) / (repeats * stamps.size) * 1e6
    started = time.perf_counter()
    for _ in range(repeats):
        _estimator_loop(est_params, est_state.copy(), stamps, odometry, has_terms, terms_ns, z8,
                        bracket)
    estimator_us = (time.perf_counter() - started) / (repeats * stamps.size) * 1e6
    state = packed.state.copy()
    started = time.perf_counter()
    for stamp_ns, odom13, has_mass, mass_kg, _ in calls:
        pk.position_step(*packed[:1], state, *packed[2:], stamp_ns, odom13, has_mass, mass_kg,
                         out)
    python_call_us = (time.perf_counter() - started) / len(calls) * 1e6
    print(f'\nposition_step {position_us:.3f} us, estimator_step {estimator_us:.3f} us per '
          f'step in a compiled loop; position_step called from Python {python_call_us:.2f} '
          f'us; driver loops compiled in {compile_s:.2f} s')
