"""Compiled :class:`fo_attitude_controller.stage.AttitudeStage`: one vehicle's tick per call.

:func:`pack_attitude` turns a stage built by
:func:`fo_attitude_controller.parameters.build_attitude_stage` (``fopid``
with either fractional method, or ``pid``) into a float64 parameter row and
a float64 state row; :func:`attitude_step` is then ``AttitudeStage.step``
(setpoint handling, stale-setpoint failsafe, quaternion to ZYX Euler, the
cascade of :meth:`~fo_attitude_controller.cascade.CascadeAttitudeController.update`
with its six :class:`~fo_attitude_controller.cascade.AxisLoop`), and
:func:`set_hover_thrust` is ``AttitudeStage.set_hover_thrust``. The
arithmetic is the Python's, operation for operation, so the wrench is equal
(``==``) to the stage's.

Layout of a parameter row (``P_*``)
-----------------------------------
``P_TIMEOUT_NS``, then six loop blocks of ``LOOP_PARAMS`` floats from
``P_LOOPS`` (loop ``i`` at ``P_LOOPS + i LOOP_PARAMS``; ``LOOP_ROLL_ANGLE``
.. ``LOOP_Z_RATE``), fields ``LP_*``:

* ``LP_KP, LP_KI, LP_KD, LP_OUTPUT_LIMIT, LP_TRACKING_GAIN``: AxisLoop's
  gains and limit (``inf`` = no limit);
* ``LP_ANTI_WINDUP``: ``AW_NONE``, ``AW_CLAMPING`` or ``AW_BACK_CALCULATION``;
* ``LP_ANGULAR``: 1.0 for an angle measurement (unwrapped before its derivative);
* ``LP_FILTER_A``: the derivative filter's ``1 - exp(-dt/tc)``, NaN for none;
* ``LP_INTEGRATOR, LP_DIFFERENTIATOR``: offset in the row of the operator
  record of ``s^-lambda`` / ``s^mu``, -1.0 where the loop has no such term
  (zero gain, as AxisLoop drops it).

From ``P_OPERATORS`` on, the operator records, one after the other, each
sized to its own operator. A record is its number of components, then the
components of the chain, input side first (:class:`Identity` has none;
:class:`ChainOperator` is flattened). A component is ``OP_FIELDS`` header
floats ``(OP_KIND, OP_STATE, OP_ARG)``, ``OP_STATE`` being the offset of its
state in the state row, then its coefficients:

* ``KIND_EULER`` (:class:`BackwardEulerIntegrator`): ``OP_ARG`` = dt s; state ``y``;
* ``KIND_DIFFERENCE`` (:class:`BackwardDifference`): ``OP_ARG`` = dt s; state ``x_prev``;
* ``KIND_SOS`` (:class:`OustaloupOperator`): ``OP_ARG`` = sections ``S``,
  then ``5 S`` coefficients ``(b0, b1, b2, a1, a2)`` per section; state
  ``2 S`` (``s1, s2`` per section);
* ``KIND_GL`` (:class:`GrunwaldLetnikovOperator`): ``OP_ARG`` = memory
  ``L`` samples, then its ``L`` pre-scaled weights oldest first; state: the
  ring position, then the ``2 L`` mirrored ring buffer.

Layout of a state row (``S_*``)
-------------------------------
``S_HAS_HOVER_THRUST`` (0.0 while the stage's ``hover_thrust_n`` is None),
``S_HOVER_THRUST`` N, six loop blocks of ``LOOP_STATE`` floats from
``S_LOOPS``, fields ``LS_*`` (AxisLoop's ``_excess``, ``_first`` as 1.0/0.0,
``_y0``, ``_y_prev``, ``_y_unwrapped``, ``_d_filt``), then from
``S_OPERATORS`` the operator states at the offsets their records give.
AxisLoop's ``last_*`` and the cascade's last rate setpoints are diagnostics
that no later tick reads; they are not kept.

Many vehicles: a row holds exactly what its own operators need, so rows of
vehicles with different orders, section counts or memories differ in length.
:func:`stack_rows` pads them with zeros at the end into one 2-D array (no
offset points into the padding); each row is then stepped as it is.

Exactness: every operation is a scalar IEEE double operation in the
Python's order (no fastmath; ``math`` functions are libm's, as CPython's);
the Grünwald-Letnikov sum, which the Python takes with ``numpy.dot`` (an
OpenBLAS ``ddot`` whose summation order depends on the CPU's kernel), is
taken by calling that same ``ddot`` of numpy's own OpenBLAS.
"""

from __future__ import annotations

import glob
import math
import os

