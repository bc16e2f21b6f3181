"""Closed loop, attitude only: 10 degree steps and a constant moment on the full plant.

The attitude cores (FOPI/FOPD cascade with Oustaloup or Grunwald-Letnikov
operators, and the PID cascade) fly the nonlinear 6-DOF plant at 500 Hz
(docs/design.md section 4), airborne at z = 1 m, 25 kg. There is no position
controller: the collective thrust is m g / (cos(phi) cos(theta)) of the
measured attitude, so the vehicle holds its altitude and the attitude
dynamics are those of the rigid body plus mixer (thrust does not couple into
the torques while no rotor saturates).

Step: 10 degrees on roll, then pitch, then yaw (one axis per run, the others
held at 0), applied at t = 0.2 s; metrics over the 3 s after the step:
settling time into the 2 % band (0.2 degree), overshoot, and the error at
3 s. Targets: settling < 1 s, overshoot < 10 %, |error| < 0.1 degree.

Moment disturbance: 0.05 N m about body x from t = 0.5 s, emulated by
adding it to the commanded U2 (the mixer then realises it exactly). With
P action alone the roll error would be tau / (kp_rate kp_angle) = 0.45
degree (default FOPID); the integral action must bring it back within 0.2
degree within 2 s. The FO rate loop is a PD (paper Fig. 3), so only the
angle loop's FOPI integrates, and with its default ki = 2 (lambda = 0.9)
that takes 7.2 s (a test says so). Each case flies the packages' default
gains and the shipped ones (config/fo_ib.yaml, config/pid.yaml, read whole
by :func:`closed_loop.shipped_attitude_gains`).
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
import pytest

import closed_loop as cl

STEP_RAD = math.radians(10.0)
STEP_AT_S = 0.2
STEP_WINDOW_S = 3.0
TORQUE_N_M = 0.05
TORQUE_AT_S = 0.5
TORQUE_WINDOW_S = 4.0
KINDS = ('fopid', 'fopid_gl', 'pid')
AXES = ('roll', 'pitch', 'yaw')


def _gains(kind: str, shipped: bool):
    return cl.shipped_attitude_gains(kind) if shipped else None


@lru_cache(maxsize=None)
def step_response(kind: str, axis: int, shipped: bool = False) -> dict:
    """Fly one 10 degree step; return its metrics (degrees, seconds, percent)."""
    plant = cl.hover_plant((0.0, 0.0, 1.0))
    ctrl = cl.attitude_controller(kind, gains=_gains(kind, shipped))

    def setpoint(t):
        sp = [0.0, 0.0, 0.0]
        if t >= STEP_AT_S:
            sp[axis] = STEP_RAD
        return sp

    tr = cl.fly(plant, ctrl, STEP_AT_S + STEP_WINDOW_S, attitude_setpoint=setpoint)
    y = tr.euler[:, axis]
    after = tr.t >= STEP_AT_S
    others = np.delete(tr.euler[after], axis, axis=1)
    return {
        'settling_s': cl.settling_time(tr.t, y, 0.0, STEP_RAD, 0.02, STEP_AT_S),
        'overshoot_pct': cl.overshoot_percent(y[after], 0.0, STEP_RAD),
        'error_3s_deg': math.degrees(y[-1] - STEP_RAD),
        'cross_axis_deg': math.degrees(float(np.max(np.abs(others)))),
        'peak_torque_n_m': float(np.max(np.abs(tr.wrench[:, 1 + axis]))),
    }


@lru_cache(maxsize=None)
def torque_rejection(kind: str, shipped: bool = False) -> dict:
    """Hold level attitude under a 0.05 N m moment about x; return the roll error metrics."""
    plant = cl.hover_plant((0.0, 0.0, 1.0))
    ctrl = cl.attitude_controller(kind, gains=_gains(kind, shipped))
    tr = cl.fly(plant, ctrl, TORQUE_AT_S + TORQUE_WINDOW_S,
                torque_disturbance=lambda t: (TORQUE_N_M if t >= TORQUE_AT_S else 0.0, 0.0, 0.0))
    after = tr.t >= TORQUE_AT_S
    e = np.degrees(tr.euler[after, 0])
    t = tr.t[after] - TORQUE_AT_S
    return {
        'peak_deg': float(np.max(np.abs(e))),
        'within_0.2deg_after_s': cl.first_time_within(t, e, 0.0, 0.2),
        'error_2s_deg': float(e[np.searchsorted(t, 2.0)]),
        'error_4s_deg': float(e[-1]),
    }


def _print_steps(shipped: bool) -> None:
    rows = []
    for kind in KINDS:
        for axis, name in enumerate(AXES):
            m = step_response(kind, axis, shipped)
            rows.append((kind, name, m['settling_s'], m['overshoot_pct'], m['error_3s_deg'],
                         m['cross_axis_deg'], m['peak_torque_n_m']))
    gains = 'shipped gains (config/fo_ib.yaml, config/pid.yaml)' if shipped else 'default gains'
    print(cl.table(f'attitude 10 deg step, {gains}',
                   ('ctrl', 'axis', 'settle_s', 'overshoot_%', 'err@3s_deg', 'cross_deg',
                    'peak_U_Nm'), rows))


def _print_torque() -> None:
    rows = []
    for shipped in (False, True):
        for kind in KINDS:
            m = torque_rejection(kind, shipped)
            rows.append((kind, 'shipped' if shipped else 'default', m['peak_deg'],
                         m['within_0.2deg_after_s'], m['error_2s_deg'], m['error_4s_deg']))
    print(cl.table(f'{TORQUE_N_M} N m moment about x from t = {TORQUE_AT_S} s (roll error)',
                   ('ctrl', 'gains', 'peak_deg', 'in_0.2deg_after_s', 'err@2s_deg',
                    'err@4s_deg'), rows))


@pytest.fixture(scope='module', autouse=True)
def report():
    """Print every measured number once per module (``pytest -s``)."""
    _print_steps(False)
    _print_steps(True)
    _print_torque()


# The Grunwald-Letnikov variant's step with the shipped gains is its own test (below).
CASES = [(kind, shipped) for kind in KINDS for shipped in (False, True)
         if not (kind == 'fopid_gl' and shipped)]


@pytest.mark.parametrize('axis', range(3), ids=AXES)
@pytest.mark.parametrize('kind, shipped', CASES,
                         ids=[f'{k}-{"shipped" if r else "default"}' for k, r in CASES])
def test_ten_degree_step_settles_without_overshoot(kind, axis, shipped):
    """2 % settling < 1 s, overshoot < 10 %, |error| at 3 s < 0.1 degree.

    The residual error at 3 s is the slow tail of the angle-loop integral
    (charged during the rise, discharged through the zero ki / kp), not a
    steady-state offset: there is no moment to hold at rest. The shipped
    gains come from tuning whole flights (the heading flight scores yaw
    steps; roll and pitch steps are scored through the take-off): the FOPID
    settles in 0.83 s (roll) and 0.39 s (yaw) with 7.1-7.5 % overshoot, the
    PID in 0.14 s and 0.19 s with 0.5-1.3 %.
    """
    m = step_response(kind, axis, shipped)
    where = f'{kind} {AXES[axis]} ({"shipped" if shipped else "default"} gains)'
    assert m['settling_s'] < 1.0, f'{where}: 2 % settling {m["settling_s"]:.3f} s >= 1 s'
    assert m['overshoot_pct'] < 10.0, f'{where}: overshoot {m["overshoot_pct"]:.2f} % >= 10 %'
    assert abs(m['error_3s_deg']) < 0.1, (
        f'{where}: error 3 s after the step {m["error_3s_deg"]:.4f} deg, |.| >= 0.1 deg')
    # A single-axis step must not leak into the other axes (decoupled mixer, Eq. 4 inverse).
    assert m['cross_axis_deg'] < 0.01, f'{where}: cross-axis {m["cross_axis_deg"]:.4f} deg'


@pytest.mark.parametrize('kind', ('fopid', 'fopid_gl'))
def test_default_fo_gains_reject_moments_too_slowly(kind):
    """Why the FOPID defaults are not flown: they hold a constant moment too slowly.

    The FOPD rate loop has no integrator, so a constant moment (the
    `realistic` vehicle's 2 mm centre-of-mass offset is one) is held by the
    FOPI angle integral alone: ki = 2 with lambda = 0.9 needs ~7 s to build
    the rate offset that 0.05 N m / kp_rate asks for; Grunwald-Letnikov with
    a 2.5 s memory never builds it (its short-memory integral is bounded).
    """
    m = torque_rejection(kind)
    print(f'{kind} default gains: {m["error_2s_deg"]:.3f} deg after 2 s, '
          f'{m["error_4s_deg"]:.3f} deg after 4 s')
    assert m['error_2s_deg'] > 0.2, (
        f'{kind}: the defaults now reject the moment ({m["error_2s_deg"]:.3f} deg at 2 s); '
        'the test\'s reason for not flying them is gone')


@pytest.mark.parametrize('kind', ('fopid', 'fopid_gl'))
def test_moment_rejected_with_shipped_gains(kind):
    """The shipped roll/pitch gains: back within 0.2 degree within 2 s (0.32 s measured).

    The peak (0.22 deg) is set by the angle and rate kp (9.9 and 0.89).
    """
    m = torque_rejection(kind, shipped=True)
    assert m['within_0.2deg_after_s'] <= 2.0, (
        f'{kind} shipped gains: back within 0.2 deg only after '
        f'{m["within_0.2deg_after_s"]:.3g} s (error {m["error_2s_deg"]:.3f} deg at 2 s)')
    assert m['peak_deg'] < 0.45, f'{kind}: peak roll error {m["peak_deg"]:.3f} deg'


def test_grunwald_letnikov_short_memory_cannot_hold_the_flight_integral():
    """Why the flight method is Oustaloup: the 2.5 s GL memory forgets the integral it built.

    With the shipped gains a held moment creeps back under GL (roll error
    0.093 deg at 2 s, 0.105 at 4 s) where Oustaloup's integral keeps
    removing it (0.094, then 0.069); after a 10 deg step GL is 0.073 deg
    off at 3 s, twice Oustaloup's 0.036.
    """
    gl, oustaloup = step_response('fopid_gl', 0, True), step_response('fopid', 0, True)
    assert abs(oustaloup['error_3s_deg']) < 0.05 < abs(gl['error_3s_deg'])
    assert abs(gl['error_3s_deg']) > 1.5 * abs(oustaloup['error_3s_deg'])
    held_gl = torque_rejection('fopid_gl', shipped=True)
    held = torque_rejection('fopid', shipped=True)
    assert held_gl['error_4s_deg'] > held_gl['error_2s_deg']       # creeps back
    assert held['error_4s_deg'] < 0.8 * held['error_2s_deg']       # keeps converging


def test_moment_rejected_by_pid_rate_integral():
    """The PID cascade integrates in its rate loop (ki = 0.5): rejects the moment at once."""
    m = torque_rejection('pid')
    assert m['within_0.2deg_after_s'] <= 2.0, (
        f'pid: back within 0.2 deg only after {m["within_0.2deg_after_s"]:.3g} s')
    assert abs(m['error_4s_deg']) < 0.05, f'pid: residual {m["error_4s_deg"]:.4f} deg at 4 s'
