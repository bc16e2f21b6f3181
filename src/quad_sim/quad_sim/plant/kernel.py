"""The plant's per-tick math, compiled: the one implementation everything flies.

:class:`quad_sim.plant.model.Plant` (so :class:`~quad_sim.plant.simulator.SimulatorCore`,
the simulator node and :class:`~quad_sim.engine.OfflineRun`), the batch engine
and the tuner all step a plant through these functions. A plant is one row
of a structured array of dtype :data:`PLANT` (a single plant holds a length-1
array); every function takes the array and the row index ``i``, so the same
code serves one vehicle called from Python and a batch looped over in
compiled code. Nothing here raises: a function that meets a non-finite value
returns a nonzero status (the ``STATUS_*`` constants).

What is integrated (paper Eq. 1-10, the full nonlinear model; see
:mod:`quad_sim.plant.dynamics` for the frames and conventions):

* translation, world ENU, Eq. (2)-(3): ``m v_dot = R e3 U1 - Kd v + F_ext - m g e3``;
* rotation, base_link FLU, Eq. (5), (8):
  ``I w_dot = M - w x (I w) + I_r (-q, p, 0)(-O1 + O2 - O3 + O4)``;
* attitude quaternion body->world ``q_dot = 1/2 q (x) (0, w)``, renormalised
  after each step;
* rotor speeds: first-order lag ``O_dot = (O_cmd - O) / tau`` (``lagged``),
  or ideal motors (the rotor speeds are the command);
* the mixer of Eq. (9) (inverse and per-rotor clip of the squared speeds to
  the rotor-speed limits), see :mod:`quad_sim.plant.mixer`;
* classic RK4 with the mass evaluated at t, t + dt/2 and t + dt, so that a
  flowing payload is integrated to 4th order;
* the payload: airdrops at once, and the exact integral of a piecewise-linear
  release rate (never below the airframe mass; the empty time in closed form);
* ground contact as an exact constraint (rest, lift-off when
  ``R33 U1 + F_ext,z > m g``, touch-down located inside the substep by an
  Illinois search, inelastic and sticky, levelled with the yaw kept);
* what differs between the vehicle the controllers know and the one that
  flies (``quad_sim.conditions``): the mixer allocates with the nominal
  coefficients (``mix_*``) while the rotors act with the true ones, a
  centre-of-mass offset turns the thrust into a roll/pitch moment, and the
  thrust coefficient may fade over the flight (battery sag);
* the measurement a state estimator would hand the controllers
  (:func:`measure`): truth plus white noise and a bias (a first-order
  Gauss-Markov process, or a random walk) per channel, a latency in whole
  ticks and optional dropouts, from a counter-based generator, so that a
  tick's noise depends only on (seed, tick) and a vehicle flies the same
  alone, in a batch or as a ROS node.
"""

from __future__ import annotations

import math

import numpy as np
from numba import config, njit

from quad_common.flow import (FLOW, cumulative_kg, table_cumulative_kg,
                              table_time_of_cumulative_s, time_of_cumulative_s)
from quad_common.kernel_math import rotate_world_to_body

#: Contact transitions one ``advance`` call logs before it returns early.
CONTACT_CAPACITY = 16
# Contact transitions one substep can make: (lift off, touch down) x 3 passes.
_CONTACTS_PER_SUBSTEP = 6


#: Vehicle and schedule constants of one plant.
PLANT_PARAMS = np.dtype([
    ('dt_s', 'f8'),                    # RK4 substep, s
    ('substeps', 'i8'),                # substeps per end_tick
    ('b', 'f8'),                       # thrust coefficient, N s^2, Eq. (6) (the true one)
    ('lb', 'f8'),                      # arm length times b, N m s^2
    ('d', 'f8'),                       # drag torque coefficient, N m s^2
    ('mix_b', 'f8'),                   # b, l b, d the mixer allocates with (the nominal
    ('mix_lb', 'f8'),                  # vehicle's: the flight controller's model)
    ('mix_d', 'f8'),
    ('com_offset', 'f8', (3,)),        # centre of mass from the rotor centre, base_link, m
    ('thrust_loss_per_s', 'f8'),       # fraction of b lost per second of flight (sag)
    ('desaturate', 'b1'),              # the mixer keeps the torques, the collective gives way
    ('speed_sq_min', 'f8'),            # rotor speed limits squared, rad^2/s^2
    ('speed_sq_max', 'f8'),
    ('rotor_inertia', 'f8'),           # I_r, kg m^2, Eq. (8)
    ('inv_inertia', 'f8', (3,)),       # 1 / (Ix, Iy, Iz), 1/(kg m^2)
    ('gyro', 'f8', (3,)),              # (Iz - Iy, Ix - Iz, Iy - Ix) of w x (I w), kg m^2
    ('linear_drag', 'f8', (3,)),       # K_dx, K_dy, K_dz, N s/m
    ('gravity', 'f8'),                 # m/s^2
    ('airframe_mass_kg', 'f8'),
    ('lagged', 'b1'),                  # first-order rotor lag (else ideal motors)
    ('inv_tau', 'f8'),                 # 1 / motor time constant, 1/s
    ('log_contacts', 'b1'),            # keep the contact log (a single plant's reports)
])

