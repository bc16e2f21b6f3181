"""``quad_sim_node``: the plant as a ROS 2 node (docs/design.md sections 3 and 4).

Publishes
    ``/clock`` (rosgraph_msgs/Clock, every tick, lockstep only),
    ``/quad/odom`` (nav_msgs/Odometry, every tick: the state estimate the
    controllers fly, pose in ``world``, twist in ``base_link``),
    ``/quad/ground_truth/odom`` (the same layout, every tick: the plant's true
    state; equal to ``/quad/odom`` byte for byte under conditions without a
    sensor model, e.g. ``ideal``), ``/quad/rotor_speeds`` (sensor_msgs/JointState, every tick),
    ``/quad/true_mass`` (geometry_msgs/InertiaStamped) and
    ``/quad/true_disturbance`` (geometry_msgs/WrenchStamped, ``world``), both
    every ``truth_every_ticks`` and at every tick where an event changed them.
Subscribes
    ``/quad/wrench_cmd`` (the command stamped t_k is awaited at tick k in
    lockstep), ``/quad/payload/drop``, ``/quad/payload/flow``,
    ``/quad/disturbance/force`` (events, applied at the first tick at or
    after their stamp).

Flight conditions (parameter ``conditions``: a shipped name of
``config/conditions/`` or a file, default ``ideal``; :mod:`quad_sim.conditions`)
set how the flown vehicle differs from the nominal ``vehicle.yaml`` and what
the state estimate on ``/quad/odom`` is: the truth, or with the sensor
model's noise, bias and latency (:meth:`quad_sim.plant.model.Plant.measured_message`).

Lockstep: the node owns time. It does not tick until its start barrier is
met (the named peers are in the graph, the odometry and wrench topics are
matched here, and every node of ``start_barrier.ready_nodes`` has raised its
latched ``/quad/<node>/ready`` flag: its own ends of its links are matched,
see :mod:`quad_common.readiness`), then loops: apply due events, publish t_k, wait for the wrench
stamped t_k, integrate to t_k+1. A peer that stays silent costs a missed
deadline per tick (``deadline_timeout_s`` of wall time, the last command is
held), never a hang. With ``duration_s`` > 0 the node stops by itself after
that much simulated time and exits 0.

Realtime: a steady wall-clock timer integrates one tick per period with the
newest command; messages are stamped with the ROS clock. With
``start_barrier.realtime`` (``run_scenario`` sets it) the timer starts only
once the same start barrier is met, so that no node is still importing when
the vehicle's clock runs; without it the clock runs from start-up, for
nodes started by hand.

Input validation (one rate-limited log line per topic and field naming the
value; each refused message is counted in the summary's ``rejected_messages``)

- ``/quad/wrench_cmd``: refused if a field is non-finite, the frame is not
  ``base_link``, the force has x or y components, U1 is outside
  [0, max thrust] or a torque is beyond what the rotors produce
  (:class:`~quad_common.limits.InputLimits`); within those the mixer
  saturates per rotor (``saturated_ticks``). A refused command answers no
  tick (anyone can publish on the topic): the tick waits for a valid one or
  its deadline. The first valid command per stamp wins, a second is
  refused; in lockstep a command stamped before the newest valid one and
  the newest tick integrated is refused as out of time order.
- ``/quad/payload/drop``: refused if non-finite, not in ``base_link``,
  <= 0 kg or more than the vehicle's whole payload; at its tick, if more
  than the payload still on board (nothing is released).
- ``/quad/payload/flow``: refused unless the one joint is ``payload_flow``,
  every rate is finite and within [0, ``limits.max_flow_rate_kg_s``], and
  the times are >= 0 and increasing.
- ``/quad/disturbance/force``: refused if non-finite, not in ``world``, with
  a torque, or with a magnitude above ``limits.max_disturbance_force_n``.
- Events out of time order: a flow profile or a disturbance force stamped
  before the newest one of its kind already applied is refused (it would
  undo a newer command). A late event (its time passed, but newer than
  any applied) is applied at once, logged and counted in ``late_events``;
  drops add up, so a late drop is always applied at once.

Command-loss failsafe (:mod:`quad_sim.plant.failsafe`): after
``failsafe.missed_ticks`` consecutive ticks without a valid wrench command
(lockstep: missed deadlines; a valid command that arrives late, after its
tick, shows a slow but live controller and restarts the count; the last
command is held until then) or ``failsafe.command_timeout_s`` of wall time
without one (realtime), the node flies the onboard "land" behaviour
instead: level attitude, descent at ``failsafe.descent_rate_m_s``, motors
off on the ground. It logs that once, counts ``failsafe_activations`` and
``failsafe_ticks``, and returns to the commands when a valid one arrives.
Before the first valid command the vehicle rests (motors off): no failsafe.
"""

