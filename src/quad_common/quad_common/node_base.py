"""ROS glue shared by the controller and estimator nodes.

:class:`TickedNode` runs a node's computation on the schedule of docs/design.md
section 4 with one code path for both time modes:

- ``lockstep``: inputs go through a :class:`~quad_common.lockstep.TickGate`;
  the computation for tick k runs once the inputs due at k have arrived (or
  a wall-clock deadline passed, which is counted) and its outputs carry t_k.
- ``realtime``: a steady wall-clock timer at the node's rate runs the same
  computation on the newest inputs, stamped with the current time.

Subclasses declare parameters, call :meth:`start_schedule` with their input
rules, register inputs with :meth:`add_input`, create the publishers of their
lockstep outputs with :meth:`create_output`, and implement :meth:`on_tick`.
In lockstep a node publishes its start-up readiness flag once its own links
are matched (:mod:`quad_common.readiness`). Invalid messages are refused
with one rate-limited log line naming the topic, field and value, and
never reach the computation, which uses the last valid value of each input.

Invalid means beyond :class:`~quad_common.limits.InputLimits` too (a
position of 1e300 m is finite but no state of this vehicle).

Anyone may publish on a stream topic, and a message does not say who sent
it, so three rules keep a foreign publisher from deciding what a tick
computes (:meth:`~quad_common.lockstep.TickGate.offer`): a refused message
answers nothing (in lockstep the tick still waits for a valid one, or for
its deadline); the first valid message per stamp wins and a later one with
the same stamp is refused (``header.stamp`` and "the first per stamp wins"
in the log line); and a valid input stamped before the newest valid
message of its input and (lockstep) the newest tick computed is refused as
out of time order. What they cannot stop, a foreign valid message that
arrives before the real one, the node makes visible: it names a second
publisher on a stream topic it reads in one warning (:class:`PublisherWatch`).
Each refusal is counted in ``rejected_messages``. A message that arrives
after a missed deadline released its tick is kept as the newest value,
counted in ``late_inputs`` and logged. A zero stamp on a stream input is a
stamp like any other (a stream has no "next tick"), so after tick 0 it is
out of order.
"""

from __future__ import annotations

import json
import math
import os
import signal
import sys
import time
from typing import Any, Callable, Optional, Sequence

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.signals import SignalHandlerOptions
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.time import Time
from rclpy.time_source import CLOCK_TOPIC
from diagnostic_msgs.msg import DiagnosticArray
from std_msgs.msg import Bool, String

from quad_common.config import ConfigError, load_schedule, load_vehicle
from quad_common import scheduling, topics
from quad_common.cdr import CdrError, stamp_ns_of
from quad_common.conversions import InvalidMessage, odometry_from_bytes, received_stamp_ns
from quad_common.limits import InputLimits
from quad_common.lockstep import (MAX_STREAM_LEAD_NS, Arrival, InputRule, TickGate,
                                  duplicate_stamp, lead_refusal, out_of_order)
from quad_common.params import declare
from quad_common.qos import LATCHED_QOS, STREAM_QOS
from quad_common.readiness import READY_TOPIC, LinkCheck, parse_link_counts
from quad_common.summary import summary_line
from quad_common.time_mode import MODES, ModeState, TimeModeCheck, refusal_line
from quad_common import diagnostics
from quad_common.diagnostics import DIAGNOSTICS_PERIOD_S, DIAGNOSTICS_TOPIC, diagnostics_msg
from quad_common.topics import NAMESPACE

SUMMARY_MARKER = 'QUAD_SUMMARY'
#: Wall-clock (steady) time for deadlines and realtime timers, never sim time.
STEADY_CLOCK = Clock(clock_type=ClockType.STEADY_TIME)
#: Inputs for this long without a time mode announcement are worth a warning, s.
WAITING_FOR_MODE_S = 1.0


class ThrottledLog:
    """At most one log line per key and period, with a count of the suppressed ones."""

    def __init__(self, logger, period_s: float = 1.0):
        self._logger = logger
        self._period_s = period_s
        self._last: dict[str, tuple[float, int]] = {}

    def warn(self, key: str, text: str) -> None:
        """Log ``text`` unless ``key`` was logged less than a period ago."""
        now = time.monotonic()
        last, suppressed = self._last.get(key, (-float('inf'), 0))
        if now - last >= self._period_s:
            more = f' ({suppressed} more since last report)' if suppressed else ''
            self._logger.warning(text + more)
            self._last[key] = (now, 0)
        else:
            self._last[key] = (last, suppressed + 1)


#: The node name the ROS graph gives an endpoint whose node it does not know
#: yet: rmw_dds_common's graph cache (``graph_cache.cpp``, which rmw_fastrtps
#: uses) returns it until the participant's ``ros_discovery_info`` arrives.
#: rclpy's ``TopicEndpointInfo`` has no other sign of it (its gid and QoS are
#: known from DDS discovery already), so this string is the only signal.
NODE_NAME_UNKNOWN = '_NODE_NAME_UNKNOWN_'