import llvmlite.binding
import numba
import numpy as np
from numba import types
from numba.extending import intrinsic

from quad_common.kernel_math import quaternion_to_euler

from fo_attitude_controller.cascade import (AxisLoop, CascadeAttitudeController,
                                            NonFiniteInputError, wrap_angle_rad)
from fo_attitude_controller.fractional import (BackwardDifference, BackwardEulerIntegrator,
                                               ChainOperator, GrunwaldLetnikovOperator,
                                               Identity, OustaloupOperator)
from fo_attitude_controller.stage import AttitudeStage

# -- parameter row ----------------------------------------------------------------
P_TIMEOUT_NS = 0
P_LOOPS = 1
N_LOOPS = 6
LOOP_ROLL_ANGLE, LOOP_PITCH_ANGLE, LOOP_YAW_ANGLE, LOOP_X_RATE, LOOP_Y_RATE, LOOP_Z_RATE = \
    range(N_LOOPS)
(LP_KP, LP_KI, LP_KD, LP_OUTPUT_LIMIT, LP_TRACKING_GAIN, LP_ANTI_WINDUP, LP_ANGULAR,
 LP_FILTER_A, LP_INTEGRATOR, LP_DIFFERENTIATOR) = range(10)
LOOP_PARAMS = 10
P_OPERATORS = P_LOOPS + N_LOOPS * LOOP_PARAMS

AW_NONE, AW_CLAMPING, AW_BACK_CALCULATION = 0.0, 1.0, 2.0
_ANTI_WINDUP_CODES = {'none': AW_NONE, 'clamping': AW_CLAMPING,
                      'back_calculation': AW_BACK_CALCULATION}

OP_KIND, OP_STATE, OP_ARG = range(3)
OP_FIELDS = 3
KIND_EULER, KIND_DIFFERENCE, KIND_SOS, KIND_GL = 1.0, 2.0, 3.0, 4.0
SOS_COEFFS = 5
NO_OPERATOR = -1.0

# -- state row --------------------------------------------------------------------
S_HAS_HOVER_THRUST = 0
S_HOVER_THRUST = 1
S_LOOPS = 2
LS_EXCESS, LS_FIRST, LS_Y0, LS_Y_PREV, LS_Y_UNWRAPPED, LS_D_FILT = range(6)
LOOP_STATE = 6
S_OPERATORS = S_LOOPS + N_LOOPS * LOOP_STATE


def _numpy_openblas() -> str:
    """Path of the OpenBLAS that the numpy wheel bundles (and numpy.dot calls)."""
    libs = glob.glob(os.path.join(os.path.dirname(os.path.dirname(np.__file__)), 'numpy.libs',
                                  'libscipy_openblas64_*.so'))
    if len(libs) != 1:
        raise ImportError(f'attitude kernel: expected the one OpenBLAS of the numpy wheel, '
                          f'found {libs}')
    return libs[0]


# numpy.dot of two float64 vectors is this function (ILP64 cblas_ddot of the
# wheel's OpenBLAS); the same symbol keeps the GL sums bit for bit numpy's.
llvmlite.binding.load_library_permanently(_numpy_openblas())
_ddot = types.ExternalFunction('scipy_cblas_ddot64_', types.float64(
    types.int64, types.CPointer(types.float64), types.int64,
    types.CPointer(types.float64), types.int64))


@intrinsic
def _element_pointer(typingctx, row, index):
    """``&row[index]`` of a float64 array or pointer.

    The helpers below take rows as pointers: an array argument (or a slice)
    costs two atomic reference-count updates per call, more than a loop's
    arithmetic.
    """
    def codegen(context, builder, signature, args):
        data = args[0]
        if isinstance(signature.args[0], types.Array):
            data = context.make_array(signature.args[0])(context, builder, data).data
        return builder.gep(data, [args[1]])
    return types.CPointer(types.float64)(row, index), codegen


# --------------------------------------------------------------------------
# Packing
# --------------------------------------------------------------------------

def _components(op) -> list:
    """The chain of primitive operators that ``op.step`` runs, input side first."""
    if type(op) is Identity:
        return []
    if type(op) is ChainOperator:
        return [c for o in op.operators for c in _components(o)]
    if type(op) in (BackwardEulerIntegrator, BackwardDifference, OustaloupOperator,
                    GrunwaldLetnikovOperator):
        return [op]
    raise NotImplementedError(f'attitude kernel: operator {type(op).__name__} '
                              f'({op.describe()})')


