"""fo_attitude_controller.kernel against the AttitudeStage of real offline runs.

Each recording flies an :class:`~quad_sim.engine.OfflineRun` with the stage's
``step`` and ``set_hover_thrust`` logged; the kernel, packed from a copy of
the stage taken before the run (or mid-run), replays the logged calls and
must give equal wrenches (``==``, and even the sign of a zero) and failsafe
flags.
"""

import copy
import functools
import time

import numba
import numpy as np
import pytest

from fo_attitude_controller import kernel
from fo_attitude_controller.cascade import NonFiniteInputError
from fo_attitude_controller.fractional import FractionalOperator
from quad_common.config import load_vehicle
from quad_sim.engine import OfflineRun
from quad_sim.scenario import load_scenario

# name -> (scenario, controller set, duration s, attitude_controller overrides)
CONFIGS = {
    'fo_ib': ('constant_mass', 'fo_ib', 3.0, {}),
    # The first drop is at 10 s: 10.6 s see the mass change and the hover thrust follow.
    'fo_ib_airdrop': ('airdrop', 'fo_ib', 10.6, {}),
    'pid': ('constant_mass', 'pid', 3.0, {}),
    'pid_airdrop': ('airdrop', 'pid', 10.6, {}),
    'gl': ('constant_mass', 'fo_ib', 3.0, {'fopid.fractional.method': 'grunwald_letnikov'}),
    # Integer orders (backward Euler alone, backward difference alone), a short memory.
    'gl_short_integer': ('constant_mass', 'fo_ib', 3.0, {
        'fopid.fractional.method': 'grunwald_letnikov', 'fopid.fractional.gl_memory_s': 0.3,
        'fopid.roll_angle.lambda': 1.0, 'fopid.pitch_rate.mu': 1.0,
        'fopid.anti_windup.mode': 'back_calculation'}),
    # One sample of memory: numpy's dot of one-element vectors is a plain product.
    'gl_one_sample': ('constant_mass', 'fo_ib', 3.0, {
        'fopid.fractional.method': 'grunwald_letnikov', 'fopid.fractional.gl_memory_s': 0.002}),
    # Fewer sections, prewarped; lambda > 1 chains the integrator and the sections.
    'oustaloup_n3': ('airdrop', 'fo_ib', 3.0, {
        'fopid.fractional.oustaloup_n': 3, 'fopid.fractional.oustaloup_prewarp_rad_s': 50.0,
        'fopid.roll_angle.lambda': 1.3, 'fopid.anti_windup.mode': 'none'}),
    # Derivative on the measured (unwrapped) angle, filtered; back-calculation.
    'pid_angle_derivative': ('constant_mass', 'pid', 3.0, {
        'pid.roll_angle.kd': 0.05, 'pid.roll_angle.d_filter_tc_s': 0.01,
        'pid.yaw_angle.kd': 0.02, 'pid.anti_windup.mode': 'back_calculation'}),
}


@functools.lru_cache(maxsize=None)
def recording(name):
    """(copy of the stage before the run, [(kind, args, output)] of every call)."""
    scenario, controller_set, duration_s, overrides = CONFIGS[name]
    vehicle = load_vehicle()
    run = OfflineRun(load_scenario(scenario, vehicle), controller_set, duration_s=duration_s,
                     vehicle=vehicle, overrides={'attitude_controller': overrides})
    stage = run.stages.attitude
    before = copy.deepcopy(stage)
    calls = []
    step, set_hover_thrust = stage.step, stage.set_hover_thrust

    def logged_step(*args):
        out = step(*args)
        calls.append(('step', args, out))
        return out

    def logged_set_hover_thrust(thrust_n):
        set_hover_thrust(thrust_n)
        calls.append(('hover', thrust_n, None))

    stage.step, stage.set_hover_thrust = logged_step, logged_set_hover_thrust
    run.run()
    return before, calls


def kernel_args(stamp_ns, odometry, attitude_sp, thrust_sp):
    """attitude_step's arguments (before ``out4``) for one AttitudeStage.step call."""
    odom13 = np.array([v for part in odometry for v in part], dtype=np.float64)
    a_stamp, (roll, pitch, yaw) = attitude_sp if attitude_sp is not None else (0, (0.0,) * 3)
    t_stamp, thrust = thrust_sp if thrust_sp is not None else (0, 0.0)
    return (stamp_ns, odom13, attitude_sp is not None, a_stamp, roll, pitch, yaw,
            thrust_sp is not None, t_stamp, thrust)


def same_bits(kernel_result, python_output):
    """Whether (wrench, failsafe) are identical, down to the sign of a zero."""
    wrench, failsafe = kernel_result
    return (failsafe == python_output.failsafe
            and np.array(wrench).tobytes() == np.array(python_output.wrench).tobytes())


def replay(params, state, calls):
    """Feed ``calls`` to the kernel; the mismatches [(index, kernel, python)]."""
    out = np.empty(4)
    mismatches = []
    for i, (kind, args, expected) in enumerate(calls):
        if kind == 'hover':
            kernel.set_hover_thrust(params, state, args)
            continue
        failsafe = kernel.attitude_step(params, state, *kernel_args(*args), out)
        got = (tuple(out.tolist()), failsafe)
        if not same_bits(got, expected):
            mismatches.append((i, got, (expected.wrench, expected.failsafe)))
    return mismatches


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


def steps(calls):
    return sum(kind == 'step' for kind, _, _ in calls)


@pytest.mark.parametrize('name', list(CONFIGS))
def test_kernel_replays_the_offline_run(name):
    before, calls = recording(name)
    params, state = kernel.pack_attitude(before)
    assert replay(params, state, calls)[:3] == []
    assert steps(calls) >= 1500


