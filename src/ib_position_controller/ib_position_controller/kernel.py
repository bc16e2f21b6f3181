"""Compiled :class:`~ib_position_controller.stage.PositionStage`: one vehicle's tick per call.

Mirrors the stage (setpoint queue, reference generator, ``ib`` or ``pid``
controller) float for float: :func:`position_step` writes what
:meth:`PositionStage.step` returns and the offline engine uses (attitude
setpoint, thrust, altitude terms, tracking errors, D-hat). The batched
offline engine (``quad_sim.batch``) calls it for many vehicles; the tests
that hold it equal to the stage replay real offline runs, so they live in
``quad_sim`` (``test_batch_position.py``).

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

* ``params`` (float64, :data:`POSITION_PARAMS_SIZE`): ``P_*``;
* ``state`` (float64): ``S_*`` scalars, then from :data:`S_PROGRAM`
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
* ``out`` (float64, :data:`POSITION_OUT_SIZE`): ``O_*``.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np
from numba import njit

from quad_common.kernel_math import clip, quaternion_to_euler, rotate_body_to_world

from ib_position_controller.backstepping import IntegralBacksteppingController
from ib_position_controller.pid_position import PidPositionController
from ib_position_controller.reference import _wrap as reference_wrap
from ib_position_controller.stage import POSE, PositionStage

__all__ = ['PositionArrays', 'pack_position', 'position_step', 'stack_positions']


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
O_ROLL = 0                  #: attitude setpoint (command.attitude_setpoint_rpy_rad), rad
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


# -- scalar helpers (CPython's math and the reference's wrap) ----------------------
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


#: ``reference._wrap`` itself, compiled: the angle wrapped by atan2(sin, cos), rad.
_wrap = njit(cache=True)(reference_wrap)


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
    velocity = rotate_body_to_world(qx, qy, qz, qw, odom13[7], odom13[8], odom13[9])
    roll, pitch, yaw = quaternion_to_euler(qx, qy, qz, qw)
    if state[S_HOLDING_FIRST] == 0.0:
        # Before any setpoint, hold where the vehicle is (it rests on the ground).
        box = P_BOX
        _set_pose(state, clip(position[0], params[box], params[box + 1]),
                  clip(position[1], params[box + 2], params[box + 3]),
                  clip(position[2], params[box + 4], params[box + 5]), yaw)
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
    out[O_ROLL], out[O_PITCH], out[O_YAW] = roll_sp, pitch_sp, ref[9]