#: The evolving state of one plant and its held inputs.
PLANT_STATE = np.dtype([
    ('position', 'f8', (3,)),          # world ENU, m
    ('velocity', 'f8', (3,)),          # world ENU, m/s
    ('quaternion', 'f8', (4,)),        # body->world (x, y, z, w)
    ('body_rates', 'f8', (3,)),        # p, q, r, base_link FLU, rad/s
    ('rotor_speeds', 'f8', (4,)),      # Omega_1..4, rad/s
    ('step', 'f8', (17,)),             # an RK4 step's result, not yet taken (the five above)
    ('command', 'f8', (4,)),           # held rotor speed command (clipped), rad/s
    ('wrench', 'f8', (4,)),            # held requested wrench U1 N, U2..U4 N m
    ('speed_sq_requested', 'f8', (4,)),  # inverse mixer before the clip, rad^2/s^2
    ('achieved_wrench', 'f8', (4,)),   # Eq. (9) of the clipped command
    ('saturated', 'b1'),               # a rotor was clipped
    ('thrust_scale', 'f8'),            # b now / b at t = 0 (thrust_loss_per_s)
    ('force', 'f8', (3,)),             # held disturbance force, world ENU, N
    ('steps', 'i8'),                   # substeps integrated (time = steps * dt_s)
    ('on_ground', 'b1'),
    ('mass_kg', 'f8'),                 # total mass now
    ('payload_kg', 'f8'),              # payload now
    ('ref_time_s', 'f8'),              # the last payload event's time,
    ('ref_payload_kg', 'f8'),          # the payload then,
    ('ref_cumulative_kg', 'f8'),       # and the flow's cumulative release then
    ('empty_time_s', 'f8'),            # when the payload reached 0 (NaN: not yet)
    ('contacts', 'i8'),                # entries in the contact log
    ('contact_time_s', 'f8', (CONTACT_CAPACITY,)),
    ('contact_kind', 'i8', (CONTACT_CAPACITY,)),      # LIFTOFF or TOUCHDOWN
    ('contact_velocity', 'f8', (CONTACT_CAPACITY, 3)),  # world velocity before, m/s
])

#: Most ticks of measurement latency (the history :func:`measure` keeps).
LATENCY_CAPACITY = 32
#: Measured channels, in this order: position x, y, z (world, m), velocity x, y, z
#: (world, m/s), attitude error about x, y, z (base_link, rad), body rates p, q, r (rad/s).
SENSOR_CHANNELS = 12

#: The state estimate's error model and its memory.
SENSOR = np.dtype([
    ('enabled', 'b1'),                 # False: the measurement is the truth
    ('seed', 'i8'),                    # the noise of a tick depends on (seed, tick) only
    ('latency_ticks', 'i8'),           # the measurement of tick k is the estimate of k - L
    ('dropout_probability', 'f8'),     # per tick: the estimate is not updated (held)
    ('noise_std', 'f8', (SENSOR_CHANNELS,)),       # white noise, one sigma per sample
    ('bias_step_std', 'f8', (SENSOR_CHANNELS,)),   # bias random walk, one sigma per tick
    ('bias_decay', 'f8', (SENSOR_CHANNELS,)),      # exp(-tick / correlation time); 1: a walk
    ('biased', 'b1'),                              # some bias_step_std > 0
    ('bias', 'f8', (SENSOR_CHANNELS,)),            # the bias now
    ('draws', 'f8', (SENSOR_CHANNELS,)),           # scratch: this tick's normals
    ('history', 'f8', (LATENCY_CAPACITY, 13)),     # estimates by tick, odometry layout
])

#: One plant: parameters, state, active flow profile, the state estimate's errors.
PLANT = np.dtype([('params', PLANT_PARAMS), ('state', PLANT_STATE), ('flow', FLOW),
                  ('sensor', SENSOR)])

#: A payload or force event (kind DROP, FLOW, FORCE); ``stamp_ns`` for a batch.
EVENT = np.dtype([('stamp_ns', 'i8'), ('kind', 'i8'), ('mass_kg', 'f8'),
                  ('force_n', 'f8', (3,)), ('flow', FLOW)])

DROP, FLOW_CHANGE, FORCE = 0, 1, 2
LIFTOFF, TOUCHDOWN = 0, 1

STATUS_OK = 0
STATUS_SATURATED = 1          # end_tick / hold_command: a rotor was clipped
STATUS_LOG_FULL = 2           # advance: returned early, the contact log is full
STATUS_BAD_COMMAND = -1       # a non-finite wrench (nothing changed)
STATUS_DIVERGED = -2          # the state is no longer finite
STATUS_BAD_MASS = -3          # a drop mass is negative or not finite
STATUS_EXCEEDS_PAYLOAD = -4   # a drop is more than the payload left
STATUS_BAD_FORCE = -5         # a disturbance force is not finite
STATUS_BAD_QUATERNION = -6    # odometry: the quaternion is not a finite unit quaternion

#: Round-off allowance when a drop equals the remaining payload, kg.
DROP_TOLERANCE_KG = 1e-9
#: Largest deviation of the odometry quaternion's norm from 1 (unit_quaternion's).
UNIT_NORM_TOLERANCE = 1e-3


def records(array: np.ndarray) -> np.ndarray:
    """``array`` (of one of the dtypes above) as the kernels take it.

    With ``NUMBA_DISABLE_JIT=1`` the kernels run as Python, where a row's
    fields are attributes only of a :class:`numpy.recarray`; compiled, a plain
    array (numba types a recarray argument several times slower).
    """
    return array.view(np.recarray) if config.DISABLE_JIT else array


def new_records(dtype: np.dtype, shape=1) -> np.ndarray:
    """Zeroed records of ``dtype`` (:func:`records`)."""
    return records(np.zeros(shape, dtype))


def new_plants(n: int = 1) -> np.ndarray:
    """``n`` zeroed plant rows (no payload event yet, not empty)."""
    plants = new_records(PLANT, n)
    plants['state']['empty_time_s'] = np.nan
    plants['state']['thrust_scale'] = 1.0
    return plants


# ----------------------------------------------------------------------------
# Mixer, Eq. (9)
# ----------------------------------------------------------------------------

