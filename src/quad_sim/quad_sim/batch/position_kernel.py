"""Compiled position controller and Lyapunov mass estimator, one vehicle per array row.

Mirrors :class:`ib_position_controller.stage.PositionStage` (setpoint queue,
reference generator, ``ib`` or ``pid`` controller) and
:class:`mass_estimator.stage.EstimatorStage` with method ``lyapunov``, float
for float: :func:`position_step` writes what :meth:`quad_sim.engine.OfflineRun.run`
takes from ``PositionStage.step`` (the attitude setpoint already through the
attitude node's quaternion decoding, :func:`quad_sim.engine.decoded_attitude_setpoint`),
:func:`estimator_step` returns ``EstimatorStage.step(...).mass_kg`` (``lyapunov`` or
``kalman``, whose wrench commands :func:`estimator_add_wrench` takes).

Exactness: the arithmetic is the Python's, operation for operation; the one
function that is not a plain libm call, CPython's ``math.hypot``, is
reproduced by :func:`_hypot` (same exact squares, compensated sum and
square-root correction), since the C library's ``hypot`` differs from it
in the last bit for about 0.3 % of arguments.

Setpoints are fixed when packing: every setpoint the stage holds (validated,
so inside the flight box, when it was queued) is copied with its due time,
and the kernel applies them at the ticks the stage's queue would. Queued
setpoints cannot be refused when applied (the reference repeats the checks
the queueing already passed), so there is no rejection path; warnings change
no output. Before any setpoint the reference holds the first odometry's
position, clipped to the flight box, and its yaw.

Layouts (each a module-level index, so rows of many vehicles stack):

* position ``params`` (float64, :data:`POSITION_PARAMS_SIZE`): ``P_*``;
* position ``state`` (float64): ``S_*`` scalars, then from :data:`S_PROGRAM`
  the knots of the active trajectory, :data:`KNOT_SIZE` floats each
  (``K_*``: absolute time s, position m, velocity m/s, acceleration m/s^2,
  unwrapped yaw rad), room for the longest queued trajectory plus the knot
  prepended at its start;
* ``setpoint_ns`` (int64, (S, 2)): ``SN_DUE`` (tick time it is applied at,
  ns; padding rows :data:`NEVER_NS`), ``SN_STAMP`` (its stamp, ns; 0 starts
  a trajectory at the tick it is applied at), in application order;
* ``setpoint_values`` (float64, (S, :data:`SETPOINT_SIZE`)): ``SP_KIND``
  (:data:`KIND_POSE` or :data:`KIND_TRAJECTORY`), then a pose's ``SP_X``,
  ``SP_Y``, ``SP_Z`` m and ``SP_YAW`` rad, or a trajectory's
  ``SP_FIRST_POINT`` (row in ``trajectory_points``) and ``SP_POINT_COUNT``;
* ``trajectory_points`` (float64, (P, :data:`KNOT_SIZE`)): the ``K_*``
  layout with ``K_TIME`` the time from the trajectory's start, s, and
  ``K_YAW`` the point's yaw as decoded;
* position ``out`` (float64, :data:`POSITION_OUT_SIZE`): ``O_*``;
* estimator ``params`` (float64, :data:`ESTIMATOR_PARAMS_SIZE`): ``EP_*``,
  the method, then a ``lyapunov`` and a ``kalman`` block; estimator
  ``state`` (float64, :data:`ESTIMATOR_STATE_SIZE`): ``ES_*``, likewise.

``kalman`` keeps, instead of the stage's window of stamped commands, the
running sum its average is taken from; that is the window's result for
commands added in stamp order, each with the odometry of its own tick, all
within the period the next step averages (the engine's calls), and the
kernels raise :class:`ValueError` for any other use.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np
from numba import njit

from ib_position_controller.backstepping import IntegralBacksteppingController
from ib_position_controller.pid_position import PidPositionController
from ib_position_controller.stage import POSE, PositionStage
from mass_estimator.hover_thrust_kf import HoverThrustKalmanFilter
from mass_estimator.lyapunov import LyapunovMassEstimator
from mass_estimator.stage import EstimatorStage

from quad_sim.batch.rotations import quaternion_to_euler, rotation_matrix

__all__ = [
    'PositionArrays',
    'estimator_add_wrench',
    'estimator_step',
    'pack_estimator',
    'pack_position',
    'position_step',
    'stack_positions',
]

# -- position params ------------------------------------------------------------
CONTROLLER_IB = 0.0
CONTROLLER_PID = 1.0

P_CONTROLLER = 0            #: CONTROLLER_IB or CONTROLLER_PID
P_DT = 1                    #: controller period, s
P_NOMINAL_MASS = 2          #: ib: m_hat before the first estimate; pid: its fixed mass, kg
P_GRAVITY = 3               #: g, m/s^2
P_THRUST_MIN = 4            #: N
P_THRUST_MAX = 5            #: N
P_TAN_TILT_MAX = 6          #: tan(tilt_max_rad), as the Python computes it each update
P_COS_TILT_MAX = 7          #: cos(tilt_max_rad), floor of cos(phi) cos(theta) (Eq. 32)
P_BOX = 8                   #: flight box min x, max x, min y, max y, min z, max z, m
P_AXES = 14                 #: per-axis gains, x, y, z, AXIS_SIZE each (A_* for ib, G_* for pid)
AXIS_SIZE = 9
POSITION_PARAMS_SIZE = P_AXES + 3 * AXIS_SIZE

# Offsets in an ib axis block (_Axis: x = (c9, c10, sigma_x, zeta_x), y, z = (c7, c8, ...)).
A_C1 = 0                    #: position-error gain (c9, c11, c7), 1/s
A_SIGMA = 1                 #: integral gain, 1/s^2
A_ZETA = 2                  #: D_hat adaptation gain (Eq. 27-28), kg/s^2
A_P_LIMIT = 3               #: anti-windup bound on |p|, m s
A_P_BAND = 4                #: p integrates only while |error| <= this, m
A_D_LIMIT = 5               #: projection bound on |D_hat|, N
A_K_ERR = 6                 #: bracket coefficients of Eq. (24, 29): -c1^2 + sigma + 1,
A_K_RATE = 7                #: c1 + c2,
A_K_INT = 8                 #: -c1 sigma
# Offsets in a pid axis block.
G_KP = 0                    #: 1/s^2
G_KI = 1                    #: 1/s^3
G_KD = 2                    #: 1/s
G_INTEGRAL_LIMIT = 3        #: m s

# -- position state -------------------------------------------------------------
S_HOLDING_FIRST = 0         #: 1 once the first odometry set the reference
S_NEXT_SETPOINT = 1         #: row of the next setpoint to apply
S_HOLD_POSITION = 2         #: (3,) reference held after a pose or a trajectory's end, m
S_HOLD_YAW = 5              #: its yaw, rad (wrapped)
S_KNOTS = 6                 #: knots of the active trajectory (0: holding)
S_INTEGRAL = 7              #: (3,) x, y, z integrals (ib p9, p11, p7; pid I), m s
S_D_HAT = 10                #: (3,) D_hat x, y, z, N (ib)
S_HOLD_SIGN = 13            #: (3,) anti-windup memory x, y, z: +1, -1 or 0
S_PROGRAM = 16              #: first knot

K_TIME = 0
K_POSITION = 1
K_VELOCITY = 4
K_ACCELERATION = 7
K_YAW = 10
KNOT_SIZE = 11

# -- setpoints ------------------------------------------------------------------
NEVER_NS = np.iinfo(np.int64).max
SN_DUE = 0
SN_STAMP = 1
KIND_POSE = 0.0
KIND_TRAJECTORY = 1.0
SP_KIND = 0
SP_X = 1
SP_Y = 2
SP_Z = 3
SP_YAW = 4
SP_FIRST_POINT = 1
SP_POINT_COUNT = 2
SETPOINT_SIZE = 5

# -- position out ---------------------------------------------------------------
O_ROLL = 0                  #: decoded attitude setpoint, rad
O_PITCH = 1
O_YAW = 2
O_THRUST = 3                #: U1, N
O_HAS_TERMS = 4             #: 1 for ib (altitude terms below), 0 for pid (NaN below)
O_Z8 = 5                    #: m/s
O_BRACKET_Z = 6             #: B_z of Eq. (32), m/s^2
O_Z7 = 7                    #: m
O_ERRORS = 8                #: (3,) tracking errors (z9, z11, z7), m
O_D_HAT = 11                #: (3,) D_hat, N (zeros for pid)
POSITION_OUT_SIZE = 14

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


class PositionArrays(NamedTuple):
    """One vehicle's (1-D / 2-D) or a batch's (one more leading axis) position arrays."""

    params: np.ndarray
    state: np.ndarray
    setpoint_ns: np.ndarray
    setpoint_values: np.ndarray
    trajectory_points: np.ndarray


# -- packing ----------------------------------------------------------------------
def _pack_controller(stage: PositionStage, params: np.ndarray) -> None:
    controller = stage.controller
    if isinstance(controller, IntegralBacksteppingController) and stage.uses_estimate:
        params[P_CONTROLLER] = CONTROLLER_IB
        params[P_NOMINAL_MASS] = stage.nominal_mass_kg
        for i, axis in enumerate((controller._x, controller._y, controller._z)):
            block = P_AXES + i * AXIS_SIZE
            params[block:block + AXIS_SIZE] = (
                axis.c1, axis.sigma, axis.zeta, axis.p_limit, axis.p_band, axis.d_limit,
                axis.k_err, axis.k_rate, axis.k_int)
    elif isinstance(controller, PidPositionController) and not stage.uses_estimate:
        params[P_CONTROLLER] = CONTROLLER_PID
        params[P_NOMINAL_MASS] = controller.nominal_mass_kg
        for i in range(3):
            block = P_AXES + i * AXIS_SIZE
            params[block + G_KP] = controller._kp[i]
            params[block + G_KI] = controller._ki[i]
            params[block + G_KD] = controller._kd[i]
            params[block + G_INTEGRAL_LIMIT] = controller._ilim[i]
    else:
        raise NotImplementedError(f'position controller {type(controller).__name__} with '
                                  f'uses_estimate={stage.uses_estimate}')
    conversion = controller.conversion
    params[P_DT] = controller.dt_s
    params[P_GRAVITY] = conversion.gravity_m_s2
    params[P_THRUST_MIN] = conversion.thrust_min_n
    params[P_THRUST_MAX] = conversion.thrust_max_n
    params[P_TAN_TILT_MAX] = math.tan(conversion.tilt_max_rad)
    params[P_COS_TILT_MAX] = math.cos(conversion.tilt_max_rad)


def pack_position(stage: PositionStage) -> PositionArrays:
    """Arrays of a position stage that has not stepped yet, its setpoints queued.

    Parameters
    ----------
    stage : PositionStage
        From :func:`~ib_position_controller.stage.build_position_stage`
        (``ib`` or ``pid``), with the setpoints queued (as
        :class:`quad_sim.engine.OfflineRun` does when it is constructed).

    Returns
    -------
    PositionArrays
        1-D params and state, 2-D setpoint arrays (layouts in the module
        docstring).

    Raises
    ------
    ValueError
        If the stage has already stepped.
    NotImplementedError
        For a controller other than those two.
    """
    if stage.processed_ns != -1:
        raise ValueError('pack_position needs a stage that has not stepped yet '
                         f'(processed_ns is {stage.processed_ns})')
    params = np.zeros(POSITION_PARAMS_SIZE)
    _pack_controller(stage, params)
    params[P_BOX:P_BOX + 6] = [bound for interval in stage.reference.params.box
                               for bound in interval]

    pending = stage._setpoints.pending()       # (due ns, (kind, setpoint)), in order
    setpoint_ns = np.zeros((len(pending), 2), dtype=np.int64)
    setpoint_values = np.zeros((len(pending), SETPOINT_SIZE))
    points = []
    longest = 0
    for row, (due_ns, (kind, setpoint)) in enumerate(pending):
        setpoint_ns[row] = (due_ns, setpoint.stamp_ns)
        if kind == POSE:
            setpoint_values[row] = (KIND_POSE, *setpoint.position_m, setpoint.yaw_rad)
        else:
            setpoint_values[row, :3] = (KIND_TRAJECTORY, len(points), len(setpoint.points))
            points.extend((p.time_s, *p.position_m, *p.velocity_m_s, *p.acceleration_m_s2,
                           p.yaw_rad) for p in setpoint.points)
            longest = max(longest, len(setpoint.points))
    trajectory_points = np.array(points, dtype=float).reshape(-1, KNOT_SIZE)
    # + 1: the reference at the start, prepended when the first point is later.
    capacity = longest + 1 if longest else 0
    state = np.zeros(S_PROGRAM + capacity * KNOT_SIZE)
    return PositionArrays(params, state, setpoint_ns, setpoint_values, trajectory_points)


def _pad(arrays: Sequence[np.ndarray], fill) -> np.ndarray:
    """Stack along a new first axis, padding the first axis of each with ``fill``."""
    rows = max(a.shape[0] for a in arrays)
    out = np.full((len(arrays), rows) + arrays[0].shape[1:], fill, dtype=arrays[0].dtype)
    for i, a in enumerate(arrays):
        out[i, :a.shape[0]] = a
    return out


def stack_positions(packs: Sequence[PositionArrays]) -> PositionArrays:
    """One batch from several :func:`pack_position` results (row i: vehicle i).

    States get room for the longest program, setpoint queues are padded with
    rows never due.
    """
    return PositionArrays(np.stack([p.params for p in packs]),
                          _pad([p.state for p in packs], 0.0),
                          _pad([p.setpoint_ns for p in packs], NEVER_NS),
                          _pad([p.setpoint_values for p in packs], 0.0),
                          _pad([p.trajectory_points for p in packs], 0.0))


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


# -- scalar helpers (quad_common.rotations and CPython's math) ---------------------
_SPLIT = 134217729.0        # 2**27 + 1: Veltkamp's splitter for 53-bit doubles


@njit(cache=True)
def _exact_square(a):
    """a * a as hi + lo exactly (Dekker's product with a Veltkamp split)."""
    hi_part = _SPLIT * a
    hi = hi_part - (hi_part - a)
    lo = a - hi
    square = a * a
    return square, ((hi * hi - square) + 2.0 * hi * lo) + lo * lo


@njit(cache=True)
def _hypot(a, b):
    """``math.hypot(a, b)`` of CPython >= 3.10, bit for bit (subnormal arguments aside).

    sqrt(a^2 + b^2) from exact squares of the scaled arguments, a
    compensated sum (its running sum starts at 1 so that it always
    dominates the addends) and one differential correction of the square
    root, h += (s - h^2) / 2h: almost always correctly rounded.
    """
    a, b = abs(a), abs(b)
    if math.isinf(a) or math.isinf(b):
        return math.inf
    if math.isnan(a) or math.isnan(b):
        return math.nan
    largest = a if a > b else b
    if largest == 0.0:
        return 0.0
    exponent = math.frexp(largest)[1]
    a, b = math.ldexp(a, -exponent), math.ldexp(b, -exponent)     # lossless: into [0.5, 1)
    square_a, error_a = _exact_square(a)
    square_b, error_b = _exact_square(b)
    total = 1.0 + square_a
    sum_error = (1.0 - total) + square_a
    partial = total + square_b
    sum_error += (total - partial) + square_b
    total = partial
    square_error = error_a + error_b
    h = math.sqrt(total - 1.0 + (square_error + sum_error))
    square_h, error_h = _exact_square(h)
    partial = total - square_h
    sum_error += (total - partial) - square_h
    square_error -= error_h
    residual = partial - 1.0 + (square_error + sum_error)
    h += residual / (2.0 * h)
    return math.ldexp(h, exponent)


@njit(cache=True)
def _wrap(angle_rad):
    """Angle wrapped by atan2(sin, cos) as ``reference._wrap``, rad."""
    return math.atan2(math.sin(angle_rad), math.cos(angle_rad))


@njit(cache=True)
def _decoded_attitude(roll_rad, pitch_rad, yaw_rad):
    """Euler -> quaternion -> unit quaternion -> Euler, the attitude node's decoding.

    ``quad_sim.engine.decoded_attitude_setpoint`` (``euler_to_quaternion``,
    ``unit_quaternion``, ``quaternion_to_euler``); the unit-norm check cannot
    fail for a quaternion built from finite angles.
    """
    cr, sr = math.cos(0.5 * roll_rad), math.sin(0.5 * roll_rad)
    cp, sp = math.cos(0.5 * pitch_rad), math.sin(0.5 * pitch_rad)
    cy, sy = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    w = cr * cp * cy + sr * sp * sy
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    return quaternion_to_euler(x / norm, y / norm, z / norm, w / norm)


@njit(cache=True)
def _body_to_world(x, y, z, w, vx, vy, vz):
    """``rotate_body_to_world``: R(q) v, m/s."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = rotation_matrix(x, y, z, w)
    return (r00 * vx + r01 * vy + r02 * vz,
            r10 * vx + r11 * vy + r12 * vz,
            r20 * vx + r21 * vy + r22 * vz)


@njit(cache=True)
def _clip(value, low, high):
    """min(max(value, low), high) as Python evaluates it (keeps the sign of a zero)."""
    value = low if low > value else value
    return high if high < value else value


@njit(cache=True)
def _clamp(value, limit):
    """``lim if v > lim else (-lim if v < -lim else v)``."""
    return limit if value > limit else (-limit if value < -limit else value)


# -- reference generator -----------------------------------------------------------
@njit(cache=True)
def _set_pose(state, x, y, z, yaw_rad):
    """``ReferenceGenerator.set_pose``: hold a pose, drop the trajectory."""
    state[S_HOLD_POSITION] = x
    state[S_HOLD_POSITION + 1] = y
    state[S_HOLD_POSITION + 2] = z
    state[S_HOLD_YAW] = _wrap(yaw_rad)
    state[S_KNOTS] = 0.0


@njit(cache=True)
def _sample(state, t_s):
    """``ReferenceGenerator.sample``: (position (3), velocity (3), acceleration (3), yaw).

    Between knots: the cubic Hermite through positions and velocities, its
    derivative, linear acceleration and linear (unwrapped) yaw.
    """
    knots = int(state[S_KNOTS])
    if knots == 0 or t_s >= state[S_PROGRAM + (knots - 1) * KNOT_SIZE + K_TIME]:
        h = S_HOLD_POSITION
        return (state[h], state[h + 1], state[h + 2], 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                state[S_HOLD_YAW])
    k0 = S_PROGRAM
    if t_s <= state[k0 + K_TIME]:
        p, v, a = k0 + K_POSITION, k0 + K_VELOCITY, k0 + K_ACCELERATION
        return (state[p], state[p + 1], state[p + 2], state[v], state[v + 1], state[v + 2],
                state[a], state[a + 1], state[a + 2], _wrap(state[k0 + K_YAW]))
    # bisect_right(times, t_s) - 1: the last knot at or before t_s.
    low, high = 0, knots
    while low < high:
        middle = (low + high) // 2
        if t_s < state[S_PROGRAM + middle * KNOT_SIZE + K_TIME]:
            high = middle
        else:
            low = middle + 1
    k0 = S_PROGRAM + (low - 1) * KNOT_SIZE
    k1 = k0 + KNOT_SIZE
    t0 = state[k0 + K_TIME]
    h = state[k1 + K_TIME] - t0
    s = (t_s - t0) / h
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
    d00, d10, d01, d11 = 6 * s2 - 6 * s, 3 * s2 - 4 * s + 1, -6 * s2 + 6 * s, 3 * s2 - 2 * s
    p0, p1 = k0 + K_POSITION, k1 + K_POSITION
    v0, v1 = k0 + K_VELOCITY, k1 + K_VELOCITY
    a0, a1 = k0 + K_ACCELERATION, k1 + K_ACCELERATION
    px = h00 * state[p0] + h10 * h * state[v0] + h01 * state[p1] + h11 * h * state[v1]
    py = (h00 * state[p0 + 1] + h10 * h * state[v0 + 1] + h01 * state[p1 + 1]
          + h11 * h * state[v1 + 1])
    pz = (h00 * state[p0 + 2] + h10 * h * state[v0 + 2] + h01 * state[p1 + 2]
          + h11 * h * state[v1 + 2])
    vx = (d00 * state[p0] + d10 * h * state[v0] + d01 * state[p1] + d11 * h * state[v1]) / h
    vy = (d00 * state[p0 + 1] + d10 * h * state[v0 + 1] + d01 * state[p1 + 1]
          + d11 * h * state[v1 + 1]) / h
    vz = (d00 * state[p0 + 2] + d10 * h * state[v0 + 2] + d01 * state[p1 + 2]
          + d11 * h * state[v1 + 2]) / h
    ax = state[a0] + s * (state[a1] - state[a0])
    ay = state[a0 + 1] + s * (state[a1 + 1] - state[a0 + 1])
    az = state[a0 + 2] + s * (state[a1 + 2] - state[a0 + 2])
    yaw0 = state[k0 + K_YAW]
    return px, py, pz, vx, vy, vz, ax, ay, az, _wrap(yaw0 + s * (state[k1 + K_YAW] - yaw0))


@njit(cache=True)
def _set_trajectory(state, points, first, count, start_s):
    """``ReferenceGenerator.set_trajectory``: ``count`` points from row ``first``, at start_s.

    If the first point is later than the start, the reference at the start
    becomes knot 0 (no jump); yaw is unwrapped along the knots so that the
    linear interpolation goes the shorter way round.
    """
    prepend = start_s + points[first, K_TIME] > start_s
    knot = S_PROGRAM
    if prepend:
        now = _sample(state, start_s)        # of the program being replaced
        state[knot + K_TIME] = start_s
        for j in range(9):                   # position, velocity, acceleration
            state[knot + K_POSITION + j] = now[j]
        state[knot + K_YAW] = now[9]
        knot += KNOT_SIZE
    for i in range(first, first + count):
        state[knot + K_TIME] = start_s + points[i, K_TIME]
        for j in range(K_POSITION, K_YAW + 1):
            state[knot + j] = points[i, j]
        knot += KNOT_SIZE
    knots = count + 1 if prepend else count
    previous = _wrap(state[S_PROGRAM + K_YAW])
    state[S_PROGRAM + K_YAW] = previous
    for k in range(1, knots):
        yaw = S_PROGRAM + k * KNOT_SIZE + K_YAW
        previous = previous + _wrap(state[yaw] - previous)
        state[yaw] = previous
    last = S_PROGRAM + (knots - 1) * KNOT_SIZE
    for j in range(3):
        state[S_HOLD_POSITION + j] = state[last + K_POSITION + j]
    state[S_HOLD_YAW] = _wrap(previous)
    state[S_KNOTS] = knots


@njit(cache=True)
def _apply_due_setpoints(state, setpoint_ns, setpoint_values, points, stamp_ns):
    """``PositionStage._apply_due_setpoints``: every setpoint due at or before stamp_ns."""
    row = int(state[S_NEXT_SETPOINT])
    while row < setpoint_ns.shape[0] and setpoint_ns[row, SN_DUE] <= stamp_ns:
        values = setpoint_values[row]
        if values[SP_KIND] == KIND_POSE:
            _set_pose(state, values[SP_X], values[SP_Y], values[SP_Z], values[SP_YAW])
        else:
            # A zero stamp starts the trajectory at the tick it is applied at.
            start_ns = setpoint_ns[row, SN_STAMP]
            if start_ns == 0:
                start_ns = stamp_ns
            _set_trajectory(state, points, int(values[SP_FIRST_POINT]),
                            int(values[SP_POINT_COUNT]), start_ns * 1e-9)
        row += 1
    state[S_NEXT_SETPOINT] = row


# -- controllers --------------------------------------------------------------------
@njit(cache=True)
def _thrust_accel_to_attitude(params, ax, ay, az, mass_kg, yaw_rad, cos_tilt_now):
    """``thrust_accel_to_attitude``: the inversion of Eq. (11) with the limits.

    Returns (roll rad, pitch rad, U1 N, tilt_limited, thrust_saturation): the
    tilt limit keeps the vertical force, the thrust ceiling leaves the
    horizontal part what it does not need, and U1 = f_z / cos(phi) cos(theta)
    of the measured attitude (Eq. 32), the cosine floored at cos(tilt_max).
    """
    fx = mass_kg * ax
    fy = mass_kg * ay
    fz = mass_kg * az
    thrust_min, thrust_max = params[P_THRUST_MIN], params[P_THRUST_MAX]
    saturation = 0
    tilt_limited = False
    if fz < thrust_min:
        fz = thrust_min
        saturation = -1
    if fz > thrust_max:
        fz = thrust_max
        saturation = 1
    horizontal = _hypot(fx, fy)
    horizontal_max = fz * params[P_TAN_TILT_MAX]
    room = thrust_max * thrust_max - fz * fz
    ceiling_room = math.sqrt(room) if room > 0.0 else 0.0
    if ceiling_room < horizontal_max:
        horizontal_max = ceiling_room
    if horizontal > horizontal_max:
        scale = horizontal_max / horizontal
        fx *= scale
        fy *= scale
        horizontal = horizontal_max
        tilt_limited = True
    norm = math.sqrt(horizontal * horizontal + fz * fz)
    if norm > 1e-9:
        nx, ny, nz = fx / norm, fy / norm, fz / norm
    else:
        nx, ny, nz = 0.0, 0.0, 1.0
    sy, cy = math.sin(yaw_rad), math.cos(yaw_rad)
    bx = cy * nx + sy * ny
    by = -sy * nx + cy * ny
    pitch = math.atan2(bx, nz)
    roll = math.atan2(-by, _hypot(bx, nz))
    cos_floor = params[P_COS_TILT_MAX]
    thrust = fz / (cos_tilt_now if cos_tilt_now > cos_floor else cos_floor)
    if thrust > thrust_max:
        thrust = thrust_max
        saturation = 1
    elif thrust < thrust_min:
        thrust = thrust_min
    return roll, pitch, thrust, tilt_limited, saturation


@njit(cache=True)
def _ib_axis(params, state, axis, pos_ref, vel_ref, acc_ref, pos, vel, dt):
    """One ``_Axis``: errors (Eq. 16-18), D_hat (Eq. 27-28), bracket (Eq. 24, 29).

    Returns (position error, rate error, bracket without + g); p and D_hat
    are updated in ``state`` with the conditional integration, clamping,
    freeze and projection of the Python.
    """
    block = P_AXES + axis * AXIS_SIZE
    hold = state[S_HOLD_SIGN + axis]
    p_band = params[block + A_P_BAND]
    e = pos_ref - pos
    if -p_band <= e <= p_band and not ((hold > 0 and e > 0.0) or (hold < 0 and e < 0.0)):
        state[S_INTEGRAL + axis] = _clamp(state[S_INTEGRAL + axis] + e * dt,
                                          params[block + A_P_LIMIT])
    p = state[S_INTEGRAL + axis]
    rate = vel_ref + params[block + A_C1] * e + params[block + A_SIGMA] * p - vel
    zeta = params[block + A_ZETA]
    if not (zeta == 0.0 or (hold > 0 and rate > 0.0) or (hold < 0 and rate < 0.0)):
        state[S_D_HAT + axis] = _clamp(state[S_D_HAT + axis] - zeta * rate * dt,
                                       params[block + A_D_LIMIT])
    bracket = (params[block + A_K_ERR] * e + params[block + A_K_RATE] * rate
               + params[block + A_K_INT] * p + acc_ref)
    return e, rate, bracket


@njit(cache=True)
def _hold_signs(state, saturation, tilt_limited, demand_x, demand_y):
    """Anti-windup memory for the next step (+1: a positive error pushes into the limit)."""
    state[S_HOLD_SIGN + 2] = saturation
    if tilt_limited:
        state[S_HOLD_SIGN] = 1.0 if demand_x > 0.0 else -1.0
        state[S_HOLD_SIGN + 1] = 1.0 if demand_y > 0.0 else -1.0
    else:
        state[S_HOLD_SIGN] = 0.0
        state[S_HOLD_SIGN + 1] = 0.0


@njit(cache=True)
def _ib_update(params, state, ref, position, velocity, roll, pitch, yaw, m_hat, out):
    """``IntegralBacksteppingController.update`` (Eq. 16-32), from the demand to ``out``."""
    dt = params[P_DT]
    z9, z10, b_x = _ib_axis(params, state, 0, ref[0], ref[3], ref[6], position[0],
                            velocity[0], dt)
    z11, z12, b_y = _ib_axis(params, state, 1, ref[1], ref[4], ref[7], position[1],
                             velocity[1], dt)
    z7, z8, b_z = _ib_axis(params, state, 2, ref[2], ref[5], ref[8], position[2],
                           velocity[2], dt)
    b_z = b_z + params[P_GRAVITY]
    inv_m = 1.0 / m_hat
    demand_x = b_x - state[S_D_HAT] * inv_m
    demand_y = b_y - state[S_D_HAT + 1] * inv_m
    demand_z = b_z - state[S_D_HAT + 2] * inv_m
    roll_sp, pitch_sp, thrust, tilt_limited, saturation = _thrust_accel_to_attitude(
        params, demand_x, demand_y, demand_z, m_hat, yaw, math.cos(roll) * math.cos(pitch))
    _hold_signs(state, saturation, tilt_limited, demand_x, demand_y)
    out[O_THRUST] = thrust
    out[O_HAS_TERMS] = 1.0
    out[O_Z8] = z8
    out[O_BRACKET_Z] = b_z
    out[O_Z7] = z7
    out[O_ERRORS] = z9
    out[O_ERRORS + 1] = z11
    out[O_ERRORS + 2] = z7
    for i in range(3):
        out[O_D_HAT + i] = state[S_D_HAT + i]
    return roll_sp, pitch_sp


@njit(cache=True)
def _pid_axis(params, state, axis, pos_ref, vel_ref, acc_ref, pos, vel, dt):
    """One PID axis: (position error, desired acceleration); the integral in ``state``.

    The integral is clamped and frozen while the output saturates in the
    direction the error pushes it (conditional integration).
    """
    block = P_AXES + axis * AXIS_SIZE
    hold = state[S_HOLD_SIGN + axis]
    e = pos_ref - pos
    if not ((hold > 0 and e > 0.0) or (hold < 0 and e < 0.0)):
        state[S_INTEGRAL + axis] = _clamp(state[S_INTEGRAL + axis] + e * dt,
                                          params[block + G_INTEGRAL_LIMIT])
    demand = (params[block + G_KP] * e + params[block + G_KI] * state[S_INTEGRAL + axis]
              + params[block + G_KD] * (vel_ref - vel) + acc_ref)
    return e, demand


@njit(cache=True)
def _pid_update(params, state, ref, position, velocity, roll, pitch, yaw, out):
    """``PidPositionController.update`` with its fixed nominal mass, into ``out``."""
    dt = params[P_DT]
    e_x, demand_x = _pid_axis(params, state, 0, ref[0], ref[3], ref[6], position[0],
                              velocity[0], dt)
    e_y, demand_y = _pid_axis(params, state, 1, ref[1], ref[4], ref[7], position[1],
                              velocity[1], dt)
    e_z, demand_z = _pid_axis(params, state, 2, ref[2], ref[5], ref[8], position[2],
                              velocity[2], dt)
    demand_z += params[P_GRAVITY]
    roll_sp, pitch_sp, thrust, tilt_limited, saturation = _thrust_accel_to_attitude(
        params, demand_x, demand_y, demand_z, params[P_NOMINAL_MASS], yaw,
        math.cos(roll) * math.cos(pitch))
    _hold_signs(state, saturation, tilt_limited, demand_x, demand_y)
    out[O_THRUST] = thrust
    out[O_HAS_TERMS] = 0.0
    out[O_Z8] = math.nan
    out[O_BRACKET_Z] = math.nan
    out[O_Z7] = math.nan
    out[O_ERRORS] = e_x
    out[O_ERRORS + 1] = e_y
    out[O_ERRORS + 2] = e_z
    for i in range(3):
        out[O_D_HAT + i] = 0.0
    return roll_sp, pitch_sp


@njit(cache=True)
def position_step(params, state, setpoint_ns, setpoint_values, trajectory_points, stamp_ns,
                  odom13, has_mass_estimate, mass_estimate_kg, out):
    """One ``PositionStage.step`` of one vehicle; the engine's values into ``out``.

    Parameters
    ----------
    params, state, setpoint_ns, setpoint_values, trajectory_points : ndarray
        One vehicle's rows of :func:`pack_position` (``state`` is updated).
    stamp_ns : int
        t_k, ns.
    odom13 : (13,) float64
        Decoded odometry of tick k (position m, unit quaternion xyzw, body
        velocity m/s, body rates rad/s).
    has_mass_estimate : bool
        False before the first estimate (ib then flies ``nominal_mass_kg``).
    mass_estimate_kg : float, kg
        m_hat_k (ib; ignored by pid and when ``has_mass_estimate`` is False).
    out : (POSITION_OUT_SIZE,) float64
        ``O_*``: decoded attitude setpoint, U1, altitude terms, tracking
        errors, D_hat.

    Raises
    ------
    ValueError
        If the state is not finite or the mass not > 0 (``check_inputs``).
    """
    qx, qy, qz, qw = odom13[3], odom13[4], odom13[5], odom13[6]
    position = odom13[0:3]
    velocity = _body_to_world(qx, qy, qz, qw, odom13[7], odom13[8], odom13[9])
    roll, pitch, yaw = quaternion_to_euler(qx, qy, qz, qw)
    if state[S_HOLDING_FIRST] == 0.0:
        # Before any setpoint, hold where the vehicle is (it rests on the ground).
        box = P_BOX
        _set_pose(state, _clip(position[0], params[box], params[box + 1]),
                  _clip(position[1], params[box + 2], params[box + 3]),
                  _clip(position[2], params[box + 4], params[box + 5]), yaw)
        state[S_HOLDING_FIRST] = 1.0
    _apply_due_setpoints(state, setpoint_ns, setpoint_values, trajectory_points, stamp_ns)
    ref = _sample(state, stamp_ns * 1e-9)

    ib = params[P_CONTROLLER] == CONTROLLER_IB
    if not ib:
        mass_kg = params[P_NOMINAL_MASS]
    elif has_mass_estimate:
        mass_kg = mass_estimate_kg
    else:
        mass_kg = params[P_NOMINAL_MASS]
    # check_inputs: one sum is non-finite if any input is.
    total = (position[0] + position[1] + position[2] + velocity[0] + velocity[1] + velocity[2]
             + roll + pitch + yaw)
    if not math.isfinite(total) or not (math.isfinite(mass_kg) and mass_kg > 0.0):
        raise ValueError('non-finite state or mass not > 0 kg')
    if ib:
        roll_sp, pitch_sp = _ib_update(params, state, ref, position, velocity, roll, pitch,
                                       yaw, mass_kg, out)
    else:
        roll_sp, pitch_sp = _pid_update(params, state, ref, position, velocity, roll, pitch,
                                        yaw, out)
    out[O_ROLL], out[O_PITCH], out[O_YAW] = _decoded_attitude(roll_sp, pitch_sp, ref[9])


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
    mass = _clip(previous + rate * dt, params[EP_MASS_MIN], params[EP_MASS_MAX])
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
    velocity = _body_to_world(odom13[3], odom13[4], odom13[5], odom13[6], odom13[7],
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
