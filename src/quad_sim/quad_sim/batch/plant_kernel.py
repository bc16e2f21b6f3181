"""Compiled :class:`quad_sim.simulator.SimulatorCore` (float for float).

One vehicle's plant is three arrays made by :func:`pack_plant` and its
queued events three more made by :func:`pack_events` (a
:class:`~quad_sim.plant.Plant` flown without a core: :func:`pack_bare_plant`,
and :func:`end_tick` alone). Per tick the engine calls, like
:meth:`quad_sim.engine.OfflineRun.run` does on the core:

1. :func:`begin_tick`: apply the events due at t_k (drops, flow profiles,
   disturbance forces, in the queue's order; refused ones are counted);
2. :func:`odometry`: the decoded odometry of t_k
   (:func:`quad_sim.engine.odometry_of`);
3. :func:`end_tick`: hold the wrench command (mixer clip) and integrate
   ``physics_substeps`` RK4 substeps with variable mass and ground contact;
   it says whether the mixer clipped a rotor.

Ideal motors (``motor_time_constant_s == 0``): the rotor speeds are the
held command. First-order rotor lag: the rotor speeds are states chasing
the command, held apart in ``state[S_COMMAND]``; they evolve in flight
and while resting on the ground. ``params[P_LAGGED]`` chooses per vehicle;
the two models are compiled apart, so the ideal path runs no lag code.

The trajectory rows read the plant's 17 values as ``state[PLANT_STATE]``
(within it, :mod:`quad_sim.dynamics`' POSITION, VELOCITY, ... slices) and
the true mass with :func:`true_mass`.

Every step function repeats the Python code's float operations in its order
(:mod:`quad_sim.dynamics` ``step_ideal_motors`` and ``step``,
:mod:`quad_sim.plant`, :mod:`quad_sim.payload`, :mod:`quad_sim.mixer`,
:mod:`quad_common.rotations`), so the results are equal, not close.

Not mirrored, because nothing downstream of the offline engine reads them:
contact-event reports (impact velocities), the payload-empty time and the
``publish_truth`` flag of :class:`~quad_sim.simulator.TickOutput`.
"""

from __future__ import annotations

import inspect
import math

import numpy as np
from numba import njit, types
from numba.extending import overload

from quad_common.kernel_math import rotate_world_to_body
from quad_common.rotations import unit_quaternion

from quad_sim.dynamics import STATE_SIZE
from quad_sim.payload import DROP_TOLERANCE_KG, FlowProfile, FlowProfileError
from quad_sim.simulator import DisturbanceForce, PayloadDrop, PayloadFlow

# -- params: float64 vehicle / schedule constants ---------------------------
P_DT = 0                 # physics substep, s
P_SUBSTEPS = 1           # RK4 substeps per tick (a whole number)
P_MIX_B = 2              # mixer: thrust coefficient b, N s^2
P_MIX_LB = 3             # mixer: l b, N m s^2
P_MIX_D = 4              # mixer: drag torque coefficient d, N m s^2
P_SQ_MIN = 5             # (rotor speed min)^2, rad^2/s^2
P_SQ_MAX = 6             # (rotor speed max)^2, rad^2/s^2
P_B = 7                  # dynamics: b, N s^2 (also the lift-off test's)
P_LB = 8                 # dynamics: l b, N m s^2
P_D = 9                  # dynamics: d, N m s^2
P_IR = 10                # rotor inertia I_r, kg m^2
P_INV_IX = 11            # 1 / Ix, 1/(kg m^2)
P_INV_IY = 12
P_INV_IZ = 13
P_C_P = 14               # Iz - Iy, kg m^2 (w x I w factors)
P_C_Q = 15               # Ix - Iz
P_C_R = 16               # Iy - Ix
P_KDX = 17               # linear drag, N s/m
P_KDY = 18
P_KDZ = 19
P_G = 20                 # gravity, m/s^2 (also the lift-off test's)
P_AIRFRAME_KG = 21       # mass with no payload, kg
P_LAGGED = 22            # 1.0: first-order rotor lag, 0.0: ideal motors
P_INV_TAU = 23           # 1 / motor time constant, 1/s (0.0 for ideal motors)
PARAMS_SIZE = 24

# -- state: float64, the plant's 17 values then its held inputs and payload --
#: The plant's (17,) state, layout of :mod:`quad_sim.dynamics`: position (3) m
#: and velocity (3) m/s in world, quaternion xyzw (4), body rates (3) rad/s,
#: rotor speeds (4) rad/s (equal to the held command with ideal motors,
#: lagging behind it with ``motor_time_constant_s > 0``).
PLANT_STATE = slice(0, STATE_SIZE)
S_FORCE = 17             # disturbance force (3), world, N
S_REF_PAYLOAD = 20       # payload at the last payload event, kg
S_REF_CUM = 21           # the flow's cumulative release at that event, kg
S_FLOW_START = 22        # active flow profile's start time, s
S_COMMAND = 23           # held rotor speed command (4), rad/s (Plant.rotor_speed_command_rad_s)
S_FLOW = 27              # active profile, capacity C points: times from start (C) s,
#                          rates (C) kg/s, slopes (C) kg/s^2, cumulative release (C) kg
STATE_FIXED_SIZE = S_FLOW
# No payload clock: PayloadModel's is advanced to steps * dt, the plant's (I_STEPS).