from __future__ import annotations

import sys
import time
from typing import Optional

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import InertiaStamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, String, UInt32
from trajectory_msgs.msg import JointTrajectory

from quad_common import topics
from quad_common import diagnostics
from quad_common.config import ConfigError, load_schedule, load_vehicle
from quad_common.diagnostics import DIAGNOSTICS_PERIOD_S, DIAGNOSTICS_TOPIC, diagnostics_msg
from quad_common.conversions import (InvalidMessage, clock_bytes, force_from_msg,
                                     inertia_msg, odometry_bytes, payload_drop_from_msg,
                                     payload_flow_from_msg, received_stamp_ns,
                                     rotor_speeds_bytes, stamp_to_ns, wrench_command_from_bytes,
                                     wrench_msg)
from quad_common.limits import (DEFAULT_MAX_DISTURBANCE_FORCE_N, MAX_FLOW_RATE_SPEC,
                                InputLimits)
from quad_common.lockstep import (Arrival, InputRule, OutOfOrderEvent, TickGate, duplicate_stamp,
                                  lead_refusal, out_of_order)
from quad_common.node_base import (MODES, STEADY_CLOCK, PublisherWatch, ThrottledLog,
                                   declare_realtime_priority, run_node)
from quad_common.param_spec import ParamSpec, field_specs
from quad_common.params import declare, declare_specs, reject_unknown_overrides
from quad_common.qos import CLOCK_QOS, EVENT_QOS, LATCHED_QOS, STREAM_QOS
from quad_common.readiness import LinkCheck, parse_link_counts, ready_topic_of
from quad_common.rotations import rotate_world_to_body

from quad_sim.conditions import DEFAULT_CONDITIONS, load_conditions
from quad_sim.plant.failsafe import LandingFailsafe, LandingParams
from quad_sim.plant.model import PlantDivergedError
from quad_sim.plant.simulator import (DisturbanceForce, PayloadDrop, PayloadFlow,
                                      SimulatorCore)


#: The node's parameters besides ``mode``, ``config_dir`` and
#: ``initial_payload_kg`` (its range is the vehicle's payload): one table,
#: declared with its descriptors (``quad_common.params.declare_specs``).
PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('conditions', DEFAULT_CONDITIONS,
              'flight conditions: a name of config/conditions/ (ideal, realistic) or a '
              'conditions file path'),
    ParamSpec('duration_s', 0.0, 'stop after this much simulated time, s (0 = run until '
              'shut down)', 0.0, 1e6),
    ParamSpec('start_barrier.nodes', [''],
              'node names that must be in the graph before tick 0'),
    ParamSpec('start_barrier.topics', [''],
              'topics (relative to /quad) between other nodes that must each show a '
              'publisher and a subscriber in the graph before tick 0'),
    ParamSpec('start_barrier.odom_subscribers', 1,
              'matched /quad/odom subscriptions needed before tick 0', 0, 100),
    ParamSpec('start_barrier.publishers', ['wrench_cmd=1'],
              '<topic>=<count> for inputs (wrench_cmd and the event topics) that must '
              'match that many publishers before tick 0'),
    ParamSpec('start_barrier.scenario_player', False,
              'wait for the scenario player\'s events (its published_events count) '
              'before tick 0'),
    ParamSpec('start_barrier.ready_nodes', [''],
              'nodes (in /quad) whose latched <node>/ready flag must be true before '
              'tick 0: each says its own links are matched (quad_common.readiness)'),
    ParamSpec('start_barrier.subscribers', [''],
              '<topic>=<count> for outputs (besides /quad/odom) that must match '
              'that many subscriptions before tick 0'),
    # For nodes started by hand, which count no setpoints in (start_barrier.received):
    # at 0.1 s a pid run, whose position controller waits for no estimate, once
    # computed tick 0 without its setpoint. run_scenario's runs do count them, and
    # settle 0.1 s (quad_sim.orchestrator.SETTLE_S).
    ParamSpec('start_barrier.settle_s', 0.5,
              'wall time to wait after the barrier is met, s', 0.0, 60.0),
    ParamSpec('start_barrier.timeout_s', 60.0,
              'give up (exit 1) if the barrier is not met in this wall time, s', 0.1, 3600.0),
    ParamSpec('start_barrier.realtime', False,
              'realtime: meet the same start barrier before the clock starts (run_scenario '
              'sets it; false: tick from start-up, for nodes started by hand in any order)'),
    ParamSpec('limits.max_disturbance_force_n', DEFAULT_MAX_DISTURBANCE_FORCE_N,
              'largest accepted disturbance force magnitude, N', 0.0, 1e5),
    MAX_FLOW_RATE_SPEC,
    ParamSpec('deadline_timeout_s', 0.0,
              'lockstep: wall time to wait for a command before a missed deadline, s '
              '(0 = the schedule\'s)', 0.0, 600.0),
    ParamSpec('failsafe.missed_ticks', 5,
              'lockstep: consecutive ticks without a valid wrench command (missed deadline '
              'or refused) after which the land failsafe takes over', 1, 1_000_000),
    ParamSpec('failsafe.command_timeout_s', 0.2,
              'realtime: wall time without a valid wrench command after which the land '
              'failsafe takes over, s', 0.001, 3600.0),
    *(spec for spec in field_specs(LandingParams(), 'failsafe')
      if spec.name == 'failsafe.descent_rate_m_s'),
)


