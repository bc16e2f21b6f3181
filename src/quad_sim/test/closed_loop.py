"""Closed-loop harness for the test_closed_loop_* tests: pure cores on the pure plant.

No ROS. One function, :func:`fly`, steps the controller cores on the
nonlinear 6-DOF :class:`quad_sim.plant.model.Plant` on the lockstep schedule of
docs/design.md section 4, so that what these tests measure is what the ROS nodes
would fly. At tick k (t_k = k * tick):

1. apply the events due at t_k (payload drops, flow, disturbance forces);
2. read the state (position, world velocity, ZYX Euler angles, body rates);
3. if k % position_every == 0:

   * estimator: the Lyapunov law (Eq. 34) with z8 and B_z of the position
     controller's previous due tick (none at k = 0: m_hat then only follows
     the known rate); or the hover-thrust Kalman filter with the world
     vertical velocity and the mean of U1 cos(phi) cos(theta) over the
     wrench commands of the ticks since its previous update, each paired
     with the attitude of its own tick;
   * position controller with that m_hat (the PID: its fixed nominal mass);

4. attitude controller (every tick) with the latest setpoints;
5. ``plant.set_command(wrench)`` (plus an optional external torque, added to
   U2..U4 to emulate a moment disturbance) and advance one tick in RK4
   substeps.

Also small metric helpers (settling time, overshoot, time to stay in a band),
the hover start state, the controller factories and the shipped gains.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable, Mapping, Optional, Sequence

import numpy as np

from quad_common.config import load_schedule, load_vehicle
from quad_common.param_spec import from_mapping, from_section
from quad_common.rotations import quaternion_to_euler
from quad_sim.plant.model import Plant

from fo_attitude_controller.cascade import (FOCascadeAttitudeController,
                                            PIDCascadeAttitudeController)
from fo_attitude_controller.gains import (FOAttitudeGains, FractionalMethodConfig,
                                          PIDAttitudeGains)
from ib_position_controller.backstepping import (BacksteppingGains, ConversionParams,
                                                 IntegralBacksteppingController)
from ib_position_controller.pid_position import PidPositionController, PidPositionGains
from ib_position_controller.reference import PositionReference
from mass_estimator.config import HoverThrustKfParams, LyapunovMassParams
from mass_estimator.hover_thrust_kf import HoverThrustKalmanFilter, VerticalThrustAverager
from mass_estimator.lyapunov import LyapunovMassEstimator

VEHICLE = load_vehicle()
SCHEDULE = load_schedule()
TICK_S = SCHEDULE.tick_period_s
G = VEHICLE.gravity_m_s2
# The position controller's and the estimators' period on the default schedule.
POSITION_DT_S = TICK_S * SCHEDULE.position_every_ticks

# -- the shipped gains: config/fo_ib.yaml and config/pid.yaml, read whole ---------------
# (read from the files, so that these tests check the gains that actually fly)
def _shipped_values(set_name: str, node: str) -> dict:
    from quad_common.config import config_dir
    from quad_common.param_spec import load_node_parameters
    return load_node_parameters(config_dir() / f'{set_name}.yaml', f'/quad/{node}')


def _shipped_overrides(set_name: str, node: str, prefix: str) -> dict:
    values = _shipped_values(set_name, node)
    return {k[len(prefix):]: v for k, v in values.items() if k.startswith(prefix)}


def shipped_attitude_gains(kind: str) -> FOAttitudeGains | PIDAttitudeGains:
    """The attitude gains the ``fo_ib`` set ('fopid', 'fopid_gl') or ``pid`` set flies."""
    set_name, cls, prefix = (('pid', PIDAttitudeGains, 'pid') if kind == 'pid'
                             else ('fo_ib', FOAttitudeGains, 'fopid'))
    return from_section(cls, _shipped_values(set_name, 'attitude_controller'), prefix,
                        f'config/{set_name}.yaml')


SHIPPED_BACKSTEPPING = _shipped_overrides('fo_ib', 'position_controller', 'ib.')
SHIPPED_LYAPUNOV = _shipped_overrides('fo_ib', 'mass_estimator', 'lyapunov.')
SHIPPED_PID_POSITION = _shipped_overrides('pid', 'position_controller', 'pid.')


@dataclass
class Trace:
    """Per-tick record of one closed-loop run (arrays of length n_ticks).

    Attributes
    ----------
    t : (n,) s
        t_k, the time the state was read and the command computed.
    position, velocity : (n, 3) m, m/s, world ENU
    euler : (n, 3) rad, ZYX (roll, pitch, yaw)
    rates : (n, 3) rad/s, base_link p, q, r
    mass : (n,) kg
        True mass at t_k (after the events of tick k).
    m_hat : (n,) kg
        Mass the position controller used at its latest due tick (nominal
        mass for the PID; NaN without a position controller).
    d_hat : (n, 3) N, world
        Latest D_hat (zeros for the PID).
    wrench : (n, 4)
        Requested (U1 N, U2, U3, U4 N m) held over [t_k, t_k+1), including
        the emulated external torque.
    z7, z8, bracket, p7 : (n,) m, m/s, m/s^2, m s
        Latest altitude terms of the backstepping controller (NaN otherwise).
    setpoint : (n, 3) rad
        Attitude setpoint the attitude controller used at tick k.
    force : (n, 3) N, world
        External force acting over [t_k, t_k+1).
    due : (n,) bool
        The position controller ran at tick k.
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    euler: np.ndarray
    rates: np.ndarray
    mass: np.ndarray
    m_hat: np.ndarray
    d_hat: np.ndarray
    wrench: np.ndarray
    z7: np.ndarray
    z8: np.ndarray
    bracket: np.ndarray
    p7: np.ndarray
    setpoint: np.ndarray
    force: np.ndarray
    due: np.ndarray