# -- istate: int64 -----------------------------------------------------------
I_STEPS = 0              # substeps integrated (time = steps * dt)
I_ON_GROUND = 1          # 1 while resting on the ground
I_FLOW_POINTS = 2        # points of the active flow profile, 0: no flow
I_EVENT_CURSOR = 3       # index of the next event to apply
I_REJECTED = 4           # events refused (SimulatorCore's TickOutput.rejected)
ISTATE_SIZE = 5

# -- events: kind codes and the columns of values -----------------------------
DROP = 0                 # values[0]: mass, kg
FLOW = 1                 # values[0]: start time s, [1]: points n (0: an invalid
#                          profile), then from E_FLOW with capacity C per column
#                          block: times (C), rates (C), slopes (C), cumulative (C)
FORCE = 2                # values[0:3]: force, world, N
E_FLOW_START = 0
E_FLOW_POINTS = 1
E_FLOW = 2

#: The tolerance on the odometry quaternion's norm odometry_of decodes with.
_UNIT_NORM_TOLERANCE = inspect.signature(unit_quaternion).parameters['tolerance'].default


# ----------------------------------------------------------------------------
# Packing (Python)
# ----------------------------------------------------------------------------

def _profile_of(event: PayloadFlow):
    """The FlowProfile ``Plant.set_flow`` builds for the event, None if it is refused."""
    try:
        return FlowProfile(event.start_ns * 1e-9, event.profile)
    except FlowProfileError:
        return None


def _flow_points_needed(core) -> int:
    """Most points among the core's active and queued valid flow profiles."""
    counts = [len(profile.points) for profile in
              [core.plant.flow] + [_profile_of(e) for _, e in core.events.pending()
                                   if isinstance(e, PayloadFlow)]
              if profile is not None]
    return max(counts, default=0)


def _write_profile(row: np.ndarray, profile: FlowProfile, capacity: int) -> None:
    # The profile's own segment tables: the floats its cumulative_kg uses.
    n = len(profile.points)
    for block, column in enumerate((profile._taus, profile._rates, profile._slopes,
                                    profile._cum)):
        row[block * capacity:block * capacity + n] = column


def pack_plant(core, flow_points=None):
    """(params, state, istate) of a :class:`~quad_sim.simulator.SimulatorCore`.

    Parameters
    ----------
    core : SimulatorCore
        Ideal motors (``motor_time_constant_s == 0``) or first-order rotor lag.
    flow_points : int or None
        Capacity for a flow profile's points (one size for a batch); default:
        the most points among the core's active and queued flows.

    Returns
    -------
    params : (PARAMS_SIZE,) float64
    state : (STATE_FIXED_SIZE + 4 * flow_points,) float64
    istate : (ISTATE_SIZE,) int64
        Layouts: the ``P_*``, ``S_*`` / slices and ``I_*`` constants.
    """
    capacity = _flow_points_needed(core) if flow_points is None else int(flow_points)
    return pack_bare_plant(core.plant, core.schedule.physics_substeps, capacity)


def pack_bare_plant(plant, substeps, flow_points=None):
    """(params, state, istate) of a :class:`~quad_sim.plant.Plant` flown without a core.

    For a plant stepped directly (no event queue; e.g. built with an
    explicit airborne ``state=``): :func:`end_tick` then does what
    ``plant.set_command(wrench)`` followed by ``plant.advance_steps(substeps)``
    does.

    Parameters
    ----------
    plant : Plant
        Ideal motors or first-order rotor lag.
    substeps : int
        RK4 substeps per :func:`end_tick` (>= 1).
    flow_points : int or None
        Capacity for a flow profile's points; default: the active flow's.

    Returns
    -------
    As :func:`pack_plant`.
    """
    if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
        raise ValueError(f'substeps must be a whole number >= 1, got {substeps!r}')
    flow = plant.flow
    if flow_points is not None:
        capacity = int(flow_points)
    else:
        capacity = 0 if flow is None else len(flow.points)
    mixer, dyn, payload = plant.mixer, plant._params, plant._payload
    ix, iy, iz = dyn.inertia_kg_m2
    kdx, kdy, kdz = dyn.linear_drag_n_s_m

    params = np.zeros(PARAMS_SIZE)
    params[P_DT] = plant.physics_dt_s
    params[P_SUBSTEPS] = substeps
    params[P_MIX_B], params[P_MIX_LB], params[P_MIX_D] = mixer._b, mixer._lb, mixer._d
    params[P_SQ_MIN], params[P_SQ_MAX] = mixer._sq_min, mixer._sq_max
    # The constants dynamics._build_scalar_model derives, by the same expressions.
    params[P_B] = dyn.thrust_coeff_n_s2
    params[P_LB] = dyn.arm_length_m * dyn.thrust_coeff_n_s2
    params[P_D] = dyn.drag_torque_coeff_n_m_s2
    params[P_IR] = dyn.rotor_inertia_kg_m2
    params[P_INV_IX], params[P_INV_IY], params[P_INV_IZ] = 1.0 / ix, 1.0 / iy, 1.0 / iz
    params[P_C_P], params[P_C_Q], params[P_C_R] = iz - iy, ix - iz, iy - ix
    params[P_KDX], params[P_KDY], params[P_KDZ] = kdx, kdy, kdz
    params[P_G] = dyn.gravity_m_s2
    params[P_AIRFRAME_KG] = payload.airframe_mass_kg
    # Plant's 1 / tau, the one dynamics._build_scalar_model computes too.
    params[P_LAGGED], params[P_INV_TAU] = float(plant._lagged), plant._inv_tau

    state = np.zeros(STATE_FIXED_SIZE + 4 * capacity)
    state[PLANT_STATE] = plant.state_values
    state[S_FORCE:S_FORCE + 3] = plant.disturbance_force_n
    state[S_REF_PAYLOAD] = payload._ref_payload_kg
    state[S_REF_CUM] = payload._ref_cum_kg
    state[S_COMMAND:S_COMMAND + 4] = plant.rotor_speed_command_rad_s
    istate = np.zeros(ISTATE_SIZE, dtype=np.int64)
    istate[I_STEPS] = plant.step_count
    istate[I_ON_GROUND] = plant.on_ground
    if flow is not None:
        if len(flow.points) > capacity:
            raise ValueError(f'the active flow has {len(flow.points)} points, '
                             f'more than flow_points = {capacity}')
        state[S_FLOW_START] = flow.start_time_s
        _write_profile(state[S_FLOW:], flow, capacity)
        istate[I_FLOW_POINTS] = len(flow.points)
    return params, state, istate


