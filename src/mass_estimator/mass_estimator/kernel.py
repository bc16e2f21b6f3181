"""Compiled :class:`~mass_estimator.stage.EstimatorStage`: one vehicle's tick per call.

Mirrors the stage with method ``lyapunov`` (the paper's adaptive law,
Eq. 34) or ``kalman`` (the hover-thrust filter) float for float:
:func:`estimator_step` returns ``EstimatorStage.step(...).mass_kg`` and
:func:`estimator_add_wrench` takes the wrench commands ``kalman`` averages.
The batched offline engine (``quad_sim.batch``) calls them for many
vehicles; the tests that hold them equal to the stage replay real offline
runs, so they live in ``quad_sim`` (``test_batch_position.py``).

``kalman`` keeps, instead of the stage's window of stamped commands, the
running sum its average is taken from; that is the window's result for
commands added in stamp order, each with the odometry of its own tick, all
within the period the next step averages (the engine's calls), and the
kernels raise :class:`ValueError` for any other use.

Layouts (module-level indices, so rows of many vehicles stack): ``params``
(float64, :data:`ESTIMATOR_PARAMS_SIZE`): ``EP_*``, the method, then a
``lyapunov`` and a ``kalman`` block; ``state`` (float64,
:data:`ESTIMATOR_STATE_SIZE`): ``ES_*``, likewise.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from quad_common.kernel_math import clip, quaternion_to_euler, rotate_body_to_world

from mass_estimator.hover_thrust_kf import HoverThrustKalmanFilter
from mass_estimator.lyapunov import LyapunovMassEstimator
from mass_estimator.stage import EstimatorStage

__all__ = ['estimator_add_wrench', 'estimator_step', 'pack_estimator']


# -- estimator ------------------------------------------------------------------
METHOD_LYAPUNOV = 0.0
METHOD_KALMAN = 1.0

EP_METHOD = 0               #: METHOD_LYAPUNOV or METHOD_KALMAN
EP_DT = 1                   #: estimator period, s
# lyapunov (LyapunovMassEstimator)
EP_MASS_MIN = 2             #: projection interval, kg
EP_MASS_MAX = 3
EP_GAMMA = 4                #: gain of Eq. (34), kg s/m^2
EP_KNOWN_RATE = 5           #: a of Eq. (33), kg/s
EP_RATE_ALPHA = 6           #: dt / (tau + dt) of the rate low-pass
EP_AIRBORNE_ALTITUDE = 7    #: m
EP_TERMS_MAX_AGE_NS = 8     #: terms_max_age_s * 1e9
# kalman (HoverThrustKalmanFilter, its precomputed values)
EP_INV_MASS_MIN = 9         #: projection interval of x = 1/m, 1/kg
EP_INV_MASS_MAX = 10
EP_VARIANCE_MAX = 11        #: prior variance of x, also its cap, 1/kg^2
EP_PROCESS_VARIANCE = 12    #: q dt, 1/kg^2 per step
EP_MEASUREMENT_VARIANCE = 13    #: R, (m/s^2)^2
EP_GATE_SQUARED = 14        #: innovation gate^2, 1
EP_OFFSET_ALPHA = 15        #: dt / (tau + dt) of the signed test-ratio low-pass
EP_OFFSET_THRESHOLD = 16    #: |low-passed ratio| above which P is boosted, 1
EP_VARIANCE_BOOST = 17      #: boost, in units of q dt, 1
EP_THRUST_FLOOR = 18        #: no learning below this vertical thrust, N
EP_LEARN_ALTITUDE = 19      #: no learning unless above this at both ends, m
EP_GRAVITY = 20             #: m/s^2
EP_VERTICAL_DRAG = 21       #: K_dz, N s/m
EP_WINDOW_CAPACITY = 22     #: most wrench commands the stage keeps between ticks
ESTIMATOR_PARAMS_SIZE = 23

# lyapunov
ES_MASS = 0                 #: m_hat, kg
ES_RATE = 1                 #: rate applied at the last step, kg/s
ES_RATE_LPF = 2             #: its low-pass, kg/s (validity flag)
ES_AIRBORNE_S = 3           #: time airborne, s (validity flag)
# kalman
ES_INV_MASS = 4             #: x = 1/m_hat, 1/kg
ES_VARIANCE = 5             #: P, 1/kg^2
ES_HAS_PREVIOUS = 6         #: 1 once a step has run (the previous v_z, z below)
ES_PREVIOUS_VELOCITY = 7    #: m/s, world z
ES_PREVIOUS_ALTITUDE = 8    #: m
ES_OFFSET_RATIO_LPF = 9     #: low-passed signed test ratio, 1
ES_PREVIOUS_TICK_NS = 10    #: stamp of the previous step, ns (-1 before the first)
ES_THRUST_SUM = 11          #: sum of U1 cos(phi) cos(theta) of the commands since then, N
ES_THRUST_COUNT = 12        #: their number
ES_FIRST_WRENCH_NS = 13     #: stamps of the first and the newest of them, ns
ES_LAST_WRENCH_NS = 14
ESTIMATOR_STATE_SIZE = 15


def pack_estimator(stage: EstimatorStage) -> tuple[np.ndarray, np.ndarray]:
    """(params, state) of an estimator stage.

    ``lyapunov`` at any point of its run; ``kalman`` with no wrench command
    held (before its run, or right after a step that took them all).

    Raises
    ------
    ValueError
        A ``kalman`` stage holding wrench commands.
    NotImplementedError
        For an estimator other than those two.
    """
    estimator = stage.estimator
    params = np.zeros(ESTIMATOR_PARAMS_SIZE)
    state = np.zeros(ESTIMATOR_STATE_SIZE)
    params[EP_DT] = estimator.dt_s
    if stage.method == 'lyapunov' and isinstance(estimator, LyapunovMassEstimator):
        p = estimator.params
        params[EP_METHOD] = METHOD_LYAPUNOV
        params[EP_MASS_MIN] = estimator.bounds.mass_min_kg
        params[EP_MASS_MAX] = estimator.bounds.mass_max_kg
        params[EP_GAMMA] = p.gamma
        params[EP_KNOWN_RATE] = p.known_mass_rate_kg_s
        params[EP_RATE_ALPHA] = estimator._alpha
        params[EP_AIRBORNE_ALTITUDE] = p.airborne_altitude_m
        params[EP_TERMS_MAX_AGE_NS] = stage.terms_max_age_s * 1e9
        state[ES_MASS] = estimator.mass_kg
        state[ES_RATE] = estimator._rate
        state[ES_RATE_LPF] = estimator._rate_lpf
        state[ES_AIRBORNE_S] = estimator._airborne_s
    elif stage.method == 'kalman' and isinstance(estimator, HoverThrustKalmanFilter):
        if len(stage._commands):
            raise ValueError(f'pack_estimator needs a kalman stage holding no wrench command '
                             f'(it holds {len(stage._commands)})')
        p = estimator.params
        params[EP_METHOD] = METHOD_KALMAN
        params[EP_INV_MASS_MIN] = estimator._x_min
        params[EP_INV_MASS_MAX] = estimator._x_max
        params[EP_VARIANCE_MAX] = estimator._p0
        params[EP_PROCESS_VARIANCE] = estimator._q_dt
        params[EP_MEASUREMENT_VARIANCE] = estimator._r
        params[EP_GATE_SQUARED] = estimator._gate2
        params[EP_OFFSET_ALPHA] = estimator._alpha
        params[EP_OFFSET_THRESHOLD] = p.offset_ratio_threshold
        params[EP_VARIANCE_BOOST] = p.variance_boost
        params[EP_THRUST_FLOOR] = estimator._thrust_floor_n
        params[EP_LEARN_ALTITUDE] = estimator._airborne_z
        params[EP_GRAVITY] = estimator.gravity_m_s2
        params[EP_VERTICAL_DRAG] = p.vertical_drag_n_s_m
        params[EP_WINDOW_CAPACITY] = stage._commands._capacity
        state[ES_INV_MASS] = estimator._x
        state[ES_VARIANCE] = estimator._p
        if estimator._prev_velocity is not None:
            state[ES_HAS_PREVIOUS] = 1.0
            state[ES_PREVIOUS_VELOCITY] = estimator._prev_velocity
            state[ES_PREVIOUS_ALTITUDE] = estimator._prev_altitude
        state[ES_OFFSET_RATIO_LPF] = estimator.status.offset_ratio_lpf
        state[ES_PREVIOUS_TICK_NS] = (-1.0 if stage.previous_tick_ns is None
                                      else stage.previous_tick_ns)
    else:
        raise NotImplementedError(f'mass estimator method {stage.method!r} '
                                  f'({type(estimator).__name__})')
    return params, state


@njit(cache=True)
def estimator_add_wrench(params, state, stamp_ns, thrust_n, odom13):
    """``EstimatorStage.add_wrench`` with the odometry of the command's own tick.

    ``kalman`` keeps the running sum of U1 cos(phi) cos(theta) (the
    ``VerticalThrustAverager`` sum, in stamp order) that its next step
    averages; ``lyapunov`` ignores commands.

    Parameters
    ----------
    params, state : ndarray
        One vehicle's rows of :func:`pack_estimator` (``state`` is updated).
    stamp_ns : int
        The command's tick, ns.
    thrust_n : float
        U1 of the wrench command, N.
    odom13 : (13,) float64
        The decoded odometry of that tick (its roll and pitch are used).

    Raises
    ------
    ValueError
        For a command not after the previous one, or more commands between
        two steps than the stage's window holds: the Python's window would
        replace or drop one, the running sum cannot.
    """
    if params[EP_METHOD] != METHOD_KALMAN:
        return
    count = state[ES_THRUST_COUNT]
    if count > 0.0 and not stamp_ns > state[ES_LAST_WRENCH_NS]:
        raise ValueError('wrench commands must come in increasing stamp order')
    if count >= params[EP_WINDOW_CAPACITY]:
        raise ValueError('more wrench commands between two steps than the window holds')
    roll, pitch, _ = quaternion_to_euler(odom13[3], odom13[4], odom13[5], odom13[6])
    if count == 0.0:
        state[ES_FIRST_WRENCH_NS] = stamp_ns
    state[ES_LAST_WRENCH_NS] = stamp_ns
    state[ES_THRUST_SUM] += thrust_n * math.cos(roll) * math.cos(pitch)
    state[ES_THRUST_COUNT] = count + 1.0


@njit(cache=True)
def _lyapunov_step(params, state, stamp_ns, altitude_m, has_terms, terms_stamp_ns, z8_m_s,
                   bracket_z_m_s2):
    """``LyapunovMassEstimator.update`` (Eq. 34 by forward Euler, projected); m_hat, kg."""
    use_terms = has_terms and not stamp_ns - terms_stamp_ns > params[EP_TERMS_MAX_AGE_NS]
    rate = params[EP_KNOWN_RATE]
    if use_terms:
        rate += params[EP_GAMMA] * z8_m_s * bracket_z_m_s2
    if not math.isfinite(rate):
        raise ValueError('non-finite mass rate')
    dt = params[EP_DT]
    previous = state[ES_MASS]
    mass = clip(previous + rate * dt, params[EP_MASS_MIN], params[EP_MASS_MAX])
    state[ES_MASS] = mass
    # The rate actually applied (zero when pinned at a bound).
    state[ES_RATE] = (mass - previous) / dt
    state[ES_RATE_LPF] += params[EP_RATE_ALPHA] * (state[ES_RATE] - state[ES_RATE_LPF])
    if altitude_m > params[EP_AIRBORNE_ALTITUDE]:
        state[ES_AIRBORNE_S] += dt
    else:
        state[ES_AIRBORNE_S] = 0.0
    return mass


@njit(cache=True)
def _mean_vertical_thrust(state, stamp_ns):
    """(has mean, mean U1 cos(phi) cos(theta), N) of the commands in [t_prev, t_k).

    Before the first step there is no period (the commands are dropped).
    """
    count = state[ES_THRUST_COUNT]
    previous_ns = state[ES_PREVIOUS_TICK_NS]
    if count > 0.0 and (not state[ES_LAST_WRENCH_NS] < stamp_ns
                        or (previous_ns >= 0.0 and state[ES_FIRST_WRENCH_NS] < previous_ns)):
        raise ValueError('wrench commands outside the period [previous step, this step)')
    has_mean = previous_ns >= 0.0 and count > 0.0
    mean = state[ES_THRUST_SUM] / count if has_mean else 0.0
    state[ES_THRUST_SUM] = 0.0
    state[ES_THRUST_COUNT] = 0.0
    return has_mean, mean


@njit(cache=True)
def _kalman_step(params, state, stamp_ns, odom13):
    """``HoverThrustKalmanFilter.update`` on x = 1/m (gated fusion, offset boost); m_hat, kg.

    The measurement y = a_z + g = H x with H the period's mean vertical
    thrust (less the vertical drag), a_z the difference of the world
    vertical velocity over the period.
    """
    has_thrust, thrust_n = _mean_vertical_thrust(state, stamp_ns)
    velocity = rotate_body_to_world(odom13[3], odom13[4], odom13[5], odom13[6], odom13[7],
                              odom13[8], odom13[9])[2]
    altitude = odom13[2]
    if not (math.isfinite(velocity) and math.isfinite(altitude)) or (
            has_thrust and not math.isfinite(thrust_n)):
        raise ValueError('non-finite vertical velocity, altitude or thrust')
    dt = params[EP_DT]
    variance_max = params[EP_VARIANCE_MAX]
    x = state[ES_INV_MASS]
    mass_before = 1.0 / x
    has_previous = state[ES_HAS_PREVIOUS] != 0.0
    previous_velocity = state[ES_PREVIOUS_VELOCITY]
    previous_altitude = state[ES_PREVIOUS_ALTITUDE]
    state[ES_HAS_PREVIOUS] = 1.0
    state[ES_PREVIOUS_VELOCITY] = velocity
    state[ES_PREVIOUS_ALTITUDE] = altitude
    state[ES_PREVIOUS_TICK_NS] = stamp_ns

    variance = state[ES_VARIANCE] + params[EP_PROCESS_VARIANCE]
    variance = variance_max if variance_max < variance else variance
    state[ES_VARIANCE] = variance
    learn_above = params[EP_LEARN_ALTITUDE]
    if (not has_previous or not has_thrust or thrust_n < params[EP_THRUST_FLOOR]
            or altitude <= learn_above or previous_altitude <= learn_above):
        return mass_before
    y = (velocity - previous_velocity) / dt + params[EP_GRAVITY]
    h = thrust_n - params[EP_VERTICAL_DRAG] * 0.5 * (velocity + previous_velocity)
    s = h * h * variance + params[EP_MEASUREMENT_VARIANCE]
    innovation = y - h * x
    ratio = innovation * innovation / (params[EP_GATE_SQUARED] * s)
    if ratio <= 1.0:
        k = variance * h / s
        x = x + k * innovation
        low, high = params[EP_INV_MASS_MIN], params[EP_INV_MASS_MAX]
        x = low if x < low else (high if x > high else x)
        state[ES_INV_MASS] = x
        variance = (1.0 - k * h) * variance
    signed = math.copysign(1.0 if 1.0 < ratio else ratio, innovation)
    offset = state[ES_OFFSET_RATIO_LPF]
    offset += params[EP_OFFSET_ALPHA] * (signed - offset)
    state[ES_OFFSET_RATIO_LPF] = offset
    if abs(offset) > params[EP_OFFSET_THRESHOLD]:
        # One-sided innovations: the mass changed, so let the gain grow.
        variance = variance + params[EP_VARIANCE_BOOST] * params[EP_PROCESS_VARIANCE]
        variance = variance_max if variance_max < variance else variance
    state[ES_VARIANCE] = variance
    return 1.0 / x


@njit(cache=True)
def estimator_step(params, state, stamp_ns, odom13, has_terms, terms_stamp_ns, z8_m_s,
                   bracket_z_m_s2):
    """One ``EstimatorStage.step``: m_hat of a due tick, kg.

    Parameters
    ----------
    params, state : ndarray
        One vehicle's rows of :func:`pack_estimator` (``state`` is updated).
    stamp_ns : int
        t_k, ns.
    odom13 : (13,) float64
        Decoded odometry of tick k (lyapunov: its altitude feeds the validity
        timer; kalman: altitude and world vertical velocity).
    has_terms : bool
        lyapunov: the position controller has run (its altitude terms follow).
    terms_stamp_ns : int
        Tick of those terms, ns; older than ``terms_max_age_s`` they are not
        integrated.
    z8_m_s, bracket_z_m_s2 : float
        z8 and B_z of that tick (z7 is not used by the law). kalman ignores
        the terms and averages the commands of :func:`estimator_add_wrench`.

    Raises
    ------
    ValueError
        For non-finite inputs, as the Python estimators.
    """
    if params[EP_METHOD] == METHOD_KALMAN:
        return _kalman_step(params, state, stamp_ns, odom13)
    return _lyapunov_step(params, state, stamp_ns, odom13[2], has_terms, terms_stamp_ns,
                          z8_m_s, bracket_z_m_s2)
