"""``bag_record``: record topics to a rosbag2 MCAP bag directory, like ``ros2 bag record``.

Usage::

    bag_record [-o DIR] [--all] [--topics TOPIC [TOPIC ...]] [--mode lockstep|realtime]
               [--log-time auto|stamp|receive] [--ros-args -p NAME:=VALUE ...]

Without ``--topics`` every contract topic of docs/design.md section 3
(:data:`quad_common.topics.CONTRACT_TOPICS`) is recorded into ``DIR``
(default ``rosbag2_YYYY_MM_DD-HH_MM_SS``, as rosbag2 names it), which must be
new or empty. Each option is also a parameter of the node ``bag_recorder``
(``output``, ``topics``, ``all``, ``mode``, ``log_time``); a ``-p`` override
wins over the option.

Topics
    A TOPIC is a fully qualified name (a relative one is taken relative to
    ``/``). A contract topic needs no type; any other is given as
    ``NAME:pkg/msg/Type`` (subscribed at start, like the contract topics), or
    as a bare name whose type is read from the graph once a publisher
    appears. ``--all`` records the contract topics and every other visible
    (not hidden) topic that appears on the graph. Subscriptions with a known
    type exist from start-up, so publishers that appear later are recorded
    from their first message.

What is recorded
    The serialized CDR bytes exactly as received from DDS (``raw=True``
    subscriptions, never deserialized or re-serialized). Subscriptions are
    reliable, volatile, keep-last ``queue_depth`` deep: they match every
    contract publisher (reliable, volatile or transient-local) and absorb
    bursts while a chunk is compressed. A topic found by discovery gets the
    reliability and durability its publishers offer, as rosbag2 adapts them.
    The bag records, per topic, the QoS profiles the publishers offer as
    the ROS graph reports them when the topic's first message arrives
    (``offered_qos_profiles``, rosbag2 metadata version 9); a topic that got
    no message is listed with a count of 0.

Log time (the MCAP ``log_time`` that replay schedules by)
    ``stamp`` (what ``auto`` picks when ``use_sim_time`` is true, i.e. in
    lockstep runs): a message whose first field is a ``std_msgs/Header`` or a
    ``builtin_interfaces/Time`` (every contract type; ``/clock`` included) is
    logged at that stamp, and ``publish_time`` = ``log_time``. In lockstep a
    message stamped t_k is published while the simulation is at t_k, so the
    stamp *is* its receive time in sim time; reading it from the message
    avoids the race between the ``/clock`` and the data topics that makes
    the node's own sim clock lag a tick at random, and two runs of one
    scenario record identical log times. An event published ahead of its
    effect time is therefore logged at its effect time (when replay delivers
    it). A zero stamp on an event topic ("at the next tick"), an unreadable
    one or a message without a stamp gets the receive time; on any other
    topic a zero stamp is t = 0 (the first tick's ``/clock`` and odometry,
    which a recorder that is a tick behind would otherwise log late).

    ``receive`` (what ``auto`` picks otherwise; what rosbag2 records): the
    receive time on the node's clock: with ``use_sim_time`` the sim time
    when the callback runs, otherwise the DDS reception timestamp of the
    message info (system time, taken before any executor queueing);
    ``publish_time`` is the publisher's source timestamp.

Throughput
    An executor wake-up costs more than recording a message, so the loop
    lets messages gather for 2 ms between waits and each callback takes its
    subscription's whole backlog. Measured here (2 cores): the contract rate
    (about 2,600 messages/s) costs about 20 % of a core, and 20,800
    messages/s for 10 s were recorded without loss.

Losses
    Reliable delivery holds only within the publisher's keep-last history
    (5,000 samples for the streams, quad_common.qos): a recorder
    descheduled for longer than that history lasts in wall time (about
    1.3 s at 500 Hz in a lockstep run at 3-4x real time) misses what was
    pushed out of it, and its bag has a gap in the middle. The node finds each gap in the
    publisher's sequence numbers (message info
    ``publication_sequence_number``; on a topic with one publisher, as
    every contract stream has), logs a warning (topic, count, total so far)
    and counts the messages in ``lost_messages``. DDS's own message-lost
    event is not enough: Fast DDS 2.14 reported 4 of 2,986 samples pushed
    out while the recorder was stopped (SIGSTOP), skipping the rest
    silently. Measured in a lockstep run (``spraying``): the recorder
    stopped for 1 s lost 7,711 messages with a history of 500 samples, and
    none when stopped for 2 s with 5,000.

Stopping
    SIGINT/SIGTERM: the node takes what DDS has already delivered, then
    finishes the MCAP file and writes ``metadata.yaml``, prints a
    ``QUAD_SUMMARY`` line (JSON: per-topic message counts, ``lost_messages``)
    and exits 0. SIGKILL: a chunk is finished at least every
    ``flush_interval_s`` (<= 1 s) of wall time, so ``bag_info --recover``
    reads the bag up to then: what the recorder lost is that tail, plus the
    gaps its log reported (Losses).

Exit status: 0 after a clean stop, 1 if writing failed, 2 for a
configuration error (bad topic or type, output directory not empty).
"""