class _RowBuilder:
    """Appends operator records to the parameter row and their states to the state row."""

    def __init__(self):
        self.params = [0.0] * P_OPERATORS
        self.state = [0.0] * S_OPERATORS

    def operator(self, op) -> float:
        """Append ``op`` (or nothing for None); its record's offset, or NO_OPERATOR."""
        if op is None:
            return NO_OPERATOR
        components = _components(op)
        record = len(self.params)
        self.params.append(float(len(components)))
        for c in components:
            state_offset = float(len(self.state))
            if isinstance(c, BackwardEulerIntegrator):
                self.params += [KIND_EULER, state_offset, c.dt_s]
                self.state.append(c._y)
            elif isinstance(c, BackwardDifference):
                self.params += [KIND_DIFFERENCE, state_offset, c.dt_s]
                self.state.append(c._x_prev)
            elif isinstance(c, OustaloupOperator):
                self.params += [KIND_SOS, state_offset, float(len(c._coeffs))]
                self.params += [v for section in c._coeffs for v in section]
                self.state += [float(v) for v in c._state]
            else:
                self.params += [KIND_GL, state_offset, float(c.memory_samples)]
                self.params += c._w_rev.tolist()
                self.state.append(float(c._pos))
                self.state += c._buf.tolist()
        return float(record)


def pack_attitude(stage: AttitudeStage) -> tuple[np.ndarray, np.ndarray]:
    """(params, state) float64 rows of ``stage``, its current state included.

    Parameters
    ----------
    stage : AttitudeStage
        As :func:`~fo_attitude_controller.parameters.build_attitude_stage`
        builds it (``fopid`` or ``pid``), fresh or mid-run: stepping the
        packed rows continues exactly where the stage is. The stage itself
        is not changed.

    Returns
    -------
    params, state : ndarray, float64
        Rows in the layout of the module docstring.

    Raises
    ------
    NotImplementedError
        Naming what the kernel does not reproduce: a controller that is not
        a :class:`CascadeAttitudeController` running its own ``update``, a
        loop that is not a plain :class:`AxisLoop`, an unknown anti-windup
        mode, an operator other than the integer, Oustaloup and
        Grünwald-Letnikov ones :func:`make_operator` builds.
    """
    if type(stage) is not AttitudeStage:
        raise NotImplementedError(f'attitude kernel: stage {type(stage).__name__}')
    controller = stage.controller
    if (not isinstance(controller, CascadeAttitudeController)
            or type(controller).update is not CascadeAttitudeController.update):
        raise NotImplementedError(f'attitude kernel: controller {type(controller).__name__}')
    if float(stage.setpoint_timeout_ns) != stage.setpoint_timeout_ns:
        raise NotImplementedError(f'attitude kernel: setpoint timeout '
                                  f'{stage.setpoint_timeout_ns} ns (beyond 2^53 ns)')
    rows = _RowBuilder()
    rows.params[P_TIMEOUT_NS] = float(stage.setpoint_timeout_ns)
    if stage.hover_thrust_n is not None:
        rows.state[S_HAS_HOVER_THRUST] = 1.0
        rows.state[S_HOVER_THRUST] = float(stage.hover_thrust_n)
    for i, loop in enumerate(controller.angle_loops + controller.rate_loops):
        if type(loop) is not AxisLoop:
            raise NotImplementedError(f'attitude kernel: loop {type(loop).__name__}')
        if loop._aw_mode not in _ANTI_WINDUP_CODES:
            raise NotImplementedError(f'attitude kernel: anti-windup mode {loop._aw_mode!r}')
        p = P_LOOPS + i * LOOP_PARAMS
        rows.params[p + LP_KP] = loop.kp
        rows.params[p + LP_KI] = loop.ki
        rows.params[p + LP_KD] = loop.kd
        rows.params[p + LP_OUTPUT_LIMIT] = loop.output_limit
        rows.params[p + LP_TRACKING_GAIN] = loop.tracking_gain
        rows.params[p + LP_ANTI_WINDUP] = _ANTI_WINDUP_CODES[loop._aw_mode]
        rows.params[p + LP_ANGULAR] = 1.0 if loop._angular else 0.0
        rows.params[p + LP_FILTER_A] = math.nan if loop._filter_a is None else loop._filter_a
        rows.params[p + LP_INTEGRATOR] = rows.operator(loop.integrator)
        rows.params[p + LP_DIFFERENTIATOR] = rows.operator(loop.differentiator)
        s = S_LOOPS + i * LOOP_STATE
        rows.state[s + LS_EXCESS] = loop._excess
        rows.state[s + LS_FIRST] = 1.0 if loop._first else 0.0
        rows.state[s + LS_Y0] = loop._y0
        rows.state[s + LS_Y_PREV] = loop._y_prev
        rows.state[s + LS_Y_UNWRAPPED] = loop._y_unwrapped
        rows.state[s + LS_D_FILT] = loop._d_filt
    return np.array(rows.params, dtype=np.float64), np.array(rows.state, dtype=np.float64)