class QuadSimNode(Node):
    """The variable-mass quadrotor plant node."""

    def __init__(self, **kwargs):
        super().__init__('quad_sim', namespace=topics.NAMESPACE, **kwargs)
        self.mode = declare(self, 'mode', 'lockstep',
                            'time mode: lockstep (this node owns time) or realtime',
                            choices=MODES)
        config_dir = declare(self, 'config_dir', '',
                             'directory with vehicle.yaml and schedule.yaml; '
                             'empty = $QUAD_CONFIG_DIR or the installed copy')
        declare_realtime_priority(self)
        vehicle = load_vehicle(f'{config_dir}/vehicle.yaml' if config_dir else None)
        self.schedule = load_schedule(f'{config_dir}/schedule.yaml' if config_dir else None)
        payload_kg = declare(self, 'initial_payload_kg', vehicle.max_payload_kg,
                             'payload on board at t = 0, kg', 0.0, vehicle.max_payload_kg)
        values = declare_specs(self, PARAMETERS)
        self.duration_s = values['duration_s']
        self.barrier_nodes = list(values['start_barrier.nodes'])
        self.barrier_topics = list(values['start_barrier.topics'])
        self.barrier_odom_subscribers = values['start_barrier.odom_subscribers']
        self.barrier_publishers = parse_link_counts(values['start_barrier.publishers'],
                                                    'start_barrier.publishers')
        self.barrier_player = values['start_barrier.scenario_player']
        self.barrier_ready_nodes = list(values['start_barrier.ready_nodes'])
        self.barrier_subscribers = parse_link_counts(values['start_barrier.subscribers'],
                                                     'start_barrier.subscribers')
        self.barrier_settle_s = values['start_barrier.settle_s']
        self.barrier_timeout_s = values['start_barrier.timeout_s']
        self.barrier_in_realtime = values['start_barrier.realtime']
        self.max_disturbance_n = values['limits.max_disturbance_force_n']
        self.max_flow_kg_s = values['limits.max_flow_rate_kg_s']
        deadline_timeout_s = values['deadline_timeout_s']
        self.failsafe_missed_ticks = values['failsafe.missed_ticks']
        self.failsafe_timeout_s = values['failsafe.command_timeout_s']
        descent_rate_m_s = values['failsafe.descent_rate_m_s']
        reject_unknown_overrides(self)
        self.failsafe = LandingFailsafe(vehicle, LandingParams(descent_rate_m_s=descent_rate_m_s))
        self.barrier_nodes = [n for n in self.barrier_nodes if n]
        self.barrier_topics = [self.resolve_topic_name(t) for t in self.barrier_topics if t]
        self.barrier_ready_nodes = [n for n in self.barrier_ready_nodes if n]
        # ConfigError (naming the file and key) ends the node before it joins the graph.
        self.conditions = load_conditions(values['conditions'] or DEFAULT_CONDITIONS,
                                          config_dir or None)
        # Without a sensor model /quad/odom is the truth message itself (no re-encoding).
        self.measured = self.conditions.sensors.enabled

        self.core = SimulatorCore(vehicle, self.schedule, payload_kg=payload_kg,
                                  conditions=self.conditions)
        self.limits = InputLimits.for_vehicle(vehicle)
        self.gate = TickGate(self.schedule, 1, [InputRule('wrench')],
                             deadline_timeout_s=deadline_timeout_s or None)
        self.command: Optional[tuple] = None
        self.failsafe_active = False
        self.ticks_without_command = 0          # lockstep: consecutive
        self.last_command_wall_s: Optional[float] = None   # realtime
        self.newest_command_ns = -1              # realtime: for the time-order check
        self.wrench_messages = 0                 # taken on /quad/wrench_cmd, valid or not
        self.throttled = ThrottledLog(self.get_logger())
        self.counters = {'ticks': 0, 'missed_deadlines': 0, 'rejected_messages': 0,
                         'late_events': 0, 'saturated_ticks': 0,
                         'failsafe_activations': 0, 'failsafe_ticks': 0}
        self.realtime_origin_ns: Optional[int] = None
        self.finished = False   # realtime: duration_s reached
        self.ticking_since: Optional[float] = None   # wall time of tick 0 (monotonic)
        self.ticking_until: Optional[float] = None   # wall time of the last tick

        # Controllers command only in this mode (quad_common.time_mode).
        self.pub_time_mode = self.create_publisher(String, topics.TIME_MODE, LATCHED_QOS)
        self.pub_time_mode.publish(String(data=self.mode))
        self.pub_clock = self.create_publisher(ClockMsg, topics.CLOCK, CLOCK_QOS)
        self.pub_diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics, clock=STEADY_CLOCK)
        self.pub_odom = self.create_publisher(Odometry, topics.ODOM, STREAM_QOS)
        self.pub_truth_odom = self.create_publisher(Odometry, topics.GROUND_TRUTH_ODOM,
                                                    STREAM_QOS)
        self.pub_rotors = self.create_publisher(JointState, topics.ROTOR_SPEEDS, STREAM_QOS)
        self.pub_mass = self.create_publisher(InertiaStamped, topics.TRUE_MASS, STREAM_QOS)
        self.pub_disturbance = self.create_publisher(WrenchStamped, topics.TRUE_DISTURBANCE,
                                                     STREAM_QOS)
        # Raw, decoded by quad_common.cdr: the one message the simulator takes every tick.
        self.sub_wrench = self.create_subscription(WrenchStamped, topics.WRENCH_CMD,
                                                   self._on_wrench, STREAM_QOS, raw=True)
        self.publisher_watch = PublisherWatch(self, self.throttled)
        self.publisher_watch.add(topics.WRENCH_CMD, self.sub_wrench)
        self.create_timer(1.0, self.publisher_watch.check, clock=STEADY_CLOCK)
        self.events_expected: Optional[int] = None
        self.events_received = 0
        self.create_subscription(UInt32, topics.PLAYER_PUBLISHED_EVENTS, self._on_player_count,
                                 LATCHED_QOS)
        self.ready_flags = {name: False for name in self.barrier_ready_nodes}
        for name in self.barrier_ready_nodes:
            self.create_subscription(
                Bool, ready_topic_of(name),
                lambda msg, name=name: self.ready_flags.__setitem__(name, bool(msg.data)),
                LATCHED_QOS)
        self.links = LinkCheck()
        outputs = {topics.CLOCK: self.pub_clock, topics.ROTOR_SPEEDS: self.pub_rotors,
                   topics.GROUND_TRUTH_ODOM: self.pub_truth_odom,
                   topics.TRUE_MASS: self.pub_mass, topics.TRUE_DISTURBANCE: self.pub_disturbance}
        for topic, count in self.barrier_subscribers.items():
            if topic not in outputs:
                raise ConfigError('parameters', 'start_barrier.subscribers',
                                  f'{topic!r} is not one of {sorted(outputs)}')
            self.links.expect_subscribers(topic, outputs[topic], count)
        inputs = {topics.WRENCH_CMD: self.sub_wrench,
                  topics.PAYLOAD_DROP: self.create_subscription(
                      InertiaStamped, topics.PAYLOAD_DROP, self._on_drop, EVENT_QOS),
                  topics.PAYLOAD_FLOW: self.create_subscription(
                      JointTrajectory, topics.PAYLOAD_FLOW, self._on_flow, EVENT_QOS),
                  topics.DISTURBANCE_FORCE: self.create_subscription(
                      WrenchStamped, topics.DISTURBANCE_FORCE, self._on_disturbance, EVENT_QOS)}
        for topic, count in self.barrier_publishers.items():
            if topic not in inputs:
                raise ConfigError('parameters', 'start_barrier.publishers',
                                  f'{topic!r} is not one of {sorted(inputs)}')
            self.links.expect_publishers(topic, inputs[topic], count)
        waits = self.mode == 'lockstep' or self.barrier_in_realtime
        if not waits:
            self.start_realtime_clock()
        self.get_logger().info(
            f'{self.mode} mode, {1.0 / self.schedule.tick_period_s:g} Hz, '
            f'{self.core.plant.mass_kg:g} kg on the ground ({payload_kg:g} kg payload)'
            + ('; waiting for the start barrier' if waits else '; ticking'))
        self.get_logger().info(f'conditions {self.conditions.name}: '
                               f'{self.conditions.description}')

    # -- inputs ----------------------------------------------------------
    def _reject(self, topic: str, reason: str) -> None:
        self.counters['rejected_messages'] += 1
        # One line per topic and field per period (the reason starts with the field).
        self.throttled.warn(f'reject:{topic}:{reason.split(" ", 1)[0]}',
                            f'rejected message on {self.resolve_topic_name(topic)}: {reason}')

    def _now_ns(self) -> int:
        """Current simulation time: t_k in lockstep, plant time in realtime."""
        return self.core.time_ns

    def _event_stamp_ns(self, msg) -> int:
        """An event's effect time on the plant's clock; InvalidMessage for a malformed stamp."""
        stamp_ns = received_stamp_ns(msg.header.stamp)
        if self.mode == 'realtime' and stamp_ns != 0:
            # Realtime stamps are ROS (wall) time; the plant counts from its start.
            stamp_ns = max(1, stamp_ns - (self.realtime_origin_ns or 0))
        return stamp_ns

    def _schedule(self, topic: str, msg, stamp_ns: int, event) -> None:
        try:
            late = self.core.schedule_event(stamp_ns, event)
        except OutOfOrderEvent as exc:
            self._reject(topic, str(exc))
            return
        if late:
            self.counters['late_events'] += 1
            self.throttled.warn(f'late:{topic}', (
                f'late event on {self.resolve_topic_name(topic)}: stamped '
                f'{stamp_to_ns(msg.header.stamp) * 1e-9:.3f} s, received at '
                f'{self._now_ns() * 1e-9:.3f} s; applied at once'))

    def _on_wrench(self, data: bytes) -> None:
        self.wrench_messages += 1
        try:
            stamp_ns, command = wrench_command_from_bytes(data, self.limits)
        except InvalidMessage as exc:
            # Answers no tick: anyone can publish here (see TickGate.offer).
            self._reject(topics.WRENCH_CMD, str(exc))
            return
        now_ns = (self.core.time_ns if self.mode == 'lockstep'
                  else self.get_clock().now().nanoseconds)
        problem = lead_refusal(stamp_ns, now_ns, "the simulator's time")
        if problem is not None:
            self._reject(topics.WRENCH_CMD, problem)
            return
        if self.mode == 'lockstep':
            arrival = self.gate.offer('wrench', stamp_ns, command, time.monotonic())
            if arrival is Arrival.DUPLICATE:
                self._reject(topics.WRENCH_CMD, duplicate_stamp(stamp_ns))
            elif arrival is Arrival.OUT_OF_ORDER:
                integrated_ns = self.schedule.tick_time_ns(self.gate.last_released_tick)
                self._reject(topics.WRENCH_CMD, out_of_order(
                    stamp_ns, f'tick t = {integrated_ns * 1e-9:.6f} s already integrated'))
            elif arrival is Arrival.LATE:
                # Slow, not silent: the failsafe counts ticks with no command at all.
                self.ticks_without_command = 0
                self.throttled.warn('late:wrench', (
                    f'late message on {self.resolve_topic_name(topics.WRENCH_CMD)}: '
                    f'header.stamp is {stamp_ns * 1e-9:.6f} s, after its tick was integrated '
                    'at a missed deadline; not used'))
        else:
            if stamp_ns < self.newest_command_ns:
                self._reject(topics.WRENCH_CMD, out_of_order(
                    stamp_ns, f'the newest valid command, {self.newest_command_ns * 1e-9:.6f} s'))
                return
            if stamp_ns == self.newest_command_ns:
                self._reject(topics.WRENCH_CMD, duplicate_stamp(stamp_ns))
                return
            self.newest_command_ns = stamp_ns
            self.command = command
            self.last_command_wall_s = time.monotonic()

    def _on_player_count(self, msg: UInt32) -> None:
        self.events_expected = msg.data

    def _on_drop(self, msg: InertiaStamped) -> None:
        self.events_received += 1
        try:
            stamp_ns = self._event_stamp_ns(msg)
            mass_kg = payload_drop_from_msg(msg, self.core.vehicle.max_payload_kg)
        except InvalidMessage as exc:
            self._reject(topics.PAYLOAD_DROP, str(exc))
            return
        self._schedule(topics.PAYLOAD_DROP, msg, stamp_ns, PayloadDrop(mass_kg))

    def _on_flow(self, msg: JointTrajectory) -> None:
        self.events_received += 1
        try:
            stamp_ns = self._event_stamp_ns(msg)
            profile = payload_flow_from_msg(msg, self.max_flow_kg_s)
        except InvalidMessage as exc:
            self._reject(topics.PAYLOAD_FLOW, str(exc))
            return
        start_ns = stamp_ns if stamp_ns else self._now_ns()
        self._schedule(topics.PAYLOAD_FLOW, msg, stamp_ns, PayloadFlow(start_ns, tuple(profile)))

    def _on_disturbance(self, msg: WrenchStamped) -> None:
        self.events_received += 1
        try:
            stamp_ns = self._event_stamp_ns(msg)
            force = force_from_msg(msg, self.max_disturbance_n)
        except InvalidMessage as exc:
            self._reject(topics.DISTURBANCE_FORCE, str(exc))
            return
        self._schedule(topics.DISTURBANCE_FORCE, msg, stamp_ns, DisturbanceForce(force))

    # -- one tick --------------------------------------------------------
    def _publish_tick(self, stamp_ns: int) -> None:
        """Apply due events and publish the state at the current tick."""
        out = self.core.begin_tick()
        for event, reason in out.rejected:
            self._reject(_event_topic(event), f'{event}: {reason}')
        for event in out.applied:
            self.get_logger().info(f't = {self.core.time_ns * 1e-9:.3f} s: '
                                   f'{describe_event(event)} '
                                   f'(mass now {self.core.plant.mass_kg:.3f} kg)')
        plant = self.core.plant
        state = plant.state
        velocity_body = rotate_world_to_body(state.quaternion_xyzw, state.velocity_m_s)
        # Pre-serialized by quad_common.cdr: ~50 us less per tick than rclpy's path.
        truth = odometry_bytes(stamp_ns, state.position_m, state.quaternion_xyzw,
                               velocity_body, state.body_rates_rad_s)
        if self.measured:
            # The engine's measurement of the same tick index (batch._fly's tick).
            measured = plant.measured_message(out.tick)
            if measured is None:
                raise PlantDivergedError(f'no valid attitude to measure at t = '
                                         f'{self.core.time_ns * 1e-9:.6f} s: {state}')
            odom = odometry_bytes(stamp_ns, *measured)
        else:
            odom = truth
        # Odometry first: it starts the tick's chain of controllers, and each
        # publish costs ~0.1-0.2 ms here; the rest goes out while they compute.
        self.pub_odom.publish(odom)
        if self.mode == 'lockstep':
            self.pub_clock.publish(clock_bytes(stamp_ns))
        self.pub_rotors.publish(rotor_speeds_bytes(stamp_ns, state.rotor_speeds_rad_s))
        self.pub_truth_odom.publish(truth)
        if out.publish_truth:
            self.pub_mass.publish(inertia_msg(stamp_ns, topics.BODY_FRAME, plant.mass_kg,
                                              inertia_kg_m2=self.core.vehicle.inertia_kg_m2))
            self.pub_disturbance.publish(wrench_msg(stamp_ns, topics.WORLD_FRAME,
                                                    plant.disturbance_force_n, (0.0, 0.0, 0.0)))

    def _set_failsafe(self, active: bool, why: str) -> None:
        """Enter or leave the land failsafe, with one log line each way."""
        if active == self.failsafe_active:
            return
        self.failsafe_active = active
        if active:
            self.counters['failsafe_activations'] += 1
            self.get_logger().warning(
                f'failsafe: {why}; landing (level attitude, descent at '
                f'{self.failsafe.params.descent_rate_m_s:g} m/s, motors off on the ground)')
        else:
            self.get_logger().info(f'failsafe ended: {why}; following the commands again')

    def _publish_diagnostics(self) -> None:
        if self.failsafe_active:
            level, message = diagnostics.WARN, 'land failsafe: no valid wrench command'
        elif self.command is None:
            level, message = diagnostics.OK, 'resting: no wrench command yet'
        else:
            level, message = diagnostics.OK, 'flying the commands'
        self.pub_diagnostics.publish(diagnostics_msg(
            self.get_clock().now().to_msg(), self.get_fully_qualified_name(), level, message,
            {**self.summary(), 'failsafe_active': self.failsafe_active}))

    def _failsafe_command(self) -> tuple:
        state = self.core.plant.state
        return self.failsafe.command(state.position_m, state.velocity_m_s,
                                     state.quaternion_xyzw, state.body_rates_rad_s,
                                     self.core.plant.mass_kg)

    def _integrate(self, command) -> None:
        if self.failsafe_active:
            command = self._failsafe_command()
            self.counters['failsafe_ticks'] += 1
        report = self.core.end_tick(command)
        if report is not None and report.saturated:
            self.counters['saturated_ticks'] += 1
            self.throttled.warn('saturation', f't = {self.core.time_ns * 1e-9:.3f} s: '
                                              f'{report.describe()}')
        self.counters['ticks'] += 1

    def start_realtime_clock(self) -> None:
        """Realtime: integrate one tick per period of the steady clock from now on."""
        self.create_timer(self.schedule.tick_period_s, self._realtime_tick, clock=STEADY_CLOCK)

    def _realtime_tick(self) -> None:
        if self.finished:
            return
        if self.duration_s > 0 and self.core.time_ns >= self.duration_s * 1e9:
            self.finished = True
            return
        if self.realtime_origin_ns is None:
            self.realtime_origin_ns = self.get_clock().now().nanoseconds
            self.ticking_since = time.monotonic()
        self._publish_tick(self.realtime_origin_ns + self.core.time_ns)
        if self.last_command_wall_s is not None:
            silent_s = time.monotonic() - self.last_command_wall_s
            if silent_s > self.failsafe_timeout_s:
                self._set_failsafe(True, f'no valid /quad/wrench_cmd for {silent_s:.3f} s '
                                         '(failsafe.command_timeout_s '
                                         f'{self.failsafe_timeout_s:g})')
            else:
                self._set_failsafe(False, 'a valid /quad/wrench_cmd arrived')
        self._integrate(self.command)

    # -- lockstep loop ---------------------------------------------------
    def _barrier_met(self) -> Optional[str]:
        """None when every expected peer is up, else what is still missing."""
        present = set(self.get_node_names())
        missing = [n for n in self.barrier_nodes if n not in present]
        if missing:
            return f'nodes {missing}'
        for topic in self.barrier_topics:
            if self.count_publishers(topic) < 1 or self.count_subscribers(topic) < 1:
                return f'a publisher and a subscriber on {topic}'
        if self.pub_odom.get_subscription_count() < self.barrier_odom_subscribers:
            return (f'{self.pub_odom.get_subscription_count()} of '
                    f'{self.barrier_odom_subscribers} /quad/odom subscribers')
        if self.barrier_player and (self.events_expected is None or
                                    self.events_received < self.events_expected):
            return (f'the scenario player\'s events ({self.events_received} of '
                    f'{"?" if self.events_expected is None else self.events_expected})')
        not_ready = [n for n, ready in self.ready_flags.items() if not ready]
        if not_ready:
            return f'the ready flag of {not_ready} (their own links matched)'
        return self.links.missing()

    def wait_for_peers(self, executor, stop) -> bool:
        """Start-up barrier (docs/design.md section 4); False if it timed out."""
        started = time.monotonic()
        missing = self._barrier_met()
        while missing is not None and not stop:
            if time.monotonic() - started > self.barrier_timeout_s:
                self.get_logger().error(f'start barrier not met after '
                                        f'{self.barrier_timeout_s:g} s: waiting for {missing}')
                return False
            executor.spin_once(timeout_sec=0.05)
            missing = self._barrier_met()
        settle_until = time.monotonic() + self.barrier_settle_s
        while time.monotonic() < settle_until and not stop:
            executor.spin_once(timeout_sec=0.02)
        if stop:
            return False
        self.get_logger().info(f'start barrier met after {time.monotonic() - started:.2f} s; '
                               'ticking')
        self.ticking_since = time.monotonic()
        return True

    def run_lockstep(self, executor, stop) -> None:
        """Tick until ``duration_s`` of simulated time (or shutdown)."""
        last_tick = (round(self.duration_s / self.schedule.tick_period_s)
                     if self.duration_s > 0 else None)
        while not stop:
            tick = self.core.tick
            stamp_ns = self.core.time_ns
            self._publish_tick(stamp_ns)
            if last_tick is not None and tick >= last_tick:
                self.ticking_until = time.monotonic()
                break
            opened_s = time.monotonic()
            self.gate.open_tick(tick, opened_s)
            releases = self.gate.poll(opened_s)
            # Wake up at least once per deadline, so that short deadlines stay short.
            spin_s = min(0.1, self.gate.deadline_timeout_s)
            deadline_s = opened_s + self.gate.deadline_timeout_s
            while not releases:
                if stop:
                    return
                heard = self.wrench_messages
                executor.spin_once(timeout_sec=spin_s)
                # Only a wrench or the deadline can release the tick; composed, most
                # callbacks spun here are the other nodes' (5 or 6 a tick), not ours.
                now_s = time.monotonic()
                if self.wrench_messages != heard or now_s >= deadline_s:
                    releases = self.gate.poll(now_s)
            (release,) = releases
            if release.missed_deadline:
                self.counters['missed_deadlines'] += 1
                self.throttled.warn('deadline', (
                    f'missed deadline at tick {tick} (t = {stamp_ns * 1e-9:.3f} s): no '
                    f'/quad/wrench_cmd within {self.gate.deadline_timeout_s:g} s; holding '
                    'the last command'))
            (command,) = release.inputs
            if release.missed_deadline or command is None:
                self.ticks_without_command += 1
                if (self.command is not None and
                        self.ticks_without_command >= self.failsafe_missed_ticks):
                    self._set_failsafe(True, f'no valid /quad/wrench_cmd for '
                                             f'{self.ticks_without_command} consecutive ticks '
                                             '(failsafe.missed_ticks '
                                             f'{self.failsafe_missed_ticks})')
            else:
                self.command = command
                self.ticks_without_command = 0
                self._set_failsafe(False, f'a valid /quad/wrench_cmd at tick {tick}')
            self._integrate(self.command)

    def summary(self) -> dict:
        """Counters reported at shutdown (the orchestrator parses them)."""
        plant = self.core.plant
        end = self.ticking_until or time.monotonic()
        ticking_s = (end - self.ticking_since) if self.ticking_since else 0.0
        return {'node': self.get_name(), 'mode': self.mode, **self.counters,
                'wall_ticking_s': round(ticking_s, 3),
                'late_inputs': self.gate.late_inputs,
                'sim_time_s': self.core.time_ns * 1e-9, 'final_mass_kg': plant.mass_kg}