from __future__ import annotations

import argparse
import struct
import sys
import time
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any, Callable, Optional

from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_policy_name_from_kind)
from rclpy.utilities import remove_ros_args

from quad_common.config import ConfigError
from quad_common.node_base import (MODES, STEADY_CLOCK, ThrottledLog, declare_realtime_priority,
                                   run_node)
from quad_common.params import declare, reject_unknown_overrides
from quad_common.topics import EVENT_TOPICS, TOPIC_TYPES, absolute

from quad_sim.bag.msgdefs import (
                                  DELIMITER,
                                  InvalidTypeNameError,
                                  MessageDefinitionNotFoundError,
                                  get_definition,
                                  normalize_type_name,
                                  )
from quad_sim.bag.reader import UnknownMessageTypeError, get_message_class
from quad_sim.bag.writer import BagExistsError, BagWriter

NODE_NAME = 'bag_recorder'
LOG_TIME_SOURCES = ('auto', 'stamp', 'receive')
#: Wall time between polls of the graph for topics to discover, s.
DISCOVERY_PERIOD_S = 0.5
#: After a stop request, the drain ends once this many consecutive waits of
#: ``_DRAIN_WAIT_S`` brought nothing, or after ``_DRAIN_LIMIT_S``.
_DRAIN_IDLE_WAITS = 3
_DRAIN_WAIT_S = 0.05
_DRAIN_LIMIT_S = 10.0
_TAKE_BURST = 200
_BATCH_SLEEP_S = 0.002

# First-field types whose value is the message's time: the stamp then sits
# right after the 4-byte CDR encapsulation header (int32 sec, uint32 nanosec).
_STAMP_FIELD_TYPES = frozenset({
    'Header', 'std_msgs/Header', 'std_msgs/msg/Header',
    'time', 'builtin_interfaces/Time', 'builtin_interfaces/msg/Time',
})
_STAMP_LE = struct.Struct('<iI')
_STAMP_BE = struct.Struct('>iI')


# -- pure helpers -------------------------------------------------------------

def starts_with_stamp(type_name: str) -> bool:
    """True if the first field of ``pkg/msg/Type`` is a Header or a Time.

    Read from the root ``.msg`` text (constants and comments skipped).

    Raises
    ------
    quad_sim.bag.msgdefs.MessageDefinitionNotFoundError
        If the type's ``.msg`` file is not installed.
    """
    root = get_definition(type_name).text.split('\n' + DELIMITER, 1)[0]
    for line in root.splitlines():
        tokens = line.split('#', 1)[0].split()
        if len(tokens) < 2:
            continue
        if '=' in tokens[1] or (len(tokens) > 2 and tokens[2].startswith('=')):
            continue  # a constant, not a field
        return tokens[0] in _STAMP_FIELD_TYPES
    return False