def pack_events(core, flow_points=None):
    """(stamp_ns, kind, values) of the core's queued events, in the order it applies them.

    Parameters
    ----------
    core : SimulatorCore
    flow_points : int or None
        Capacity for a profile's points (default: the most among the queued
        flows). A profile ``FlowProfile`` refuses is packed with 0 points.

    Returns
    -------
    stamp_ns : (N,) int64
        Due time of each event (the first tick at or after it applies it).
    kind : (N,) int64
        DROP, FLOW or FORCE.
    values : (N, max(3, E_FLOW + 4 * flow_points)) float64
        Columns per kind: see the DROP / FLOW / FORCE constants.
    """
    capacity = _flow_points_needed(core) if flow_points is None else int(flow_points)
    pending = core.events.pending()
    stamp_ns = np.zeros(len(pending), dtype=np.int64)
    kind = np.zeros(len(pending), dtype=np.int64)
    values = np.zeros((len(pending), max(3, E_FLOW + 4 * capacity)))
    for i, (due_ns, event) in enumerate(pending):
        stamp_ns[i] = due_ns
        row = values[i]
        if isinstance(event, PayloadDrop):
            kind[i] = DROP
            row[0] = event.mass_kg
        elif isinstance(event, PayloadFlow):
            kind[i] = FLOW
            profile = _profile_of(event)
            row[E_FLOW_START] = event.start_ns * 1e-9
            if profile is not None:
                if len(profile.points) > capacity:
                    raise ValueError(f'flow event {i} has {len(profile.points)} points, '
                                     f'more than flow_points = {capacity}')
                row[E_FLOW_POINTS] = len(profile.points)
                _write_profile(row[E_FLOW:], profile, capacity)
        elif isinstance(event, DisturbanceForce):
            kind[i] = FORCE
            force = np.asarray(event.force_n, dtype=float)
            # Plant.set_disturbance_force refuses another shape; NaN is refused alike.
            row[0:3] = force if force.shape == (3,) else math.nan
        else:
            raise TypeError(f'unknown event {event!r}')
    return stamp_ns, kind, values


# ----------------------------------------------------------------------------
# Payload (PayloadModel and FlowProfile.cumulative_kg)
# ----------------------------------------------------------------------------

@njit(cache=True)
def _cumulative_kg(table, start_s, n, capacity, time_s):
    """FlowProfile.cumulative_kg of a profile stored as its four columns, kg."""
    tau = time_s - start_s
    if tau <= table[0]:
        return 0.0
    i = 0                      # bisect_right(taus, tau) - 1: times increase strictly
    while i + 1 < n and table[i + 1] <= tau:
        i += 1
    x = tau - table[i]
    return table[3 * capacity + i] + x * (table[capacity + i]
                                          + 0.5 * table[2 * capacity + i] * x)


@njit(cache=True)
def _flow_cumulative_kg(state, istate, time_s):
    capacity = (state.shape[0] - S_FLOW) // 4
    return _cumulative_kg(state[S_FLOW:], state[S_FLOW_START], istate[I_FLOW_POINTS],
                          capacity, time_s)


@njit(cache=True)
def _payload_at(state, istate, time_s):
    """PayloadModel.payload_at, kg."""
    if istate[I_FLOW_POINTS] == 0:
        return state[S_REF_PAYLOAD]
    left = state[S_REF_PAYLOAD] - (_flow_cumulative_kg(state, istate, time_s)
                                   - state[S_REF_CUM])
    return left if left > 0.0 else 0.0