def stack_rows(rows) -> np.ndarray:
    """Rows of different lengths as one (n, longest) float64 array, zero-padded at the end."""
    out = np.zeros((len(rows), max(len(r) for r in rows)))
    for i, r in enumerate(rows):
        out[i, :len(r)] = r
    return out


# --------------------------------------------------------------------------
# Kernels
# --------------------------------------------------------------------------

@numba.njit(cache=True)
def set_hover_thrust(params, state, thrust_n):
    """``AttitudeStage.set_hover_thrust``: the failsafe thrust, N (``params`` unused)."""
    state[S_HAS_HOVER_THRUST] = 1.0
    state[S_HOVER_THRUST] = thrust_n


#: ``cascade.wrap_angle_rad`` itself, compiled (numba's float % has Python's sign rule).
wrap_angle = numba.njit(cache=True)(wrap_angle_rad)


@numba.njit(cache=True)
def _operator_step(params, state, record, x):
    """One sample ``x`` through the operator record at ``record``; its output.

    ``params`` and ``state`` are pointers to the rows.
    """
    c = record + 1
    for _ in range(int(params[record])):
        kind = params[c + OP_KIND]
        s = int(params[c + OP_STATE])
        arg = params[c + OP_ARG]
        c += OP_FIELDS
        if kind == KIND_EULER:
            y = state[s] + arg * x
            state[s] = y
            x = y
        elif kind == KIND_DIFFERENCE:
            y = (x - state[s]) / arg
            state[s] = x
            x = y
        elif kind == KIND_SOS:
            # Transposed direct form II, section by section (OustaloupOperator.step).
            for _section in range(int(arg)):
                y = params[c] * x + state[s]
                state[s] = params[c + 1] * x - params[c + 3] * y + state[s + 1]
                state[s + 1] = params[c + 2] * x - params[c + 4] * y
                x = y
                c += SOS_COEFFS
                s += 2
        else:
            # GrunwaldLetnikovOperator.step: ring of L mirrored at +L, so the
            # last L samples are one slice, oldest first, against the weights.
            memory = int(arg)
            pos = int(state[s]) + 1
            if pos == memory:
                pos = 0
            state[s] = pos
            buf = s + 1
            state[buf + pos] = x
            state[buf + pos + memory] = x
            start = buf + pos + 1
            if memory == 1:
                # numpy multiplies one-element vectors as scalars, without BLAS.
                x = params[c] * state[start]
            else:
                # numpy.dot returns 0.0 + ddot (DOUBLE_dot sums BLAS chunks from 0.0).
                x = 0.0 + _ddot(memory, _element_pointer(params, c), 1,
                                _element_pointer(state, start), 1)
            c += memory
    return x


@numba.njit(cache=True)
def _loop_update(params, state, loop, error, measurement):
    """``AxisLoop.update`` of loop ``loop``: ``u = sat(kp e + I(ki e + aw) - kd F D(y))``.

    ``params`` and ``state`` are pointers to the rows.
    """
    p = P_LOOPS + loop * LOOP_PARAMS
    s = S_LOOPS + loop * LOOP_STATE
    u = params[p + LP_KP] * error
    integrator = params[p + LP_INTEGRATOR]
    if integrator != NO_OPERATOR:
        v = params[p + LP_KI] * error
        excess = state[s + LS_EXCESS]
        if excess != 0.0:
            mode = params[p + LP_ANTI_WINDUP]
            if mode == AW_BACK_CALCULATION:
                v += params[p + LP_TRACKING_GAIN] * excess
            elif mode == AW_CLAMPING and v * excess < 0.0:
                v = 0.0
        u += _operator_step(params, state, int(integrator), v)
    differentiator = params[p + LP_DIFFERENTIATOR]
    if differentiator != NO_OPERATOR:
        if state[s + LS_FIRST] != 0.0:
            # Derivative relative to the first measurement: no kick at switch-on.
            state[s + LS_FIRST] = 0.0
            state[s + LS_Y0] = measurement
            state[s + LS_Y_PREV] = measurement
        if params[p + LP_ANGULAR] != 0.0:
            state[s + LS_Y_UNWRAPPED] += wrap_angle(measurement - state[s + LS_Y_PREV])
            state[s + LS_Y_PREV] = measurement
            d = _operator_step(params, state, int(differentiator), state[s + LS_Y_UNWRAPPED])
        else:
            d = _operator_step(params, state, int(differentiator),
                               measurement - state[s + LS_Y0])
        a = params[p + LP_FILTER_A]
        if not math.isnan(a):
            d = state[s + LS_D_FILT] + a * (d - state[s + LS_D_FILT])
            state[s + LS_D_FILT] = d
        u -= params[p + LP_KD] * d
    unsaturated = u
    limit = params[p + LP_OUTPUT_LIMIT]
    if u > limit:
        u = limit
    elif u < -limit:
        u = -limit
    state[s + LS_EXCESS] = u - unsaturated
    return u