# -- factories ------------------------------------------------------------------

def attitude_controller(kind: str, dt_s: float = TICK_S, gains=None):
    """Attitude core by name: 'fopid' (Oustaloup), 'fopid_gl' (Grunwald-Letnikov), 'pid'."""
    if kind == 'fopid':
        return FOCascadeAttitudeController(gains or FOAttitudeGains(), dt_s)
    if kind == 'fopid_gl':
        base = gains or FOAttitudeGains()
        gl = FractionalMethodConfig(method='grunwald_letnikov',
                                    gl_memory_s=base.fractional.gl_memory_s)
        return FOCascadeAttitudeController(
            FOAttitudeGains(base.roll_angle, base.pitch_angle, base.yaw_angle, base.roll_rate,
                            base.pitch_rate, base.yaw_rate, base.anti_windup, gl), dt_s)
    if kind == 'pid':
        return PIDCascadeAttitudeController(gains, dt_s)
    raise ValueError(f'unknown attitude controller {kind!r}')


def conversion() -> ConversionParams:
    """Conversion limits as the position node builds them (g, thrust ceiling of the vehicle)."""
    return ConversionParams.from_vehicle(VEHICLE)


def backstepping(dt_s: float, **gains) -> IntegralBacksteppingController:
    """Integral backstepping core; ``gains`` override :class:`BacksteppingGains` defaults."""
    gains = from_mapping(BacksteppingGains, gains, 'ib')
    return IntegralBacksteppingController(gains, conversion(), dt_s)


def pid_position(nominal_mass_kg: float, dt_s: float, **gains) -> PidPositionController:
    """PID position baseline with the fixed nominal mass; ``gains`` override the defaults."""
    gains = from_mapping(PidPositionGains, gains, 'pid')
    return PidPositionController(gains, conversion(), nominal_mass_kg, dt_s)


def lyapunov(initial_mass_kg: float, dt_s: float, **params) -> LyapunovMassEstimator:
    """Eq. (34) estimator with the vehicle's mass bounds."""
    params = from_mapping(LyapunovMassParams, params, 'lyapunov')
    return LyapunovMassEstimator.from_vehicle(VEHICLE, params, initial_mass_kg, dt_s)


def kalman(initial_mass_kg: float, dt_s: float, **params) -> HoverThrustKalmanFilter:
    """Hover-thrust Kalman filter with the vehicle's mass bounds."""
    params = from_mapping(HoverThrustKfParams, params, 'kalman')
    return HoverThrustKalmanFilter.from_vehicle(VEHICLE, params, initial_mass_kg, dt_s)


def hover_plant(position_m: Sequence[float], payload_kg: Optional[float] = None,
                tick_s: float = TICK_S, substeps: int = SCHEDULE.physics_substeps) -> Plant:
    """Plant airborne at ``position_m``, level, at rest, rotors at hover speed (U1 = m g)."""
    probe = Plant(VEHICLE, physics_dt_s=tick_s / substeps, payload_kg=payload_kg,
                  position_m=position_m)
    w_hover = math.sqrt(probe.mass_kg * G / (4.0 * VEHICLE.thrust_coeff_n_s2))
    state = probe.state_vector
    state[13:17] = w_hover
    return Plant(VEHICLE, physics_dt_s=tick_s / substeps, payload_kg=payload_kg, state=state)


