"""Record layouts of the compiled attitude controller: one per operator, loop and vehicle.

The per-tick math is numba-compiled and lives beside its Python class:
:func:`.fractional.operator_step` (the fractional operators),
:func:`.cascade.loop_step` and :func:`.cascade.cascade_step` (the FOPI/FOPD
and PID loops, Eq. 12, and the cascade with the inverse of Eq. 4) and
:func:`.stage.attitude_step` (setpoint watchdog and failsafe). They read and
write numpy structured arrays whose dtypes are defined here, once, with
named fields (``loop.kp * e``). The Python classes build these records from
their configuration (filter design with scipy happens there, once) and hold
them as length-1 arrays; a batch holds one row per vehicle.

Sizes are fixed per dtype so that numba compiles one kernel per layout:
at most :data:`MAX_SECTIONS` second-order sections (Oustaloup ``N <= 20``)
and :data:`MAX_INTEGER_STEPS` exact integer integrators or differences per
operator; the Grünwald-Letnikov weights and history take ``gl_capacity``
samples, the largest memory of the record's operators (1 when none is GL).
Rows of different capacities are brought to one with :func:`resized`.
"""

from __future__ import annotations

import functools

import numpy as np

#: Second-order sections an operator can run: ``N + 1`` for Oustaloup ``N <= 20``.
MAX_SECTIONS = 21
#: Exact integer integrators (or differences) chained before the remainder: ``|order| < 5``.
MAX_INTEGER_STEPS = 4

#: ``fraction`` of an operator: what follows its integer part.
FRACTION_NONE, FRACTION_SOS, FRACTION_GL = 0, 1, 2

#: ``anti_windup`` of a loop.
AW_NONE, AW_CLAMPING, AW_BACK_CALCULATION = 0, 1, 2
ANTI_WINDUP_CODES = {'none': AW_NONE, 'clamping': AW_CLAMPING,
                     'back_calculation': AW_BACK_CALCULATION}

#: What a cascade or stage step returns first: 0, or why its output is not to be used.
STATUS_OK = 0
#: A setpoint, attitude or rate was NaN or infinite; nothing was changed.
STATUS_NON_FINITE_INPUT = 1
#: The step ran but its output is not finite (the state, or the thrust, is not).
STATUS_NON_FINITE_OUTPUT = 2


def _record(fields) -> np.dtype:
    # Aligned (numba's fast path) and of np.record type, so that rows read as
    # ``row.field`` in plain Python too (NUMBA_DISABLE_JIT=1).
    return np.dtype((np.record, np.dtype(fields, align=True)))


@functools.lru_cache(maxsize=None)
def operator_dtype(gl_capacity: int = 1) -> np.dtype:
    """One discrete ``s^order``: exact integer part, then a fractional remainder.

    Fields
    ------
    integer_steps : int
        ``-k``: ``k`` backward-Euler integrators ``y_k = y_{k-1} + dt x_k``;
        ``+k``: ``k`` backward differences ``y_k = (x_k - x_{k-1}) / dt``.
    dt_s : float, s
    integer_state : (MAX_INTEGER_STEPS,) float
        Each integrator's ``y_{k-1}`` / each difference's ``x_{k-1}``.
    fraction : int
        ``FRACTION_NONE``, ``FRACTION_SOS`` (Oustaloup) or ``FRACTION_GL``.
    sections : int
        Second-order sections in use.
    sos : (MAX_SECTIONS, 5) float
        ``(b0, b1, b2, a1, a2)`` per section (``a0 = 1``).
    sos_state : (MAX_SECTIONS, 2) float
        Transposed direct form II state ``(s1, s2)`` per section.
    gl_memory : int
        ``L``, samples (<= gl_capacity).
    gl_weights : (gl_capacity,) float
        ``dt^-alpha w_j``, oldest sample's first (``j = L - 1 .. 0``).
    gl_position : int
        Ring position of the newest sample.
    gl_history : (2 gl_capacity,) float
        The last ``L`` inputs, stored twice (``[p]`` and ``[p + L]``) so that
        they are one contiguous window, oldest first.
    """
    return _record([
        ('integer_steps', 'i8'), ('dt_s', 'f8'),
        ('integer_state', 'f8', (MAX_INTEGER_STEPS,)),
        ('fraction', 'i8'), ('sections', 'i8'),
        ('sos', 'f8', (MAX_SECTIONS, 5)), ('sos_state', 'f8', (MAX_SECTIONS, 2)),
        ('gl_memory', 'i8'), ('gl_weights', 'f8', (gl_capacity,)),
        ('gl_position', 'i8'), ('gl_history', 'f8', (2 * gl_capacity,)),
    ])


