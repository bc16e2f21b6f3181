"""Discrete-time fractional-order integrators and differentiators.

Pure module (numpy, scipy and numba; no ROS). It realises the operators
``s^alpha`` of the paper's FOPID law (Eq. 12): ``D^-lambda`` (fractional
integral, ``alpha = -lambda``) and ``D^mu`` (fractional derivative,
``alpha = mu``) for a fixed sample time ``dt_s``. Every operator is a causal,
linear, single-input single-output filter behind one small interface,
:class:`FractionalOperator`. Its design (the weights or sections, with
scipy) is computed once, in Python, into an operator record
(:func:`.kernel.operator_dtype`); one compiled function,
:func:`operator_step`, runs every kind of operator on its record, for the
loops of :mod:`.cascade` and for the operators used alone:

``step(x) -> y``
    advance one sample (plain Python floats in and out);
``free_response() -> float``
    the output this step would have for ``x = 0``, without changing state;
    together with :attr:`FractionalOperator.feedthrough` (``y = d0 x + f``)
    it solves algebraic loops such as ``y = G(r - y)`` exactly;
``reset()``
    zero the state (zero input history);
``frequency_response(omega_rad_s)``
    the discrete response ``H(exp(j omega dt))`` of exactly what ``step``
    runs, for tests and documentation.

Methods
-------
``'oustaloup'`` -- :class:`OustaloupOperator`
    Oustaloup's recursive approximation of ``s^alpha`` (``0 < |alpha| < 1``)
    by ``2N + 1`` real pole/zero pairs spread geometrically over the band
    ``[wb, wh]`` rad/s, discretised by Tustin (optionally prewarped at one
    frequency) and run as ``N + 1`` second-order sections in transposed
    direct form II. Defaults: ``N = 5``, band ``[1e-3, 5e3]`` rad/s, no
    prewarp. Cost per step: about 5 multiply-adds per section (6 sections,
    12 floats of state), independent of time. Accuracy (measured by
    ``test_fractional.py``) over 1-100 rad/s at 250/500/1000 Hz for
    ``s^+-0.5``: magnitude within 0.05 dB, phase within 0.6 degrees.
    What it loses: outside the band it is an integer-order filter, so the
    integrator ``s^-lambda`` has the *finite* DC gain ``wb^-lambda`` (31.6
    for ``lambda = 0.5``; a constant error is integrated to that gain, not
    without bound), and the differentiator's gain flattens at ``wh^mu``.
    Tustin maps ``s = inf`` to the Nyquist frequency, so the continuous band
    is squeezed into ``[0, pi/dt)``; putting ``wh`` above the Nyquist
    frequency (5e3 rad/s against 1571 rad/s at 500 Hz) keeps the band edge,
    where the phase error lives, far above the control band. Prewarping at
    ``w0`` makes the magnitude exact at ``w0``; since the ideal phase is
    flat, it changes only the (already small) magnitude error, so it is off
    by default.

    Band choice at 500 Hz, N = 5 (``python -m
    fo_attitude_controller.frequency_response``, which evaluates these
    sections at ``z = exp(j omega dt)``): worst ``|dB| / |deg|`` against
    ``(j omega)^alpha`` over the control band 0.1-300 rad/s, plain Tustin
    (``s^-alpha``'s error is the opposite of ``s^alpha``'s; lambda 0.055 has
    about half of 0.111's)::

        band [wb, wh] rad/s  wh on z  |alpha| 0.111  0.5           0.6           0.9
        [1e-3, 5e3] shipped  1373     0.028 / 0.40   0.125 / 1.77  0.150 / 2.11  0.225 / 3.17
        [1e-3, 1e3] = 2/dt   785      0.007 / 1.82   0.037 / 8.30  0.049 / 10.01 0.104 / 15.33
        [1e-2, 1e3]          785      0.008 / 1.84   0.042 / 8.37  0.055 / 10.08 0.107 / 15.37
        [1e-3, 500]          464      0.103 / 3.43   0.490 / 15.55 0.602 / 18.72 0.991 / 28.43
        [1e-3, 1e4]          1471     0.034 / 0.15   0.146 / 0.74  0.172 / 0.92  0.241 / 1.54

    Every worst error sits at 300 rad/s. Tustin puts ``wh`` at ``(2/dt)
    atan(wh dt / 2)`` ("wh on z"), below the Nyquist frequency whatever
    ``wh``, so a ``wh`` above it aliases nothing; it moves the upper edge's
    phase droop out of the control band, and a lower ``wh`` brings 4.6-9.0x
    the phase error. The magnitude error left at 300 rad/s is mostly Tustin's
    warping, ``alpha 20 log10(tan(omega dt/2) 2/(omega dt))`` (0.24 dB for
    ``alpha = 0.9``), which no band removes; prewarping at 72 rad/s moves no
    worst error by more than 0.014 dB or 0.04 degrees (0.013 dB and 0.005
    degrees on the shipped band). The DC gain of ``s^-lambda`` is
    ``wb^-lambda`` whatever ``wh`` (Tustin maps ``s = 0`` to ``z = 1``; the
    sections' rounding moves it by under 1e-5): 2.153 / 1.462 / 501.2 for
    lambda 0.111 / 0.055 / 0.9 with ``wb = 1e-3``, 1.667 / 1.288 / 63.1
    with ``wb = 1e-2``. The weak integral action of a small lambda is the
    order's, not the band's: the ideal ``|(j 0.1)^-0.111|`` is 1.291 and
    the sections give 1.292.
``'grunwald_letnikov'`` -- :class:`GrunwaldLetnikovOperator`
    ``y_k = dt^-alpha sum_{j=0}^{L-1} w_j x_{k-j}`` with the binomial weights
    ``w_0 = 1, w_j = w_{j-1} (1 - (alpha + 1) / j)`` and a memory of ``L``
    samples (short-memory principle) kept in a ring buffer. First-order
    accurate in ``dt`` (its generating function is the backward difference
    ``((1 - z^-1)/dt)^alpha``). Cost per step: one ``L``-term dot product,
    ``L`` floats (plus an ``L``-float mirror) of state. The sum runs over
    the window oldest first in four interleaved partial sums (``j mod 4``),
    added pairwise at the end: a fixed order, so a step gives the same
    floats compiled or not. Default memory
    2.5 s (1250 samples at 500 Hz). What it loses: below about ``2 pi / T``
    (``T = L dt``) the truncated sum is wrong: for ``D^0.5`` the error at
    1 rad/s is 1.39 dB / 5.2 degrees with a 1 s memory, 0.27 dB / 3.3
    degrees (over 1-100 rad/s, 500 Hz) with 2.5 s, and 0.5 dB needs 2.01 s
    (1003 samples at 500 Hz). The integrator is hit much harder: its
    weights decay only like ``j^(lambda - 1)``, so a short-memory
    ``D^-lambda`` forgets old error and *loses integral action* (a constant
    error gives the bounded output ``~ e (L dt)^lambda / Gamma(1 + lambda)``,
    1.8 e for ``lambda = 0.5`` and 2.5 s) and its error over 1-100 rad/s
    is 2.6 dB / 26 degrees with 1 s, 2.5 dB / 15 degrees with 2.5 s, and
    0.4-0.5 dB only with 60-100 s of memory. The
    high-frequency phase error is ``alpha omega dt / 2`` (2.9 degrees at
    100 rad/s and 500 Hz for ``alpha = 0.5``).

Integer orders are exact and shared with the classic PID
------------------------------------------------------------
:func:`make_operator` returns, for any method:

* order 0: :class:`Identity`;
* order -1: :class:`BackwardEulerIntegrator` ``y_k = y_{k-1} + dt x_k``, the
  classic PID's integrator;
* order +1: :class:`BackwardDifference` ``y_k = (x_k - x_{k-1}) / dt``, the
  classic PID's derivative;
* other integer orders: a chain of those;
* ``1 < |alpha| < 2``: the exact integer operator chained with the
  fractional remainder (``s^-1.5 = s^-1 s^-0.5``), so integral action of a
  ``lambda > 1`` integrator is never truncated.

so ``lambda = mu = 1`` reproduces the classic PID's output sequence bit for
bit. Both integer operators are the GL operators of order -1 / +1 with
infinite memory.
"""