# -- the loop ---------------------------------------------------------------------

Event = Callable[[Plant], None]


def fly(plant: Plant, attitude, duration_s: float, *, position=None, estimator=None,
        reference: PositionReference | Callable[[float], PositionReference] | None = None,
        attitude_setpoint: Callable[[float], Sequence[float]] | None = None,
        thrust: Callable[[float, Sequence[float]], float] | None = None,
        events: Mapping[float, Event] | None = None,
        torque_disturbance: Callable[[float], Sequence[float]] | None = None,
        mass_rate: Callable[[float], float] | None = None,
        tick_s: float = TICK_S, position_every: int = SCHEDULE.position_every_ticks,
        initial_mass_kg: Optional[float] = None) -> Trace:
    """Run the docs/design.md section 4 loop for ``duration_s`` and record every tick.

    Parameters
    ----------
    plant : Plant
        Its ``physics_dt_s`` must divide ``tick_s``.
    attitude : FOCascadeAttitudeController or PIDCascadeAttitudeController
        Built with ``dt_s = tick_s``.
    duration_s : float, s
    position : IntegralBacksteppingController or PidPositionController, optional
        Built with ``dt_s = tick_s * position_every``. Without one,
        ``attitude_setpoint`` and ``thrust`` drive the attitude loop directly.
    estimator : LyapunovMassEstimator or HoverThrustKalmanFilter, optional
        Built with the position controller's period. None: the position
        controller gets ``initial_mass_kg`` (PID: ignored, it has its own).
    reference : PositionReference or callable t -> PositionReference
    attitude_setpoint : callable t -> (3,) rad, optional
        Only without a position controller.
    thrust : callable (t, euler) -> U1 N, optional
        Only without a position controller (default: m g / (c phi c theta)).
    events : mapping t_s -> callable(plant)
        Applied at the first tick at or after t_s.
    torque_disturbance : callable t -> (3,) N m, optional
        External moment about base_link, emulated by adding it to U2..U4.
    mass_rate : callable t -> kg/s, optional
        Known mass rate a of Eq. (33) passed to the Lyapunov law.
    tick_s : float, s
    position_every : int
        Position controller and estimator period in ticks.
    initial_mass_kg : float, optional
        m_hat without an estimator (default: the plant's initial mass).

    Returns
    -------
    Trace
    """
    n = int(round(duration_s / tick_s))
    substeps = int(round(tick_s / plant.physics_dt_s))
    if abs(substeps * plant.physics_dt_s - tick_s) > 1e-12:
        raise ValueError('physics_dt_s must divide tick_s')
    # Events keyed by the first tick at or after their time.
    due_events: dict[int, list[Event]] = {}
    for t_ev, ev in sorted((events or {}).items()):
        due_events.setdefault(int(math.ceil(t_ev / tick_s - 1e-9)), []).append(ev)
    if reference is None:
        ref_fn = None
    elif isinstance(reference, PositionReference):
        def ref_fn(_t, r=reference):
            return r
    else:
        ref_fn = reference
    is_lyap = isinstance(estimator, LyapunovMassEstimator)
    is_kf = isinstance(estimator, HoverThrustKalmanFilter)
    averager = VerticalThrustAverager()
    m_hat = plant.mass_kg if initial_mass_kg is None else float(initial_mass_kg)
    if estimator is not None:
        m_hat = estimator.mass_kg
    if isinstance(position, PidPositionController):
        m_hat = position.nominal_mass_kg

    # One flat row per tick (plain floats: numpy per-tick assignment costs more than the plant).
    rows = []
    due = np.zeros(n, dtype=bool)
    terms = None            # altitude terms of the previous due tick
    nan4 = (math.nan,) * 4
    setpoint = (0.0, 0.0, 0.0)
    thrust_n = plant.mass_kg * G
    d_hat = (0.0, 0.0, 0.0)
    force = tuple(plant.disturbance_force_n.tolist())
    for k in range(n):
        t = k * tick_s
        events_now = due_events.get(k, ())
        for ev in events_now:
            ev(plant)
        if events_now:
            force = tuple(plant.disturbance_force_n.tolist())
        x = plant.state_vector.tolist()
        pos, vel, rates = x[0:3], x[3:6], x[10:13]
        rpy = quaternion_to_euler(*x[6:10])
        if position is not None and k % position_every == 0:
            due[k] = True
            if is_lyap:
                a = None if mass_rate is None else mass_rate(t)
                if terms is None:
                    m_hat = estimator.update(None, None, pos[2], a).mass_kg
                else:
                    m_hat = estimator.update(terms.z8_m_s, terms.bracket_z_m_s2, pos[2],
                                             a).mass_kg
            elif is_kf:
                m_hat = estimator.update(vel[2], averager.take_mean(), pos[2]).mass_kg
            cmd = position.update(ref_fn(t), pos, vel, rpy, m_hat)
            terms = cmd.altitude_terms
            setpoint = cmd.attitude_setpoint_rpy_rad
            thrust_n = cmd.thrust_n
            d_hat = cmd.disturbance_estimate_n
        elif position is None:
            setpoint = tuple(attitude_setpoint(t)) if attitude_setpoint else (0.0, 0.0, 0.0)
            thrust_n = (thrust(t, rpy) if thrust is not None
                        else plant.mass_kg * G / (math.cos(rpy[0]) * math.cos(rpy[1])))
        torque = attitude.update(setpoint, rpy, rates)
        wrench = [thrust_n, float(torque[0]), float(torque[1]), float(torque[2])]
        if torque_disturbance is not None:
            extra = torque_disturbance(t)
            for i in range(3):
                wrench[i + 1] += extra[i]
        if is_kf:
            # Paired with the attitude of its own tick (the mass node does the same).
            averager.add(wrench[0], rpy[0], rpy[1])
        rows.append((*pos, *vel, *rpy, *rates, plant.mass_kg,
                     m_hat if position is not None else math.nan, *d_hat, *wrench,
                     *(terms if terms is not None else nan4), *setpoint, *force))
        plant.set_command(wrench)
        plant.advance_steps(substeps)
    a = np.array(rows, dtype=float).reshape(n, _ROW_WIDTH)
    rec = {name: (a[:, i] if w == 1 else a[:, i:i + w]) for name, i, w in _COLUMNS}
    return Trace(t=np.arange(n) * tick_s, due=due, **rec)