@njit(cache=True)
def _mass_at(params, state, istate, time_s):
    """PayloadModel.mass_at, kg."""
    return params[P_AIRFRAME_KG] + _payload_at(state, istate, time_s)


@njit(cache=True)
def true_mass(params, state, istate):
    """The plant's total mass now (``Plant.mass_kg``), kg."""
    return _mass_at(params, state, istate, istate[I_STEPS] * params[P_DT])


@njit(cache=True)
def _rebase(state, istate, payload_kg, time_s):
    """PayloadModel._rebase: the payload event's reference point."""
    state[S_REF_PAYLOAD] = payload_kg
    state[S_REF_CUM] = (0.0 if istate[I_FLOW_POINTS] == 0
                        else _flow_cumulative_kg(state, istate, time_s))


# ----------------------------------------------------------------------------
# Events (SimulatorCore.begin_tick and _apply)
# ----------------------------------------------------------------------------

@njit(cache=True)
def _drop(state, istate, mass_kg, time_s):
    """PayloadModel.drop; False where it raises DropError (nothing changes)."""
    if not math.isfinite(mass_kg) or mass_kg < 0:
        return False
    left = _payload_at(state, istate, time_s)
    if mass_kg > left + DROP_TOLERANCE_KG:
        return False
    new = left - mass_kg
    if 0.0 > new:              # max(left - m, 0.0): the first argument on a tie
        new = 0.0
    _rebase(state, istate, new, time_s)
    return True


@njit(cache=True)
def _set_flow(state, istate, row, time_s):
    """PayloadModel.set_flow of a packed profile; False where FlowProfile refuses it."""
    n = int(row[E_FLOW_POINTS])
    if n == 0:
        return False
    capacity = (state.shape[0] - S_FLOW) // 4
    row_capacity = (row.shape[0] - E_FLOW) // 4
    if n > capacity:
        raise ValueError('flow profile has more points than the state holds (flow_points)')
    left = _payload_at(state, istate, time_s)
    state[S_FLOW_START] = row[E_FLOW_START]
    for block in range(4):
        for i in range(n):
            state[S_FLOW + block * capacity + i] = row[E_FLOW + block * row_capacity + i]
    istate[I_FLOW_POINTS] = n
    _rebase(state, istate, left, time_s)
    return True


@njit(cache=True)
def _set_force(state, row):
    """Plant.set_disturbance_force; False where it raises (a non-finite component)."""
    if not (math.isfinite(row[0]) and math.isfinite(row[1]) and math.isfinite(row[2])):
        return False
    state[S_FORCE] = row[0]
    state[S_FORCE + 1] = row[1]
    state[S_FORCE + 2] = row[2]
    return True


@njit(cache=True)
def begin_tick(params, state, istate, ev_stamp, ev_kind, ev_values, now_ns):
    """Apply every event due at ``now_ns`` (int64 ns), in order; count the refused ones.

    The events are the arrays of :func:`pack_events`; ``istate[I_EVENT_CURSOR]``
    is the next one. Returns how many events were applied at this tick.
    """
    time_s = istate[I_STEPS] * params[P_DT]
    applied = 0
    i = istate[I_EVENT_CURSOR]
    while i < ev_stamp.shape[0] and ev_stamp[i] <= now_ns:
        kind = ev_kind[i]
        if kind == DROP:
            ok = _drop(state, istate, ev_values[i, 0], time_s)
        elif kind == FLOW:
            ok = _set_flow(state, istate, ev_values[i], time_s)
        else:
            ok = _set_force(state, ev_values[i])
        if ok:
            applied += 1
        else:
            istate[I_REJECTED] += 1
        i += 1
    istate[I_EVENT_CURSOR] = i
    return applied


# ----------------------------------------------------------------------------
# Odometry (quad_sim.engine.odometry_of)
# ----------------------------------------------------------------------------

@njit(cache=True)
def odometry(state, out13):
    """The decoded odometry of the current state into ``out13`` (layout: the package's).

    unit_quaternion of the raw quaternion, and the world velocity rotated by
    the raw quaternion (rotate_world_to_body), as odometry_of does.
    """
    x, y, z, w = state[6], state[7], state[8], state[9]
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z) and math.isfinite(w)):
        raise ValueError('pose.pose.orientation is not finite')
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if abs(norm - 1.0) > _UNIT_NORM_TOLERANCE:
        raise ValueError('pose.pose.orientation is not a unit quaternion')
    out13[0] = state[0]
    out13[1] = state[1]
    out13[2] = state[2]
    out13[3] = x / norm
    out13[4] = y / norm
    out13[5] = z / norm
    out13[6] = w / norm
    out13[7], out13[8], out13[9] = rotate_world_to_body(x, y, z, w, state[3], state[4],
                                                        state[5])
    out13[10] = state[10]
    out13[11] = state[11]
    out13[12] = state[12]