class PublisherWatch:
    """Says, once per topic and count, when a stream input has more than one publisher.

    Every stream topic of the contract has one producer. A second publisher
    is foreign (a test tool, a replayed bag, a stray script) or a restarted
    producer whose predecessor has not left the graph yet. Its invalid,
    duplicate and stale messages are refused anyway (:meth:`TickGate.offer`),
    but a valid message of it that arrives before the real one wins a tick,
    and nothing in a message says who sent it: so the node names it in its
    log. ``check`` runs on a slow steady timer; it reads the graph cache.
    """

    #: Checks to wait for discovery to name a new publisher's node
    #: (:data:`NODE_NAME_UNKNOWN` until then).
    NAME_WAIT_CHECKS = 5

    def __init__(self, node: Node, log: 'ThrottledLog'):
        self._node = node
        self._log = log
        self._subscriptions: dict[str, Any] = {}
        self._reported: dict[str, int] = {}
        self._waited: dict[str, int] = {}

    def add(self, topic: str, subscription) -> None:
        """Watch ``subscription`` of ``topic``."""
        self._subscriptions[topic] = subscription

    def check(self) -> None:
        """Log each watched topic whose publisher count rose above one (and above the last)."""
        for topic, subscription in self._subscriptions.items():
            count = subscription.get_publisher_count()
            if count <= max(1, self._reported.get(topic, 1)):
                continue
            name = self._node.resolve_topic_name(topic)
            publishers = self._node.get_publishers_info_by_topic(name)
            nodes = sorted(f'{info.node_namespace.rstrip("/")}/{info.node_name}'
                           for info in publishers)
            waited = self._waited.get(topic, 0)
            if any(info.node_name == NODE_NAME_UNKNOWN for info in publishers) and \
                    waited < self.NAME_WAIT_CHECKS:
                self._waited[topic] = waited + 1      # name it at a later check
                continue
            self._waited.pop(topic, None)
            self._reported[topic] = count
            self._log.warn(f'publishers:{topic}:{count}', (
                f'{count} publishers on {name} ({", ".join(nodes)}): the topic has one '
                'producer, and a valid message from any other can win a tick (a message '
                'does not say who sent it)'))