@njit(cache=True)
def forward_mix(b, lb, d, s1, s2, s3, s4):
    """Eq. (9): squared rotor speeds rad^2/s^2 -> (U1 N, U2, U3, U4 N m)."""
    return b * (s1 + s2 + s3 + s4), lb * (s4 - s2), lb * (s3 - s1), d * (-s1 + s2 - s3 + s4)


@njit(cache=True)
def inverse_mix(b, lb, d, u1, u2, u3, u4):
    """Inverse of Eq. (9), unclipped: wrench -> squared rotor speeds, rad^2/s^2.

    Closed form: with T = U1/b, Y = U4/d the pairs (1, 3) and (2, 4) share
    (T - Y)/2 and (T + Y)/2; U3, U2 split each pair.
    """
    t, y = u1 / b, u4 / d
    ro, pi = u2 / lb, u3 / lb
    a, c = 0.25 * (t - y), 0.25 * (t + y)
    return a - 0.5 * pi, c - 0.5 * ro, a + 0.5 * pi, c + 0.5 * ro


@njit(cache=True)
def clip_speed_sq(s, lo, hi):
    """A squared rotor speed clipped to [lo, hi] (the limits squared)."""
    return lo if s < lo else hi if s > hi else s


@njit(cache=True)
def _desaturated(s1, s2, s3, s4, lo, hi):
    """Squared speeds with the collective shifted so that the torques fit in [lo, hi].

    The collective thrust adds the same to every rotor's squared speed, so a
    common shift changes U1 only: a flight controller's mixer gives up thrust
    before attitude (PX4's desaturation). Torques wider than the range are
    centred in it and clipped by the caller.
    """
    top = max(max(s1, s2), max(s3, s4))
    bottom = min(min(s1, s2), min(s3, s4))
    if top <= hi and bottom >= lo:
        return s1, s2, s3, s4
    if top - bottom <= hi - lo:
        shift = hi - top if top > hi else lo - bottom
    else:
        shift = 0.5 * (hi + lo) - 0.5 * (top + bottom)
    return s1 + shift, s2 + shift, s3 + shift, s4 + shift


@njit(cache=True)
def hold_command(plants, i, u1, u2, u3, u4):
    """Hold a wrench (U1 N, U2..U4 N m) from now on: inverse mixer, per-rotor clip.

    Ideal motors take the command at once. Returns STATUS_SATURATED if a rotor
    was clipped, STATUS_OK, or STATUS_BAD_COMMAND (non-finite; nothing held).
    """
    if not (math.isfinite(u1) and math.isfinite(u2) and math.isfinite(u3)
            and math.isfinite(u4)):
        return STATUS_BAD_COMMAND
    p = plants[i].params
    s = plants[i].state
    s1, s2, s3, s4 = inverse_mix(p.mix_b, p.mix_lb, p.mix_d, u1, u2, u3, u4)
    lo, hi = p.speed_sq_min, p.speed_sq_max
    d1, d2, d3, d4 = s1, s2, s3, s4
    if p.desaturate:
        d1, d2, d3, d4 = _desaturated(s1, s2, s3, s4, lo, hi)
    c1, c2 = clip_speed_sq(d1, lo, hi), clip_speed_sq(d2, lo, hi)
    c3, c4 = clip_speed_sq(d3, lo, hi), clip_speed_sq(d4, lo, hi)
    s.wrench[0], s.wrench[1], s.wrench[2], s.wrench[3] = u1, u2, u3, u4
    s.speed_sq_requested[0], s.speed_sq_requested[1] = s1, s2
    s.speed_sq_requested[2], s.speed_sq_requested[3] = s3, s4
    # What the allocation achieves by the mixer's own model (the saturation report).
    a1, a2, a3, a4 = forward_mix(p.mix_b, p.mix_lb, p.mix_d, c1, c2, c3, c4)
    s.achieved_wrench[0], s.achieved_wrench[1] = a1, a2
    s.achieved_wrench[2], s.achieved_wrench[3] = a3, a4
    s.command[0], s.command[1] = math.sqrt(c1), math.sqrt(c2)
    s.command[2], s.command[3] = math.sqrt(c3), math.sqrt(c4)
    s.saturated = c1 != s1 or c2 != s2 or c3 != s3 or c4 != s4
    if not p.lagged:
        for k in range(4):
            s.rotor_speeds[k] = s.command[k]
    return STATUS_SATURATED if s.saturated else STATUS_OK


# ----------------------------------------------------------------------------
# Right-hand side and RK4
# ----------------------------------------------------------------------------

# The part of the state the right-hand side reads is a 14-tuple ``y``: velocity
# (3), quaternion (4), body rates (3), rotor speeds (4); its derivative ``k``
# has the same layout (accelerations, quaternion rates, angular accelerations,
# rotor accelerations), so an RK4 stage state is ``y + h k`` entry by entry.