# ----------------------------------------------------------------------------
# Dynamics (dynamics._build_scalar_model: rigid_body_rates, step_ideal_motors, step)
# ----------------------------------------------------------------------------

@njit(cache=True)
def _rotor_wrench(params, w1, w2, w3, w4):
    """Eq. (9) and (8) of rotor speeds w1..w4 rad/s: U1 N, U2..U4 N m and the
    gyroscopic sum -w1 + w2 - w3 + w4 rad/s."""
    s1, s2, s3, s4 = w1 * w1, w2 * w2, w3 * w3, w4 * w4
    return (params[P_B] * (s1 + s2 + s3 + s4),
            params[P_LB] * (s4 - s2),
            params[P_LB] * (s3 - s1),
            params[P_D] * (-s1 + s2 - s3 + s4),
            -w1 + w2 - w3 + w4)


@njit(cache=True)
def _rigid_body_rates(params, vx, vy, vz, qx, qy, qz, qw, p, q, r, inv_m,
                      u1, u2, u3, u4, w_sum, fx, fy, fz):
    """Derivatives of velocity (3), quaternion (4) and body rates (3)."""
    r13 = 2.0 * (qx * qz + qw * qy)
    r23 = 2.0 * (qy * qz - qw * qx)
    r33 = 1.0 - 2.0 * (qx * qx + qy * qy)
    ir = params[P_IR]
    return ((r13 * u1 - params[P_KDX] * vx + fx) * inv_m,
            (r23 * u1 - params[P_KDY] * vy + fy) * inv_m,
            (r33 * u1 - params[P_KDZ] * vz + fz) * inv_m - params[P_G],
            0.5 * (qw * p + qy * r - qz * q),
            0.5 * (qw * q + qz * p - qx * r),
            0.5 * (qw * r + qx * q - qy * p),
            -0.5 * (qx * p + qy * q + qz * r),
            (u2 - params[P_C_P] * q * r - ir * q * w_sum) * params[P_INV_IX],
            (u3 - params[P_C_Q] * p * r + ir * p * w_sum) * params[P_INV_IY],
            (u4 - params[P_C_R] * p * q) * params[P_INV_IZ])


@njit(cache=True)
def _rk4_ideal_motors(params, state, m0, m_half, m1, dt_s):
    """step_ideal_motors: one RK4 step of length dt_s from the state row, the new
    first 13 values.

    The rotor speeds (the held command) do not change, so their terms are
    computed once for the four stages.
    """
    c1, c2, c3, c4 = state[13], state[14], state[15], state[16]
    u1, u2, u3, u4, w_sum = _rotor_wrench(params, c1, c2, c3, c4)
    fx, fy, fz = state[S_FORCE], state[S_FORCE + 1], state[S_FORCE + 2]
    px, py, pz, vx, vy, vz = state[0], state[1], state[2], state[3], state[4], state[5]
    qx, qy, qz, qw = state[6], state[7], state[8], state[9]
    p, q, r = state[10], state[11], state[12]
    h2 = 0.5 * dt_s
    a1x, a1y, a1z, e1x, e1y, e1z, e1w, g1p, g1q, g1r = _rigid_body_rates(
        params, vx, vy, vz, qx, qy, qz, qw, p, q, r, 1.0 / m0,
        u1, u2, u3, u4, w_sum, fx, fy, fz)
    inv_m = 1.0 / m_half
    v2x, v2y, v2z = vx + h2 * a1x, vy + h2 * a1y, vz + h2 * a1z
    a2x, a2y, a2z, e2x, e2y, e2z, e2w, g2p, g2q, g2r = _rigid_body_rates(
        params, v2x, v2y, v2z, qx + h2 * e1x, qy + h2 * e1y, qz + h2 * e1z, qw + h2 * e1w,
        p + h2 * g1p, q + h2 * g1q, r + h2 * g1r, inv_m, u1, u2, u3, u4, w_sum, fx, fy, fz)
    v3x, v3y, v3z = vx + h2 * a2x, vy + h2 * a2y, vz + h2 * a2z
    a3x, a3y, a3z, e3x, e3y, e3z, e3w, g3p, g3q, g3r = _rigid_body_rates(
        params, v3x, v3y, v3z, qx + h2 * e2x, qy + h2 * e2y, qz + h2 * e2z, qw + h2 * e2w,
        p + h2 * g2p, q + h2 * g2q, r + h2 * g2r, inv_m, u1, u2, u3, u4, w_sum, fx, fy, fz)
    v4x, v4y, v4z = vx + dt_s * a3x, vy + dt_s * a3y, vz + dt_s * a3z
    a4x, a4y, a4z, e4x, e4y, e4z, e4w, g4p, g4q, g4r = _rigid_body_rates(
        params, v4x, v4y, v4z, qx + dt_s * e3x, qy + dt_s * e3y, qz + dt_s * e3z,
        qw + dt_s * e3w, p + dt_s * g3p, q + dt_s * g3q, r + dt_s * g3r, 1.0 / m1,
        u1, u2, u3, u4, w_sum, fx, fy, fz)
    h6 = dt_s / 6.0
    nqx = qx + h6 * (e1x + 2.0 * (e2x + e3x) + e4x)
    nqy = qy + h6 * (e1y + 2.0 * (e2y + e3y) + e4y)
    nqz = qz + h6 * (e1z + 2.0 * (e2z + e3z) + e4z)
    nqw = qw + h6 * (e1w + 2.0 * (e2w + e3w) + e4w)
    n = 1.0 / math.sqrt(nqx * nqx + nqy * nqy + nqz * nqz + nqw * nqw)
    return (px + h6 * (vx + 2.0 * (v2x + v3x) + v4x),
            py + h6 * (vy + 2.0 * (v2y + v3y) + v4y),
            pz + h6 * (vz + 2.0 * (v2z + v3z) + v4z),
            vx + h6 * (a1x + 2.0 * (a2x + a3x) + a4x),
            vy + h6 * (a1y + 2.0 * (a2y + a3y) + a4y),
            vz + h6 * (a1z + 2.0 * (a2z + a3z) + a4z),
            nqx * n, nqy * n, nqz * n, nqw * n,
            p + h6 * (g1p + 2.0 * (g2p + g3p) + g4p),
            q + h6 * (g1q + 2.0 * (g2q + g3q) + g4q),
            r + h6 * (g1r + 2.0 * (g2r + g3r) + g4r))