class TickedNode(Node):
    """Base class: parameters ``mode`` and ``config_dir``, schedule, inputs, summary."""

    def __init__(self, node_name: str, **kwargs):
        # Contract topics are relative names in /quad (docs/design.md section 3);
        # `--ros-args -r __ns:=/other` moves the whole node.
        kwargs.setdefault('namespace', NAMESPACE)
        # Before Node's own set-up, which may subscribe (/clock under use_sim_time).
        self._subscriptions_by_topic: dict[str, Any] = {}   # for start_barrier.publishers
        super().__init__(node_name, **kwargs)
        self.mode = declare(self, 'mode', 'lockstep',
                            'time mode: lockstep (simulator owns time) or realtime '
                            '(wall-clock timers)', choices=MODES)
        config_dir = declare(self, 'config_dir', '',
                             'directory with vehicle.yaml and schedule.yaml; '
                             'empty = $QUAD_CONFIG_DIR or the installed copy')
        self.deadline_timeout_s = declare(
            self, 'deadline_timeout_s', 0.0,
            'lockstep: wall time to wait for the inputs of a tick before a missed '
            'deadline, s (0 = the schedule\'s)', 0.0, 600.0)
        declare_realtime_priority(self)
        self.ready_subscribers = parse_link_counts(declare(
            self, 'start_barrier.subscribers', [''],
            '<topic>=<count> for outputs that must match that many subscriptions '
            'before this node reports ready on ~/ready'), 'start_barrier.subscribers')
        self.ready_publishers = parse_link_counts(declare(
            self, 'start_barrier.publishers', [''],
            '<topic>=<count> for subscribed topics that must match that many publishers '
            'before this node reports ready (default: each lockstep input, one)'),
            'start_barrier.publishers')
        self.ready_received = parse_link_counts(declare(
            self, 'start_barrier.received', [''],
            '<topic>=<count> messages that must have arrived on a subscribed topic before '
            'this node reports ready (lockstep: the scenario player\'s stamped setpoints, '
            'which the first tick may need)'), 'start_barrier.received')
        # Messages taken so far on those topics (create_subscription counts them).
        self._received = dict.fromkeys(self.ready_received, 0)
        self.vehicle = load_vehicle(f'{config_dir}/vehicle.yaml' if config_dir else None)
        self.schedule = load_schedule(f'{config_dir}/schedule.yaml' if config_dir else None)
        #: What this node's inputs must stay within (quad_common.limits).
        self.limits = InputLimits.for_vehicle(self.vehicle)
        self._lead_bound_ns = -1     # stamps up to this are within the lead (_too_far_ahead)
        if self.mode == 'lockstep':
            self.set_parameters([Parameter('use_sim_time', Parameter.Type.BOOL, True)])
            self._clock_follows_ticks()
        self.throttled = ThrottledLog(self.get_logger())
        self.counters = {'ticks': 0, 'missed_deadlines': 0, 'rejected_messages': 0,
                         'core_faults': 0}
        self._gate: Optional[TickGate] = None
        self._last_valid: list[Any] = []
        self._newest_valid_ns: list[int] = []     # realtime: per input, for the order check
        self._input_index: dict[str, int] = {}
        self._input_subscriptions: dict[str, tuple[str, Any]] = {}
        self._on_accepted: dict[str, Callable[[int, Any], None]] = {}
        self._outputs: dict[str, Any] = {}
        self._ready_timer = None
        self.publisher_watch = PublisherWatch(self, self.throttled)
        # Command only in the simulator's time mode (quad_common.time_mode).
        self.time_mode = TimeModeCheck(node_name, self.mode)
        self._first_input_s: Optional[float] = None   # monotonic, while no mode is known
        self._told_waiting = False
        self.create_subscription(String, topics.TIME_MODE, self._on_time_mode, LATCHED_QOS)
        self._pub_diagnostics = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics, clock=STEADY_CLOCK)
        self.get_logger().info(f'{self.mode} mode; waiting for the simulator to announce its '
                               f'time mode on {self.resolve_topic_name(topics.TIME_MODE)}')

    # -- set-up ----------------------------------------------------------
    def _clock_follows_ticks(self) -> None:
        """Lockstep: set this node's sim-time clock from the ticks it computes, not /clock.

        Under ``use_sim_time`` rclpy subscribes ``/clock`` and deserializes
        every sample in Python, 500 times a second, in every node: in runs
        alternated in one invocation that cost the whole lockstep run 2.07-2.15
        ms of CPU per 2 ms tick against 1.52-1.94 without, the 100 Hz nodes
        most of it (0.31-0.32 and 0.35-0.37 ms against 0.20-0.26 and
        0.25-0.32 for the estimator and the position controller;
        docs/benchmarks.md has the same comparison in real-time factor).
        In lockstep a node's time is the stamp of the tick it computes, so
        :meth:`_drain` sets the clock to t_k before each :meth:`on_tick`;
        ``get_clock().now()`` is then the sim time of this node's newest tick
        (0 before the first). Its timers run on the steady clock either way.
        ``QUAD_CLOCK_TOPIC=1`` keeps the subscription (the behaviour before,
        for bench/bench_lockstep.py's comparison).
        """
        if os.environ.get(CLOCK_TOPIC_ENV) == '1':
            return
        for subscription in list(self.subscriptions):
            if subscription.topic_name == CLOCK_TOPIC:
                self.destroy_subscription(subscription)

    @property
    def lockstep(self) -> bool:
        """True in lockstep mode."""
        return self.mode == 'lockstep'

    def start_schedule(self, every_ticks: int, rules: Sequence[InputRule],
                       trigger: str) -> None:
        """Create the gate (lockstep) or the rate timer (realtime)."""
        self._gate = TickGate(self.schedule, every_ticks, rules, trigger=trigger,
                              deadline_timeout_s=self.deadline_timeout_s or None)
        self._input_index = {rule.name: i for i, rule in enumerate(rules)}
        self._last_valid = [None] * len(rules)
        self._newest_valid_ns = [-1] * len(rules)
        self.every_ticks = every_ticks
        self.create_timer(1.0, self.publisher_watch.check, clock=STEADY_CLOCK)
        # Both modes: a realtime simulator may wait for the flag too (its
        # start_barrier.realtime), so that its clock starts after every node's.
        self._pub_ready = self.create_publisher(Bool, READY_TOPIC, LATCHED_QOS)
        self._ready_timer = self.create_timer(0.05, self._check_ready, clock=STEADY_CLOCK)
        if self.lockstep:
            # Deadlines are wall-clock: a steady timer, not a sim-time one.
            self.create_timer(0.05, self._check_deadlines, clock=STEADY_CLOCK)
        else:
            self.create_timer(self.schedule.tick_period_s * every_ticks,
                              self._realtime_tick, clock=STEADY_CLOCK)

    def add_input(self, name: str, msg_type, topic: str,
                  parse: Callable[[Any], Any], qos=STREAM_QOS,
                  on_accepted: Optional[Callable[[int, Any], None]] = None,
                  decode: Optional[Callable[[bytes], Any]] = None) -> None:
        """Subscribe ``topic``; each message is parsed, validated and buffered.

        ``on_accepted`` (stamp_ns, value) sees each message that was valid and
        in time order (e.g. to keep a window of them); a refused one never.
        ``decode`` (a :mod:`quad_common.cdr` decoder) takes the message raw and
        hands ``parse`` its view (the typed message's attribute names) instead
        of an rclpy message, which costs 12-29 us to build here; bytes it
        cannot read are refused with its reason.
        """
        if on_accepted is not None:
            self._on_accepted[name] = on_accepted

        if decode is None:
            def callback(msg, name=name, topic=topic, parse=parse):
                self._on_input(name, topic, parse, msg)
        else:
            def callback(data, name=name, topic=topic, parse=parse, decode=decode):
                try:
                    msg = decode(data)
                except CdrError as exc:
                    self.reject(topic, str(exc))
                    return                  # answers nothing (TickGate.offer)
                self._on_input(name, topic, parse, msg)
        self._input_subscriptions[name] = (
            topic, self.create_subscription(msg_type, topic, callback, qos,
                                            raw=decode is not None))
        if qos is STREAM_QOS:
            self.publisher_watch.add(topic, self._input_subscriptions[name][1])

    def create_output(self, msg_type, topic: str, qos=STREAM_QOS):
        """A publisher whose matching the readiness check can require."""
        publisher = self.create_publisher(msg_type, topic, qos)
        self._outputs[topic] = publisher
        return publisher

    def add_odometry_input(self, name: str = 'odom',
                           on_odometry: Optional[Callable[[int, tuple], None]] = None) -> None:
        """Subscribe ``/quad/odom`` as raw CDR and decode it with the fast codec.

        The 500 Hz odometry is the one message every node reads every tick;
        :mod:`quad_common.cdr` decodes the fields used ~10x faster than
        rclpy's deserialisation (the numbers are the same). ``on_odometry``
        (stamp_ns, odometry) sees each valid message in time order, e.g. to
        keep a window.
        """
        from nav_msgs.msg import Odometry

        if on_odometry is not None:
            self._on_accepted[name] = on_odometry
        tick_ns = self.schedule.tick_ns
        every = self._gate.every_ticks if self._gate is not None else 1
        # Odometry of ticks this node does not compute at is not needed, unless
        # a hook keeps a window of it (the Kalman filter pairs every command).
        skip_not_due = self.lockstep and every > 1 and on_odometry is None

        def callback(data: bytes) -> None:
            if skip_not_due:
                try:
                    if (stamp_ns_of(data) // tick_ns) % every:
                        return
                except CdrError:
                    pass            # decoded (and refused) below
            try:
                stamp_ns, value = odometry_from_bytes(data, self.limits)
            except InvalidMessage as exc:
                self.reject(topics.ODOM, str(exc))
                return              # answers nothing (TickGate.offer)
            self._offer(name, stamp_ns, value)
        self._input_subscriptions[name] = (topics.ODOM, self.create_subscription(
            Odometry, topics.ODOM, callback, STREAM_QOS, raw=True))
        self.publisher_watch.add(topics.ODOM, self._input_subscriptions[name][1])

    def at(self, stamp_ns: int) -> str:
        """``'t = 12.340 s: '`` for a log line in lockstep; '' in realtime (the stamp is
        wall-clock time there, which the log line's own time already says)."""
        return f't = {stamp_ns * 1e-9:.3f} s: ' if self.lockstep else ''

    # -- time mode -------------------------------------------------------
    def _on_time_mode(self, msg) -> None:
        try:
            level, line = self.time_mode.announce(msg.data)
        except ValueError as exc:
            self.reject(topics.TIME_MODE, str(exc))
            return
        if level:
            getattr(self.get_logger(), level)(line)

    def _publish_diagnostics(self) -> None:
        if self.time_mode.commanding:
            level, message = diagnostics.OK, 'commanding'
        elif self.time_mode.state is ModeState.MISMATCHED:
            level, message = diagnostics.ERROR, refusal_line(
                self.get_name(), self.mode, self.time_mode.simulator_mode)
        else:
            level, message = diagnostics.WARN, 'waiting for the simulator\'s time mode'
        self._pub_diagnostics.publish(diagnostics_msg(
            self.get_clock().now().to_msg(), self.get_fully_qualified_name(), level, message,
            self.summary()))

    def _not_commanding(self) -> bool:
        """True while this node must not command; says once why, if inputs come without a mode."""
        if self.time_mode.commanding:
            return False
        if (self.time_mode.state is ModeState.UNKNOWN and not self._told_waiting
                and self._first_input_s is not None
                and time.monotonic() - self._first_input_s > WAITING_FOR_MODE_S):
            self._told_waiting = True
            self.get_logger().warning(self.time_mode.waiting_line(
                self.resolve_topic_name(topics.ODOM)))
        return True

    # -- input path ------------------------------------------------------
    def reject(self, topic: str, reason: str) -> None:
        """Count and log (rate-limited) a refused message."""
        self.counters['rejected_messages'] += 1
        # One line per topic and field per period (the reason starts with the field).
        self.throttled.warn(f'reject:{topic}:{reason.split(" ", 1)[0]}',
                            f'rejected message on {self.resolve_topic_name(topic)}: {reason}')

    def _on_input(self, name: str, topic: str, parse, msg) -> None:
        try:
            stamp_ns = received_stamp_ns(msg.header.stamp)
            value = parse(msg)
        except InvalidMessage as exc:
            self.reject(topic, str(exc))
            return
        self._offer(name, stamp_ns, value)

    def _too_far_ahead(self, topic: str, stamp_ns: int) -> bool:
        """Refuse a stream message stamped beyond MAX_STREAM_LEAD_S after this node's clock.

        Before the node's clock has started (lockstep: no /clock yet) nothing is refused.
        The clock is read only for a stamp past the bound of the last reading (the
        clock never goes back), so the 500 Hz inputs rarely pay for it.
        """
        if stamp_ns <= self._lead_bound_ns:
            return False
        now_ns = self.get_clock().now().nanoseconds
        if now_ns <= 0:
            return False
        self._lead_bound_ns = now_ns + MAX_STREAM_LEAD_NS
        problem = lead_refusal(stamp_ns, now_ns, "this node's clock")
        if problem is not None:
            self.reject(topic, problem)
        return problem is not None

    def _offer(self, name: str, stamp_ns: int, value) -> None:
        """A valid input (refused ones never get here: they answer nothing)."""
        topic = self._input_subscriptions[name][0]
        if self._too_far_ahead(topic, stamp_ns):
            return
        if self._first_input_s is None:
            self._first_input_s = time.monotonic()
        if self.lockstep:
            arrival = self._gate.offer(name, stamp_ns, value, time.monotonic())
            if arrival is Arrival.OUT_OF_ORDER:
                self._reject_out_of_order(topic, stamp_ns, self._gate.last_released_tick)
            elif arrival is Arrival.DUPLICATE:
                self.reject(topic, duplicate_stamp(stamp_ns))
            elif name in self._on_accepted:
                self._on_accepted[name](stamp_ns, value)
            if arrival is Arrival.LATE:
                self.throttled.warn(f'late:{topic}', (
                    f'late message on {self.resolve_topic_name(topic)}: header.stamp is '
                    f'{stamp_ns * 1e-9:.6f} s, after its tick was released at a missed '
                    'deadline; kept as the newest value'))
            self._drain()
        else:
            i = self._input_index[name]
            if stamp_ns < self._newest_valid_ns[i]:
                self._reject_out_of_order(topic, stamp_ns, None, self._newest_valid_ns[i])
                return
            if stamp_ns == self._newest_valid_ns[i]:
                self.reject(topic, duplicate_stamp(stamp_ns))
                return
            self._newest_valid_ns[i] = stamp_ns
            self._last_valid[i] = value
            if name in self._on_accepted:
                self._on_accepted[name](stamp_ns, value)

    def _reject_out_of_order(self, topic: str, stamp_ns: int, released_tick: Optional[int],
                             newest_ns: Optional[int] = None) -> None:
        if released_tick is not None:
            newest_ns = self.schedule.tick_time_ns(released_tick)
            what = f'tick t = {newest_ns * 1e-9:.6f} s already computed'
        else:
            what = f'the newest valid message, {newest_ns * 1e-9:.6f} s'
        self.reject(topic, out_of_order(stamp_ns, what))

    def _drain(self) -> None:
        if self._not_commanding():
            if self.time_mode.state is ModeState.UNKNOWN:
                # Hold the inputs: the announcement and tick 0's inputs race
                # when a node joins, and tick 0 must not be lost.
                return
            for _ in self._gate.poll(time.monotonic()):
                pass                    # another mode's ticks: consumed, never computed
            return
        for release in self._gate.poll(time.monotonic()):
            if release.missed_deadline:
                self.counters['missed_deadlines'] += 1
                self.throttled.warn('deadline', (
                    f'missed deadline at tick {release.tick} '
                    f'(t = {release.stamp_ns * 1e-9:.3f} s): no {", ".join(release.missing)} '
                    f'within {self._gate.deadline_timeout_s:g} s; using the newest inputs'))
            inputs = []
            for i, value in enumerate(release.inputs):
                if value is None:
                    value = self._last_valid[i]
                else:
                    self._last_valid[i] = value
                inputs.append(value)
            self.counters['ticks'] += 1
            if self.lockstep:
                self.get_clock().set_ros_time_override(
                    Time(nanoseconds=release.stamp_ns, clock_type=ClockType.ROS_TIME))
            self.on_tick(release.tick, release.stamp_ns, tuple(inputs))

    def _check_deadlines(self) -> None:
        self._drain()

    def create_subscription(self, msg_type, topic, callback, qos_profile, **kwargs):
        """rclpy's, also remembered by topic for the ``start_barrier.publishers`` check;
        on a ``start_barrier.received`` topic each message taken is counted."""
        if topic in getattr(self, '_received', ()):    # (not yet set in Node's own set-up)
            callback = self._counting(topic, callback)
        subscription = super().create_subscription(msg_type, topic, callback, qos_profile,
                                                   **kwargs)
        self._subscriptions_by_topic[topic] = subscription
        return subscription

    def _counting(self, topic: str, callback: Callable[[Any], None]) -> Callable[[Any], None]:
        def counted(msg) -> None:
            callback(msg)
            self._received[topic] += 1
        return counted

    def _link_check(self) -> LinkCheck:
        check = LinkCheck()
        inputs = {self._input_subscriptions[name][0] for name in self._input_index
                  if name in self._input_subscriptions}
        for topic in sorted(inputs | set(self.ready_publishers)):
            if topic not in self._subscriptions_by_topic:
                raise ConfigError('parameters', 'start_barrier.publishers',
                                  f'this node subscribes no {topic!r} (it has '
                                  f'{sorted(self._subscriptions_by_topic)})')
            check.expect_publishers(topic, self._subscriptions_by_topic[topic],
                                    self.ready_publishers.get(topic, 1))
        for topic, count in self.ready_subscribers.items():
            if topic not in self._outputs:
                raise ConfigError('parameters', 'start_barrier.subscribers',
                                  f'this node publishes no lockstep output {topic!r} '
                                  f'(it has {sorted(self._outputs)})')
            check.expect_subscribers(topic, self._outputs[topic], count)
        for topic, count in self.ready_received.items():
            if topic not in self._subscriptions_by_topic:
                raise ConfigError('parameters', 'start_barrier.received',
                                  f'this node subscribes no {topic!r} (it has '
                                  f'{sorted(self._subscriptions_by_topic)})')
            check.expect_messages(topic, lambda topic=topic: self._received[topic], count)
        return check

    def _check_ready(self) -> None:
        """Publish ``~/ready`` once every input and listed output is matched here."""
        try:
            missing = self._link_check().missing()
        except ConfigError as exc:
            self.get_logger().error(f'never ready: {exc}')
            self._ready_timer.cancel()
            return
        if missing is None and self.time_mode.commanding:
            self._ready_timer.cancel()
            self.get_logger().info('links matched: ready')
            self._pub_ready.publish(Bool(data=True))

    def _realtime_tick(self) -> None:
        if self._not_commanding():
            return
        now_ns = self.get_clock().now().nanoseconds
        self.counters['ticks'] += 1
        self.on_tick(None, now_ns, tuple(self._last_valid))

    # -- guarded core calls ----------------------------------------------
    def guarded_step(self, what: str, step: Callable[[], Any],
                     outputs_finite: Callable[[Any], bool]) -> Optional[Any]:
        """Run one core step; None (counted, logged) if it failed, never an exception.

        A core refuses a non-finite input with a ``ValueError`` (leaving its
        state as it was) and ought never to produce a non-finite output; if
        either happens here, the node must not die of it, nor publish it:
        the caller holds its last good output instead (PX4's
        ``PositionControl::update()`` returns validity for the same reason).
        Counted in ``core_faults``, one log line per period.
        """
        try:
            out = step()
        except ValueError as exc:      # the cores' refusal of a non-finite value
            problem = str(exc)
        else:
            if outputs_finite(out):
                return out
            problem = f'non-finite output {out!r}'
        self.counters['core_faults'] += 1
        self.throttled.warn(f'core:{what}', f'{what}: {problem}; holding the last good output')
        return None

    # -- subclass interface ----------------------------------------------
    def on_tick(self, tick: Optional[int], stamp_ns: int, inputs: tuple) -> None:
        """Compute and publish for one tick; ``tick`` is None in realtime mode.

        ``inputs`` follow the rule order given to :meth:`start_schedule`;
        an input never received is None.
        """
        raise NotImplementedError

    def summary(self) -> dict[str, Any]:
        """Counters reported at shutdown (the orchestrator parses them)."""
        gate = self._gate
        extra = {'late_inputs': gate.late_inputs} if gate is not None else {}
        return {'node': self.get_name(), 'mode': self.mode, **self.counters,
                'time_mode_refusals': self.time_mode.refusals, **extra}


class StopRequest:
    """Set by SIGINT/SIGTERM; loops poll it between executor steps.

    rclpy's own signal handler shuts the context down asynchronously, which
    can make a subscription take fail mid-spin with a RuntimeError; a flag
    checked between ``spin_once`` calls stops cleanly instead.
    """

    def __init__(self):
        self.requested = False
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, self._handle)

    def _handle(self, signum, frame) -> None:
        self.requested = True

    def __bool__(self) -> bool:
        return self.requested