from __future__ import annotations

import copy
import functools
import math
from typing import Sequence

import numba
import numpy as np

from fo_attitude_controller.kernel import (FRACTION_GL, FRACTION_NONE, FRACTION_SOS,
                                           MAX_INTEGER_STEPS, MAX_SECTIONS, operator_dtype)

METHODS = ('oustaloup', 'grunwald_letnikov')

DEFAULT_OUSTALOUP_BAND_RAD_S = (1e-3, 5e3)
DEFAULT_OUSTALOUP_N = 5
DEFAULT_GL_MEMORY_S = 2.5


class FractionalOperatorError(ValueError):
    """An operator was asked for with an invalid order, band or memory."""


def _check_dt(dt_s: float) -> float:
    dt_s = float(dt_s)
    if not (math.isfinite(dt_s) and dt_s > 0.0):
        raise FractionalOperatorError(f'dt_s must be finite and > 0, got {dt_s!r}')
    return dt_s


# --------------------------------------------------------------------------
# The step, compiled: every operator kind on its record
# --------------------------------------------------------------------------

@numba.njit(cache=True)
def _gl_sum(op, x):
    """Grünwald-Letnikov: push ``x`` into the ring; ``sum_j w_j x_{k-j}`` over the memory."""
    memory = op.gl_memory
    p = op.gl_position + 1
    if p == memory:
        p = 0
    op.gl_position = p
    history = op.gl_history
    history[p] = x
    history[p + memory] = x
    weights = op.gl_weights
    start = p + 1
    # Four partial sums (independent chains, several times faster than one)
    # in a fixed order, then added pairwise.
    s0 = s1 = s2 = s3 = 0.0
    j = 0
    while j + 4 <= memory:
        s0 += weights[j] * history[start + j]
        s1 += weights[j + 1] * history[start + j + 1]
        s2 += weights[j + 2] * history[start + j + 2]
        s3 += weights[j + 3] * history[start + j + 3]
        j += 4
    while j < memory:
        s0 += weights[j] * history[start + j]
        j += 1
    return (s0 + s1) + (s2 + s3)