@njit(cache=True)
def _lagged_rates(params, vx, vy, vz, qx, qy, qz, qw, p, q, r, w1, w2, w3, w4, inv_m,
                  c1, c2, c3, c4, fx, fy, fz):
    """derivative_at with rotor lag: the derivatives of velocity (3), quaternion (4),
    body rates (3) and rotor speeds (4) at one RK4 stage, commands c1..c4 rad/s."""
    u1, u2, u3, u4, w_sum = _rotor_wrench(params, w1, w2, w3, w4)
    ax, ay, az, ex, ey, ez, ew, gp, gq, gr = _rigid_body_rates(
        params, vx, vy, vz, qx, qy, qz, qw, p, q, r, inv_m, u1, u2, u3, u4, w_sum, fx, fy, fz)
    inv_tau = params[P_INV_TAU]
    return (ax, ay, az, ex, ey, ez, ew, gp, gq, gr,
            (c1 - w1) * inv_tau, (c2 - w2) * inv_tau, (c3 - w3) * inv_tau,
            (c4 - w4) * inv_tau)


@njit(cache=True)
def _rk4_lagged_motors(params, state, command, m0, m_half, m1, dt_s):
    """step with rotor lag: one RK4 step of length dt_s from the state row, the new
    17 values.

    The rotor speeds are states chasing the held command (4 rad/s), so each
    stage has its own rotor terms. o<stage><rotor> is a rotor's acceleration.
    """
    c1, c2, c3, c4 = command
    fx, fy, fz = state[S_FORCE], state[S_FORCE + 1], state[S_FORCE + 2]
    px, py, pz, vx, vy, vz = state[0], state[1], state[2], state[3], state[4], state[5]
    qx, qy, qz, qw = state[6], state[7], state[8], state[9]
    p, q, r = state[10], state[11], state[12]
    w1, w2, w3, w4 = state[13], state[14], state[15], state[16]
    h2 = 0.5 * dt_s
    a1x, a1y, a1z, e1x, e1y, e1z, e1w, g1p, g1q, g1r, o11, o12, o13, o14 = _lagged_rates(
        params, vx, vy, vz, qx, qy, qz, qw, p, q, r, w1, w2, w3, w4, 1.0 / m0,
        c1, c2, c3, c4, fx, fy, fz)
    inv_m = 1.0 / m_half
    v2x, v2y, v2z = vx + h2 * a1x, vy + h2 * a1y, vz + h2 * a1z
    a2x, a2y, a2z, e2x, e2y, e2z, e2w, g2p, g2q, g2r, o21, o22, o23, o24 = _lagged_rates(
        params, v2x, v2y, v2z, qx + h2 * e1x, qy + h2 * e1y, qz + h2 * e1z, qw + h2 * e1w,
        p + h2 * g1p, q + h2 * g1q, r + h2 * g1r,
        w1 + h2 * o11, w2 + h2 * o12, w3 + h2 * o13, w4 + h2 * o14, inv_m,
        c1, c2, c3, c4, fx, fy, fz)
    v3x, v3y, v3z = vx + h2 * a2x, vy + h2 * a2y, vz + h2 * a2z
    a3x, a3y, a3z, e3x, e3y, e3z, e3w, g3p, g3q, g3r, o31, o32, o33, o34 = _lagged_rates(
        params, v3x, v3y, v3z, qx + h2 * e2x, qy + h2 * e2y, qz + h2 * e2z, qw + h2 * e2w,
        p + h2 * g2p, q + h2 * g2q, r + h2 * g2r,
        w1 + h2 * o21, w2 + h2 * o22, w3 + h2 * o23, w4 + h2 * o24, inv_m,
        c1, c2, c3, c4, fx, fy, fz)
    v4x, v4y, v4z = vx + dt_s * a3x, vy + dt_s * a3y, vz + dt_s * a3z
    a4x, a4y, a4z, e4x, e4y, e4z, e4w, g4p, g4q, g4r, o41, o42, o43, o44 = _lagged_rates(
        params, v4x, v4y, v4z, qx + dt_s * e3x, qy + dt_s * e3y, qz + dt_s * e3z,
        qw + dt_s * e3w, p + dt_s * g3p, q + dt_s * g3q, r + dt_s * g3r,
        w1 + dt_s * o31, w2 + dt_s * o32, w3 + dt_s * o33, w4 + dt_s * o34, 1.0 / m1,
        c1, c2, c3, c4, fx, fy, fz)
    h6 = dt_s / 6.0
    nqx = qx + h6 * (e1x + 2.0 * (e2x + e3x) + e4x)
    nqy = qy + h6 * (e1y + 2.0 * (e2y + e3y) + e4y)
    nqz = qz + h6 * (e1z + 2.0 * (e2z + e3z) + e4z)
    nqw = qw + h6 * (e1w + 2.0 * (e2w + e3w) + e4w)
    n = 1.0 / math.sqrt(nqx * nqx + nqy * nqy + nqz * nqz + nqw * nqw)
    return (px + h6 * (vx + 2.0 * (v2x + v3x) + v4x),
            py + h6 * (vy + 2.0 * (v2y + v3y) + v4y),
            pz + h6 * (vz + 2.0 * (v2z + v3z) + v4z),
            vx + h6 * (a1x + 2.0 * (a2x + a3x) + a4x),
            vy + h6 * (a1y + 2.0 * (a2y + a3y) + a4y),
            vz + h6 * (a1z + 2.0 * (a2z + a3z) + a4z),
            nqx * n, nqy * n, nqz * n, nqw * n,
            p + h6 * (g1p + 2.0 * (g2p + g3p) + g4p),
            q + h6 * (g1q + 2.0 * (g2q + g3q) + g4q),
            r + h6 * (g1r + 2.0 * (g2r + g3r) + g4r),
            w1 + h6 * (o11 + 2.0 * (o21 + o31) + o41),
            w2 + h6 * (o12 + 2.0 * (o22 + o32) + o42),
            w3 + h6 * (o13 + 2.0 * (o23 + o33) + o43),
            w4 + h6 * (o14 + 2.0 * (o24 + o34) + o44))