#: Environment variable choosing the executor (for before/after benchmarks).
EXECUTOR_ENV = 'QUAD_EXECUTOR'
#: ``1``: a lockstep node keeps rclpy's /clock subscription (before/after benchmarks).
CLOCK_TOPIC_ENV = 'QUAD_CLOCK_TOPIC'
#: Environment variable naming a directory: each node writes <name>.prof (cProfile).
PROFILE_ENV = 'QUAD_PROFILE_DIR'


def make_executor():
    """The executor the nodes spin: ``events`` (default) or ``single``.

    rclpy's EventsExecutor roughly halves message latency (measured between
    processes on the build machine); its ``spin()`` without a timeout ignores
    signals, so every loop in this project steps it with
    ``spin_once(timeout_sec=...)``.
    ``QUAD_EXECUTOR=single`` selects the SingleThreadedExecutor.
    """
    kind = os.environ.get(EXECUTOR_ENV, 'events')
    if kind == 'events':
        return EventsExecutor()
    if kind == 'single':
        return SingleThreadedExecutor()
    raise ConfigError('environment', EXECUTOR_ENV, f'is {kind!r}; must be events or single')


def spin_until_stopped(node: Node, executor, stop: StopRequest) -> int:
    """Default node loop: process callbacks until a stop is requested."""
    while not stop:
        executor.spin_once(timeout_sec=0.1)
    return 0