@numba.njit(cache=True)
def operator_step(op, x):
    """One sample ``x_k`` through the operator record ``op``; its output ``y_k``.

    The exact integer part first (backward-Euler integrators or backward
    differences, the classic PID's), then the fractional remainder:
    Oustaloup's sections in transposed direct form II
    (``y = b0 x + s1; s1 = b1 x - a1 y + s2; s2 = b2 x - a2 y``) or the
    Grünwald-Letnikov sum.
    """
    n = op.integer_steps
    dt = op.dt_s
    state = op.integer_state
    for k in range(-n):
        x = state[k] + dt * x
        state[k] = x
    for k in range(n):
        y = (x - state[k]) / dt
        state[k] = x
        x = y
    if op.fraction == FRACTION_SOS:
        c = op.sos
        s = op.sos_state
        for i in range(op.sections):
            y = c[i, 0] * x + s[i, 0]
            s[i, 0] = c[i, 1] * x - c[i, 3] * y + s[i, 1]
            s[i, 1] = c[i, 2] * x - c[i, 4] * y
            x = y
    elif op.fraction == FRACTION_GL:
        x = _gl_sum(op, x)
    return x


@numba.njit(cache=True)
def step_operator(operators, i, x):
    """:func:`operator_step` of row ``i`` of an operator record array."""
    return operator_step(operators[i], x)


# --------------------------------------------------------------------------
# Operators: design in Python, state in a record
# --------------------------------------------------------------------------