def _rk4_step(params, state, command, m0, m_half, m1, dt_s):
    """ScalarModel.step of the plant's motors: the new first 13 values with ideal
    motors (command None), all 17 with rotor lag (command: the held 4 rad/s)."""
    raise NotImplementedError('compiled code only (the overload below)')


@overload(_rk4_step, inline='always')
def _rk4_step_of(params, state, command, m0, m_half, m1, dt_s):
    # Chosen by the command's type when compiling, so the ideal path carries no
    # lag code and no branch (the helpers below are compiled once per model).
    if isinstance(command, types.NoneType):
        return (lambda params, state, command, m0, m_half, m1, dt_s:
                _rk4_ideal_motors(params, state, m0, m_half, m1, dt_s))
    return (lambda params, state, command, m0, m_half, m1, dt_s:
            _rk4_lagged_motors(params, state, command, m0, m_half, m1, dt_s))


# ----------------------------------------------------------------------------
# Plant integration (Plant._substep and its helpers)
# ----------------------------------------------------------------------------
# ``command`` is None with ideal motors (the rotor speeds are the command) and
# the held rotor speed command (4 rad/s) with rotor lag.

@njit(cache=True)
def _flight_step(params, state, istate, command, t_s, dt_s):
    """Plant._flight_step: the mass at the step's start, middle and end (one value
    without a flow)."""
    if istate[I_FLOW_POINTS] == 0:
        m0 = _mass_at(params, state, istate, t_s)
        return _rk4_step(params, state, command, m0, m0, m0, dt_s)
    return _rk4_step(params, state, command, _mass_at(params, state, istate, t_s),
                     _mass_at(params, state, istate, t_s + 0.5 * dt_s),
                     _mass_at(params, state, istate, t_s + dt_s), dt_s)


@njit(cache=True)
def _lift_off_holds(params, state, mass_kg):
    """Plant._lift_off_holds: R33 U1 + F_ext,z > m g (strictly), U1 of the rotor
    speeds (the command with ideal motors)."""
    w1, w2, w3, w4 = state[13], state[14], state[15], state[16]
    thrust = params[P_B] * (w1 * w1 + w2 * w2 + w3 * w3 + w4 * w4)
    r33 = 1.0 - 2.0 * (state[6] * state[6] + state[7] * state[7])
    return r33 * thrust + state[S_FORCE + 2] > mass_kg * params[P_G]


@njit(cache=True)
def _rest(params, state, command, dt_s):
    """Plant._rest: resting for dt_s s, only lagged rotor speeds evolve (RK4's
    polynomial of the linear lag, so the same floats as in flight)."""
    if command is None:
        return
    z = dt_s * params[P_INV_TAU]
    # math.pow is CPython's z ** 3 (libm pow); numba's integer power multiplies
    # and rounds differently.
    gain = 1.0 - z + z * z / 2.0 - math.pow(z, 3.0) / 6.0 + math.pow(z, 4.0) / 24.0
    for i in range(4):
        state[13 + i] = command[i] + (state[13 + i] - command[i]) * gain