#: At shutdown a node waits up to this long, in all, until every reliable
#: sample it published is acknowledged (see :func:`wait_for_acknowledgements`).
ACK_TIMEOUT_S = 5.0


def wait_for_acknowledgements(node: Node, timeout_s: float = ACK_TIMEOUT_S) -> list[str]:
    """Wait until the readers acknowledged what ``node`` published; the topics that did not.

    A sample the transport dropped (a full shared-memory queue on a busy
    machine) is re-sent only when the reader asks at the writer's next
    heartbeat, and a process that exits first takes it with it: the
    recorder would miss a run's last messages. A reader that died (and is
    still matched until its lease expires) costs at most ``timeout_s``.
    """
    deadline = time.monotonic() + timeout_s
    unacknowledged = []
    for publisher in node.publishers:
        left_ns = max(0, int((deadline - time.monotonic()) * 1e9))
        if not publisher.wait_for_all_acked(Duration(nanoseconds=left_ns)):
            unacknowledged.append(publisher.topic_name)
    return unacknowledged


def declare_realtime_priority(node: Node) -> int:
    """Declare ``realtime.priority`` (:mod:`quad_common.scheduling`); its value."""
    return declare(node, scheduling.PARAMETER, 0, scheduling.DESCRIPTION, 0,
                   scheduling.MAX_PRIORITY)