def stamp_log_time_ns(data: bytes, zero_means_next_tick: bool) -> Optional[int]:
    """The log time a stamped message gets under ``log_time: stamp``; None: its receive time.

    Its stamp, unless unreadable, or zero on a topic where zero means "at the
    next tick" (an event typed in a terminal): on a stream, stamp 0 is t = 0.
    """
    stamp_ns = leading_stamp_ns(data)
    if stamp_ns == 0 and zero_means_next_tick:
        return None
    return stamp_ns


#: Recorded names of the event topics (a zero stamp there means "at the next tick").
EVENT_TOPIC_NAMES = frozenset(absolute(name) for name in EVENT_TOPICS)


def leading_stamp_ns(data: bytes) -> Optional[int]:
    """The time (ns) a CDR message starts with; None if it cannot be read or is negative.

    Parameters
    ----------
    data : bytes
        A serialized message whose first field is a ``std_msgs/Header`` or a
        ``builtin_interfaces/Time`` (see :func:`starts_with_stamp`), with its
        4-byte encapsulation header (plain CDR, either byte order).
    """
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        return None
    sec, nanosec = (_STAMP_LE if data[1] else _STAMP_BE).unpack_from(data, 4)
    if sec < 0 or nanosec >= 1_000_000_000:
        return None
    return sec * 1_000_000_000 + nanosec


@dataclass(frozen=True)
class TopicRequest:
    """One topic to record.

    Attributes
    ----------
    name : str
        Fully qualified topic name.
    type_name : str or None
        ``pkg/msg/Type``; None = read it from the graph when it appears.
    """

    name: str
    type_name: Optional[str]


def parse_topic_requests(items: list[str]) -> list[TopicRequest]:
    """Parse ``NAME`` / ``NAME:pkg/msg/Type`` items (default: the contract topics).

    Raises
    ------
    ValueError
        For an empty name, a malformed type, or a contract topic given another type.
    """
    if not items:
        return [TopicRequest(name, type_name) for name, type_name in TOPIC_TYPES.items()]
    requests: dict[str, TopicRequest] = {}
    for item in items:
        name, _, type_name = (part.strip() for part in item.partition(':'))
        if not name or name == '/':
            raise ValueError(f'topic {item!r} has no name')
        name = name if name.startswith('/') else '/' + name
        if type_name:
            try:
                type_name = normalize_type_name(type_name)
            except InvalidTypeNameError as err:
                raise ValueError(f'topic {item!r}: {err}') from None
        contract = TOPIC_TYPES.get(name)
        if contract is not None and type_name and type_name != contract:
            raise ValueError(f'topic {name} is a contract topic of type {contract}, '
                             f'not {type_name}')
        requests[name] = TopicRequest(name, type_name or contract)
    return list(requests.values())


def default_bag_name(now: Optional[datetime] = None) -> str:
    """``rosbag2_YYYY_MM_DD-HH_MM_SS``, the directory name ``ros2 bag record`` picks."""
    return (now or datetime.now()).strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


def is_hidden(name: str) -> bool:
    """True for names with a component starting with ``_`` (rosbag2 skips them)."""
    return any(part.startswith('_') for part in name.split('/'))


# -- the node -----------------------------------------------------------------

