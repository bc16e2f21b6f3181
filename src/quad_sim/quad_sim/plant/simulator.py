"""The simulator's tick logic, shared by ``quad_sim_node`` and the offline engine.

Pure (no rclpy). One tick k of docs/design.md section 4, seen from the plant:

1. :meth:`SimulatorCore.begin_tick` applies every event due at t_k (payload
   drops, flow profiles, disturbance forces, in stamp order) and returns what
   is published at t_k: the state, and whether the ground-truth mass or
   disturbance must be published now (every ``truth_every_ticks`` and on
   every discrete change).
2. The caller obtains the wrench command stamped t_k (the node waits for it
   on the topic; the offline engine calls the controllers).
3. :meth:`SimulatorCore.end_tick` holds that command and integrates the plant
   to t_k+1 in ``physics_substeps`` RK4 substeps.

Keeping this in one place is what makes the offline engine's trajectory
equal the lockstep ROS run's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Sequence, Union

import numpy as np

from quad_common.config import Schedule, VehicleParams
from quad_common.lockstep import EventQueue

from quad_sim.plant import kernel as plant_kernel
from quad_sim.plant.payload import FlowProfile, flow_event
from quad_sim.plant.model import Plant


class EventError(ValueError):
    """An event cannot be applied (e.g. a drop larger than the payload left)."""


@dataclass(frozen=True)
class PayloadDrop:
    """Release ``mass_kg`` of payload at once (airdrop), kg."""

    mass_kg: float


@dataclass(frozen=True)
class PayloadFlow:
    """Release payload at a piecewise-linear rate from ``start_ns`` on.

    ``profile`` holds (time_from_start_s, rate_kg_s) points, linear between
    points and held after the last; one point means a constant rate.
    """

    start_ns: int
    profile: tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class DisturbanceForce:
    """External force in ``world`` in effect from the event on, N."""

    force_n: tuple[float, float, float]


Event = Union[PayloadDrop, PayloadFlow, DisturbanceForce]


@dataclass(frozen=True)
class TickOutput:
    """What the simulator publishes at t_k.

    Attributes
    ----------
    tick, time_ns : int
        k and t_k.
    publish_truth : bool
        True when ``/quad/true_mass`` and ``/quad/true_disturbance`` are due
        (every ``truth_every_ticks`` ticks, and at a tick where an event
        changed mass or disturbance).
    applied : tuple of Event
        Events applied at this tick.
    rejected : tuple of (Event, str)
        Events refused at this tick, with the reason.
    """

    tick: int
    time_ns: int
    publish_truth: bool
    applied: tuple
    rejected: tuple


class SimulatorCore:
    """Plant + event queue + tick counter on the shared schedule.

    Parameters
    ----------
    vehicle : VehicleParams
    schedule : Schedule
    payload_kg : float or None
        Initial payload (default: full load).
    initial_position_m : (3,) sequence or None
        Initial position in ``world``; z must be 0 (resting on the ground)
        unless the caller wants to start airborne.
    conditions : quad_sim.conditions.Conditions or None
        Sensing, actuation and plant deviations (None: ideal). ``vehicle``
        stays the nominal one (what the controllers know).
    """

    def __init__(self, vehicle: VehicleParams, schedule: Schedule,
                 payload_kg: Optional[float] = None,
                 initial_position_m: Optional[Sequence[float]] = None, conditions=None):
        self.vehicle = vehicle
        self.schedule = schedule
        self.plant = Plant(vehicle, physics_dt_s=schedule.physics_dt_s, payload_kg=payload_kg,
                           position_m=initial_position_m, substeps=schedule.physics_substeps,
                           conditions=conditions)
        self.events: EventQueue[Event] = EventQueue()
        self.tick = 0
        self._processed_ns = -1      # t_k of the newest tick whose events were applied
        self._truth_dirty = True

    @property
    def time_ns(self) -> int:
        """t_k of the current tick, ns."""
        return self.schedule.tick_time_ns(self.tick)

    def schedule_event(self, stamp_ns: int, event: Event) -> bool:
        """Queue an event for the first tick at or after ``stamp_ns``; True if late.

        A flow profile or a disturbance force replaces the previous one of
        its kind: one stamped before the newest of its kind already applied
        raises :class:`~quad_common.lockstep.OutOfOrderEvent` (nothing is
        queued). Drops add up, so a late drop is applied at once.
        """
        return self.events.push(stamp_ns, event, self._processed_ns, key=_order_key(event))

    def _apply(self, event: Event) -> None:
        plant = self.plant
        if isinstance(event, PayloadDrop):
            plant.drop_payload(event.mass_kg)
        elif isinstance(event, PayloadFlow):
            plant.set_flow(event.start_ns * 1e-9, event.profile)
        elif isinstance(event, DisturbanceForce):
            plant.set_disturbance_force(event.force_n)
        else:
            raise TypeError(f'unknown event {event!r}')

    def begin_tick(self) -> TickOutput:
        """Apply the events due at t_k; say what to publish."""
        applied, rejected = [], []
        self._processed_ns = self.time_ns
        for event in self.events.pop_due(self.time_ns):
            try:
                self._apply(event)
            except ValueError as exc:
                rejected.append((event, str(exc)))
            else:
                applied.append(event)
                self._truth_dirty = True
        publish_truth = self._truth_dirty or self.tick % self.schedule.truth_every_ticks == 0
        self._truth_dirty = False
        return TickOutput(self.tick, self.time_ns, publish_truth, tuple(applied),
                          tuple(rejected))

    def end_tick(self, wrench_command: Optional[Sequence[float]], report: bool = True):
        """Hold ``wrench_command`` (U1 N, U2..U4 N m; None keeps the last) and step to t_k+1.

        Returns the plant's saturation report for the command (or None; always
        None with ``report=False``, which skips building it: the offline
        engine's hot path, same trajectory). One compiled call holds the
        command and integrates the substeps. Raises
        :class:`~quad_sim.plant.model.PlantDivergedError` if the state is no longer
        finite (the physics cannot go on).
        """
        saturation = None
        if wrench_command is None:
            self.plant.advance_steps(self.schedule.physics_substeps)
        else:
            if not all(math.isfinite(u) for u in wrench_command):
                raise EventError(f'wrench command {tuple(wrench_command)} is not finite')
            self.plant.end_tick(wrench_command)
            if report:
                saturation = self.plant.saturation
        self.tick += 1
        return saturation

    def pending_events(self) -> np.ndarray:
        """The queued events as kernel events (``plant_kernel.EVENT``), in the order they apply.

        ``stamp_ns`` is the time each is due. A flow profile (or a drop mass
        that is not a number) the plant would refuse is left out, as
        :meth:`begin_tick` refuses it; the kernel checks the rest when it applies.
        """
        rows = []
        for due_ns, event in self.events.pending():
            try:
                row = event_record(event)
            except ValueError:          # a profile or a mass the plant refuses
                continue
            row['stamp_ns'] = due_ns
            rows.append(row)
        return plant_kernel.records(np.concatenate(rows)) if rows else \
            plant_kernel.new_records(plant_kernel.EVENT, 0)


def event_record(event: Event) -> np.ndarray:
    """The kernel event (a length-1 ``plant_kernel.EVENT``) of a simulator event.

    Raises FlowProfileError for a flow profile the plant refuses.
    """
    if isinstance(event, PayloadFlow):
        return flow_event(FlowProfile(event.start_ns * 1e-9, event.profile))
    row = plant_kernel.new_records(plant_kernel.EVENT)
    if isinstance(event, PayloadDrop):
        row['kind'] = plant_kernel.DROP
        row['mass_kg'] = float(event.mass_kg)
    elif isinstance(event, DisturbanceForce):
        row['kind'] = plant_kernel.FORCE
        force = np.asarray(event.force_n, dtype=float)
        # The plant refuses another shape; a NaN is refused alike.
        row['force_n'] = force if force.shape == (3,) else math.nan
    else:
        raise TypeError(f'unknown event {event!r}')
    return row


def _order_key(event: Event):
    """Kind of a state-setting event for the time-order check (None: drops add up)."""
    if isinstance(event, PayloadFlow):
        return 'payload flow'
    if isinstance(event, DisturbanceForce):
        return 'disturbance force'
    return None