def _schedule(node: Node) -> None:
    """Realtime mode: freeze the start-up objects, then the node's scheduling priority.

    After the executor was made and the node added, so that the threads the
    middleware started for them are there to be raised with the main one.
    Lockstep waits for messages, not for the clock: the priority is ignored.
    """
    priority = node.get_parameter(scheduling.PARAMETER).value \
        if node.has_parameter(scheduling.PARAMETER) else 0
    if getattr(node, 'mode', None) != 'realtime':
        if priority:
            node.get_logger().warning(f'{scheduling.PARAMETER} applies to realtime mode '
                                      'only; ignored in lockstep')
        return
    scheduling.freeze_startup_objects()
    problem = scheduling.set_fifo_priority(priority)
    if problem is not None:
        node.get_logger().warning(f'{scheduling.PARAMETER}: {problem}; running under the '
                                  'normal scheduler')
    elif priority:
        node.get_logger().info(f'{scheduling.PARAMETER}: {len(scheduling.thread_ids())} '
                               f'threads under SCHED_FIFO priority {priority}')


def run_node(factory: Callable[[], Node], args: Optional[list[str]] = None,
             spin: Callable[[Node, Any, StopRequest], int] = spin_until_stopped,
             executor_factory: Callable[[], Any] = make_executor) -> int:
    """Init rclpy, run the node until stopped, print its summary; return an exit code.

    ``spin(node, executor, stop)`` runs the node and returns the exit code;
    the default processes callbacks until SIGINT or SIGTERM.
    ``executor_factory`` makes the executor (default :func:`make_executor`).

    A configuration error at construction (bad parameter file, invalid
    value) ends the process with exit code 2 and a one-line message naming
    what was wrong, before the node joins the graph.

    ``-h``/``--help`` among the non-ROS arguments prints :func:`node_help`
    and returns 0 (1 if the node cannot be built with its defaults) without
    joining a ROS graph. At exit the node's summary is
    printed as a human line (:func:`~quad_common.summary.summary_line`) and, when stdout is not a
    terminal (a log file the orchestrator parses), as ``QUAD_SUMMARY {json}``.
    """
    argv = list(sys.argv if args is None else args)
    if wants_help(argv):
        text, code = node_help(factory, os.path.basename(argv[0]) if argv else 'node')
        print(text, flush=True)
        return code
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()
    try:
        executor = executor_factory()
        node = factory()
    except ValueError as exc:
        # ConfigError, and each package's gain/parameter validation errors.
        print(f'configuration error: {exc}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    try:
        executor.add_node(node)
        _schedule(node)
        profile_dir = os.environ.get(PROFILE_ENV)
        if profile_dir:
            # Where the time goes per node (make bench, issue "performance").
            import cProfile
            profiler = cProfile.Profile()
            code = profiler.runcall(spin, node, executor, stop)
            profiler.dump_stats(os.path.join(profile_dir, f'{node.get_name()}.prof'))
        else:
            code = spin(node, executor, stop)
    finally:
        if rclpy.ok():
            unacknowledged = wait_for_acknowledgements(node)
            if unacknowledged:
                node.get_logger().warning(f'exiting with unacknowledged samples on '
                                          f'{unacknowledged} after {ACK_TIMEOUT_S:g} s')
        summary = getattr(node, 'summary', None)
        if summary is not None:
            print_summary(node, summary())
        node.destroy_node()
        rclpy.try_shutdown()
    return code


# -- exit summary ----------------------------------------------------------
def print_summary(node: Node, summary: dict[str, Any]) -> None:
    """Print a node's exit summary: a human line, then the JSON marker unless on a terminal.

    The human line is the node's own ``summary_line()`` if it has one, else
    :func:`quad_common.summary.summary_line`. The ``QUAD_SUMMARY {json}`` line
    is what the orchestrator and the tests parse from a node's log (stdout a
    file or a pipe); on a terminal it would only be noise.
    """
    own = getattr(node, 'summary_line', None)
    print(own() if callable(own) else summary_line(None, summary, with_mode=True),
          flush=True)
    if not sys.stdout.isatty():
        print(f'{SUMMARY_MARKER} {json.dumps(summary)}', flush=True)


# -- --help ----------------------------------------------------------------
HELP_FLAGS = ('-h', '--help')
#: Environment of the --help node: discovery off (a leased ROS_DOMAIN_ID on top).
_HELP_ENV = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'OFF', 'ROS_STATIC_PEERS': None,
             'ROS_LOCALHOST_ONLY': None}