@njit(cache=True)
def _locate_touchdown(params, state, istate, command, t_s, dt_s, z_end, x_end):
    """Plant._locate_touchdown: step length in (0, dt_s] where z crosses 0, and the
    state there (Illinois search on the step length)."""
    a, fa = 0.0, state[2]
    b, fb = dt_s, z_end
    best_c, best_x = dt_s, x_end   # both replaced by the first iteration
    side = 0
    for _ in range(60):
        c = (a * fb - b * fa) / (fb - fa)
        if not (a < c and c < b):
            c = 0.5 * (a + b)
        xc = _flight_step(params, state, istate, command, t_s, c)
        fc = xc[2]
        best_c, best_x = c, xc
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
    return best_c, best_x


@njit(cache=True)
def _touch_down(state, istate):
    """Plant._touch_down of the state row: sticky inelastic contact, level on the
    gear, yaw kept."""
    qx, qy, qz, qw = state[6], state[7], state[8], state[9]
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    for i in range(2, 13):
        state[i] = 0.0
    state[8] = math.sin(0.5 * yaw)
    state[9] = math.cos(0.5 * yaw)
    istate[I_ON_GROUND] = 1


@njit(cache=True)
def _substep(params, state, istate, command):
    """Plant._substep: rest, fly, touch down, lift off within one physics substep."""
    dt = params[P_DT]
    t = istate[I_STEPS] * dt
    t_end = t + dt
    remaining = dt
    # At most: (rest | fly) -> touch down -> (rest | lift off and fly).
    for _ in range(3):
        if istate[I_ON_GROUND] == 1:
            if _lift_off_holds(params, state, _mass_at(params, state, istate, t)):
                istate[I_ON_GROUND] = 0
            else:
                _rest(params, state, command, remaining)
                return
        xn = _flight_step(params, state, istate, command, t, remaining)
        if xn[2] >= 0.0:
            for i in range(len(xn)):
                state[i] = xn[i]
            return
        if state[2] <= 0.0:
            tau = 0.0               # touches down where it is
        else:
            tau, xc = _locate_touchdown(params, state, istate, command, t, remaining, xn[2],
                                        xn)
            for i in range(len(xc)):
                state[i] = xc[i]
        _touch_down(state, istate)
        t = t + tau
        remaining = t_end - t
        if remaining <= 0.0:
            return
    _rest(params, state, command, remaining)


@njit(cache=True)
def end_tick(params, state, istate, u1, u2, u3, u4):
    """Hold the wrench (U1 N, U2..U4 N m) and integrate one tick to t_k+1.

    Mixer.clipped_rotor_speeds (inverse Eq. 9, per-rotor clip of the squared
    speeds) held as the command (Plant.hold_command: ideal rotors take it at
    once), then ``physics_substeps`` substeps of Plant.advance_steps.

    Returns True when a rotor's squared speed was clipped to its limits
    (``SaturationReport.saturated`` of ``Plant.set_command``).
    """
    if not (math.isfinite(u1) and math.isfinite(u2) and math.isfinite(u3)
            and math.isfinite(u4)):
        raise ValueError('wrench command is not finite')
    t, y = u1 / params[P_MIX_B], u4 / params[P_MIX_D]
    ro, pi = u2 / params[P_MIX_LB], u3 / params[P_MIX_LB]
    a, c = 0.25 * (t - y), 0.25 * (t + y)
    lo, hi = params[P_SQ_MIN], params[P_SQ_MAX]
    s1, s2, s3, s4 = a - 0.5 * pi, c - 0.5 * ro, a + 0.5 * pi, c + 0.5 * ro
    saturated = ((s1 < lo) | (s1 > hi) | (s2 < lo) | (s2 > hi) | (s3 < lo) | (s3 > hi)
                 | (s4 < lo) | (s4 > hi))
    w1 = math.sqrt(lo if s1 < lo else hi if s1 > hi else s1)
    w2 = math.sqrt(lo if s2 < lo else hi if s2 > hi else s2)
    w3 = math.sqrt(lo if s3 < lo else hi if s3 > hi else s3)
    w4 = math.sqrt(lo if s4 < lo else hi if s4 > hi else s4)
    state[S_COMMAND], state[S_COMMAND + 1], state[S_COMMAND + 2], state[S_COMMAND + 3] = \
        w1, w2, w3, w4
    lagged = params[P_LAGGED] != 0.0
    if not lagged:              # ideal rotors are at the command at once
        state[13], state[14], state[15], state[16] = w1, w2, w3, w4
    for _ in range(int(params[P_SUBSTEPS])):
        if lagged:
            _substep(params, state, istate, (w1, w2, w3, w4))
        else:
            _substep(params, state, istate, None)
        # PayloadModel.advance_to(steps * dt): the payload clock is this count.
        istate[I_STEPS] += 1
    return saturated