class FractionalOperator:
    """A causal discrete-time approximation of ``s^order`` at a fixed ``dt_s``.

    Subclasses design the operator and fill its record (:attr:`record`, a
    length-1 array of :func:`.kernel.operator_dtype`); :meth:`step` runs it
    with the compiled :func:`operator_step`, as the loops do.

    Attributes
    ----------
    order : float
        ``alpha`` in ``s^alpha``: negative integrates (``-lambda``), positive
        differentiates (``mu``).
    dt_s : float
        Sample time, s.
    """

    order: float
    dt_s: float
    _d0: float

    def _new_record(self, integer_steps: int = 0, gl_capacity: int = 1) -> np.record:
        """A zero record of this operator (its row), kept as :attr:`record`."""
        self._record = np.zeros(1, operator_dtype(gl_capacity))
        self._initial = None
        row = self._record[0]
        row.integer_steps = integer_steps
        row.dt_s = self.dt_s
        row.fraction = FRACTION_NONE
        return row

    def _designed(self) -> None:
        self._initial = self._record.copy()

    @property
    def record(self) -> np.ndarray:
        """The operator's record, shape (1,): its design and its state."""
        return self._record

    def bound_to(self, record: np.ndarray) -> 'FractionalOperator':
        """This design as an operator whose state is ``record`` (a loop's field, say)."""
        other = copy.copy(self)
        other._record = record
        return other

    @property
    def feedthrough(self) -> float:
        """Direct gain ``d0``: ``step(x) == d0 * x + free_response()``."""
        return self._d0

    def step(self, x: float) -> float:
        """Consume input sample ``x_k``; return output ``y_k``."""
        return step_operator(self._record, 0, float(x))

    def free_response(self) -> float:
        """Output of the next step for a zero input; state is not changed."""
        return step_operator(self._record.copy(), 0, 0.0)

    def reset(self) -> None:
        """Forget all past input (zero initial conditions)."""
        self._record[...] = self._initial

    def frequency_response(self, omega_rad_s) -> np.ndarray:
        """Discrete response ``H(exp(j omega dt_s))``.

        Parameters
        ----------
        omega_rad_s : array_like, shape (n,), rad/s
            Frequencies, below the Nyquist frequency ``pi / dt_s``.

        Returns
        -------
        ndarray of complex, shape (n,)
        """
        raise NotImplementedError

    def describe(self) -> str:
        """One line: method, order, band or memory, cost per step."""
        raise NotImplementedError

    @property
    def gl_capacity(self) -> int:
        """Samples of Grünwald-Letnikov memory its record holds (1 if none)."""
        return self._record.dtype['gl_weights'].shape[0]

    def _z_inv(self, omega_rad_s) -> np.ndarray:
        return np.exp(-1j * np.asarray(omega_rad_s, dtype=float) * self.dt_s)


class Identity(FractionalOperator):
    """``s^0``: ``y_k = x_k``."""

    def __init__(self, dt_s: float):
        self.order = 0.0
        self.dt_s = _check_dt(dt_s)
        self._d0 = 1.0
        self._new_record()
        self._designed()

    def frequency_response(self, omega_rad_s) -> np.ndarray:
        return np.ones_like(self._z_inv(omega_rad_s))

    def describe(self) -> str:
        return 'identity (order 0), no state'


class BackwardEulerIntegrator(FractionalOperator):
    """``s^-1`` as the classic PID's integrator ``y_k = y_{k-1} + dt x_k``.

    ``H(z) = dt / (1 - z^-1)``; GL of order -1 with infinite memory.
    One float of state, one multiply-add per step.
    """

    def __init__(self, dt_s: float):
        self.order = -1.0
        self.dt_s = _check_dt(dt_s)
        self._d0 = self.dt_s
        self._new_record(integer_steps=-1)
        self._designed()

    def frequency_response(self, omega_rad_s) -> np.ndarray:
        return self.dt_s / (1.0 - self._z_inv(omega_rad_s))

    def describe(self) -> str:
        return 'backward-Euler integrator (order -1, exact), 1 float of state'


class BackwardDifference(FractionalOperator):
    """``s^+1`` as the classic PID's derivative ``y_k = (x_k - x_{k-1}) / dt``.

    ``H(z) = (1 - z^-1) / dt``; GL of order +1 (exact with any memory >= 2).
    One float of state.
    """

    def __init__(self, dt_s: float):
        self.order = 1.0
        self.dt_s = _check_dt(dt_s)
        self._d0 = 1.0 / self.dt_s
        self._new_record(integer_steps=1)
        self._designed()

    def frequency_response(self, omega_rad_s) -> np.ndarray:
        return (1.0 - self._z_inv(omega_rad_s)) / self.dt_s

    def describe(self) -> str:
        return 'backward difference (order +1, exact), 1 float of state'