@functools.lru_cache(maxsize=None)
def loop_dtype(gl_capacity: int = 1) -> np.dtype:
    """One loop of one axis, ``u = sat(kp e + I(ki e + aw) - kd F D(y))`` (Eq. 12).

    Fields
    ------
    kp, ki, kd : float
        Gains; ``has_integrator`` / ``has_differentiator`` are False where
        the gain is 0 (the term and its state are skipped).
    output_limit : float
        ``|u| <= output_limit`` (inf = none).
    anti_windup : int
        ``AW_NONE``, ``AW_CLAMPING`` or ``AW_BACK_CALCULATION``.
    tracking_gain : float
        Back-calculation ``kt``.
    angular : bool
        The measurement is an angle: unwrapped before its derivative.
    has_filter, filter_a : bool, float
        Derivative low-pass ``1/(tc s + 1)`` with ``filter_a = 1 - exp(-dt/tc)``.
    integrator, differentiator : operator records
        ``s^-lambda`` and ``s^mu``.
    excess, first, y0, y_prev, y_unwrapped, d_filt
        State: the previous step's ``u_sat - u``; whether no measurement was
        differentiated yet; the first measurement; the previous one; the
        unwrapped angle; the filtered derivative.
    output, unsaturated, integral, derivative : float
        The last step's ``u``, ``u`` before the limit, integral term and
        derivative term (diagnostics: no step reads them).
    """
    op = operator_dtype(gl_capacity)
    return _record([
        ('kp', 'f8'), ('ki', 'f8'), ('kd', 'f8'), ('output_limit', 'f8'),
        ('anti_windup', 'i8'), ('tracking_gain', 'f8'), ('angular', 'b1'),
        ('has_integrator', 'b1'), ('has_differentiator', 'b1'), ('has_filter', 'b1'),
        ('filter_a', 'f8'), ('integrator', op), ('differentiator', op),
        ('excess', 'f8'), ('first', 'b1'), ('y0', 'f8'), ('y_prev', 'f8'),
        ('y_unwrapped', 'f8'), ('d_filt', 'f8'),
        ('output', 'f8'), ('unsaturated', 'f8'), ('integral', 'f8'), ('derivative', 'f8'),
    ])


@functools.lru_cache(maxsize=None)
def attitude_dtype(gl_capacity: int = 1) -> np.dtype:
    """One vehicle's attitude controller: the stage's watchdog and the cascade.

    Fields
    ------
    setpoint_timeout_ns : int
        Setpoints older than this (ns) are stale.
    has_hover_thrust, hover_thrust_n : bool, float N
        The failsafe thrust (False: the last valid thrust setpoint).
    angle, rate : (3,) loop records
        Outer loops (roll, pitch, yaw), inner loops (x, y, z body rates).
    euler_rate_setpoint_rad_s, body_rate_setpoint_rad_s : (3,) float
        The last step's outer-loop output and its body rates (Eq. 4 inverse).
    """
    loop = loop_dtype(gl_capacity)
    return _record([
        ('setpoint_timeout_ns', 'i8'), ('has_hover_thrust', 'b1'), ('hover_thrust_n', 'f8'),
        ('angle', loop, (3,)), ('rate', loop, (3,)),
        ('euler_rate_setpoint_rad_s', 'f8', (3,)), ('body_rate_setpoint_rad_s', 'f8', (3,)),
    ])


def gl_capacity(records: np.ndarray) -> int:
    """The ``gl_capacity`` of an operator, loop or attitude record array's dtype."""
    dtype = records.dtype
    while 'gl_weights' not in dtype.names:
        name = 'angle' if 'angle' in dtype.names else 'integrator'
        dtype = dtype[name].base
    return dtype['gl_weights'].shape[0]


def copy_into(dst: np.ndarray, src: np.ndarray) -> None:
    """``dst[...] = src`` field by field; a shorter GL array fills the start of a longer one.

    ``dst`` and ``src`` are (record) arrays of the same shape whose dtypes
    differ at most in ``gl_capacity`` (``dst``'s at least ``src``'s).
    """
    if src.dtype == dst.dtype and src.shape == dst.shape:
        dst[...] = src
        return
    if src.dtype.names is None:
        dst[..., :src.shape[-1]] = src
        return
    for name in src.dtype.names:
        copy_into(dst[name], src[name])


def resized(records: np.ndarray, dtype_of, capacity: int) -> np.ndarray:
    """A copy of ``records`` with GL capacity ``capacity`` (``dtype_of``: e.g. attitude_dtype)."""
    out = np.zeros(records.shape, dtype_of(capacity))
    copy_into(out, records)
    return out


def stacked(records, dtype_of=attitude_dtype) -> np.ndarray:
    """Several vehicles' length-1 record arrays as one array, at their largest GL capacity."""
    capacity = max(gl_capacity(r) for r in records)
    return np.concatenate([r if gl_capacity(r) == capacity else resized(r, dtype_of, capacity)
                           for r in records])