def wants_help(argv: Sequence[str]) -> bool:
    """True if ``-h`` or ``--help`` is among the non-ROS arguments after the program name."""
    from rclpy.utilities import remove_ros_args
    return any(arg in HELP_FLAGS for arg in remove_ros_args(list(argv))[1:])


def first_paragraph(doc: Optional[str]) -> str:
    """The first paragraph of a docstring as plain text (reST roles and literals unwrapped)."""
    import re
    text = (doc or '').strip().split('\n\n', 1)[0]
    # :class:`~a.b.C` reads C, :mod:`a.b` reads a.b, as Sphinx renders them.
    text = re.sub(r':\w+:`(~?)([^`]+)`',
                  lambda m: m.group(2).rsplit('.', 1)[-1] if m.group(1) else m.group(2), text)
    return ' '.join(text.replace('``', '').split())


class DeclaredParameter:
    """One parameter as a node declared it: name, ROS type, default, description, range.

    ``constraint`` is the range (``[lo, hi]``, ``>= lo``) or the allowed
    values, '' if there are none.
    """

    def __init__(self, name: str, type_name: str, default: Any, description: str,
                 constraint: str):
        self.name, self.type_name, self.default = name, type_name, default
        self.description, self.constraint = description, constraint


def _limit(value: float) -> str:
    return f'{value:g}'


def _constraint(descriptor) -> str:
    """The range and allowed values a descriptor states (quad_common.params.descriptor)."""
    low = high = None
    if descriptor.floating_point_range:
        low, high = (descriptor.floating_point_range[0].from_value,
                     descriptor.floating_point_range[0].to_value)
        low = None if low == -math.inf else low
        high = None if high == math.inf else high
    elif descriptor.integer_range:
        low, high = descriptor.integer_range[0].from_value, descriptor.integer_range[0].to_value
        low = None if low == -2 ** 63 else low
        high = None if high == 2 ** 63 - 1 else high
    parts = []
    if low is not None and high is not None:
        parts.append(f'range [{_limit(low)}, {_limit(high)}]')
    elif low is not None:
        parts.append(f'range >= {_limit(low)}')
    elif high is not None:
        parts.append(f'range <= {_limit(high)}')
    if descriptor.additional_constraints:
        parts.append(descriptor.additional_constraints)
    return ', '.join(parts)