# Layout of one recorded row: (name, first column, width).
_COLUMNS, _ROW_WIDTH = [], 0
for _name, _width in (('position', 3), ('velocity', 3), ('euler', 3), ('rates', 3), ('mass', 1),
                      ('m_hat', 1), ('d_hat', 3), ('wrench', 4), ('z7', 1), ('z8', 1),
                      ('bracket', 1), ('p7', 1), ('setpoint', 3), ('force', 3)):
    _COLUMNS.append((_name, _ROW_WIDTH, _width))
    _ROW_WIDTH += _width


# -- metrics ------------------------------------------------------------------------

def settling_time(t: np.ndarray, y: np.ndarray, start: float, target: float,
                  band: float = 0.02, t0: float = 0.0) -> float:
    """Time after ``t0`` from which ``y`` stays within ``band`` |target - start| of target, s.

    Returns inf if it is outside the band at the last sample.
    """
    tol = band * abs(target - start)
    sel = t >= t0
    tt, yy = t[sel], y[sel]
    outside = np.flatnonzero(np.abs(yy - target) > tol)
    if outside.size == 0:
        return 0.0
    if outside[-1] == yy.size - 1:
        return math.inf
    return float(tt[outside[-1] + 1] - t0)


def overshoot_percent(y: np.ndarray, start: float, target: float) -> float:
    """Largest excursion past ``target`` in percent of the step |target - start|."""
    step = target - start
    return float(max(0.0, np.max((y - target) * np.sign(step))) / abs(step) * 100.0)


def first_time_within(t: np.ndarray, y: np.ndarray, target: float, tol: float) -> float:
    """Time from which ``y`` stays within ``tol`` of ``target`` (inf if never), s."""
    outside = np.flatnonzero(np.abs(y - target) > tol)
    if outside.size == 0:
        return float(t[0])
    if outside[-1] == y.size - 1:
        return math.inf
    return float(t[outside[-1] + 1])


def table(title: str, header: Sequence[str], rows: Sequence[Sequence]) -> str:
    """Plain-text table for ``pytest -s`` output."""
    def fmt(v):
        if isinstance(v, float):
            return f'{v:.5g}'
        return str(v)
    cells = [[fmt(v) for v in row] for row in rows]
    widths = [max(len(h), *(len(r[i]) for r in cells)) for i, h in enumerate(header)]
    lines = [f'\n== {title} ==',
             '  '.join(h.ljust(w) for h, w in zip(header, widths)),
             '  '.join('-' * w for w in widths)]
    lines += ['  '.join(c.ljust(w) for c, w in zip(r, widths)) for r in cells]
    return '\n'.join(lines)