@njit(cache=True)
def _rates(p, y, c1, c2, c3, c4, inv_m, fx, fy, fz, thrust_scale):
    """dy/dt of Eq. (2)-(3), (5), (8), (9) and the rotor lag; c1..c4: the rotor
    speed command rad/s, fx, fy, fz: the world force N, thrust_scale: b now / b."""
    vx, vy, vz, qx, qy, qz, qw, wp, wq, wr, o1, o2, o3, o4 = y
    s1, s2, s3, s4 = o1 * o1, o2 * o2, o3 * o3, o4 * o4
    u1, u2, u3, u4 = forward_mix(p.b * thrust_scale, p.lb * thrust_scale, p.d, s1, s2, s3, s4)
    # The thrust acts at the rotor centre, -r from the centre of mass: -r x (0, 0, U1).
    r = p.com_offset
    u2 = u2 - r[1] * u1
    u3 = u3 + r[0] * u1
    w_sum = -o1 + o2 - o3 + o4                      # Eq. (8)
    # Third column of R (body->world): Eq. (3)'s factors of U1.
    r13 = 2.0 * (qx * qz + qw * qy)
    r23 = 2.0 * (qy * qz - qw * qx)
    r33 = 1.0 - 2.0 * (qx * qx + qy * qy)
    kd, ir, inv_i, gyro = p.linear_drag, p.rotor_inertia, p.inv_inertia, p.gyro
    if p.lagged:
        inv_tau = p.inv_tau
        d1, d2, d3, d4 = (c1 - o1) * inv_tau, (c2 - o2) * inv_tau, (c3 - o3) * inv_tau, \
            (c4 - o4) * inv_tau
    else:
        d1 = d2 = d3 = d4 = 0.0     # ideal motors: the rotor speeds are the command
    return ((r13 * u1 - kd[0] * vx + fx) * inv_m,
            (r23 * u1 - kd[1] * vy + fy) * inv_m,
            (r33 * u1 - kd[2] * vz + fz) * inv_m - p.gravity,
            0.5 * (qw * wp + qy * wr - qz * wq),
            0.5 * (qw * wq + qz * wp - qx * wr),
            0.5 * (qw * wr + qx * wq - qy * wp),
            -0.5 * (qx * wp + qy * wq + qz * wr),
            (u2 - gyro[0] * wq * wr - ir * wq * w_sum) * inv_i[0],
            (u3 - gyro[1] * wp * wr + ir * wp * w_sum) * inv_i[1],
            (u4 - gyro[2] * wp * wq) * inv_i[2],
            d1, d2, d3, d4)


@njit(cache=True)
def _ahead(y, k, h):
    """The stage state y + h k."""
    return (y[0] + h * k[0], y[1] + h * k[1], y[2] + h * k[2], y[3] + h * k[3],
            y[4] + h * k[4], y[5] + h * k[5], y[6] + h * k[6], y[7] + h * k[7],
            y[8] + h * k[8], y[9] + h * k[9], y[10] + h * k[10], y[11] + h * k[11],
            y[12] + h * k[12], y[13] + h * k[13])


@njit(cache=True)
def _weighted(a, h6, e1, e2, e3, e4):
    """RK4's combination of the four stage slopes of one component."""
    return a + h6 * (e1 + 2.0 * (e2 + e3) + e4)


@njit(cache=True)
def _rk4(p, s, m0, m_half, m1, dt_s):
    """One classic RK4 step of length dt_s from the state s, mass m0 at its start,
    m_half in its middle, m1 at its end, into ``s.step``: position 3, velocity 3,
    renormalised quaternion 4, body rates 3, rotor speeds 4."""
    c1, c2, c3, c4 = s.command[0], s.command[1], s.command[2], s.command[3]
    fx, fy, fz = s.force[0], s.force[1], s.force[2]
    v, q, w, o = s.velocity, s.quaternion, s.body_rates, s.rotor_speeds
    y1 = (v[0], v[1], v[2], q[0], q[1], q[2], q[3], w[0], w[1], w[2], o[0], o[1], o[2], o[3])
    h2 = 0.5 * dt_s
    sc = s.thrust_scale
    k1 = _rates(p, y1, c1, c2, c3, c4, 1.0 / m0, fx, fy, fz, sc)
    inv_m = 1.0 / m_half
    y2 = _ahead(y1, k1, h2)
    k2 = _rates(p, y2, c1, c2, c3, c4, inv_m, fx, fy, fz, sc)
    y3 = _ahead(y1, k2, h2)
    k3 = _rates(p, y3, c1, c2, c3, c4, inv_m, fx, fy, fz, sc)
    y4 = _ahead(y1, k3, dt_s)
    k4 = _rates(p, y4, c1, c2, c3, c4, 1.0 / m1, fx, fy, fz, sc)
    h6 = dt_s / 6.0
    x = s.step
    for j in range(3):           # the position's slope at each stage is its velocity
        x[j] = _weighted(s.position[j], h6, y1[j], y2[j], y3[j], y4[j])
    for j in range(14):
        x[3 + j] = _weighted(y1[j], h6, k1[j], k2[j], k3[j], k4[j])
    n = 1.0 / math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
    for j in range(6, 10):
        x[j] *= n


@njit(cache=True)
def _store(s):
    """Take the step _rk4 made."""
    x = s.step
    for k in range(3):
        s.position[k] = x[k]
        s.velocity[k] = x[3 + k]
        s.body_rates[k] = x[10 + k]
    for k in range(4):
        s.quaternion[k] = x[6 + k]
        s.rotor_speeds[k] = x[13 + k]


@njit(cache=True)
def derivative(plants, i, out):
    """dx/dt of the current state into ``out`` (17: the layout of ``state.step``).

    With the held command and force and the mass now; all zeros while resting
    on the ground (unless the lift-off condition already holds).
    """
    s = plants[i].state
    if s.on_ground and not _lift_off_holds(plants[i].params, s, s.mass_kg):
        out[:] = 0.0
        return STATUS_OK
    v, q, w, o = s.velocity, s.quaternion, s.body_rates, s.rotor_speeds
    r = _rates(plants[i].params, (v[0], v[1], v[2], q[0], q[1], q[2], q[3], w[0], w[1], w[2],
                                  o[0], o[1], o[2], o[3]),
               s.command[0], s.command[1], s.command[2], s.command[3], 1.0 / s.mass_kg,
               s.force[0], s.force[1], s.force[2], s.thrust_scale)
    for k in range(3):
        out[k] = s.velocity[k]
    for k in range(14):
        out[3 + k] = r[k]
    return STATUS_OK


