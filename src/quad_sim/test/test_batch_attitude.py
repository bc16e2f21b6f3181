"""The attitude stage's compiled step on rows of a batch, with the inputs of real offline runs.

Each recording flies an :class:`~quad_sim.engine.OfflineRun` and reads the
attitude stage's calls back from the rows (odometry, newest decoded
setpoints, m-hat g at each estimator tick). The stage's step *is*
:func:`fo_attitude_controller.stage.attitude_step` on its record, so what is
checked here is what a batch adds: rows of different sizes (Grünwald-Letnikov
memories) padded into one array fly as each stage alone, the watchdog on
missing and stale setpoints, and the status a non-finite value returns.
"""

import copy
import functools
import math
import time

import numba
import numpy as np
import pytest

from fo_attitude_controller.cascade import NonFiniteInputError, NonFiniteOutputError
from fo_attitude_controller.kernel import (STATUS_NON_FINITE_INPUT, STATUS_NON_FINITE_OUTPUT,
                                           gl_capacity, stacked)
from fo_attitude_controller.stage import attitude_step, set_hover_thrust
from quad_common.config import load_vehicle
from quad_common.rotations import rotate_world_to_body, unit_quaternion
from quad_sim.engine.offline import OfflineRun
from quad_sim.scenario import load_scenario

# name -> (scenario, controller set, duration s, attitude_controller overrides)
CONFIGS = {
    'fo_ib': ('constant_mass', 'fo_ib', 3.0, {}),
    'pid': ('constant_mass', 'pid', 3.0, {}),
    'gl': ('constant_mass', 'fo_ib', 3.0, {'fopid.fractional.method': 'grunwald_letnikov'}),
    # Fewer sections, prewarped; lambda > 1 chains the integrator and the sections.
    'oustaloup_n3': ('airdrop', 'fo_ib', 3.0, {
        'fopid.fractional.oustaloup_n': 3, 'fopid.fractional.oustaloup_prewarp_rad_s': 50.0,
        'fopid.roll_angle.lambda': 1.3, 'fopid.anti_windup.mode': 'none'}),
    # A short memory, integer orders, back-calculation.
    'gl_short_integer': ('constant_mass', 'fo_ib', 3.0, {
        'fopid.fractional.method': 'grunwald_letnikov', 'fopid.fractional.gl_memory_s': 0.3,
        'fopid.roll_angle.lambda': 1.0, 'fopid.pitch_rate.mu': 1.0,
        'fopid.anti_windup.mode': 'back_calculation'}),
}


