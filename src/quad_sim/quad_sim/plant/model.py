"""Stateful quadrotor plant: dynamics + mixer + payload + ground contact.

Pure module (no ROS): the ``quad_sim`` node and the offline engine both drive
this class with the same calls (set the held inputs, then ``advance`` by a
whole number of RK4 substeps), so they produce the same trajectory. The
class validates and reports; every substep is computed by
:mod:`quad_sim.plant.kernel` on the plant's :attr:`Plant.record` (one row of
its ``PLANT`` dtype), the same compiled code the batch engine and the tuner
step.

Ground contact (docs/design.md section 2) is an exact constraint, not a spring:

* Resting: position, attitude and the zero velocities / rates are held
  exactly; torques and horizontal forces are carried by the ground (the
  landing gear neither slides nor tips). Rotor speeds, mass and time still
  evolve.
* Lift-off: checked at the start of every substep. The vehicle leaves the
  ground when the world-vertical thrust exceeds the weight minus any upward
  disturbance, ``R33 U1 + F_ext,z > m g`` (strictly); that substep is then
  integrated in flight from z = 0.
* Touch-down: when a flight substep would end below z = 0, the exact
  contact time inside the substep is located (Illinois root search on the
  RK4 step length), the state is taken there, and the contact is perfectly
  inelastic and sticky: z = 0, the whole velocity and the body rates are set
  to 0 (no bounce, no sliding), and the airframe settles level on its gear
  (roll = pitch = 0, yaw kept). The rest of the substep is spent resting
  (or flying again if the lift-off condition already holds). The impact
  velocity is reported, so that a crash can be detected downstream.

Time is counted in whole substeps (``time_s = step_count * physics_dt_s``),
so there is no drift against the tick schedule.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from quad_common.rotations import quaternion_to_euler, quaternion_to_matrix, rotate_world_to_body

from quad_sim.plant import kernel as pk
from quad_sim.plant.dynamics import STATE_SIZE, DynamicsParams
from quad_sim.plant.mixer import (Mixer, SaturationReport, WrenchCommandError, readonly_array,
                                  wrench_values)
from quad_sim.plant.payload import (DropError, FlowProfile, PayloadMassError, finite_number,
                                    flow_event)

# Tolerance on "whole number of substeps", in substeps.
_SUBSTEP_TOLERANCE = 1e-6
# Quaternion norms further than this from 1 are rejected rather than fixed.
_QUAT_NORM_TOLERANCE = 1e-6


class PlantInputError(ValueError):
    """An argument of :class:`Plant` (state, duration, force, dt) is invalid."""


class PlantDivergedError(ValueError):
    """The integrated state is no longer finite."""


#: The plant's (17,) state vector (layout of :mod:`quad_sim.plant.dynamics`) is the
#: first five fields of the kernel's state, contiguous float64.
_VECTOR_FIELDS = ('position', 'velocity', 'quaternion', 'body_rates', 'rotor_speeds')
assert list(pk.PLANT_STATE.names[:5]) == list(_VECTOR_FIELDS) and \
    pk.PLANT_STATE.fields['rotor_speeds'][1] == (STATE_SIZE - 4) * 8
_STATE_OFFSET = pk.PLANT.fields['state'][1]
#: The held command's allocation, the values of a SaturationReport, is the
#: fields command, wrench, speed_sq_requested and achieved_wrench, contiguous.
_ALLOCATION_FIELDS = ('command', 'wrench', 'speed_sq_requested', 'achieved_wrench')
assert [pk.PLANT_STATE.fields[name][1] for name in _ALLOCATION_FIELDS] == \
    [pk.PLANT_STATE.fields['command'][1] + 32 * k for k in range(4)]
_ALLOCATION_OFFSET = _STATE_OFFSET + pk.PLANT_STATE.fields['command'][1]


@dataclass(frozen=True)
class PlantState:
    """Snapshot of the plant state (read-only arrays).

    Attributes
    ----------
    position_m : (3,) ndarray, m
        Position of the centre of mass, world ENU.
    velocity_m_s : (3,) ndarray, m/s
        Velocity, world ENU.
    quaternion_xyzw : (4,) ndarray
        Attitude body (base_link FLU) -> world, ROS order (x, y, z, w).
    body_rates_rad_s : (3,) ndarray, rad/s
        p, q, r about base_link axes.
    rotor_speeds_rad_s : (4,) ndarray, rad/s
        Omega_1..4 (layout in :mod:`quad_sim.plant.mixer`).
    """

    position_m: np.ndarray
    velocity_m_s: np.ndarray
    quaternion_xyzw: np.ndarray
    body_rates_rad_s: np.ndarray
    rotor_speeds_rad_s: np.ndarray

    @classmethod
    def from_vector(cls, x) -> 'PlantState':
        """Split a (17,) state vector (layout of :mod:`quad_sim.plant.dynamics`)."""
        v = np.asarray(x, dtype=float)
        if v.shape != (STATE_SIZE,):
            raise PlantInputError(f'state vector must have shape ({STATE_SIZE},), got {v.shape}')
        return cls(readonly_array(v[0:3]), readonly_array(v[3:6]), readonly_array(v[6:10]),
                   readonly_array(v[10:13]), readonly_array(v[13:17]))

    @classmethod
    def of_values(cls, x: np.ndarray) -> 'PlantState':
        """:meth:`from_vector` of a (17,) float array known good: one copy, five views."""
        v = readonly_array(x)
        return cls(v[0:3], v[3:6], v[6:10], v[10:13], v[13:17])

    def as_vector(self) -> np.ndarray:
        """(17,) state vector, layout of :mod:`quad_sim.plant.dynamics`."""
        return np.concatenate([self.position_m, self.velocity_m_s, self.quaternion_xyzw,
                               self.body_rates_rad_s, self.rotor_speeds_rad_s])

    @property
    def euler_zyx_rad(self) -> np.ndarray:
        """(roll, pitch, yaw), rad, ZYX convention."""
        return np.array(quaternion_to_euler(*self.quaternion_xyzw))

    @property
    def rotation_matrix(self) -> np.ndarray:
        """(3, 3) body->world rotation."""
        return np.array(quaternion_to_matrix(*self.quaternion_xyzw))

    @property
    def velocity_body_m_s(self) -> np.ndarray:
        """(3,) velocity in base_link FLU, m/s (the odometry twist)."""
        return np.array(rotate_world_to_body(self.quaternion_xyzw, self.velocity_m_s))


class ContactKind(enum.Enum):
    """Kind of a ground-contact transition."""

    LIFTOFF = 'liftoff'
    TOUCHDOWN = 'touchdown'


@dataclass(frozen=True)
class ContactEvent:
    """One ground-contact transition.

    Attributes
    ----------
    time_s : float, s
        When it happened (touch-down: located inside the substep).
    kind : ContactKind
    velocity_m_s : (3,) tuple, m/s
        World velocity just before the event (the impact velocity for a
        touch-down; zeros for a lift-off).
    """

    time_s: float
    kind: ContactKind
    velocity_m_s: tuple[float, float, float]


@dataclass(frozen=True)
class AdvanceReport:
    """What happened during one :meth:`Plant.advance` call.

    Attributes
    ----------
    contact_events : tuple of ContactEvent
        Lift-offs and touch-downs, in time order.
    payload_empty_time_s : float or None, s
        Exact time the flow ran the payload empty, if it did in this call.
    """

    contact_events: tuple[ContactEvent, ...] = ()
    payload_empty_time_s: float | None = None


class Plant:
    """Nonlinear variable-mass quadrotor with rotor limits and ground contact.

    Parameters
    ----------
    vehicle : quad_common.config.VehicleParams
        Vehicle parameters (validated).
    physics_dt_s : float, s
        RK4 substep. With lagged motors it must not exceed the motor time
        constant (RK4 accuracy/stability on the rotor lag).
    payload_kg : float or None, kg
        Initial payload; None = full (``vehicle.max_payload_kg``).
    state : PlantState or (17,) array_like or None
        Initial state; None = resting on the ground at the origin, level,
        yaw 0, rotors at the minimum speed. A state with z = 0 rests on the
        ground and must have zero velocity and body rates; z < 0 is
        rejected. The held command starts as the state's rotor speeds, so
        an airborne state with hover rotor speeds hovers without a
        ``set_command`` call.
    position_m : (3,) array_like or None, m
        Shorthand for the default state (level, yaw 0, at rest, rotors at
        the minimum speed) at another world position: z = 0 rests on the
        ground, z > 0 starts airborne. Not together with ``state``.
    substeps : int
        RK4 substeps of one :meth:`end_tick` (the schedule's per tick).
    conditions : quad_sim.conditions.Conditions or None
        How the flown vehicle and its state estimate differ from ``vehicle``
        (the nominal one, which the mixer allocates with); None = ideal: the
        nominal vehicle flies and the measurement is the truth.

    Raises
    ------
    PlantInputError
        Bad ``physics_dt_s``, ``substeps`` or state.
    quad_sim.plant.payload.PayloadMassError
        ``payload_kg`` outside [0, max_payload_kg].

    Notes
    -----
    Inputs are zero-order held between calls: :meth:`set_command`,
    :meth:`set_disturbance_force`, :meth:`set_flow` act from the current time
    on, :meth:`drop_payload` at once.
    """

    def __init__(self, vehicle, physics_dt_s: float = 1e-3, payload_kg: float | None = None,
                 state=None, position_m=None, substeps: int = 1, conditions=None):
        if not (isinstance(physics_dt_s, (int, float)) and math.isfinite(physics_dt_s)
                and physics_dt_s > 0):
            raise PlantInputError(f'physics_dt_s must be finite and > 0, got {physics_dt_s!r}')
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise PlantInputError(f'substeps must be an integer >= 1, got {substeps!r}')
        nominal = vehicle
        if conditions is not None:
            vehicle = conditions.true_vehicle(nominal)
        tau = vehicle.motor_time_constant_s
        if tau > 0 and physics_dt_s > tau:
            raise PlantInputError(
                f'physics_dt_s {physics_dt_s!r} exceeds motor_time_constant_s {tau!r}: '
                'the RK4 rotor-lag integration would be inaccurate or unstable')
        self._vehicle = vehicle
        self._conditions = conditions
        self._dt = float(physics_dt_s)
        self._mixer = Mixer.from_vehicle(nominal)
        payload = vehicle.max_payload_kg if payload_kg is None else payload_kg
        payload = finite_number(payload, 'payload_kg', PayloadMassError)
        if not 0 <= payload <= vehicle.max_payload_kg:
            raise PayloadMassError(f'payload_kg must be in [0, {vehicle.max_payload_kg}] kg, '
                                   f'got {payload_kg!r}')

        if state is not None and position_m is not None:
            raise PlantInputError('give either state or position_m, not both')
        if state is None:
            w_min = float(vehicle.rotor_speed_min_rad_s)
            pos = np.zeros(3) if position_m is None else np.asarray(position_m, dtype=float)
            if pos.shape != (3,):
                raise PlantInputError(f'position_m must have shape (3,), got {pos.shape}')
            pos = pos.tolist()
            x = self._validated_state(pos + [0.0] * 6 + [1.0, 0.0, 0.0, 0.0] + [w_min] * 4)
        else:
            x = self._validated_state(state)

        pk.warm_up()             # no kernel is loaded later, inside a tick
        #: The kernel's row of this plant (:data:`quad_sim.plant.kernel.PLANT`, length 1).
        self.record = pk.new_plants(1)
        p = self.record['params']
        dyn = DynamicsParams.from_vehicle(vehicle)
        dyn.fill_kernel_params(p, self._dt, substeps)
        p['speed_sq_min'] = self._mixer.rotor_speed_min_rad_s ** 2
        p['speed_sq_max'] = self._mixer.rotor_speed_max_rad_s ** 2
        p['airframe_mass_kg'] = vehicle.airframe_mass_kg
        p['log_contacts'] = True
        # The flight controller's mixer knows the nominal vehicle only.
        p['mix_b'] = nominal.thrust_coeff_n_s2
        p['mix_lb'] = nominal.arm_length_m * nominal.thrust_coeff_n_s2
        p['mix_d'] = nominal.drag_torque_coeff_n_m_s2
        if conditions is not None:
            p['com_offset'] = conditions.plant.com_offset_m
            p['thrust_loss_per_s'] = conditions.actuators.thrust_loss_per_min / 60.0
            p['desaturate'] = conditions.actuators.mixer_desaturation
            sensors = conditions.sensors
            m = self.record['sensor']
            m['enabled'] = sensors.enabled
            m['seed'] = sensors.seed
            m['latency_ticks'] = sensors.latency_ticks
            m['dropout_probability'] = sensors.dropout_probability
            m['noise_std'] = sensors.channel_noise()
            m['bias_step_std'] = sensors.channel_bias_steps(self._dt * substeps)
            m['bias_decay'] = sensors.bias_decay(self._dt * substeps)
            m['biased'] = bool(np.any(m['bias_step_std'] > 0.0))
        self._measured = np.empty(13)
        self._views()
        self._x[:] = x
        s = self._state
        s['on_ground'] = x[2] == 0.0
        s['ref_payload_kg'] = payload
        # Held command: the state's rotor speeds (so a given state is consistent),
        # reported as the wrench they make.
        s['command'] = x[13:17]
        sq = [w * w for w in x[13:17]]
        s['speed_sq_requested'] = sq
        s['wrench'] = s['achieved_wrench'] = pk.forward_mix(
            float(p['mix_b'][0]), float(p['mix_lb'][0]), float(p['mix_d'][0]), *sq)
        pk.update_mass(self.record, 0)
        self._flow: FlowProfile | None = None
        self._report: SaturationReport | None = None

    def _views(self) -> None:
        """Views into the record: its state, the (17,) vector, the held allocation."""
        self._state = self.record['state']
        self._x = np.ndarray((STATE_SIZE,), np.float64, buffer=self.record,
                             offset=_STATE_OFFSET)
        self._allocation = np.ndarray((16,), np.float64, buffer=self.record,
                                      offset=_ALLOCATION_OFFSET)

    def __getstate__(self) -> dict:
        # A view pickles (and deep-copies) as an array of its own: rebuild them.
        state = self.__dict__.copy()
        for name in ('_state', '_x', '_allocation'):
            del state[name]
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._views()

    # ------------------------------------------------------------------
    def _validated_state(self, state) -> list[float]:
        if isinstance(state, PlantState):
            v = state.as_vector()
        else:
            v = np.asarray(state, dtype=float)
        if v.shape != (STATE_SIZE,):
            raise PlantInputError(f'state must have shape ({STATE_SIZE},), got {v.shape}')
        if not np.all(np.isfinite(v)):
            bad = np.flatnonzero(~np.isfinite(v)).tolist()
            raise PlantInputError(f'state has non-finite entries at indices {bad}')
        if v[2] < 0:
            raise PlantInputError(f'state z {v[2]!r} m is below the ground (z = 0)')
        n = float(np.linalg.norm(v[6:10]))
        if abs(n - 1.0) > _QUAT_NORM_TOLERANCE:
            raise PlantInputError(f'state quaternion norm {n!r} is not 1')
        v = v.copy()
        v[6:10] /= n
        if v[2] == 0 and (np.any(v[3:6] != 0) or np.any(v[10:13] != 0)):
            raise PlantInputError('a state on the ground (z = 0) rests: its velocity and '
                                  'body rates must be zero')
        lo, hi = self._vehicle.rotor_speed_min_rad_s, self._vehicle.rotor_speed_max_rad_s
        w = v[13:17]
        if np.any(w < lo) or np.any(w > hi):
            raise PlantInputError(f'state rotor speeds {w.tolist()} outside [{lo}, {hi}] rad/s')
        return v.tolist()

    # -- inputs ----------------------------------------------------------
    def _hold(self, wrench) -> int:
        try:
            u1, u2, u3, u4 = wrench
            status = pk.hold_command(self.record, 0, float(u1), float(u2), float(u3),
                                     float(u4))
        except (TypeError, ValueError):
            status = pk.STATUS_BAD_COMMAND
        if status == pk.STATUS_BAD_COMMAND:
            wrench_values(wrench, 'wrench')      # raises, naming the bad component
            raise WrenchCommandError(f'wrench {wrench!r} is not valid')
        self._report = None
        return status

    def set_command(self, wrench) -> SaturationReport:
        """Hold a wrench command from now on: inverse mixer + rotor-limit clip.

        Parameters
        ----------
        wrench : (4,) array_like
            [U1 N, U2 N m, U3 N m, U4 N m], base_link FLU (Eq. 9).

        Returns
        -------
        SaturationReport
            Which rotors clipped; achieved vs requested wrench.

        Raises
        ------
        quad_sim.plant.mixer.WrenchCommandError
            Wrong shape or non-finite component (the held command is kept).
        """
        self._hold(wrench)
        return self.saturation

    def hold_command(self, wrench) -> bool:
        """:meth:`set_command` without building the saturation report now.

        The same held rotor speeds; :attr:`saturation` is built when asked.
        Returns whether a rotor was clipped.
        """
        return self._hold(wrench) == pk.STATUS_SATURATED

    def set_disturbance_force(self, force_world_n) -> None:
        """Hold an external force from now on, (3,) N, world ENU."""
        f = np.asarray(force_world_n, dtype=float)
        if f.shape != (3,):
            raise PlantInputError(f'disturbance force must have shape (3,), got {f.shape}')
        event = _event(pk.FORCE)
        event['force_n'] = f
        if pk.apply_event(self.record, 0, event, 0) != pk.STATUS_OK:
            raise PlantInputError(f'disturbance force must be finite, got {f.tolist()}')

    def drop_payload(self, mass_kg: float) -> float:
        """Airdrop ``mass_kg`` now; return the new total mass, kg.

        Raises
        ------
        quad_sim.plant.payload.DropError
            Negative, NaN, or more than the remaining payload.
        """
        m = finite_number(mass_kg, 'drop mass_kg', DropError)
        event = _event(pk.DROP)
        event['mass_kg'] = m
        status = pk.apply_event(self.record, 0, event, 0)
        if status == pk.STATUS_BAD_MASS:
            raise DropError(f'drop mass_kg must be >= 0, got {mass_kg!r}')
        if status == pk.STATUS_EXCEEDS_PAYLOAD:
            raise DropError(
                f'drop mass_kg {m!r} exceeds the remaining payload {self.payload_kg!r} kg '
                f'(mass would fall below the airframe mass {self._vehicle.airframe_mass_kg} kg)')
        return self.mass_kg

    def set_flow(self, profile, points=None) -> None:
        """Replace the payload flow profile from now on (None stops it).

        Parameters
        ----------
        profile : FlowProfile or float or None
            A :class:`quad_sim.plant.payload.FlowProfile`, None to stop the flow,
            or the profile's absolute start time in s when ``points`` is given.
        points : sequence of (time_from_start_s, rate_kg_s), optional
            With a start time: ``set_flow(start_time_s, points)`` is
            ``set_flow(FlowProfile(start_time_s, points))``.

        Raises
        ------
        quad_sim.plant.payload.FlowProfileError
            Negative or non-finite rate, bad times, too many points.
        """
        if points is not None:
            profile = FlowProfile(profile, points)
        pk.apply_event(self.record, 0, flow_event(profile), 0)
        self._flow = profile

    # -- read-outs -------------------------------------------------------------
    @property
    def vehicle(self):
        """The VehicleParams that fly (the nominal ones under ideal conditions)."""
        return self._vehicle

    @property
    def conditions(self):
        """The :class:`quad_sim.conditions.Conditions` this plant flies under (None: ideal)."""
        return self._conditions

    @property
    def mixer(self) -> Mixer:
        """The mixer the flight controller allocates with (Eq. 9, the nominal vehicle)."""
        return self._mixer

    def measured_odometry(self, tick: int) -> Optional[tuple]:
        """The state estimate of ``tick``: (position (3) m, unit quaternion xyzw (4),
        base_link velocity (3) m/s, body rates (3) rad/s), or None if the state
        has no valid attitude.

        The measurement the controllers get (``quad_sim.plant.kernel.measure``):
        the truth under ideal conditions, else with the sensor errors and
        latency. Call once per tick, in order.
        """
        out = self._measured
        if pk.measure(self.record, 0, int(tick), out) != pk.STATUS_OK:
            return None
        values = out.tolist()
        return (tuple(values[0:3]), tuple(values[3:7]), tuple(values[7:10]),
                tuple(values[10:13]))

    def measured_message(self, tick: int) -> Optional[tuple]:
        """What a node publishes as the measurement of ``tick``: the layout of
        :meth:`measured_odometry`, or None if the state has no valid attitude.

        The estimate as the sensor model made it, before the decoding's
        normalisation: normalising a unit quaternion again can change its last
        bit, so the message carries the estimate's quaternion and the
        subscribers' ``unit_quaternion`` turns it into exactly the floats the
        offline engine flies (:meth:`measured_odometry`'s). Without a sensor
        model it is the truth with the state's raw quaternion (today's
        ``/quad/odom``). Call instead of :meth:`measured_odometry`, once per
        tick, in order.
        """
        if pk.measure(self.record, 0, int(tick), self._measured) != pk.STATUS_OK:
            return None
        sensor = self.record['sensor']
        if not sensor['enabled'][0]:
            s = self.state
            return (tuple(s.position_m), tuple(s.quaternion_xyzw),
                    rotate_world_to_body(s.quaternion_xyzw, s.velocity_m_s),
                    tuple(s.body_rates_rad_s))
        slot = pk.delivered_slot(int(sensor['latency_ticks'][0]), int(tick))
        values = sensor['history'][0][slot].tolist()
        return (tuple(values[0:3]), tuple(values[3:7]), tuple(values[7:10]),
                tuple(values[10:13]))

    @property
    def physics_dt_s(self) -> float:
        """RK4 substep, s."""
        return self._dt

    @property
    def step_count(self) -> int:
        """Substeps integrated since construction."""
        return int(self._state['steps'][0])

    @property
    def time_s(self) -> float:
        """Simulation time, s (= step_count * physics_dt_s)."""
        return self.step_count * self._dt

    @property
    def state(self) -> PlantState:
        """Current state snapshot."""
        return PlantState.of_values(self._x)

    @property
    def state_values(self) -> tuple[float, ...]:
        """Current (17,) state as a tuple of floats (layout of :mod:`quad_sim.plant.dynamics`).

        What :attr:`state` holds, without its five arrays: for hot loops.
        """
        return tuple(self._x.tolist())

    @property
    def state_vector(self) -> np.ndarray:
        """Current (17,) state vector (a copy)."""
        return self._x.copy()

    @property
    def mass_kg(self) -> float:
        """Current total mass, kg."""
        return float(self._state['mass_kg'][0])

    @property
    def payload_kg(self) -> float:
        """Current payload, kg."""
        return float(self._state['payload_kg'][0])

    @property
    def flow(self) -> FlowProfile | None:
        """Active flow profile, or None."""
        return self._flow

    @property
    def payload_empty_time_s(self) -> float | None:
        """When the payload reached 0, or None."""
        t = float(self._state['empty_time_s'][0])
        return None if math.isnan(t) else t

    @property
    def on_ground(self) -> bool:
        """True while resting on the ground."""
        return bool(self._state['on_ground'][0])

    @property
    def disturbance_force_n(self) -> np.ndarray:
        """Held external force, (3,) N, world ENU."""
        return readonly_array(self._state['force'][0])

    @property
    def saturation(self) -> SaturationReport:
        """Report of the held command's allocation."""
        if self._report is None:
            p = self.record['params'][0]
            self._report = SaturationReport.of_allocation(self._allocation, p['speed_sq_min'],
                                                          p['speed_sq_max'])
        return self._report

    @property
    def wrench_command(self) -> np.ndarray:
        """Held requested wrench [U1 N, U2, U3, U4 N m]."""
        return readonly_array(self._state['wrench'][0])

    @property
    def rotor_speed_command_rad_s(self) -> np.ndarray:
        """Held (clipped) rotor speed command, (4,) rad/s."""
        return readonly_array(self._state['command'][0])

    def _current_derivative(self) -> np.ndarray:
        out = np.empty(STATE_SIZE)
        pk.derivative(self.record, 0, out)
        return out

    @property
    def linear_acceleration_m_s2(self) -> np.ndarray:
        """Acceleration the dynamics apply now, (3,) m/s^2, world ENU.

        Zero while resting (unless the lift-off condition already holds).
        Reflects a drop or a new command at once.
        """
        return readonly_array(self._current_derivative()[3:6])

    @property
    def angular_acceleration_rad_s2(self) -> np.ndarray:
        """Body angular acceleration now, (3,) rad/s^2, base_link FLU."""
        return readonly_array(self._current_derivative()[10:13])

    # -- integration -----------------------------------------------------------
    def advance(self, duration_s: float) -> AdvanceReport:
        """Integrate ``duration_s`` in RK4 substeps of ``physics_dt_s``.

        Parameters
        ----------
        duration_s : float, s
            A whole number (>= 0) of substeps.

        Returns
        -------
        AdvanceReport
            Contact transitions and payload-empty time within this call.

        Raises
        ------
        PlantInputError
            Negative, non-finite, or not a whole number of substeps.
        PlantDivergedError
            The state became non-finite.
        """
        if not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s)
                and duration_s >= 0):
            raise PlantInputError(f'duration_s must be finite and >= 0, got {duration_s!r}')
        ratio = duration_s / self._dt
        n = round(ratio)
        if abs(ratio - n) > _SUBSTEP_TOLERANCE:
            raise PlantInputError(
                f'duration_s {duration_s!r} is not a whole number of substeps of '
                f'{self._dt!r} s ({ratio!r} substeps)')
        return self.advance_steps(n)

    def advance_steps(self, n_steps: int) -> AdvanceReport:
        """Integrate ``n_steps`` RK4 substeps (see :meth:`advance`)."""
        if isinstance(n_steps, bool) or int(n_steps) != n_steps or n_steps < 0:
            raise PlantInputError(f'n_steps must be a non-negative integer, got {n_steps!r}')
        empty_before = self.payload_empty_time_s
        events = self._integrate(self.step_count + int(n_steps))
        empty = self.payload_empty_time_s
        return AdvanceReport(tuple(events), empty if empty != empty_before else None)

    def end_tick(self, wrench) -> bool:
        """Hold ``wrench`` (as :meth:`hold_command`) and integrate ``substeps`` substeps.

        One kernel call: the simulator's tick. Returns whether a rotor was
        clipped; the contact events are not reported.
        """
        target = self.step_count + int(self.record['params']['substeps'][0])
        try:
            u1, u2, u3, u4 = wrench
            status = pk.end_tick(self.record, 0, float(u1), float(u2), float(u3), float(u4))
        except (TypeError, ValueError):
            status = pk.STATUS_BAD_COMMAND
        if status == pk.STATUS_BAD_COMMAND:
            self._hold(wrench)                   # raises, naming the bad component
        self._report = None
        if status == pk.STATUS_LOG_FULL or self._state['contacts'][0]:
            self._integrate(target, status)
        elif status == pk.STATUS_DIVERGED:
            self._diverged()
        return bool(self._state['saturated'][0])

    def _integrate(self, target: int, status=None) -> list[ContactEvent]:
        """Advance until the clock is at substep ``target``; the contacts on the way.

        ``status``: of a kernel call already made (its contacts not read yet).
        """
        events: list[ContactEvent] = []
        s = self._state
        while True:
            if status is None:
                s['contacts'] = 0
                status = pk.advance(self.record, 0, target - self.step_count)
            count = int(s['contacts'][0])
            if count:
                row = s[0]
                events += [ContactEvent(float(row['contact_time_s'][k]),
                                        _CONTACT_KINDS[int(row['contact_kind'][k])],
                                        tuple(row['contact_velocity'][k].tolist()))
                           for k in range(count)]
                s['contacts'] = 0
            if status == pk.STATUS_DIVERGED:
                self._diverged()
            if status != pk.STATUS_LOG_FULL and self.step_count >= target:
                return events
            status = None

    def _diverged(self):
        raise PlantDivergedError(f'the plant state is not finite at t = {self.time_s:.6f} s: '
                                 f'{self._x.tolist()}')


_CONTACT_KINDS = {pk.LIFTOFF: ContactKind.LIFTOFF, pk.TOUCHDOWN: ContactKind.TOUCHDOWN}


def _event(kind: int) -> np.ndarray:
    event = pk.new_records(pk.EVENT)
    event['kind'] = kind
    return event


def batch_records(plants) -> np.ndarray:
    """The records of several plants as one batch array (copies; no contact log)."""
    records = pk.records(np.concatenate([plant.record for plant in plants]))
    records['params']['log_contacts'] = False
    records['state']['contacts'] = 0
    return records