@njit(cache=True)
def fly_free(plants, i, n_steps):
    """``n_steps`` RK4 substeps of ``dt_s`` with the held inputs and the mass now;
    no ground contact, no clock (the bare integrator of :mod:`quad_sim.plant.dynamics`)."""
    p = plants[i].params
    s = plants[i].state
    m = s.mass_kg
    for _ in range(n_steps):
        _rk4(p, s, m, m, m, p.dt_s)
        _store(s)
    return STATUS_OK if _finite(s) else STATUS_DIVERGED


# ----------------------------------------------------------------------------
# Payload: the exact flow integral, drops
# ----------------------------------------------------------------------------

@njit(cache=True)
def _payload_at(s, f, time_s):
    """Payload at ``time_s`` (not before the last payload event), kg."""
    if f.points == 0:
        return s.ref_payload_kg
    left = s.ref_payload_kg - (cumulative_kg(f, time_s) - s.ref_cumulative_kg)
    return left if left > 0.0 else 0.0


@njit(cache=True)
def _mass_at(p, s, f, time_s):
    """Total mass at ``time_s``, kg."""
    return p.airframe_mass_kg + _payload_at(s, f, time_s)


@njit(cache=True)
def _rebase(s, f, payload_kg, time_s):
    """A payload event at ``time_s``: the payload from then on is ``payload_kg``
    less what the flow releases after it."""
    s.ref_time_s = time_s
    s.ref_payload_kg = payload_kg
    s.ref_cumulative_kg = 0.0 if f.points == 0 else cumulative_kg(f, time_s)


@njit(cache=True)
def _update_mass(p, s, f):
    """Payload and mass of the current time; the exact time the tank ran empty."""
    t = s.steps * p.dt_s
    s.payload_kg = _payload_at(s, f, t)
    s.mass_kg = p.airframe_mass_kg + s.payload_kg
    if s.payload_kg <= 0.0 and math.isnan(s.empty_time_s):
        if f.points == 0:
            s.empty_time_s = t
        else:
            t_empty = time_of_cumulative_s(f, s.ref_cumulative_kg + s.ref_payload_kg)
            s.empty_time_s = min(max(t_empty, s.ref_time_s), t)


@njit(cache=True)
def update_mass(plants, i):
    """Bring the row's payload and mass to its clock (after building or editing it)."""
    _update_mass(plants[i].params, plants[i].state, plants[i].flow)


@njit(cache=True)
def apply_event(plants, i, events, j):
    """Apply ``events[j]`` (an array of :data:`EVENT`) now: a drop, a new flow
    profile (0 points stops the flow) or a disturbance force.

    Returns STATUS_OK, or why it was refused (nothing changes):
    STATUS_BAD_MASS, STATUS_EXCEEDS_PAYLOAD, STATUS_BAD_FORCE.
    """
    p = plants[i].params
    s = plants[i].state
    f = plants[i].flow
    e = events[j]
    t = s.steps * p.dt_s
    if e.kind == DROP:
        m = e.mass_kg
        if not math.isfinite(m) or m < 0:
            return STATUS_BAD_MASS
        left = s.payload_kg
        if m > left + DROP_TOLERANCE_KG:
            return STATUS_EXCEEDS_PAYLOAD
        new = left - m
        _rebase(s, f, new if new > 0.0 else 0.0, t)
    elif e.kind == FLOW_CHANGE:
        left = s.payload_kg
        f.points = e.flow.points
        f.start_s = e.flow.start_s
        for k in range(e.flow.points):
            f.times_s[k] = e.flow.times_s[k]
            f.rates_kg_s[k] = e.flow.rates_kg_s[k]
            f.slopes_kg_s2[k] = e.flow.slopes_kg_s2[k]
            f.cumulative_kg[k] = e.flow.cumulative_kg[k]
        _rebase(s, f, left, t)
    else:
        fx, fy, fz = e.force_n[0], e.force_n[1], e.force_n[2]
        if not (math.isfinite(fx) and math.isfinite(fy) and math.isfinite(fz)):
            return STATUS_BAD_FORCE
        s.force[0], s.force[1], s.force[2] = fx, fy, fz
    _update_mass(p, s, f)
    return STATUS_OK


@njit(cache=True)
def apply_due_events(plants, i, events, cursor, now_ns):
    """Apply ``events[cursor:]`` stamped at or before ``now_ns`` (they are in the order
    they apply); refused ones are skipped, as the simulator rejects them. The new cursor."""
    while cursor < events.shape[0] and events[cursor].stamp_ns <= now_ns:
        apply_event(plants, i, events, cursor)
        cursor += 1
    return cursor


# ----------------------------------------------------------------------------
# Ground contact and the substep
# ----------------------------------------------------------------------------

@njit(cache=True)
def _finite(s):
    total = 0.0
    for k in range(3):
        total += s.position[k] + s.velocity[k] + s.body_rates[k]
    for k in range(4):
        total += s.quaternion[k] + s.rotor_speeds[k]
    return math.isfinite(total)


@njit(cache=True)
def _flight_step(p, s, f, t_s, dt_s):
    """One RK4 flight step of dt_s from t_s with the mass of the payload model, into
    ``s.step``; its z."""
    if f.points == 0:
        m0 = _mass_at(p, s, f, t_s)
        _rk4(p, s, m0, m0, m0, dt_s)
    else:
        _rk4(p, s, _mass_at(p, s, f, t_s), _mass_at(p, s, f, t_s + 0.5 * dt_s),
             _mass_at(p, s, f, t_s + dt_s), dt_s)
    return s.step[2]