def _node_being_built(exc: BaseException) -> Optional[Node]:
    """The node whose constructor raised ``exc``, from the traceback; None if there is none."""
    tb = exc.__traceback__
    while tb is not None:
        candidate = tb.tb_frame.f_locals.get('self')
        if isinstance(candidate, Node) and hasattr(candidate, '_parameters'):
            return candidate
        tb = tb.tb_next
    return None


def declared_parameters(factory: Callable[[], Node], prog: str = 'node'
                        ) -> tuple[str, list[DeclaredParameter], Optional[str]]:
    """Build the node with its defaults in isolation; its name, parameters and refusal.

    Isolation: a leased private ``ROS_DOMAIN_ID`` (:class:`~quad_common.isolation.DomainLease`)
    and ``ROS_AUTOMATIC_DISCOVERY_RANGE=OFF``, set before rclpy is initialised, so
    that the node joins no graph; no parameter overrides; nothing is spun, so
    no callback runs; the node is destroyed and rclpy shut down before
    returning. Parameters that rclpy declares on every node (``use_sim_time``,
    ...) are left out. A node that refuses its defaults (a required parameter
    without a default: ``scenario_player``'s ``scenario``) is listed as far as
    its constructor got, and the refusal is returned (else None). Ranges come
    from the descriptors (:func:`quad_common.params.descriptor`).

    Raises
    ------
    ValueError
        If the node cannot be built with its defaults and did not get as far
        as rclpy's own ``Node.__init__``.
    """
    from quad_common.isolation import DomainLease

    lease = DomainLease()
    saved = {key: os.environ.get(key) for key in (*_HELP_ENV, 'ROS_DOMAIN_ID')}
    probe = node = refusal = None
    try:
        for key, value in {**_HELP_ENV, 'ROS_DOMAIN_ID': str(lease.domain_id)}.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        # The node's start-up log lines are not part of the help.
        rclpy.init(args=[prog, '--ros-args', '--log-level', 'fatal', '--disable-rosout-logs'],
                   domain_id=lease.domain_id, signal_handler_options=SignalHandlerOptions.NO)
        probe = Node('quad_help_probe')          # what rclpy itself declares
        builtin = set(probe.list_parameters([], 0).names)
        try:
            node = factory()
        except ValueError as exc:
            node = _node_being_built(exc)
            if node is None:
                raise
            refusal = str(exc)
        declared = []
        for name in node.list_parameters([], 0).names:
            if name in builtin:
                continue
            parameter = node.get_parameter(name)
            descriptor = node.describe_parameter(name)
            declared.append(DeclaredParameter(
                name, parameter.type_.name.lower().replace('_', ' '), parameter.value,
                descriptor.description, _constraint(descriptor)))
        return node.get_fully_qualified_name(), declared, refusal
    finally:
        for created in (node, probe):
            if created is not None:
                created.destroy_node()
        rclpy.try_shutdown()
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
        lease.release()


def _parameter_text(value: Any) -> str:
    """A value as it is written after ``-p NAME:=``."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, (str, list)):
        return json.dumps(value)
    if value is None:
        return 'not set'
    return repr(value)


def node_help(factory: Callable[[], Node], prog: str) -> tuple[str, int]:
    """``--help`` text of a node executable and the exit code (1 if the node cannot be built).

    Usage, what the node does (its module docstring's first paragraph), how
    to pass parameters, and every parameter the node declares
    (:func:`declared_parameters`) with type, default, range and description.
    """
    import textwrap
    module_name = getattr(factory, '__module__', '') or ''
    about = first_paragraph(getattr(sys.modules.get(module_name), '__doc__', None))
    out = [f'usage: {prog} [-h] [--ros-args [-p NAME:=VALUE ...] [--params-file FILE]]', '']
    if about:
        out += [textwrap.fill(about, 79), f'(all of it: python -m pydoc {module_name})', '']
    try:
        fqn, parameters, refusal = declared_parameters(factory, prog)
    except ValueError as exc:
        out.append(f'{prog}: cannot list the parameters: building the node with its '
                   f'defaults failed: {exc}')
        return '\n'.join(out), 1
    out += [f'Parameters of node {fqn} are set on the command line,',
            f'  {prog} --ros-args -p NAME:=VALUE [-p NAME:=VALUE ...]',
            'or from a ROS 2 parameter file,',
            f'  {prog} --ros-args --params-file FILE',
            'that holds', f'  {fqn}:', '    ros__parameters:', '      NAME: VALUE',
            'An unknown name, a wrong type or a value out of range stops the node at '
            'start-up', 'with exit code 2, naming the parameter.', '',
            'parameters (type, default, range; description with unit):']
    if refusal:
        out[-1:-1] = textwrap.wrap(f'With its defaults alone the node does not start: {refusal}',
                                   79) + ['']
    for p in parameters:
        head = f'  {p.name}  {p.type_name}, default {_parameter_text(p.default)}'
        out.append(head + (f', {p.constraint}' if p.constraint else ''))
        if p.description:
            out += textwrap.wrap(p.description, 79, initial_indent=' ' * 6,
                                 subsequent_indent=' ' * 6)
    return '\n'.join(out), 0