class ChainOperator(FractionalOperator):
    """Series connection ``y = op_n(... op_1(x))``; the order is the sum.

    The record runs it as one operator, so the chain is: integer operators
    of one kind (integrators or differences, at most
    :data:`~.kernel.MAX_INTEGER_STEPS`), input side first, then at most one
    fractional operator (what :func:`make_operator` builds).
    """

    def __init__(self, operators: Sequence[FractionalOperator]):
        if not operators:
            raise FractionalOperatorError('a chain needs at least one operator')
        dts = {op.dt_s for op in operators}
        if len(dts) != 1:
            raise FractionalOperatorError(f'chained operators disagree on dt_s: {sorted(dts)}')
        self._ops = tuple(operators)
        self.dt_s = operators[0].dt_s
        self.order = float(sum(op.order for op in operators))
        self._d0 = math.prod(op.feedthrough for op in operators)
        steps = 0
        fraction = None
        for op in self._ops:
            n = int(op.record[0].integer_steps)
            if fraction is not None or (n and steps and (n > 0) != (steps > 0)):
                raise FractionalOperatorError(
                    'a chain is integer operators of one kind, then one fractional operator; '
                    f'got {self.describe()}')
            steps += n
            if op.record[0].fraction != FRACTION_NONE:
                fraction = op
        if abs(steps) > MAX_INTEGER_STEPS:
            raise FractionalOperatorError(f'at most {MAX_INTEGER_STEPS} integer steps in a chain, '
                                          f'got {abs(steps)}')
        self._new_record(steps, fraction.gl_capacity if fraction is not None else 1)
        if fraction is not None:
            row = self._record[0]
            src = fraction.record[0]
            for name in ('fraction', 'sections', 'sos', 'sos_state', 'gl_memory',
                         'gl_weights', 'gl_position', 'gl_history'):
                row[name] = src[name]
        self._designed()

    @property
    def operators(self) -> tuple[FractionalOperator, ...]:
        """The chained operators' designs, input side first (the chain steps its own record)."""
        return self._ops

    def frequency_response(self, omega_rad_s) -> np.ndarray:
        h = np.ones_like(self._z_inv(omega_rad_s))
        for op in self._ops:
            h = h * op.frequency_response(omega_rad_s)
        return h

    def describe(self) -> str:
        return ' * '.join(op.describe() for op in self._ops)


# --------------------------------------------------------------------------
# Oustaloup recursive approximation, Tustin, second-order sections
# --------------------------------------------------------------------------

