"""The mass estimators' per-tick math, compiled: the one implementation.

Everything that estimates a mass calls these kernels: the node and the
offline engine through :class:`~mass_estimator.stage.EstimatorStage`, the
batch engine (``quad_sim.engine``) directly, and the thin Python views
:class:`~mass_estimator.lyapunov.LyapunovMassEstimator`,
:class:`~mass_estimator.hover_thrust_kf.HoverThrustKalmanFilter` and
:class:`~mass_estimator.hover_thrust_kf.VerticalThrustAverager` that the
closed-form tests drive.

One estimator is one row of a structured array of :data:`ESTIMATOR`
(``params`` and ``state``, named fields); the kernels take the array and the
row, so the same code steps one stage (row 0) or a batch. The Python side
builds the ``params`` from the configuration dataclasses
(:mod:`mass_estimator.config`); nothing here validates configuration.

Methods: ``lyapunov`` (the paper's adaptive law, Eq. 33-34, forward Euler
with projection; see :mod:`mass_estimator.lyapunov`) and ``kalman`` (the
hover-thrust filter on x = 1/m; see :mod:`mass_estimator.hover_thrust_kf`).
``kalman`` averages the wrench commands of the period in a running sum: each
command is added with the attitude of its own tick (or, when that is not
known, with the attitude of the next estimator tick), in increasing stamp
order, all within [previous step, this step).

Failures return a status (``STATUS_*``, 0 for success) and raise nothing: a
refused step leaves the estimate and what the estimator has learnt (m_hat,
or x, P and the offset filter) as they were.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba import njit

from quad_common.kernel_math import clip, quaternion_to_euler, rotate_body_to_world

from mass_estimator.config import MassEstimate

__all__ = [
    'ESTIMATOR',
    'METHOD_KALMAN',
    'METHOD_LYAPUNOV',
    'STATUS_MESSAGES',
    'THRUST_WINDOW',
    'checked_estimate',
    'estimator_add_wrench',
    'estimator_step',
    'fill_section',
    'kalman_step',
    'kalman_update',
    'lyapunov_step',
    'new_records',
    'vertical_thrust_add',
    'vertical_thrust_take_mean',
]

METHOD_LYAPUNOV = 0
METHOD_KALMAN = 1

STATUS_OK = 0
STATUS_NON_FINITE_INPUT = 1
STATUS_NON_FINITE_STATE = 2
STATUS_COMMAND_BEFORE_PERIOD = 3
STATUS_COMMAND_OUT_OF_ORDER = 4
STATUS_COMMAND_NOT_BEFORE_TICK = 5
#: What each nonzero status means (the stage's messages).
STATUS_MESSAGES = {
    STATUS_NON_FINITE_INPUT: 'non-finite input (mass rate, vertical velocity, altitude or '
                             'thrust)',
    STATUS_NON_FINITE_STATE: 'non-finite (or out of range) estimator state',
    STATUS_COMMAND_BEFORE_PERIOD: 'wrench command stamped before the previous estimator step',
    STATUS_COMMAND_OUT_OF_ORDER: 'wrench command not after the previous one',
    STATUS_COMMAND_NOT_BEFORE_TICK: 'wrench command stamped at or after the estimator step',
}

#: One output (``mass_estimator.config.MassEstimate``).
ESTIMATE = np.dtype([
    ('mass_kg', 'f8'),              # m_hat, kg
    ('valid', '?'),
    ('std_kg', 'f8'),               # one-sigma, kg (NaN for lyapunov)
    ('rate_kg_s', 'f8'),            # rate of m_hat over the last step, kg/s
], align=True)

LYAPUNOV_PARAMS = np.dtype([
    ('mass_min_kg', 'f8'),          # projection interval, kg
    ('mass_max_kg', 'f8'),
    ('gamma', 'f8'),                # gain of Eq. (34), kg s/m^2
    ('known_mass_rate_kg_s', 'f8'),     # a of Eq. (33), kg/s
    ('rate_alpha', 'f8'),           # dt / (tau + dt) of the rate low-pass, 1
    ('airborne_altitude_m', 'f8'),  # m
    ('settle_time_s', 'f8'),        # s
    ('settled_rate_kg_s', 'f8'),    # kg/s
], align=True)

LYAPUNOV_STATE = np.dtype([
    ('mass_kg', 'f8'),              # m_hat, kg
    ('rate_kg_s', 'f8'),            # rate applied at the last step, kg/s
    ('rate_lpf_kg_s', 'f8'),        # its low-pass, kg/s (validity)
    ('airborne_s', 'f8'),           # time airborne, s (validity)
], align=True)

KALMAN_PARAMS = np.dtype([
    ('inv_mass_min', 'f8'),         # projection interval of x = 1/m, 1/kg
    ('inv_mass_max', 'f8'),
    ('variance_max', 'f8'),         # prior variance of x, also its cap, 1/kg^2
    ('process_variance', 'f8'),     # q dt, 1/kg^2 per step
    ('measurement_variance', 'f8'),     # R, (m/s^2)^2
    ('gate_squared', 'f8'),         # innovation gate^2, 1
    ('offset_alpha', 'f8'),         # dt / (tau + dt) of the signed test-ratio low-pass, 1
    ('offset_ratio_threshold', 'f8'),   # |low-passed ratio| above which P is boosted, 1
    ('variance_boost', 'f8'),       # boost, in units of q dt, 1
    ('thrust_floor_n', 'f8'),       # no learning below this vertical thrust, N
    ('learn_altitude_m', 'f8'),     # no learning unless above this at both ends, m
    ('gravity_m_s2', 'f8'),         # m/s^2
    ('vertical_drag_n_s_m', 'f8'),  # K_dz, N s/m
    ('valid_rel_std', 'f8'),        # valid once std(m) / m is below this, 1
], align=True)

KALMAN_STATE = np.dtype([
    ('inv_mass', 'f8'),             # x = 1/m_hat, 1/kg
    ('variance', 'f8'),             # P, 1/kg^2
    ('has_previous', '?'),          # a step has run since the last refused one
    ('previous_velocity_m_s', 'f8'),    # world z, at that step
    ('previous_altitude_m', 'f8'),
    ('offset_ratio_lpf', 'f8'),     # low-passed signed test ratio, 1
    ('mass_rate_kg_s', 'f8'),       # rate of 1/x over the last step, kg/s
    # Diagnostics of the last step, and counts.
    ('learning', '?'),              # the measurement was eligible
    ('fused', '?'),                 # it passed the gate and was fused
    ('boosting', '?'),              # the variance was inflated (sustained offset)
    ('innovation_m_s2', 'f8'),
    ('test_ratio', 'f8'),
    ('fused_count', 'i8'),
    ('rejected_count', 'i8'),
], align=True)

#: The running sum of the wrench commands since the previous step (``kalman``).
THRUST_WINDOW = np.dtype([
    ('vertical_sum_n', 'f8'),       # sum of U1 cos(phi) cos(theta), each at its own attitude, N
    ('unpaired_sum_n', 'f8'),       # sum of the U1 whose attitude is not known, N
    ('count', 'i8'),                # commands in the sums
    ('unpaired_count', 'i8'),
    ('last_ns', 'i8'),              # stamp of the newest, ns
], align=True)

ESTIMATOR_PARAMS = np.dtype([
    ('method', 'i8'),               # METHOD_LYAPUNOV or METHOD_KALMAN
    ('dt_s', 'f8'),                 # estimator period, s
    ('terms_max_age_ns', 'f8'),     # lyapunov: older altitude terms are not integrated, ns
    ('lyapunov', LYAPUNOV_PARAMS),
    ('kalman', KALMAN_PARAMS),
], align=True)

ESTIMATOR_STATE = np.dtype([
    ('lyapunov', LYAPUNOV_STATE),
    ('kalman', KALMAN_STATE),
    ('thrust', THRUST_WINDOW),
    ('has_previous_tick', '?'),
    ('previous_tick_ns', 'i8'),     # stamp of the newest step, ns
    ('estimate', ESTIMATE),         # the newest good output
], align=True)

#: One estimator: a row of the arrays the kernels take.
ESTIMATOR = np.dtype([('params', ESTIMATOR_PARAMS), ('state', ESTIMATOR_STATE)], align=True)


def new_records(count: int, dtype: np.dtype = ESTIMATOR) -> np.ndarray:
    """``count`` zeroed rows of ``dtype``, as the kernels take them.

    A plain array for numba (it types one quickly); with
    ``NUMBA_DISABLE_JIT=1`` a record array, whose rows read fields as
    attributes as the compiled code does.
    """
    records = np.zeros(count, dtype)
    return records.view(np.recarray) if numba.config.DISABLE_JIT else records


def fill_section(section: np.ndarray, **values) -> None:
    """Set named fields of a (one-row) structured section, e.g. ``record['params']``."""
    for name, value in values.items():
        section[name] = value


def checked_estimate(out: tuple) -> MassEstimate:
    """The estimate of a kernel's (status, mass_kg, valid, std_kg, rate_kg_s, ...) output.

    Raises
    ------
    ValueError
        The status is not 0: the kernel refused the step (its state is as it was).
    """
    if out[0]:
        raise ValueError(STATUS_MESSAGES[out[0]])
    return MassEstimate(out[1], out[2], out[3], out[4])


# -- lyapunov --------------------------------------------------------------------
@njit(cache=True)
def _lyapunov_update(p, s, dt_s, has_terms, z8_m_s, bracket_z_m_s2, altitude_m,
                     known_mass_rate_kg_s):
    """One forward-Euler step of Eq. (34), m_hat_dot = a + gamma z8 B_z, projected."""
    rate = known_mass_rate_kg_s
    if has_terms:
        rate += p.gamma * z8_m_s * bracket_z_m_s2
    if not math.isfinite(rate):
        return STATUS_NON_FINITE_INPUT
    previous = s.mass_kg
    if not (math.isfinite(previous) and math.isfinite(s.rate_lpf_kg_s)
            and math.isfinite(s.airborne_s)):
        return STATUS_NON_FINITE_STATE
    mass = clip(previous + rate * dt_s, p.mass_min_kg, p.mass_max_kg)
    s.mass_kg = mass
    # The rate actually applied (zero when pinned at a bound).
    s.rate_kg_s = (mass - previous) / dt_s
    s.rate_lpf_kg_s += p.rate_alpha * (s.rate_kg_s - s.rate_lpf_kg_s)
    if altitude_m > p.airborne_altitude_m:
        s.airborne_s += dt_s
    else:
        s.airborne_s = 0.0
    return STATUS_OK


@njit(cache=True)
def _lyapunov_estimate(p, s, out):
    """Valid once airborne for ``settle_time_s`` with a low-passed |rate| settled."""
    out.mass_kg = s.mass_kg
    out.valid = (s.airborne_s >= p.settle_time_s and abs(s.rate_lpf_kg_s) <= p.settled_rate_kg_s
                 and s.airborne_s > 0.0)
    out.std_kg = math.nan
    out.rate_kg_s = s.rate_kg_s


@njit(cache=True)
def _output(status, out, stale_age_ns):
    return status, out.mass_kg, out.valid, out.std_kg, out.rate_kg_s, stale_age_ns


@njit(cache=True)
def lyapunov_step(est, i, stamp_ns, altitude_m, has_terms, terms_stamp_ns, z8_m_s,
                  bracket_z_m_s2, known_mass_rate_kg_s):
    """One due tick of the ``lyapunov`` stage: Eq. (34) for one period.

    Parameters
    ----------
    est : array of ESTIMATOR
    i : int
        The row.
    stamp_ns : int
        t_k, ns.
    altitude_m : float, m, world z
        Of odometry k (the validity timer).
    has_terms : bool
        The position controller has run (its altitude terms follow).
    terms_stamp_ns : int
        Tick of those terms, ns; older than ``terms_max_age_ns`` they are not
        integrated (m_hat then follows the known rate only).
    z8_m_s, bracket_z_m_s2 : float
        z8 and B_z of Eq. (32) of that tick.
    known_mass_rate_kg_s : float
        a of Eq. (33) for this period, kg/s (the stage: the configured one).

    Returns
    -------
    (status, mass_kg, valid, std_kg, rate_kg_s, stale_age_ns)
        ``stale_age_ns``: the age of terms refused as too old, else -1.
    """
    e = est[i]
    p, s = e.params, e.state
    stale_age_ns = -1
    if has_terms and stamp_ns - terms_stamp_ns > p.terms_max_age_ns:
        stale_age_ns = stamp_ns - terms_stamp_ns
        has_terms = False
    status = _lyapunov_update(p.lyapunov, s.lyapunov, p.dt_s, has_terms, z8_m_s,
                              bracket_z_m_s2, altitude_m, known_mass_rate_kg_s)
    if status == STATUS_OK:
        _lyapunov_estimate(p.lyapunov, s.lyapunov, s.estimate)
    s.has_previous_tick = True
    s.previous_tick_ns = stamp_ns
    return _output(status, s.estimate, stale_age_ns)


# -- kalman ----------------------------------------------------------------------
@njit(cache=True)
def _kalman_update(p, s, dt_s, velocity_m_s, has_thrust, thrust_n, altitude_m):
    """One period of the filter on x = 1/m (predict, gated fusion, offset boost).

    The measurement y = a_z + g = H x, with a_z the difference of the world
    vertical velocity over the period and H the period's mean vertical
    thrust less the vertical drag.
    """
    if not (math.isfinite(velocity_m_s) and math.isfinite(altitude_m)) or (
            has_thrust and not math.isfinite(thrust_n)):
        return STATUS_NON_FINITE_INPUT
    x = s.inv_mass
    # (x > 0 and P >= 0 also keep every division below finite.)
    if not (math.isfinite(x) and x > 0.0 and math.isfinite(s.variance) and s.variance >= 0.0
            and math.isfinite(s.offset_ratio_lpf)):
        return STATUS_NON_FINITE_STATE
    s.learning = False
    s.fused = False
    s.boosting = False
    mass_before = 1.0 / x
    has_previous = s.has_previous
    previous_velocity = s.previous_velocity_m_s
    previous_altitude = s.previous_altitude_m
    s.has_previous = True
    s.previous_velocity_m_s = velocity_m_s
    s.previous_altitude_m = altitude_m

    variance_max = p.variance_max
    variance = s.variance + p.process_variance
    variance = variance_max if variance_max < variance else variance
    s.variance = variance
    learn_above = p.learn_altitude_m
    if (not has_previous or not has_thrust or thrust_n < p.thrust_floor_n
            or altitude_m <= learn_above or previous_altitude <= learn_above):
        s.mass_rate_kg_s = 0.0
        return STATUS_OK
    s.learning = True
    y = (velocity_m_s - previous_velocity) / dt_s + p.gravity_m_s2
    h = thrust_n - p.vertical_drag_n_s_m * 0.5 * (velocity_m_s + previous_velocity)
    innovation_variance = h * h * variance + p.measurement_variance
    innovation = y - h * x
    ratio = innovation * innovation / (p.gate_squared * innovation_variance)
    s.innovation_m_s2 = innovation
    s.test_ratio = ratio
    if ratio <= 1.0:
        k = variance * h / innovation_variance
        x = clip(x + k * innovation, p.inv_mass_min, p.inv_mass_max)
        s.inv_mass = x
        variance = (1.0 - k * h) * variance
        s.fused = True
        s.fused_count += 1
    else:
        s.rejected_count += 1
    signed = math.copysign(1.0 if 1.0 < ratio else ratio, innovation)
    s.offset_ratio_lpf += p.offset_alpha * (signed - s.offset_ratio_lpf)
    if abs(s.offset_ratio_lpf) > p.offset_ratio_threshold:
        # One-sided innovations: the mass changed, so let the gain grow.
        variance = variance + p.variance_boost * p.process_variance
        variance = variance_max if variance_max < variance else variance
        s.boosting = True
    s.variance = variance
    s.mass_rate_kg_s = (1.0 / x - mass_before) / dt_s
    return STATUS_OK


@njit(cache=True)
def _kalman_estimate(p, s, out):
    """Valid once a measurement was fused and std(m) / m = sqrt(P) / x is small."""
    x = s.inv_mass
    out.mass_kg = 1.0 / x
    out.valid = s.fused_count > 0 and math.sqrt(s.variance) / x < p.valid_rel_std
    # First order: std(m) = sqrt(P) / x^2.
    out.std_kg = math.sqrt(s.variance) / (x * x)
    out.rate_kg_s = s.mass_rate_kg_s


@njit(cache=True)
def kalman_update(est, i, velocity_m_s, has_thrust, thrust_n, altitude_m):
    """The filter alone for one period, given the period's mean vertical thrust.

    Parameters
    ----------
    velocity_m_s : float, m/s, world z
        Vertical velocity now (differenced with the previous step's).
    has_thrust : bool
        A command acted over the period (else nothing is learnt).
    thrust_n : float, N
        Mean U1 cos(phi) cos(theta) over the period.
    altitude_m : float, m, world z

    Returns
    -------
    (status, mass_kg, valid, std_kg, rate_kg_s, -1)
    """
    e = est[i]
    p, s = e.params, e.state
    status = _kalman_update(p.kalman, s.kalman, p.dt_s, velocity_m_s, has_thrust, thrust_n,
                            altitude_m)
    if status == STATUS_OK:
        _kalman_estimate(p.kalman, s.kalman, s.estimate)
    return _output(status, s.estimate, -1)


@njit(cache=True)
def _add_vertical_thrust(w, thrust_n, roll_rad, pitch_rad):
    w.vertical_sum_n += thrust_n * math.cos(roll_rad) * math.cos(pitch_rad)
    w.count += 1


@njit(cache=True)
def _take_mean(w, roll_rad, pitch_rad):
    """(has mean, mean U1 cos(phi) cos(theta), N); the unpaired commands at this attitude."""
    count = w.count
    total = w.vertical_sum_n
    if w.unpaired_count > 0:
        total += w.unpaired_sum_n * math.cos(roll_rad) * math.cos(pitch_rad)
    w.vertical_sum_n = 0.0
    w.unpaired_sum_n = 0.0
    w.count = 0
    w.unpaired_count = 0
    if count == 0:
        return False, 0.0
    return True, total / count


@njit(cache=True)
def vertical_thrust_add(windows, i, thrust_n, roll_rad, pitch_rad):
    """Add one command: U1 (N) at the ZYX roll and pitch it was applied at (rad)."""
    _add_vertical_thrust(windows[i], thrust_n, roll_rad, pitch_rad)


@njit(cache=True)
def vertical_thrust_take_mean(windows, i):
    """(has mean, mean vertical thrust N) of the commands added since the last call; resets."""
    return _take_mean(windows[i], 0.0, 0.0)


@njit(cache=True)
def estimator_add_wrench(est, i, stamp_ns, thrust_n, has_attitude, qx, qy, qz, qw):
    """Add the wrench command of one tick to the ``kalman`` period sum (``lyapunov``: no-op).

    Parameters
    ----------
    stamp_ns : int
        The command's tick, ns: at or after the previous step, after the
        previous command.
    thrust_n : float
        U1, N.
    has_attitude : bool
        The quaternion (x, y, z, w) is the odometry of the command's own tick;
        if not, the command takes the attitude of the next step.

    Returns
    -------
    int
        A status; a refused command is not added.
    """
    e = est[i]
    p, s = e.params, e.state
    if p.method != METHOD_KALMAN:
        return STATUS_OK
    w = s.thrust
    if s.has_previous_tick and stamp_ns < s.previous_tick_ns:
        return STATUS_COMMAND_BEFORE_PERIOD
    if w.count > 0 and not stamp_ns > w.last_ns:
        return STATUS_COMMAND_OUT_OF_ORDER
    if not math.isfinite(thrust_n):
        return STATUS_NON_FINITE_INPUT
    if has_attitude:
        roll, pitch, _ = quaternion_to_euler(qx, qy, qz, qw)
        _add_vertical_thrust(w, thrust_n, roll, pitch)
    else:
        w.unpaired_sum_n += thrust_n
        w.unpaired_count += 1
        w.count += 1
    w.last_ns = stamp_ns
    return STATUS_OK


@njit(cache=True)
def kalman_step(est, i, stamp_ns, altitude_m, qx, qy, qz, qw, vx, vy, vz):
    """One due tick of the ``kalman`` stage.

    Parameters
    ----------
    stamp_ns : int
        t_k, ns.
    altitude_m : float, m, world z
    qx, qy, qz, qw : float
        Attitude of odometry k (unit quaternion, ``base_link`` in ``world``).
    vx, vy, vz : float, m/s
        Its velocity in ``base_link`` (rotated here into ``world``).

    The measurement matrix is the mean of the commands added since the
    previous step (none before the first step: its commands are dropped).
    A refused step also drops them and the previous velocity, so that the
    next step learns nothing from a period it did not see whole.

    Returns
    -------
    (status, mass_kg, valid, std_kg, rate_kg_s, -1)
    """
    e = est[i]
    p, s = e.params, e.state
    w = s.thrust
    in_order = w.count == 0 or w.last_ns < stamp_ns
    roll, pitch, _ = quaternion_to_euler(qx, qy, qz, qw)
    has_mean, mean = _take_mean(w, roll, pitch)
    if not s.has_previous_tick:
        has_mean = False
    velocity = rotate_body_to_world(qx, qy, qz, qw, vx, vy, vz)[2]
    if in_order:
        status = _kalman_update(p.kalman, s.kalman, p.dt_s, velocity, has_mean, mean,
                                altitude_m)
    else:
        status = STATUS_COMMAND_NOT_BEFORE_TICK
    if status == STATUS_OK:
        _kalman_estimate(p.kalman, s.kalman, s.estimate)
    else:
        s.kalman.has_previous = False
    s.has_previous_tick = True
    s.previous_tick_ns = stamp_ns
    return _output(status, s.estimate, -1)


# -- either ----------------------------------------------------------------------
@njit(cache=True)
def estimator_step(est, i, stamp_ns, odom13, has_terms, terms_stamp_ns, z8_m_s,
                   bracket_z_m_s2):
    """One due tick of either method from a decoded odometry row; the status.

    ``odom13``: position (3,) m world, quaternion xyzw (4,), body velocity
    (3,) m/s, body rates (3,). The terms are those of :func:`lyapunov_step`
    (``kalman`` ignores them). The estimate is ``est[i].state.estimate``.
    """
    if est[i].params.method == METHOD_KALMAN:
        out = kalman_step(est, i, stamp_ns, odom13[2], odom13[3], odom13[4], odom13[5],
                          odom13[6], odom13[7], odom13[8], odom13[9])
    else:
        out = lyapunov_step(est, i, stamp_ns, odom13[2], has_terms, terms_stamp_ns, z8_m_s,
                            bracket_z_m_s2, est[i].params.lyapunov.known_mass_rate_kg_s)
    return out[0]