@njit(cache=True)
def _lift_off_holds(p, s, mass_kg):
    """R33 U1 + F_ext,z > m g (strictly), U1 of the rotor speeds."""
    w1, w2, w3, w4 = s.rotor_speeds[0], s.rotor_speeds[1], s.rotor_speeds[2], s.rotor_speeds[3]
    thrust = p.b * s.thrust_scale * (w1 * w1 + w2 * w2 + w3 * w3 + w4 * w4)
    qx, qy = s.quaternion[0], s.quaternion[1]
    r33 = 1.0 - 2.0 * (qx * qx + qy * qy)
    return r33 * thrust + s.force[2] > mass_kg * p.gravity


@njit(cache=True)
def _rest(p, s, dt_s):
    """Resting for dt_s: only lagged rotor speeds evolve, by the polynomial RK4 makes
    of the linear lag (so the same values as in flight)."""
    if not p.lagged:
        return
    z = dt_s * p.inv_tau
    gain = 1.0 - z + z * z / 2.0 - math.pow(z, 3.0) / 6.0 + math.pow(z, 4.0) / 24.0
    for k in range(4):
        s.rotor_speeds[k] = s.command[k] + (s.rotor_speeds[k] - s.command[k]) * gain


@njit(cache=True)
def _locate_touchdown(p, s, f, t_s, dt_s, z_end):
    """Step length in (0, dt_s] at which z crosses 0 (Illinois search on the RK4
    step length); the step to there is left in ``s.step``."""
    a, fa = 0.0, s.position[2]
    b, fb = dt_s, z_end
    c = dt_s
    side = 0
    for _ in range(60):
        c = (a * fb - b * fa) / (fb - fa)
        if not (a < c and c < b):
            c = 0.5 * (a + b)
        fc = _flight_step(p, s, f, t_s, c)
        if fc == 0.0 or (b - a) <= 1e-13 * dt_s or abs(fc) < 1e-14:
            break
        if fc > 0.0:
            a, fa = c, fc
            if side == 1:
                fb *= 0.5
            side = 1
        else:
            b, fb = c, fc
            if side == -1:
                fa *= 0.5
            side = -1
    return c


@njit(cache=True)
def _log_contact(p, s, time_s, kind, vx, vy, vz):
    if not p.log_contacts:
        return
    k = s.contacts
    s.contact_time_s[k] = time_s
    s.contact_kind[k] = kind
    s.contact_velocity[k, 0], s.contact_velocity[k, 1], s.contact_velocity[k, 2] = vx, vy, vz
    s.contacts = k + 1


@njit(cache=True)
def _touch_down(s):
    """Perfectly inelastic, sticky contact: z = 0, at rest, level on the gear, yaw kept."""
    qx, qy, qz, qw = s.quaternion[0], s.quaternion[1], s.quaternion[2], s.quaternion[3]
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    s.position[2] = 0.0
    for k in range(3):
        s.velocity[k] = 0.0
        s.body_rates[k] = 0.0
    s.quaternion[0] = 0.0
    s.quaternion[1] = 0.0
    s.quaternion[2] = math.sin(0.5 * yaw)
    s.quaternion[3] = math.cos(0.5 * yaw)
    s.on_ground = True


@njit(cache=True)
def _substep(p, s, f):
    """One physics substep: rest, fly, touch down, lift off."""
    dt = p.dt_s
    t = s.steps * dt
    t_end = t + dt
    remaining = dt
    # At most: (rest | fly) -> touch down -> (rest | lift off and fly).
    for _ in range(3):
        if s.on_ground:
            if _lift_off_holds(p, s, _mass_at(p, s, f, t)):
                s.on_ground = False
                _log_contact(p, s, t, LIFTOFF, 0.0, 0.0, 0.0)
            else:
                _rest(p, s, remaining)
                return
        z_end = _flight_step(p, s, f, t, remaining)
        if z_end >= 0.0:
            _store(s)
            return
        tau = 0.0                        # touches down where it is
        if s.position[2] > 0.0:
            tau = _locate_touchdown(p, s, f, t, remaining, z_end)
            _store(s)
        _log_contact(p, s, t + tau, TOUCHDOWN, s.velocity[0], s.velocity[1], s.velocity[2])
        _touch_down(s)
        t = t + tau
        remaining = t_end - t
        if remaining <= 0.0:
            return
    # Unreachable in practice (each pass returns or touches down once with zero
    # velocity); stay at rest for safety.
    _rest(p, s, remaining)


@njit(cache=True)
def advance(plants, i, n_steps):
    """Integrate ``n_steps`` substeps of ``dt_s`` (the clock counts them).

    Returns STATUS_OK, STATUS_LOG_FULL (returned early to have the contact log
    read: ``state.steps`` says how far it got) or STATUS_DIVERGED.
    """
    p = plants[i].params
    s = plants[i].state
    f = plants[i].flow
    for _ in range(n_steps):
        if p.log_contacts and s.contacts > CONTACT_CAPACITY - _CONTACTS_PER_SUBSTEP:
            return STATUS_LOG_FULL
        # Held over the substep; exactly 1.0 without sag.
        s.thrust_scale = max(1.0 - p.thrust_loss_per_s * (s.steps * p.dt_s), 0.0)
        _substep(p, s, f)
        s.steps += 1
        _update_mass(p, s, f)
    return STATUS_OK if _finite(s) else STATUS_DIVERGED


@njit(cache=True)
def end_tick(plants, i, u1, u2, u3, u4):
    """Hold the wrench (U1 N, U2..U4 N m) and integrate ``substeps`` substeps.

    Returns STATUS_OK or STATUS_SATURATED (the held command clipped a rotor),
    STATUS_BAD_COMMAND (nothing done), STATUS_LOG_FULL or STATUS_DIVERGED.
    """
    held = hold_command(plants, i, u1, u2, u3, u4)
    if held < 0:
        return held
    status = advance(plants, i, plants[i].params.substeps)
    return held if status == STATUS_OK else status


