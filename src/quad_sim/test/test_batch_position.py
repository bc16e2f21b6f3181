"""ib_position_controller.kernel against the stage of real offline runs.

Each case flies an :class:`~quad_sim.engine.OfflineRun`, logging every call
of ``PositionStage.step`` with what the engine takes from its result; the
stage is packed before the run, and the logged calls replayed into the
kernel must give the same values (``==``).
"""

import math
import time

import numpy as np
import pytest
from numba import njit

from ib_position_controller import kernel as pk
from ib_position_controller.stage import InvalidSetpoint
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
    """(packed position, position calls)."""
    run = OfflineRun(load_scenario(scenario, vehicle), controller_set, duration_s=duration_s,
                     vehicle=vehicle, overrides=overrides, estimator=estimator)
    if extra_setpoints:
        _queue_extra_setpoints(run.stages.position)
    packed = pk.pack_position(run.stages.position)
    position_calls = []
    _log_position_steps(run.stages.position, position_calls)
    run.run()
    return packed, position_calls


def _replay_position(arrays, calls) -> None:
    out = np.empty(pk.POSITION_OUT_SIZE)
    for stamp_ns, odom13, has_mass, mass_kg, expected in calls:
        pk.position_step(*arrays, stamp_ns, odom13, has_mass, mass_kg, out)
        assert np.array_equal(out, expected, equal_nan=True), (stamp_ns, out - expected)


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
    packed, position_calls = _flown(vehicle, scenario, controller_set, duration_s, extra,
                                    estimator=estimator or 'lyapunov')
    assert len(position_calls) == int(round(duration_s * 100))
    _replay_position(packed, position_calls)


@pytest.mark.parametrize('controller_set', ['fo_ib', 'pid'])
def test_first_odometry_outside_the_box_is_clipped(vehicle, controller_set):
    """Without setpoints the stage holds the first odometry clipped to the box (x 0 -> 0.5)."""
    _, calls = _flown(vehicle, 'constant_mass', controller_set, 2.0)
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
    ib, ib_calls = _flown(vehicle, 'constant_mass', 'fo_ib', 5.0, extra_setpoints=True)
    pid, pid_calls = _flown(vehicle, 'spiral', 'pid', 9.0)
    batch = pk.stack_positions([ib, pid])
    assert batch.state.shape[0] == 2 and batch.setpoint_ns.shape[1] == 6
    out = np.empty((2, pk.POSITION_OUT_SIZE))
    for k in range(len(ib_calls)):
        for row, calls in enumerate((ib_calls, pid_calls)):
            stamp_ns, odom13, has_mass, mass_kg, expected = calls[k]
            pk.position_step(*(a[row] for a in batch), stamp_ns, odom13, has_mass, mass_kg,
                             out[row])
            assert np.array_equal(out[row], expected, equal_nan=True), (row, stamp_ns)


def test_refusals(vehicle):
    run = OfflineRun(load_scenario('constant_mass', vehicle), 'fo_ib', duration_s=0.01,
                     vehicle=vehicle, estimator='kalman')
    packed = pk.pack_position(run.stages.position)
    run.run()
    with pytest.raises(ValueError, match='not stepped'):
        pk.pack_position(run.stages.position)
    odom13 = np.zeros(13)
    odom13[6] = 1.0
    odom13[7] = math.nan
    with pytest.raises(ValueError, match='non-finite'):      # as check_inputs
        pk.position_step(*packed, 0, odom13, True, 25.0, np.empty(pk.POSITION_OUT_SIZE))


@njit
def _replay_loop(params, state, setpoint_ns, setpoint_values, points, stamps, odometry,
                 has_masses, masses, out):
    for k in range(stamps.size):
        pk.position_step(params, state, setpoint_ns, setpoint_values, points, stamps[k],
                         odometry[k], has_masses[k], masses[k], out)


def test_microbenchmark(vehicle):
    """Prints us per step of one vehicle (compiled loop over the logged inputs)."""
    packed, calls = _flown(vehicle, 'constant_mass', 'fo_ib', 5.0, True)
    stamps = np.array([c[0] for c in calls], dtype=np.int64)
    odometry = np.array([c[1] for c in calls])
    has_masses = np.array([c[2] for c in calls])
    masses = np.array([c[3] for c in calls])
    out = np.empty(pk.POSITION_OUT_SIZE)
    started = time.perf_counter()
    _replay_loop(packed.params, packed.state.copy(), *packed[2:], stamps[:1], odometry[:1],
                 has_masses[:1], masses[:1], out)
    compile_s = time.perf_counter() - started
    repeats = 200
    started = time.perf_counter()
    for _ in range(repeats):
        _replay_loop(packed.params, packed.state.copy(), *packed[2:], stamps, odometry,
                     has_masses, masses, out)
    position_us = (time.perf_counter() - started) / (repeats * stamps.size) * 1e6
    state = packed.state.copy()
    started = time.perf_counter()
    for stamp_ns, odom13, has_mass, mass_kg, _ in calls:
        pk.position_step(*packed[:1], state, *packed[2:], stamp_ns, odom13, has_mass, mass_kg,
                         out)
    python_call_us = (time.perf_counter() - started) / len(calls) * 1e6
    print(f'\nposition_step {position_us:.3f} us per step in a compiled loop; position_step '
          f'called from Python {python_call_us:.2f} us; driver loops compiled in '
          f'{compile_s:.2f} s')