@functools.lru_cache(maxsize=None)
def recording(name):
    """(copy of the stage before the run, [(kind, args, output)] of every call in the flight).

    The inputs are read back from the flown rows: each tick's odometry as the
    node decodes it, the newest setpoints (stamped at the newest position
    tick) and, at each estimator tick, the failsafe thrust m-hat g. The
    outputs are a copy of the stage stepped alone on them, and equal the
    wrench the flight held: the rows' calls are the flight's.
    """
    scenario, controller_set, duration_s, overrides = CONFIGS[name]
    vehicle = load_vehicle()
    run = OfflineRun(load_scenario(scenario, vehicle), controller_set, duration_s=duration_s,
                     vehicle=vehicle, overrides={'attitude_controller': overrides})
    before = copy.deepcopy(run.stages.attitude)
    flown = run.run()
    schedule = run.schedule
    position_every, estimator_every = (schedule.position_every_ticks,
                                       schedule.estimator_every_ticks)
    inputs = []
    for k in range(len(flown.time_s) - 1):
        stamp_ns = k * schedule.tick_ns
        m_hat = flown.mass_estimate_kg[k]
        if k % estimator_every == 0 and math.isfinite(m_hat):
            inputs.append(('hover', m_hat * vehicle.gravity_m_s2, None))
        raw = tuple(flown.quaternion_xyzw[k])
        odometry = (tuple(flown.position_m[k]), unit_quaternion(raw, 'orientation'),
                    rotate_world_to_body(raw, flown.velocity_m_s[k]),
                    tuple(flown.body_rates_rad_s[k]))
        sp_stamp_ns = (k // position_every) * position_every * schedule.tick_ns
        inputs.append(('step', (stamp_ns, odometry,
                                (sp_stamp_ns, tuple(flown.attitude_setpoint_rad[k])),
                                (sp_stamp_ns, float(flown.thrust_setpoint_n[k]))), None))
    calls = python_calls(copy.deepcopy(before), inputs)
    held = [tuple(w) for w in flown.wrench[:-1]]
    assert [out.wrench for kind, _, out in calls if kind == 'step'] == held
    return before, calls


def fresh_stage(name):
    stage = copy.deepcopy(recording(name)[0])
    assert stage.controller.record is stage.record      # one record, shared
    return stage


def kernel_args(stamp_ns, odometry, attitude_sp, thrust_sp):
    """attitude_step's arguments after (records, i) for one AttitudeStage.step call."""
    _, (qx, qy, qz, qw), _, (p, q, r) = odometry
    a_stamp, (roll, pitch, yaw) = attitude_sp if attitude_sp is not None else (0, (0.0,) * 3)
    t_stamp, thrust = thrust_sp if thrust_sp is not None else (0, 0.0)
    return (stamp_ns, qx, qy, qz, qw, float(p), float(q), float(r), attitude_sp is not None,
            a_stamp, roll, pitch, yaw, thrust_sp is not None, t_stamp, thrust)


def python_calls(stage, calls):
    """Run ``calls``' inputs on ``stage``; the calls with this stage's outputs."""
    out = []
    for kind, args, _ in calls:
        if kind == 'hover':
            stage.set_hover_thrust(args)
            out.append((kind, args, None))
        else:
            out.append((kind, args, stage.step(*args)))
    return out


def with_setpoints_missing_and_stale(calls, timeout_ns):
    """The calls' inputs with None setpoints, then stale ones, then as flown."""
    out = []
    i = -1                  # ticks so far
    for kind, args, _ in calls:
        if kind == 'hover':
            if i >= 200:    # no hover thrust yet: the failsafe takes the last thrust setpoint
                out.append((kind, args, None))
            continue
        i += 1
        stamp_ns, odometry, attitude_sp, thrust_sp = args
        if i < 20:
            attitude_sp = thrust_sp = None
        elif i < 40:
            thrust_sp = None
        elif i < 60:
            attitude_sp = None
        elif i < 300:
            # Aged to the timeout (not stale), one ns past it, and well past it.
            age = (timeout_ns, timeout_ns + 1, 3 * timeout_ns)[i % 3]
            attitude_sp = (stamp_ns - age, attitude_sp[1])
            thrust_sp = (stamp_ns - (age if i % 2 else 0), thrust_sp[1])
        out.append((kind, (stamp_ns, odometry, attitude_sp, thrust_sp), None))
    return out


@pytest.mark.parametrize('name', ['fo_ib', 'pid', 'gl'])
def test_failsafe_without_and_with_stale_setpoints(name):
    stage = fresh_stage(name)
    stage.hover_thrust_n = None       # as build_attitude_stage leaves it
    timeout_ns = stage.setpoint_timeout_ns
    inputs = with_setpoints_missing_and_stale(recording(name)[1], timeout_ns)
    outputs = [(args, out) for kind, args, out in python_calls(stage, inputs) if kind == 'step']
    flags = [out.failsafe for _, out in outputs]
    assert all(flags[:60]) and not all(flags[60:300]) and any(flags[60:300])
    for k in range(60, 300):
        (stamp_ns, _, attitude_sp, thrust_sp), out = outputs[k]
        assert out.failsafe == (stamp_ns - min(attitude_sp[0], thrust_sp[0]) > timeout_ns)
    # Before any hover thrust the failsafe holds the last thrust setpoint (0 without one).
    assert outputs[0][1].wrench[0] == 0.0
    assert outputs[30][1].wrench[0] == 0.0
    assert outputs[50][1].wrench[0] == outputs[50][0][3][1]


def test_rows_of_different_sizes_fly_as_each_stage_alone():
    # Oustaloup (6 and 4 sections, a chained integrator), GL (1250 and 150
    # samples) and PID: records of two GL capacities padded into one array.
    names = ('fo_ib', 'oustaloup_n3', 'gl', 'gl_short_integer', 'pid')
    stages = [fresh_stage(n) for n in names]
    assert len({gl_capacity(s.record) for s in stages}) == 3
    records = stacked([s.record for s in stages])
    assert gl_capacity(records) == 1250
    calls = [recording(n)[1] for n in names]
    for i in range(min(len(c) for c in calls)):
        for row, row_calls in enumerate(calls):
            kind, args, expected = row_calls[i]
            if kind == 'hover':
                set_hover_thrust(records[row], args)
                continue
            status, failsafe, *wrench = attitude_step(records, row, *kernel_args(*args))
            assert status == 0
            assert (tuple(wrench), failsafe) == (expected.wrench, expected.failsafe)


def test_non_finite_input_returns_a_status_and_leaves_the_state():
    stage = fresh_stage('fo_ib')
    first = next(args for kind, args, _ in recording('fo_ib')[1] if kind == 'step')
    args = list(kernel_args(*first))
    args[6] = math.nan                   # the pitch rate
    kept = stage.record.tobytes()
    assert attitude_step(stage.record, 0, *args)[0] == STATUS_NON_FINITE_INPUT
    assert stage.record.tobytes() == kept
    with pytest.raises(NonFiniteInputError):
        stage.step(0, ((0, 0, 0), (0, 0, 0, 1), (0, 0, 0), (0.0, math.nan, 0.0)), None, None)
    assert stage.record.tobytes() == kept


@pytest.mark.parametrize('where', ['rate loop filter', 'integrator sections', 'hover thrust'])
def test_a_non_finite_state_returns_a_status(where):
    stage = fresh_stage('fo_ib')
    calls = [args for kind, args, _ in recording('fo_ib')[1] if kind == 'step']
    for args in calls[:100]:
        stage.step(*args)
    row = stage.record[0]
    if where == 'rate loop filter':
        row.rate[1].d_filt = math.nan
        args = calls[100]
    elif where == 'integrator sections':
        row.angle[2].integrator.sos_state[0, 0] = math.nan
        args = calls[100]
    else:
        row.hover_thrust_n = math.nan
        args = (calls[100][0], calls[100][1], None, None)          # the failsafe's thrust
    assert attitude_step(stage.record, 0, *kernel_args(*args))[0] == STATUS_NON_FINITE_OUTPUT
    with pytest.raises(NonFiniteOutputError):
        stage.step(*args)


def test_a_vehicle_whose_attitude_state_is_not_finite_records_nan_rows():
    from quad_sim.engine.batch import BatchRun

    vehicle = load_vehicle()
    runs = [OfflineRun(load_scenario('constant_mass', vehicle), 'fo_ib', duration_s=0.5,
                       vehicle=vehicle) for _ in range(2)]
    runs[1].stages.attitude.record[0].rate[0].d_filt = math.nan
    batch = BatchRun(runs)
    flown, last = batch.run(), batch.run(record=False)
    assert np.all(np.isnan(flown.rows[1])) and np.all(np.isnan(last.rows[1]))
    assert np.all(np.isfinite(flown.rows[0][:, :14]))          # the other vehicle flies on
    np.testing.assert_array_equal(flown.rows[0], BatchRun(runs[:1]).run().rows[0])


@numba.njit
def _replay_compiled(records, stamps_ns, odometry, setpoints, n_steps):
    """n_steps kernel steps cycling through recorded inputs (a tick's stamps, rpy and U1)."""
    failsafes = 0
    n = len(stamps_ns)
    for i in range(n_steps):
        j = i % n
        # Later cycles later in time: the stamps keep increasing.
        offset_ns = (i // n) * (stamps_ns[n - 1, 0] + 2_000_000)
        o = odometry[j]
        status, failsafe, _, _, _, _ = attitude_step(
            records, 0, stamps_ns[j, 0] + offset_ns, o[0], o[1], o[2], o[3], o[4], o[5], o[6],
            True, stamps_ns[j, 1] + offset_ns, setpoints[j, 0], setpoints[j, 1],
            setpoints[j, 2], True, stamps_ns[j, 2] + offset_ns, setpoints[j, 3])
        failsafes += failsafe + 1000 * status
    return failsafes


def test_microbenchmark():
    """Prints us per attitude step on the recorded inputs (compile excluded)."""
    for name in ('fo_ib', 'pid', 'gl'):
        before, calls = recording(name)
        steps = [a for kind, a, _ in calls if kind == 'step']
        args = [kernel_args(*a) for a in steps]
        stamps_ns = np.array([(a[0], a[9], a[14]) for a in args], dtype=np.int64)
        odometry = np.array([a[1:8] for a in args])
        setpoints = np.array([(a[10], a[11], a[12], a[15]) for a in args])
        records = copy.deepcopy(before).record
        _replay_compiled(records, stamps_ns, odometry, setpoints, 10)      # compile
        n = 300_000 if name != 'gl' else 30_000
        t0 = time.perf_counter()
        assert _replay_compiled(records, stamps_ns, odometry, setpoints, n) == 0
        compiled_us = (time.perf_counter() - t0) / n * 1e6
        stage = copy.deepcopy(before)
        t0 = time.perf_counter()
        for a in steps:
            stage.step(*a)
        python_us = (time.perf_counter() - t0) / len(steps) * 1e6
        print(f'\nattitude step {name}: {compiled_us:.3f} us/step in a compiled loop, '
              f'{python_us:.2f} us per AttitudeStage.step from Python')