# ----------------------------------------------------------------------------
# Odometry as a node decodes it
# ----------------------------------------------------------------------------

@njit(cache=True)
def odometry(plants, i, out13):
    """The decoded odometry now into ``out13``: position (3) m, unit quaternion xyzw
    (4), body-frame velocity (3) m/s, body rates (3) rad/s.

    The quaternion normalised as ``quad_common.rotations.unit_quaternion``
    does, the world velocity rotated by the raw quaternion. Returns
    STATUS_BAD_QUATERNION (``out13`` untouched) where the node's decoding
    would refuse the message.
    """
    s = plants[i].state
    x, y, z, w = s.quaternion[0], s.quaternion[1], s.quaternion[2], s.quaternion[3]
    if _decoded_quaternion(x, y, z, w, out13) != STATUS_OK:
        return STATUS_BAD_QUATERNION
    for k in range(3):
        out13[k] = s.position[k]
        out13[10 + k] = s.body_rates[k]
    out13[7], out13[8], out13[9] = rotate_world_to_body(x, y, z, w, s.velocity[0],
                                                        s.velocity[1], s.velocity[2])
    return STATUS_OK


@njit(cache=True)
def _decoded_quaternion(x, y, z, w, out13):
    """``out13[3:7]``: (x, y, z, w) normalised as ``quad_common.rotations.unit_quaternion``
    does; STATUS_BAD_QUATERNION (nothing written) where that decoding would refuse it."""
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z) and math.isfinite(w)):
        return STATUS_BAD_QUATERNION
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not abs(norm - 1.0) <= UNIT_NORM_TOLERANCE:
        return STATUS_BAD_QUATERNION
    out13[3], out13[4], out13[5], out13[6] = x / norm, y / norm, z / norm, w / norm
    return STATUS_OK


# ----------------------------------------------------------------------------
# The measurement: the truth as a state estimator would hand it over
# ----------------------------------------------------------------------------

# A counter-based generator: a tick's draws are a hash of (seed, tick, slot), so
# they do not depend on what was drawn before, on the batch a vehicle flies in or
# on the process. 32-bit arithmetic split so that every product stays below
# 2^49: the same integers compiled, in plain Python and in numpy int64.
_MASK32 = 0xFFFFFFFF
_DROPOUT_SLOT = 2 * SENSOR_CHANNELS          # after the white and the bias uniforms


@njit(cache=True)
def _mul32(x, m):
    """(x m) mod 2^32 for x, m < 2^32, without an intermediate above 2^49."""
    return ((x & 0xFFFF) * m + ((((x >> 16) * m) & 0xFFFF) << 16)) & _MASK32


@njit(cache=True)
def _hash32(x):
    """A 32-bit integer hash (xor-shift-multiply, 'lowbias32' constants)."""
    x ^= x >> 16
    x = _mul32(x, 0x7FEB352D)
    x ^= x >> 15
    x = _mul32(x, 0x846CA68B)
    x ^= x >> 16
    return x


@njit(cache=True)
def _tick_key(seed, tick):
    """The generator's key of one tick: every draw of the tick derives from it."""
    return _hash32(_hash32(seed & _MASK32) ^ (tick & _MASK32))


@njit(cache=True)
def _uniform(key, slot):
    """A uniform in (0, 1) with 53 random bits, a function of (key, slot) only."""
    a = _hash32(key ^ slot)
    b = _hash32(a ^ 0x68E31DA4)
    return ((a >> 5) * 67108864.0 + (b >> 6) + 0.5) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def _normal_pair(key, pair):
    """Two independent standard normals (Box-Muller on uniforms 2 pair, 2 pair + 1)."""
    radius = math.sqrt(-2.0 * math.log(_uniform(key, 2 * pair)))
    angle = 2.0 * math.pi * _uniform(key, 2 * pair + 1)
    return radius * math.cos(angle), radius * math.sin(angle)