@pytest.mark.parametrize('name', ['fo_ib', 'pid', 'gl', 'oustaloup_n3'])
def test_pack_mid_run_continues_identically(name):
    before, calls = recording(name)
    ticks = [i for i, (kind, _, _) in enumerate(calls) if kind == 'step']
    # After 1333 ticks the 1250-sample GL rings have wrapped.
    for n in (ticks[333], ticks[1333]):
        stage = copy.deepcopy(before)
        python_calls(stage, calls[:n])
        params, state = kernel.pack_attitude(stage)
        assert replay(params, state, calls[n:])[:3] == []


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
    before, calls = recording(name)
    stage = copy.deepcopy(before)
    stage.hover_thrust_n = None       # as build_attitude_stage leaves it
    inputs = with_setpoints_missing_and_stale(calls, stage.setpoint_timeout_ns)
    params, state = kernel.pack_attitude(stage)
    expected = python_calls(stage, inputs)
    flags = [out.failsafe for kind, _, out in expected if kind == 'step']
    assert all(flags[:60]) and not all(flags[60:300]) and any(flags[60:300])
    assert replay(params, state, expected)[:3] == []


def test_two_vehicles_in_one_batch():
    # Oustaloup (6 and 4 sections, a chained integrator) and GL (1250 samples):
    # rows of different lengths, zero-padded into one array.
    names = ('fo_ib', 'oustaloup_n3', 'gl', 'pid')
    packed = [kernel.pack_attitude(recording(n)[0]) for n in names]
    assert len({len(p) for p, _ in packed}) == len(names)
    params = kernel.stack_rows([p for p, _ in packed])
    state = kernel.stack_rows([s for _, s in packed])
    calls = [recording(n)[1] for n in names]
    out = np.empty(4)
    for i in range(min(len(c) for c in calls)):
        for row, row_calls in enumerate(calls):
            kind, args, expected = row_calls[i]
            if kind == 'hover':
                kernel.set_hover_thrust(params[row], state[row], args)
                continue
            failsafe = kernel.attitude_step(params[row], state[row], *kernel_args(*args), out)
            assert same_bits((tuple(out.tolist()), failsafe), expected)


def test_non_finite_input_raises_and_leaves_the_state():
    before, calls = recording('fo_ib')
    params, state = kernel.pack_attitude(before)
    args = list(kernel_args(*calls[1][1]))
    args[1] = args[1].copy()
    args[1][11] = np.nan
    kept = state.copy()
    with pytest.raises(NonFiniteInputError):
        kernel.attitude_step(params, state, *args, np.empty(4))
    assert state.tolist() == kept.tolist()


def test_unsupported_features_are_named():
    stage = copy.deepcopy(recording('fo_ib')[0])
    stage.controller.angle_loops[0]._aw_mode = 'integrator_reset'
    with pytest.raises(NotImplementedError, match='integrator_reset'):
        kernel.pack_attitude(stage)

    class Doubler(FractionalOperator):
        order = 0.0
        dt_s = 0.002
        feedthrough = 2.0

        def step(self, x):
            return 2.0 * x

        free_response = reset = frequency_response = None

        def describe(self):
            return 'doubler'

    stage = copy.deepcopy(recording('fo_ib')[0])
    stage.controller.rate_loops[2]._diff = Doubler()
    with pytest.raises(NotImplementedError, match='Doubler'):
        kernel.pack_attitude(stage)


@numba.njit
def _replay_compiled(params, state, stamps_ns, odom13, setpoints, n_steps, out4):
    """n_steps kernel steps cycling through recorded inputs (a tick's stamps, rpy and U1)."""
    failsafes = 0
    n = len(stamps_ns)
    for i in range(n_steps):
        j = i % n
        # Later cycles later in time: the stamps keep increasing.
        offset_ns = (i // n) * (stamps_ns[n - 1, 0] + 2_000_000)
        failsafes += kernel.attitude_step(
            params, state, stamps_ns[j, 0] + offset_ns, odom13[j], True,
            stamps_ns[j, 1] + offset_ns, setpoints[j, 0], setpoints[j, 1], setpoints[j, 2],
            True, stamps_ns[j, 2] + offset_ns, setpoints[j, 3], out4)
    return failsafes


def test_microbenchmark():
    """Prints us per attitude_step on the recorded inputs (compile excluded)."""
    out = np.empty(4)
    for name in ('fo_ib', 'pid', 'gl'):
        before, calls = recording(name)
        args = [kernel_args(*a) for kind, a, _ in calls if kind == 'step']
        stamps_ns = np.array([(a[0], a[3], a[8]) for a in args], dtype=np.int64)
        odom13 = np.array([a[1] for a in args])
        setpoints = np.array([(a[4], a[5], a[6], a[9]) for a in args])
        params, state = kernel.pack_attitude(before)
        _replay_compiled(params, state, stamps_ns, odom13, setpoints, 10, out)   # compile
        n = 300_000 if name != 'gl' else 30_000
        t0 = time.perf_counter()
        assert _replay_compiled(params, state, stamps_ns, odom13, setpoints, n, out) == 0
        compiled_us = (time.perf_counter() - t0) / n * 1e6
        kernel.attitude_step(params, state, *args[0], out)                 # dispatch warm-up
        t0 = time.perf_counter()
        for a in args:
            kernel.attitude_step(params, state, *a, out)
        python_us = (time.perf_counter() - t0) / len(args) * 1e6
        print(f'\nattitude_step {name}: {compiled_us:.3f} us/step in a compiled loop, '
              f'{python_us:.2f} us/call from Python')