def describe_event(event) -> str:
    """One log line's words for an applied event, with units."""
    if isinstance(event, PayloadDrop):
        return f'released {event.mass_kg:g} kg of payload'
    if isinstance(event, PayloadFlow):
        rates = ', '.join(f'{rate:g} kg/s at +{t:g} s' for t, rate in event.profile)
        return f'payload flow {rates}'
    fx, fy, fz = event.force_n
    return f'disturbance force ({fx:g}, {fy:g}, {fz:g}) N in world'


def _event_topic(event) -> str:
    if isinstance(event, PayloadDrop):
        return topics.PAYLOAD_DROP
    if isinstance(event, PayloadFlow):
        return topics.PAYLOAD_FLOW
    return topics.DISTURBANCE_FORCE


def fly(node: QuadSimNode, executor, stop) -> int:
    """The simulator's loop: the start barrier, then ticks until the end; exit code."""
    if node.mode == 'realtime':
        if node.barrier_in_realtime:
            if not node.wait_for_peers(executor, stop):
                return 0 if stop else 1
            node.start_realtime_clock()
        while not stop and not node.finished:
            executor.spin_once(timeout_sec=0.1)
        return 0
    if not node.wait_for_peers(executor, stop):
        return 0 if stop else 1
    node.run_lockstep(executor, stop)
    return 0


def main(args=None) -> int:
    """Entry point of ``quad_sim_node``."""
    return run_node(QuadSimNode, args, spin=fly)


if __name__ == '__main__':
    sys.exit(main())