@njit(cache=True)
def normal_draw(seed, tick, k):
    """The k-th standard normal of a tick (for the tests of the generator's statistics)."""
    first, second = _normal_pair(_tick_key(seed, tick), k // 2)
    return first if k % 2 == 0 else second


@njit(cache=True)
def _draw(m, key, first_pair, pairs):
    """``pairs`` pairs of normals from pair ``first_pair`` on, into ``m.draws``."""
    for j in range(pairs):
        a, b = _normal_pair(key, first_pair + j)
        m.draws[2 * j] = a
        m.draws[2 * j + 1] = b


@njit(cache=True)
def _estimate(s, m, key, h):
    """The estimate of this tick into ``h`` (odometry layout): the truth with this
    tick's white noise and the bias; the bias then walks one step."""
    n, b, w = m.noise_std, m.bias, m.draws
    _draw(m, key, 0, SENSOR_CHANNELS // 2)
    ex = n[6] * w[6] + b[6]
    ey = n[7] * w[7] + b[7]
    ez = n[8] * w[8] + b[8]
    for k in range(3):
        h[k] = s.position[k] + (n[k] * w[k] + b[k])
        h[10 + k] = s.body_rates[k] + (n[9 + k] * w[9 + k] + b[9 + k])
    vx = s.velocity[0] + (n[3] * w[3] + b[3])
    vy = s.velocity[1] + (n[4] * w[4] + b[4])
    vz = s.velocity[2] + (n[5] * w[5] + b[5])
    # The attitude error is a small rotation in base_link: q (x) exp(e / 2).
    angle = math.sqrt(ex * ex + ey * ey + ez * ez)
    x, y, z, q4 = s.quaternion[0], s.quaternion[1], s.quaternion[2], s.quaternion[3]
    if angle > 0.0:
        half = 0.5 * angle
        k = math.sin(half) / angle
        dx, dy, dz, dw = ex * k, ey * k, ez * k, math.cos(half)
        x, y, z, q4 = (q4 * dx + x * dw + y * dz - z * dy,
                       q4 * dy - x * dz + y * dw + z * dx,
                       q4 * dz + x * dy - y * dx + z * dw,
                       q4 * dw - x * dx - y * dy - z * dz)
    norm = math.sqrt(x * x + y * y + z * z + q4 * q4)
    x, y, z, q4 = x / norm, y / norm, z / norm, q4 / norm
    h[3], h[4], h[5], h[6] = x, y, z, q4
    # The velocity error is in world axes (a GNSS velocity), seen through the
    # estimated attitude as the odometry's base_link twist.
    h[7], h[8], h[9] = rotate_world_to_body(x, y, z, q4, vx, vy, vz)
    if m.biased:                # first-order Gauss-Markov (a random walk at decay 1)
        _draw(m, key, SENSOR_CHANNELS // 2, SENSOR_CHANNELS // 2)
        for k in range(SENSOR_CHANNELS):
            b[k] = m.bias_decay[k] * b[k] + m.bias_step_std[k] * w[k]


@njit(cache=True)
def measure(plants, i, tick, out13):
    """The measured odometry of ``tick`` into ``out13`` (the :func:`odometry` layout).

    Without a sensor model (``sensor.enabled`` False) it is :func:`odometry`:
    the truth. With one, the estimate of tick ``tick - latency_ticks`` (tick 0's
    before that): truth plus white noise plus a bias per channel that walks
    (``b = decay b + step n``, a first-order Gauss-Markov process);
    on a dropout tick the estimate is the previous one, not updated. Call it
    once per tick, in tick order: the bias walks and the history fills one
    tick per call. The quaternion is normalised as the node's decoding does
    (so the offline engine flies what a node decodes from the message).
    Returns STATUS_OK or :func:`odometry`'s STATUS_BAD_QUATERNION.
    """
    m = plants[i].sensor
    if not m.enabled:
        return odometry(plants, i, out13)
    s = plants[i].state
    q = s.quaternion
    if not (math.isfinite(q[0]) and math.isfinite(q[1]) and math.isfinite(q[2])
            and math.isfinite(q[3])):
        return STATUS_BAD_QUATERNION
    h = m.history[tick % LATENCY_CAPACITY]
    key = _tick_key(m.seed, tick)
    if tick > 0 and m.dropout_probability > 0.0 and \
            _uniform(key, _DROPOUT_SLOT) < m.dropout_probability:
        h[:] = m.history[(tick - 1) % LATENCY_CAPACITY]
    else:
        _estimate(s, m, key, h)
    source = m.history[delivered_slot(m.latency_ticks, tick)]
    if _decoded_quaternion(source[3], source[4], source[5], source[6], out13) != STATUS_OK:
        return STATUS_BAD_QUATERNION
    for k in (0, 1, 2, 7, 8, 9, 10, 11, 12):
        out13[k] = source[k]
    return STATUS_OK


@njit(cache=True)
def delivered_slot(latency_ticks, tick):
    """The history row :func:`measure` hands over at ``tick``: the estimate of tick
    ``tick - latency_ticks`` (tick 0's before that)."""
    return max(tick - latency_ticks, 0) % LATENCY_CAPACITY


_warm = False


def warm_up() -> None:
    """Load (or compile) every kernel a plant calls from Python, once per process.

    A node pays this when it builds its plant, before its first deadline.
    """
    global _warm
    if _warm:
        return
    plants = new_plants(1)
    p, s = plants['params'], plants['state']
    p['dt_s'], p['substeps'], p['b'], p['lb'], p['d'] = 1e-3, 2, 1.0, 1.0, 1.0
    p['mix_b'], p['mix_lb'], p['mix_d'] = 1.0, 1.0, 1.0
    p['speed_sq_max'], p['inv_inertia'], p['gravity'] = 1.0, 1.0, 9.81
    p['airframe_mass_kg'], p['lagged'], p['inv_tau'], p['log_contacts'] = 1.0, True, 10.0, True
    s['position'], s['quaternion'] = (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0)
    update_mass(plants, 0)
    events = new_records(EVENT, 1)
    apply_event(plants, 0, events, 0)
    apply_due_events(plants, 0, events, 0, 0)
    hold_command(plants, 0, 1.0, 0.0, 0.0, 0.0)
    end_tick(plants, 0, 1.0, 0.0, 0.0, 0.0)
    advance(plants, 0, 1)
    fly_free(plants, 0, 1)
    derivative(plants, 0, np.empty(17))
    odometry(plants, 0, np.empty(13))
    measure(plants, 0, 0, np.empty(13))
    plants['sensor']['enabled'] = True
    plants['sensor']['noise_std'] = 1e-3
    plants['sensor']['bias_step_std'] = 1e-6
    plants['sensor']['bias_decay'] = 1.0
    plants['sensor']['biased'] = True
    plants['sensor']['dropout_probability'] = 0.5
    measure(plants, 0, 1, np.empty(13))
    delivered_slot(3, 1)
    normal_draw(1, 0, 0)
    flows = new_records(FLOW, 1)
    table_cumulative_kg(flows, 0, 0.0)
    table_time_of_cumulative_s(flows, 0, 0.0)
    forward_mix(1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0)
    inverse_mix(1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0)
    clip_speed_sq(0.0, 0.0, 1.0)
    _warm = True