@numba.njit(cache=True)
def attitude_step(params, state, stamp_ns, odom13, has_attitude_sp, attitude_sp_stamp_ns,
                  sp_roll, sp_pitch, sp_yaw, has_thrust_sp, thrust_sp_stamp_ns, thrust_sp_n,
                  out4):
    """``AttitudeStage.step``: the wrench of one tick into ``out4``; whether it is the failsafe.

    Parameters
    ----------
    params, state : float64 rows
        Of :func:`pack_attitude`; ``state`` is advanced in place.
    stamp_ns : int
        Time of this tick, ns.
    odom13 : (13,) float64
        Decoded odometry: position m, unit quaternion xyzw, body velocity
        m/s, body rates rad/s (only the quaternion and the rates are used).
    has_attitude_sp, attitude_sp_stamp_ns, sp_roll, sp_pitch, sp_yaw
        The attitude setpoint ``(stamp ns, (roll, pitch, yaw) rad)``;
        ``has_attitude_sp`` False for None (the others are then ignored).
    has_thrust_sp, thrust_sp_stamp_ns, thrust_sp_n
        The thrust setpoint ``(stamp ns, U1 N)``, likewise.
    out4 : (4,) float64
        Receives ``(U1 N, U2, U3, U4 N m)``, ``base_link``.

    Returns
    -------
    bool
        True when no valid setpoint is newer than the timeout: level
        attitude, setpoint yaw kept, hover thrust (else the last thrust
        setpoint, else 0).

    Raises
    ------
    NonFiniteInputError
        A setpoint, attitude or rate is NaN or infinite; the state is untouched.
    """
    qx, qy, qz, qw = odom13[3], odom13[4], odom13[5], odom13[6]
    roll, pitch, yaw = quaternion_to_euler(qx, qy, qz, qw)
    stale = (not has_attitude_sp or not has_thrust_sp
             or stamp_ns - min(attitude_sp_stamp_ns, thrust_sp_stamp_ns)
             > np.int64(params[P_TIMEOUT_NS]))
    if stale:
        sp_roll = 0.0
        sp_pitch = 0.0
        if not has_attitude_sp:
            sp_yaw = yaw
        if state[S_HAS_HOVER_THRUST] != 0.0:
            thrust_n = state[S_HOVER_THRUST]
        elif has_thrust_sp:
            thrust_n = thrust_sp_n
        else:
            thrust_n = 0.0
    else:
        thrust_n = thrust_sp_n
    p, q, r = odom13[10], odom13[11], odom13[12]
    if not math.isfinite(sp_roll + sp_pitch + sp_yaw + roll + pitch + yaw + p + q + r):
        raise NonFiniteInputError('non-finite setpoint, attitude or body rate')
    rows = _element_pointer(params, 0), _element_pointer(state, 0)
    # Angle loops -> Euler-rate setpoints; Eq. (4) inverse -> body-rate setpoints.
    roll_dot = _loop_update(*rows, LOOP_ROLL_ANGLE, wrap_angle(sp_roll - roll), roll)
    pitch_dot = _loop_update(*rows, LOOP_PITCH_ANGLE, wrap_angle(sp_pitch - pitch),
                             pitch)
    yaw_dot = _loop_update(*rows, LOOP_YAW_ANGLE, wrap_angle(sp_yaw - yaw), yaw)
    sphi, cphi = math.sin(roll), math.cos(roll)
    stheta, ctheta = math.sin(pitch), math.cos(pitch)
    p_sp = roll_dot - stheta * yaw_dot
    q_sp = cphi * pitch_dot + sphi * ctheta * yaw_dot
    r_sp = -sphi * pitch_dot + cphi * ctheta * yaw_dot
    # Rate loops -> torques (U2, U3, U4).
    out4[0] = thrust_n
    out4[1] = _loop_update(*rows, LOOP_X_RATE, p_sp - p, p)
    out4[2] = _loop_update(*rows, LOOP_Y_RATE, q_sp - q, q)
    out4[3] = _loop_update(*rows, LOOP_Z_RATE, r_sp - r, r)
    return stale