def oustaloup_zpk(order: float, low_rad_s: float, high_rad_s: float,
                  n: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Continuous Oustaloup approximation of ``s^order`` (Oustaloup et al. 2000).

    ``s^a ~ K prod_{k=-N}^{N} (s + w'_k) / (s + w_k)`` with
    ``w'_k = wb (wh/wb)^((k + N + (1 - a)/2) / (2N + 1))``,
    ``w_k  = wb (wh/wb)^((k + N + (1 + a)/2) / (2N + 1))``, ``K = wh^a``.

    Parameters
    ----------
    order : float
        ``a``, with ``0 < |a| < 1``.
    low_rad_s, high_rad_s : float, rad/s
        Band ``[wb, wh]`` of the approximation.
    n : int
        ``N``: ``2N + 1`` pole/zero pairs.

    Returns
    -------
    zeros, poles : ndarray, shape (2N + 1,), rad/s (real, negative)
    gain : float
    """
    if not 0.0 < abs(order) < 1.0:
        raise FractionalOperatorError(f'Oustaloup needs 0 < |order| < 1, got {order!r}')
    if not (0.0 < low_rad_s < high_rad_s and math.isfinite(high_rad_s)):
        raise FractionalOperatorError(
            f'Oustaloup band must satisfy 0 < low < high < inf, got [{low_rad_s}, {high_rad_s}]')
    if (isinstance(n, bool) or not isinstance(n, (int, np.integer))
            or not 1 <= n <= MAX_SECTIONS - 1):
        raise FractionalOperatorError(
            f'Oustaloup N must be an integer in [1, {MAX_SECTIONS - 1}], got {n!r}')
    k = np.arange(-n, n + 1, dtype=float)
    m = 2 * n + 1
    ratio = high_rad_s / low_rad_s
    w_zero = low_rad_s * ratio ** ((k + n + 0.5 * (1.0 - order)) / m)
    w_pole = low_rad_s * ratio ** ((k + n + 0.5 * (1.0 + order)) / m)
    return -w_zero, -w_pole, float(high_rad_s ** order)


def tustin_zpk(zeros, poles, gain: float, dt_s: float,
               prewarp_rad_s: float | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """Bilinear (Tustin) map ``s = c (z - 1) / (z + 1)`` of an equal-degree zpk.

    ``c = 2 / dt_s``, or ``c = w0 / tan(w0 dt_s / 2)`` with prewarping at
    ``w0 = prewarp_rad_s`` (then the discrete response at ``w0`` equals the
    continuous one exactly).
    """
    zeros = np.asarray(zeros, dtype=float)
    poles = np.asarray(poles, dtype=float)
    if zeros.shape != poles.shape:
        raise FractionalOperatorError('tustin_zpk needs as many zeros as poles')
    if prewarp_rad_s:
        if not 0.0 < prewarp_rad_s < math.pi / dt_s:
            raise FractionalOperatorError(
                f'prewarp frequency must be in (0, pi/dt_s = {math.pi / dt_s:.1f}) rad/s, '
                f'got {prewarp_rad_s!r}')
        c = prewarp_rad_s / math.tan(0.5 * prewarp_rad_s * dt_s)
    else:
        c = 2.0 / dt_s
    z_d = (c + zeros) / (c - zeros)
    p_d = (c + poles) / (c - poles)
    k_d = gain * float(np.prod(c - zeros) / np.prod(c - poles))
    return z_d, p_d, k_d


def real_zpk2sos(zeros, poles, gain: float) -> np.ndarray:
    """Second-order sections of a digital zpk whose zeros and poles are all real.

    ``scipy.signal.zpk2sos(zeros, poles, gain)`` (pairing ``'nearest'``),
    step for step, for the case the Oustaloup designs have: as many zeros as
    poles, all real. Written here because importing ``scipy.signal`` costs
    about 1 s of every process's start-up, more than the rest of the
    attitude controller's set-up; ``test_fractional.py`` holds the two equal,
    to the last bit, over a sweep of designs.

    The pairing: an odd count gets one pole and one zero at 0; then, from the
    last section to the first, the two poles closest to the unit circle are
    paired with the two zeros nearest the first of them, and the gain goes
    into the first section's numerator.

    Returns
    -------
    sos : ndarray, shape (sections, 6)
        ``[b0, b1, b2, 1, a1, a2]`` per section.
    """
    z = np.asarray(zeros, dtype=float)
    p = np.asarray(poles, dtype=float)
    if z.shape != p.shape or z.ndim != 1 or len(z) == 0:
        raise FractionalOperatorError('real_zpk2sos needs as many real zeros as poles (>= 1)')
    if len(p) % 2:
        z, p = np.append(z, 0.0), np.append(p, 0.0)
    z, p = np.sort(z), np.sort(p)
    sos = np.zeros((len(p) // 2, 6))
    for section in range(len(sos) - 1, -1, -1):
        pair = []
        for _ in range(2):
            worst = int(np.argmin(np.abs(1.0 - np.abs(p))))
            pair.append(p[worst])
            p = np.delete(p, worst)
        near = []
        for _ in range(2):
            nearest = int(np.argsort(np.abs(z - pair[0]))[0])
            near.append(z[nearest])
            z = np.delete(z, nearest)
        sos[section, :3] = np.poly(near)
        sos[section, 3:] = np.poly(pair)
    sos[0, :3] *= gain
    return sos


@functools.lru_cache(maxsize=256)
def _oustaloup_sos(order: float, dt_s: float, band_rad_s: tuple[float, float], n: int,
                   prewarp_rad_s: float | None) -> np.ndarray:
    """The sections of an Oustaloup design (cached: the tuner designs the same orders again)."""
    z, p, k = oustaloup_zpk(order, *band_rad_s, n)
    sos = real_zpk2sos(*tustin_zpk(z, p, k, dt_s, prewarp_rad_s))
    sos.flags.writeable = False
    return sos


class OustaloupOperator(FractionalOperator):
    """Oustaloup ``s^order`` over ``[wb, wh]``, Tustin, run as SOS.

    Parameters
    ----------
    order : float
        ``0 < |order| < 1`` (use :func:`make_operator` for other orders).
    dt_s : float, s
        Sample time.
    band_rad_s : (2,) tuple of float, rad/s
        ``(wb, wh)``. Default ``(1e-3, 5e3)``: DC gain of ``s^-lambda`` is
        ``wb^-lambda``; ``wh`` is kept above the Nyquist frequency so that
        Tustin squeezes the band edge out of the control band.
    n : int
        Oustaloup order ``N`` (``2N + 1`` pole/zero pairs, ``N + 1``
        sections). Default 5.
    prewarp_rad_s : float or None, rad/s
        Tustin prewarp frequency; ``None`` or 0 means plain Tustin.

    Notes
    -----
    The sections (:func:`real_zpk2sos`, computed once) are run by
    :func:`operator_step` in transposed direct form II: per step, per
    section, ``y = b0 x + s1; s1 = b1 x - a1 y + s2; s2 = b2 x - a2 y``.
    """

    def __init__(self, order: float, dt_s: float,
                 band_rad_s: tuple[float, float] = DEFAULT_OUSTALOUP_BAND_RAD_S,
                 n: int = DEFAULT_OUSTALOUP_N, prewarp_rad_s: float | None = None):
        self.order = float(order)
        self.dt_s = _check_dt(dt_s)
        self.band_rad_s = (float(band_rad_s[0]), float(band_rad_s[1]))
        self.n = n
        self.prewarp_rad_s = prewarp_rad_s or None
        # a0 == 1 after zpk2sos; the record keeps (b0, b1, b2, a1, a2).
        self.sos = sos = _oustaloup_sos(self.order, self.dt_s, self.band_rad_s, n,
                                        self.prewarp_rad_s).copy()
        self._coeffs = tuple(tuple(float(v) for v in (s[0], s[1], s[2], s[4], s[5]))
                             for s in sos)
        self._d0 = math.prod(c[0] for c in self._coeffs)
        row = self._new_record()
        row.fraction = FRACTION_SOS
        row.sections = len(self._coeffs)
        row.sos[:len(self._coeffs)] = self._coeffs
        self._designed()

    @property
    def dc_gain(self) -> float:
        """Gain at z = 1 (``wb^order`` up to discretisation), dimensionless."""
        return float(np.real(self._sos_response(np.array([1.0 + 0j]))[0]))

    def _sos_response(self, z: np.ndarray) -> np.ndarray:
        zi = 1.0 / z
        h = np.ones_like(z)
        for b0, b1, b2, a1, a2 in self._coeffs:
            h = h * (b0 + zi * (b1 + zi * b2)) / (1.0 + zi * (a1 + zi * a2))
        return h

    def frequency_response(self, omega_rad_s) -> np.ndarray:
        return self._sos_response(1.0 / self._z_inv(omega_rad_s))

    def describe(self) -> str:
        warp = f', prewarp {self.prewarp_rad_s:g} rad/s' if self.prewarp_rad_s else ''
        return (f'Oustaloup s^{self.order:g}, N={self.n}, band '
                f'[{self.band_rad_s[0]:g}, {self.band_rad_s[1]:g}] rad/s, Tustin{warp}, '
                f'{len(self._coeffs)} SOS ({2 * len(self._coeffs)} floats of state, '
                f'~{5 * len(self._coeffs)} mult-adds/step)')


# --------------------------------------------------------------------------
# Grunwald-Letnikov with short memory
# --------------------------------------------------------------------------

def gl_weights(order: float, n: int) -> np.ndarray:
    """Grunwald-Letnikov binomial weights ``w_j = (-1)^j binom(order, j)``.

    Computed by the recursion ``w_0 = 1, w_j = w_{j-1} (1 - (order + 1) / j)``.

    Parameters
    ----------
    order : float
        ``alpha`` (``> 0`` differentiates, ``< 0`` integrates).
    n : int
        Number of weights (``j = 0 .. n - 1``).

    Returns
    -------
    ndarray, shape (n,)
    """
    if n < 1:
        raise FractionalOperatorError(f'need at least one GL weight, got n={n}')
    factors = np.empty(n)
    factors[0] = 1.0
    factors[1:] = 1.0 - (order + 1.0) / np.arange(1, n, dtype=float)
    return np.cumprod(factors)


class GrunwaldLetnikovOperator(FractionalOperator):
    """Short-memory Grunwald-Letnikov ``D^order`` with ``L`` samples of memory.

    ``y_k = dt^-order sum_{j=0}^{L-1} w_j x_{k-j}``, zero history before the
    first step.

    Parameters
    ----------
    order : float
        ``alpha``, any real (use :func:`make_operator` to keep integer parts
        exact).
    dt_s : float, s
        Sample time ``h``.
    memory_samples : int
        ``L`` >= 1: the current sample and ``L - 1`` past ones
        (memory ``L dt_s`` seconds).

    Notes
    -----
    The ring buffer is stored twice (``buf[i]`` and ``buf[i + L]``), so the
    last ``L`` samples are always one contiguous window, oldest first, and a
    step is two stores plus one ``L``-term sum with the reversed, pre-scaled
    weights: O(L) flops, no allocation.
    """

    def __init__(self, order: float, dt_s: float, memory_samples: int):
        self.order = float(order)
        self.dt_s = _check_dt(dt_s)
        if (isinstance(memory_samples, bool)
                or not isinstance(memory_samples, (int, np.integer)) or memory_samples < 1):
            raise FractionalOperatorError(
                f'GL memory must be an integer >= 1 samples, got {memory_samples!r}')
        self.memory_samples = L = int(memory_samples)
        self.weights = gl_weights(self.order, L)
        scale = self.dt_s ** (-self.order)
        self._w_rev = np.ascontiguousarray((self.weights * scale)[::-1])
        self._d0 = float(self._w_rev[-1])
        row = self._new_record(gl_capacity=L)
        row.fraction = FRACTION_GL
        row.gl_memory = L
        row.gl_weights[:] = self._w_rev
        self._designed()

    @property
    def memory_s(self) -> float:
        """Memory length ``L dt_s``, s."""
        return self.memory_samples * self.dt_s

    def frequency_response(self, omega_rad_s) -> np.ndarray:
        z_inv = self._z_inv(omega_rad_s)
        # Horner in z^-1 over the (scaled) weights, newest first.
        w = self._w_rev  # oldest first == highest power of z^-1 first
        h = np.zeros_like(z_inv)
        for c in w:
            h = h * z_inv + c
        return h

    def describe(self) -> str:
        return (f'Grunwald-Letnikov D^{self.order:g}, memory {self.memory_samples} samples '
                f'({self.memory_s:g} s), {self.memory_samples}-term sum/step')


# --------------------------------------------------------------------------
# Factory
# --------------------------------------------------------------------------

def _integer_operator(n: int, dt_s: float) -> list[FractionalOperator]:
    if n < 0:
        return [BackwardEulerIntegrator(dt_s) for _ in range(-n)]
    return [BackwardDifference(dt_s) for _ in range(n)]


def make_operator(order: float, dt_s: float, method: str = 'oustaloup', *,
                  oustaloup_band_rad_s: tuple[float, float] = DEFAULT_OUSTALOUP_BAND_RAD_S,
                  oustaloup_n: int = DEFAULT_OUSTALOUP_N,
                  oustaloup_prewarp_rad_s: float | None = None,
                  gl_memory_samples: int | None = None) -> FractionalOperator:
    """Build a discrete ``s^order`` by ``method``, integer parts exact.

    Parameters
    ----------
    order : float
        ``alpha``: ``-lambda`` for an integrator, ``mu`` for a derivative.
    dt_s : float, s
        Sample time.
    method : {'oustaloup', 'grunwald_letnikov'}
        Approximation of the non-integer part.
    oustaloup_band_rad_s, oustaloup_n, oustaloup_prewarp_rad_s
        See :class:`OustaloupOperator`.
    gl_memory_samples : int, optional
        ``L`` for :class:`GrunwaldLetnikovOperator`; default
        ``round(DEFAULT_GL_MEMORY_S / dt_s)``.

    Returns
    -------
    FractionalOperator
        :class:`Identity`, :class:`BackwardEulerIntegrator` or
        :class:`BackwardDifference` (or a chain of them) for integer orders,
        the approximation itself for ``0 < |order| < 1``, and
        ``integer chain -> approximation`` otherwise.
    """
    if method not in METHODS:
        raise FractionalOperatorError(f'method must be one of {METHODS}, got {method!r}')
    order = float(order)
    if not math.isfinite(order):
        raise FractionalOperatorError(f'order must be finite, got {order!r}')
    dt_s = _check_dt(dt_s)
    n_int = int(order)  # toward zero: the remainder has the same sign as order
    frac = order - n_int
    ops = _integer_operator(n_int, dt_s)
    if frac != 0.0:
        if method == 'oustaloup':
            ops.append(OustaloupOperator(frac, dt_s, oustaloup_band_rad_s, oustaloup_n,
                                         oustaloup_prewarp_rad_s))
        else:
            if gl_memory_samples is None:
                gl_memory_samples = max(1, round(DEFAULT_GL_MEMORY_S / dt_s))
            ops.append(GrunwaldLetnikovOperator(frac, dt_s, gl_memory_samples))
    if not ops:
        return Identity(dt_s)
    if len(ops) == 1:
        return ops[0]
    return ChainOperator(ops)