def recording_qos(depth: int, reliability=ReliabilityPolicy.RELIABLE,
                  durability=DurabilityPolicy.VOLATILE) -> QoSProfile:
    """Subscription QoS: keep-last `depth`; reliable and volatile unless adapted."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=reliability, durability=durability)


class _Topic:
    """A subscribed topic and its counters; the subscription's callback.

    A callable object with exactly two parameters, so that rclpy passes the
    message info along with the raw bytes.
    """

    __slots__ = ('node', 'name', 'type_name', 'stamped', 'zero_means_next_tick', 'declared',
                 'count', 'lost', 'last_sequence', 'subscription')

    def __init__(self, node: 'BagRecorderNode', name: str, type_name: str):
        self.node = node
        self.name = name
        self.type_name = type_name
        self.stamped = starts_with_stamp(type_name)
        # On an event topic a zero stamp means "at the next tick"; elsewhere it is t = 0.
        self.zero_means_next_tick = name in EVENT_TOPIC_NAMES
        self.declared = False  # added to the bag (at the first message, or at close)
        self.count = 0
        self.lost = 0  # messages its publisher sent that never reached this recorder
        self.last_sequence = 0  # publication sequence number of the last one taken
        self.subscription = None

    def __call__(self, data: bytes, info: dict) -> None:
        self.node.record(self, data, info)
        # Take the backlog of this subscription here: one executor wait per
        # message costs more than recording it (the wait set is rebuilt).
        self.take(_TAKE_BURST)

    def take(self, limit: int) -> int:
        """Record up to ``limit`` messages already received, without the executor; how many."""
        handle = self.subscription.handle
        msg_type = self.subscription.msg_type
        record = self.node.record
        # One hold of the handle for the whole burst (rclpy's guard against its
        # destruction mid-take), not one per message: the burst is this thread's.
        with handle:
            take = handle.take_message
            for count in range(limit):
                taken = take(msg_type, True)
                if taken is None:
                    return count
                record(self, taken[0], taken[1])
        return limit


def _declare_string_list(node: Node, name: str, default: list[str], description: str):
    """A string-array parameter (rclpy cannot infer that type from an empty default)."""
    descriptor = ParameterDescriptor(description=description,
                                     type=ParameterType.PARAMETER_STRING_ARRAY)
    value = node.declare_parameter(name, list(default) if default else
                                   Parameter.Type.STRING_ARRAY, descriptor).value
    return [str(v) for v in value or []]


class BagRecorderNode(Node):
    """Records raw topic data into a :class:`~quad_sim.bag.writer.BagWriter`.

    Parameters
    ----------
    cli : argparse.Namespace
        Parsed command line; its values are the parameters' defaults.
    polled : bool
        Not spun by an executor: its host calls :meth:`take_backlog` and the
        :attr:`duties` (in one process with the nodes it records, where the
        EventsExecutor cannot hand a raw message its info, and a second
        executor's thread would hold the interpreter lock from them).
    **kwargs
        For rclpy's ``Node`` (``cli_args``).
    """

    def __init__(self, cli: argparse.Namespace, polled: bool = False, **kwargs):
        super().__init__(NODE_NAME, **kwargs)
        output = declare(self, 'output', cli.output or '',
                         'bag directory to create (new or empty); empty = '
                         'rosbag2_YYYY_MM_DD-HH_MM_SS in the working directory')
        topic_items = _declare_string_list(
            self, 'topics', cli.topics or [],
            'topics to record: NAME (contract topic, or type from the graph) or '
            'NAME:pkg/msg/Type; empty = every contract topic')
        custom_items = _declare_string_list(
            self, 'custom_data', cli.custom_data or [],
            'KEY=VALUE pairs stored in the bag\'s metadata custom_data (as rosbag2 '
            '--custom-data), e.g. scenario=airdrop controller=fo_ib')
        self.record_all = declare(self, 'all', bool(cli.all),
                                  'also record every other visible topic on the graph')
        self.mode = declare(self, 'mode', cli.mode,
                            'lockstep (use_sim_time defaults to true) or realtime', choices=MODES)
        declare_realtime_priority(self)
        log_time = declare(self, 'log_time', cli.log_time,
                           'log time source: stamp (header stamp / clock value), receive '
                           '(node clock at receipt), auto = stamp with use_sim_time',
                           choices=LOG_TIME_SOURCES)
        self.queue_depth = declare(self, 'queue_depth', 10000,
                                   'keep-last depth of each subscription, messages', 1, 10**6)
        flush_interval_s = declare(self, 'flush_interval_s', 1.0,
                                   'wall time between finished chunks at most, s (what a '
                                   'SIGKILL can lose)', 0.05, 1.0)
        reject_unknown_overrides(self)
        # rclpy keeps -p/--params-file values here: an explicit use_sim_time wins over mode.
        if self.mode == 'lockstep' and 'use_sim_time' not in self._parameter_overrides:
            self.set_parameters([Parameter('use_sim_time', Parameter.Type.BOOL, True)])
        self.use_sim_time = bool(self.get_parameter('use_sim_time').value)
        self.log_time = (('stamp' if self.use_sim_time else 'receive')
                         if log_time == 'auto' else log_time)
        try:
            requests = parse_topic_requests(topic_items)
        except ValueError as err:
            raise ConfigError(f'node {NODE_NAME}', 'topics', str(err)) from None
        self.throttled = ThrottledLog(self.get_logger())
        self.topics: dict[str, _Topic] = {}
        self._wanted_untyped = {r.name for r in requests if r.type_name is None}
        self._skipped: set[str] = set()
        # Check every type before the bag directory is created.
        typed = [(r.name, r.type_name) for r in requests if r.type_name is not None]
        if self.record_all:
            typed += [(n, t) for n, t in TOPIC_TYPES.items() if n not in dict(typed)]
        for name, type_name in typed:
            problem = self._type_problem(type_name)
            if problem:
                raise ConfigError(f'node {NODE_NAME}', 'topics', f'{name}: {problem}')
        custom_data = {}
        for item in custom_items:
            key, sep, value = item.partition('=')
            if not sep or not key:
                raise ConfigError(f'node {NODE_NAME}', 'custom_data',
                                  f'{item!r} is not KEY=VALUE')
            custom_data[key] = value
        bag_dir = Path(output or default_bag_name())
        try:
            self.writer = BagWriter(bag_dir, flush_interval_s=flush_interval_s,
                                    custom_data=custom_data or None)
        except (BagExistsError, OSError) as err:
            raise ConfigError(f'node {NODE_NAME}', 'output', str(err)) from None
        for name, type_name in typed:
            self._subscribe(name, type_name, recording_qos(self.queue_depth))
        # An idle stream still gets its open chunk finished within the interval.
        #: (period s, duty): what the recorder's timers call; a polled recorder's
        #: host calls them instead (quad_sim.nodes.container).
        self.duties = [(flush_interval_s, self.writer.flush)]
        if self.record_all or self._wanted_untyped:
            self.duties.append((DISCOVERY_PERIOD_S, self.discover))
            self.discover()
        if not polled:
            for period_s, duty in self.duties:
                self.create_timer(period_s, duty, clock=STEADY_CLOCK)
        self._started = time.monotonic()
        self._cpu_started = time.process_time()
        self._wall_s = 0.0
        self._cpu_s = 0.0
        self.get_logger().info(
            f'recording {len(self.topics)} topic{"s" * (len(self.topics) != 1)} to {bag_dir} '
            f'(log time: {self.log_time}, '
            f'use_sim_time {str(self.use_sim_time).lower()})'
            + (f'; waiting for {sorted(self._wanted_untyped)}' if self._wanted_untyped else ''))

    @staticmethod
    def _type_problem(type_name: str) -> str:
        """Why a type cannot be recorded ('' if it can)."""
        try:
            get_message_class(type_name)
            get_definition(type_name)
        except (UnknownMessageTypeError, MessageDefinitionNotFoundError) as err:
            return str(err)
        return ''

    def _subscribe(self, name: str, type_name: str, qos: QoSProfile) -> None:
        topic = _Topic(self, name, type_name)
        events = SubscriptionEventCallbacks(
            incompatible_qos=lambda event, name=name: self.throttled.warn(
                f'qos:{name}', f'a publisher on {name} offers a QoS incompatible with the '
                f'recorder\'s ({qos_policy_name_from_kind(event.last_policy_kind)}); its '
                'messages are not recorded'))
        topic.subscription = self.create_subscription(
            get_message_class(type_name), name, topic, qos, raw=True, event_callbacks=events)
        self.topics[name] = topic

    # -- discovery --------------------------------------------------------
    def discover(self) -> None:
        """Subscribe topics that appeared on the graph (``--all`` or untyped names)."""
        for name, types in self.get_topic_names_and_types():
            if name in self.topics or name in self._skipped:
                continue
            if name not in self._wanted_untyped and (not self.record_all or is_hidden(name)):
                continue
            publishers = self.get_publishers_info_by_topic(name)
            if not publishers:
                continue  # only subscribers so far: wait for a publisher, like rosbag2
            if len(types) != 1:
                self._skip(name, f'it has several types {types}')
                continue
            type_name = normalize_type_name(types[0])
            problem = self._type_problem(type_name)
            if problem:
                self._skip(name, problem)
                continue
            offers = [p.qos_profile for p in publishers]
            reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offers)
            latched = all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offers)
            self._subscribe(name, type_name, recording_qos(
                self.queue_depth,
                ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE))
            self._wanted_untyped.discard(name)
            self.get_logger().info(f'subscribed to {name} ({type_name})')

    def _skip(self, name: str, reason: str) -> None:
        self._skipped.add(name)
        self.get_logger().warning(f'not recording {name}: {reason}')

    # -- recording --------------------------------------------------------
    def _lost(self, topic: _Topic, count: int) -> None:
        """``count`` messages of ``topic`` will never arrive (module doc: Losses).

        Logged before the message after the gap is written, unthrottled, so
        that the log accounts for every gap even when the recorder is killed
        before its summary.
        """
        topic.lost += count
        self.get_logger().warning(
            f'{count} messages on {topic.name} never reached the recorder (pushed out of '
            f'the publisher\'s keep-last history first): the bag has a gap there; '
            f'{topic.lost} lost on {topic.name} so far')

    def record(self, topic: _Topic, data: bytes, info: dict) -> None:
        """Write one received message (the subscriptions' callback)."""
        if not topic.declared:
            self._declare(topic)
        sequence = info.get('publication_sequence_number') or 0
        if sequence > topic.last_sequence + 1 and topic.last_sequence:
            # With two publishers the numbers interleave and say nothing.
            if topic.subscription.get_publisher_count() == 1:
                self._lost(topic, sequence - topic.last_sequence - 1)
        topic.last_sequence = sequence
        stamp_ns = (stamp_log_time_ns(data, topic.zero_means_next_tick)
                    if self.log_time == 'stamp' and topic.stamped else None)
        if stamp_ns is not None:
            log_ns = publish_ns = stamp_ns
        else:
            log_ns = self._receive_ns(info)
            publish_ns = (log_ns if self.log_time == 'stamp'
                          else info['source_timestamp'] or log_ns)
        self.writer.write(topic.name, data, log_ns, publish_ns)
        topic.count += 1

    def _receive_ns(self, info: dict) -> int:
        """Receive time: sim time with use_sim_time, else the DDS reception stamp."""
        if not self.use_sim_time and info['received_timestamp']:
            return info['received_timestamp']
        return self.get_clock().now().nanoseconds

    def _declare(self, topic: _Topic) -> None:
        """Add the topic to the bag with the QoS its publishers offer now."""
        offers = [p.qos_profile for p in self.get_publishers_info_by_topic(topic.name)]
        self.writer.add_topic(topic.name, topic.type_name, offers)
        topic.declared = True

    def take_backlog(self) -> int:
        """Record every message the subscriptions hold now (a polled recorder); how many."""
        taken = 0
        for topic in list(self.topics.values()):
            while (count := topic.take(_TAKE_BURST)):
                taken += count
        return taken

    def drain(self, executor=None) -> None:
        """Take what DDS already delivered (after a stop request); polled without ``executor``."""
        deadline = time.monotonic() + _DRAIN_LIMIT_S
        idle = 0
        while idle < _DRAIN_IDLE_WAITS and time.monotonic() < deadline:
            before = self.message_count
            if executor is None:
                time.sleep(_DRAIN_WAIT_S)
                self.take_backlog()
            else:
                executor.spin_once(timeout_sec=_DRAIN_WAIT_S)
            idle = idle + 1 if self.message_count == before else 0

    @property
    def message_count(self) -> int:
        """Messages recorded so far."""
        return self.writer.message_count

    def close(self) -> None:
        """Finish the bag: topics without messages are listed with a count of 0."""
        if self.writer.closed:
            return
        self._wall_s = time.monotonic() - self._started
        self._cpu_s = time.process_time() - self._cpu_started
        for topic in self.topics.values():
            if not topic.declared:
                self._declare(topic)
        self.writer.close()
        self.get_logger().info(f'bag {self.writer.bag_dir} closed: {self.message_count} '
                               f'messages')

    def summary(self) -> dict[str, Any]:
        """Per-topic counts and throughput, printed as the ``QUAD_SUMMARY`` line."""
        wall_s = self._wall_s or (time.monotonic() - self._started)
        cpu_s = self._cpu_s or (time.process_time() - self._cpu_started)
        return {
            'node': self.get_name(), 'bag': str(self.writer.bag_dir),
            'closed': self.writer.closed, 'log_time': self.log_time,
            'messages': self.message_count,
            'lost_messages': sum(t.lost for t in self.topics.values()),
            'topics': {name: t.count for name, t in self.topics.items()},
            'wall_s': round(wall_s, 3), 'cpu_s': round(cpu_s, 3),
        }


def record(node: BagRecorderNode, executor, stop) -> int:
    """Record until ``stop`` is true, then take what is left and close the bag; exit code."""
    def until_stopped() -> None:
        while not stop:
            executor.spin_once(timeout_sec=0.1)
            # Let messages gather: each wake-up costs more than the messages it takes.
            time.sleep(_BATCH_SLEEP_S)
        node.drain(executor)
    return finish_bag(node, until_stopped)


def finish_bag(node: BagRecorderNode, work: Callable[[], None]) -> int:
    """Run ``work`` (the recording and its drain), then close the bag; exit code.

    A failed write (disk full, directory removed under us) is one error line
    and exit code 1; the bag is closed either way, readable up to there.
    """
    try:
        work()
        node.close()
    except OSError as err:
        print(f'bag_record: error: writing {node.writer.bag_dir} failed: {err}',
              file=sys.stderr, flush=True)
        return 1
    finally:
        if not node.writer.closed:
            node.writer.close()
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Command-line interface of ``bag_record`` (ROS arguments are removed first)."""
    parser = argparse.ArgumentParser(
        prog='bag_record',
        description='Record topics (default: every contract topic) to a rosbag2 MCAP bag '
                    'directory, like "ros2 bag record".')
    parser.add_argument('-o', '--output', help='bag directory to create (new or empty); '
                        'default rosbag2_YYYY_MM_DD-HH_MM_SS')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC', default=[],
                        help='record only these: NAME (a contract topic, or any topic whose '
                             'type is read from the graph) or NAME:pkg/msg/Type')
    parser.add_argument('positional_topics', nargs='*', metavar='TOPIC', default=[],
                        help='same as --topics')
    parser.add_argument('--custom-data', nargs='+', metavar='KEY=VALUE', default=[],
                        help='store KEY=VALUE pairs in the bag metadata (custom_data)')
    parser.add_argument('-a', '--all', action='store_true',
                        help='the contract topics and every other visible topic on the graph')
    parser.add_argument('--mode', choices=MODES, default='lockstep',
                        help='lockstep: use_sim_time (default); realtime: wall clock')
    parser.add_argument('--log-time', choices=LOG_TIME_SOURCES, default='auto',
                        help='MCAP log time: stamp = header stamp (deterministic in lockstep), '
                             'receive = node clock at receipt; auto (default) = stamp with '
                             'use_sim_time, else receive')
    return parser


def parse_command_line(args: list[str]) -> argparse.Namespace:
    """``bag_record``'s options from ``args`` (no program name, no ROS arguments)."""
    cli = build_parser().parse_args(args)
    cli.topics = list(cli.topics) + list(cli.positional_topics)
    return cli


def main(args: Optional[list[str]] = None) -> int:
    """Entry point of ``bag_record``; returns the exit status."""
    argv = list(sys.argv if args is None else ['bag_record', *args])
    cli = parse_command_line(remove_ros_args(argv)[1:])
    # The EventsExecutor fails on raw subscriptions that take message info
    # (SystemError in rclpy 7.1.6): the recorder keeps the classic executor.
    return run_node(lambda: BagRecorderNode(cli), argv, spin=record,
                    executor_factory=SingleThreadedExecutor)


if __name__ == '__main__':
    sys.exit(main())
