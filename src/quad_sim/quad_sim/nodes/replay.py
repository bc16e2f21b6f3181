"""``bag_replay``: publish a bag's messages with their original timing, like ``ros2 bag play``.

Usage::

    bag_replay BAG [-r RATE] [-l] [--topics TOPIC [TOPIC ...]] [--start-offset S]
               [--clock [HZ]] [-d S] [--wait-for-subscribers] [--recover] [-q]
               [--ros-args ...]

``BAG`` is a rosbag2 MCAP bag directory (with or without ``metadata.yaml``)
or a bare ``.mcap`` file, written by this project or by anyone else
(``ros2 bag record``, the ``rosbags`` package, ...) as long as its messages
are CDR and their types are installed.

Timing
    Messages go out in log-time order, each at ``t0 + (log_time - first) /
    RATE`` of wall (steady) time, where ``first`` is the log time of the first
    message played (the first at or after bag start + ``--start-offset``) and
    ``t0`` the moment playing starts. The schedule is absolute: a late message
    does not delay the next ones. ``--loop`` plays again from the start offset
    until SIGINT; ``--delay`` waits that long before each pass.

What is published
    Each message's recorded CDR bytes, unchanged, on its topic (publishers are
    created with the recorded type; only topics that hold messages get one).
    The QoS is adapted from the recorded ``offered_qos_profiles`` as rosbag2
    does: best effort only if every recorded publisher was, transient local
    only if every one was, deadline/lifespan/liveliness when the recorded
    profiles agree; history keep-last with at least 1000 messages (a recorded
    "unknown" history and depth, what the ROS graph reports for remote
    publishers, gets 1000), the recorded depth for transient-local topics. A
    topic without recorded QoS gets reliable, volatile, keep-last 1000.

Clock
    ``--clock [HZ]`` (default 100 Hz) publishes ``/clock`` at HZ of wall time
    with the playback time (``first + elapsed * RATE``), as ``ros2 bag play
    --clock`` does; the bag's own ``/clock`` messages are then not replayed.
    Without ``--clock`` a recorded ``/clock`` is replayed like any other
    topic (a recorded lockstep run thus drives ``use_sim_time`` nodes).

Progress
    While playing, stdout shows the bag time played, the rate achieved (bag
    seconds per wall second) and the ETA of the pass (:class:`Progress`): a
    bar redrawn in place on a terminal, otherwise one line per second
    (``PROGRESS_PERIOD_S``). ``--quiet`` leaves them out.

Exit status: 0 at the end of the bag (after reliable subscribers acknowledged
everything, at most ``ACK_TIMEOUT_S``) or on SIGINT/SIGTERM; 1 if the bag is
missing, damaged (a truncated file is refused unless ``--recover``), or
holds a type that is not installed; 2 on a usage error. At the end one line
``bag_replay: published N messages, B s of bag in T s: /topic n, ...`` is
printed (B: bag time played, all passes; T: wall time, delays included) and,
when stdout is not a terminal, a ``QUAD_SUMMARY`` line with the same counts
as JSON.
"""

from __future__ import annotations

import argparse
import queue
import sys
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Optional

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile,
                       ReliabilityPolicy)
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock

from quad_common.conversions import clock_msg
from quad_common.node_base import run_node
from quad_common.qos import CLOCK_QOS
from quad_common.topics import CLOCK

from quad_sim.bag.reader import (
                                 Bag,
                                 BagCorruptError,
                                 BagMessage,
                                 TopicInfo,
                                 UnknownMessageTypeError,
                                 UnsupportedBagError,
                                 get_message_class,
                                 open_bag,
                                 )
from quad_sim.bag.writer import OfferedQos

NODE_NAME = 'bag_player'
DEFAULT_CLOCK_HZ = 100.0
#: Keep-last depth for volatile topics at least (and for topics without recorded QoS).
MIN_DEPTH = 1000
#: Wall time allowed at the end for reliable subscribers to acknowledge everything, s.
ACK_TIMEOUT_S = 5.0
#: Longest single sleep while waiting, s (bounds the reaction to SIGINT).
_MAX_SLEEP_S = 0.05
_WAIT_REPORT_S = 5.0
#: Messages read ahead by the reader thread (more than one 1 MiB chunk holds).
READ_AHEAD_MESSAGES = 10000
#: GIL switch interval while playing, s: bounds how long the reader thread can
#: hold the interpreter when a message is due (Python's default is 5 ms).
_SWITCH_INTERVAL_S = 0.0005
#: Wall time between progress lines when stdout is not a terminal, s.
PROGRESS_PERIOD_S = 1.0
#: Wall time between redraws of the progress bar on a terminal, s.
_BAR_PERIOD_S = 0.2
_BAR_WIDTH = 24


class ReplayError(ValueError):
    """The bag cannot be replayed as asked (one line naming the bag and the problem)."""


# -- pure helpers -------------------------------------------------------------

def replay_qos(profiles: Sequence[OfferedQos]) -> QoSProfile:
    """Publisher QoS for a topic recorded with `profiles` (see the module docstring)."""
    if not profiles:
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=MIN_DEPTH,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
    best_effort = all(p.reliability == 'best_effort' for p in profiles)
    latched = all(p.durability == 'transient_local' for p in profiles)
    depth = max(p.depth for p in profiles)
    qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max(depth, 1) if latched else max(depth, MIN_DEPTH),
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        avoid_ros_namespace_conventions=profiles[0].avoid_ros_namespace_conventions,
    )
    first = profiles[0]
    if all((p.deadline_ns, p.lifespan_ns, p.liveliness, p.liveliness_lease_duration_ns)
           == (first.deadline_ns, first.lifespan_ns, first.liveliness,
               first.liveliness_lease_duration_ns) for p in profiles):
        if first.deadline_ns is not None:
            qos.deadline = Duration(nanoseconds=first.deadline_ns)
        if first.lifespan_ns is not None:
            qos.lifespan = Duration(nanoseconds=first.lifespan_ns)
        if first.liveliness == 'manual_by_topic':
            qos.liveliness = LivelinessPolicy.MANUAL_BY_TOPIC
        if first.liveliness_lease_duration_ns is not None:
            qos.liveliness_lease_duration = Duration(
                nanoseconds=first.liveliness_lease_duration_ns)
    return qos


@dataclass(frozen=True)
class Schedule:
    """Maps log time to wall (steady) time for one pass.

    Attributes
    ----------
    first_log_ns : int
        Log time of the first message played.
    start_wall_s : float
        Steady time (``time.monotonic()``) at which it is played.
    rate : float
        Playback rate (2 = twice as fast).
    """

    first_log_ns: int
    start_wall_s: float
    rate: float

    def wall_time_s(self, log_ns: int) -> float:
        """Steady time at which a message logged at `log_ns` is due."""
        return self.start_wall_s + (log_ns - self.first_log_ns) * 1e-9 / self.rate

    def playback_ns(self, wall_s: float) -> int:
        """Playback (bag) time at steady time `wall_s`, for ``/clock``."""
        return self.first_log_ns + max(0, round((wall_s - self.start_wall_s) * self.rate * 1e9))


def select_topics(bag: Bag, requested: Optional[Iterable[str]], clock: bool) -> list[TopicInfo]:
    """The bag topics to play: requested (or all) ones with messages.

    With `clock`, a recorded ``/clock`` is left out (``/clock`` is generated).

    Raises
    ------
    ReplayError
        If a requested topic is not in the bag, a type is not installed, or a
        topic is not CDR.
    """
    names = list(bag.topics) if requested is None else list(dict.fromkeys(requested))
    missing = [n for n in names if n not in bag.topics]
    if missing:
        raise ReplayError(f'{bag.path}: topics {missing} are not in the bag (it has '
                          f'{sorted(bag.topics)})')
    chosen = []
    for name in names:
        topic = bag.topics[name]
        if topic.message_count == 0 or (clock and name == CLOCK):
            continue
        if topic.serialization_format != 'cdr':
            raise ReplayError(f'{bag.path}: topic {name} is serialized as '
                              f'{topic.serialization_format!r}; only cdr can be published')
        try:
            get_message_class(topic.type_name)
        except UnknownMessageTypeError as err:
            raise ReplayError(f'{bag.path}: topic {name}: {err}; leave it out with '
                              '--topics') from None
        chosen.append(topic)
    return chosen


class ReadAhead:
    """Iterate bag messages that a background thread reads ahead.

    Decompressing and indexing a chunk takes tens of milliseconds; done in
    the playing thread it would delay every message due meanwhile.

    Parameters
    ----------
    messages : iterator of BagMessage
        What to read (e.g. :meth:`Bag.messages`).
    size : int, optional
        Messages held at most.
    """

    _END = object()

    def __init__(self, messages: Iterator[BagMessage], size: int = READ_AHEAD_MESSAGES):
        self._queue: queue.Queue = queue.Queue(maxsize=size)
        self._closed = threading.Event()
        self._filled = threading.Event()  # the reader has read everything
        self._thread = threading.Thread(target=self._fill, args=(messages,),
                                        name='bag_read_ahead', daemon=True)
        self._thread.start()

    def _fill(self, messages: Iterator[BagMessage]) -> None:
        try:
            for message in messages:
                if not self._put(message):
                    return
        except (BagCorruptError, OSError) as err:
            self._put(err)  # re-raised in the playing thread
            return
        finally:
            self._filled.set()
        self._put(self._END)

    def _put(self, item: object) -> bool:
        while not self._closed.is_set():
            try:
                self._queue.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def __iter__(self) -> Iterator[BagMessage]:
        while True:
            try:
                item = self._queue.get(timeout=0.5)
            except queue.Empty:
                if not self._thread.is_alive():  # it died of a bug (traceback printed)
                    raise RuntimeError('the bag reader thread stopped unexpectedly') from None
                continue
            if item is self._END:
                return
            if isinstance(item, Exception):
                raise item
            yield item

    def prefill(self, timeout_s: float = 2.0) -> None:
        """Wait until half the read-ahead is filled or the reader is done (bounded).

        Playing starts with a margin, instead of competing with the reader
        for the interpreter while it indexes the next chunks.
        """
        deadline = time.monotonic() + timeout_s
        while (self._queue.qsize() < self._queue.maxsize // 2 and self._thread.is_alive()
               and not self._filled.is_set() and time.monotonic() < deadline):
            time.sleep(0.001)

    def close(self) -> None:
        """Stop the reader thread (it exits within 0.1 s)."""
        self._closed.set()


def _clock_text(seconds: float) -> str:
    """``m:ss`` (``h:mm:ss`` from an hour) of a non-negative duration in s."""
    minutes, secs = divmod(int(round(seconds)), 60)
    hours, minutes = divmod(minutes, 60)
    return f'{hours}:{minutes:02d}:{secs:02d}' if hours else f'{minutes}:{secs:02d}'


class Progress:
    """Playback progress on a stream: a bar redrawn in place on a terminal, else a line per period.

    Bag time is the log time of the last message published, from the first
    one of the pass; the rate is bag seconds per wall second since the pass
    started (1.00x at ``--rate 1`` if playback keeps up); the ETA is when the
    pass's last message is due (the schedule is absolute, so a late player
    catches up).

    Parameters
    ----------
    stream : text stream
        Where to write (stdout).
    end_ns : int or None
        Log time of the bag's last message, ns.
    tty : bool
        Redraw a bar in place (``\r``) every ``_BAR_PERIOD_S`` instead of a
        line every ``PROGRESS_PERIOD_S``.
    """

    def __init__(self, stream, end_ns: Optional[int], tty: bool):
        self.stream = stream
        self.end_ns = end_ns
        self.tty = tty
        self.period_s = _BAR_PERIOD_S if tty else PROGRESS_PERIOD_S
        self.next_s = float('inf')          # no output before a pass starts
        self._schedule: Optional[Schedule] = None
        self._drawn = False

    def start(self, schedule: Schedule) -> None:
        """A pass starts on ``schedule``."""
        self._schedule = schedule
        self.next_s = schedule.start_wall_s + self.period_s

    def update(self, now_s: float, last_log_ns: int, messages: int, passes: int) -> None:
        """Write the progress at steady time ``now_s`` (call when ``now_s >= next_s``)."""
        schedule = self._schedule
        self.next_s = now_s + self.period_s
        played_s = (last_log_ns - schedule.first_log_ns) * 1e-9
        total_s = max(played_s, ((self.end_ns or last_log_ns) - schedule.first_log_ns) * 1e-9)
        wall_s = now_s - schedule.start_wall_s
        rate = played_s / wall_s if wall_s > 0 else 0.0
        eta_s = max(0.0, schedule.wall_time_s(schedule.first_log_ns + round(total_s * 1e9))
                    - now_s)
        looping = f', pass {passes}' if passes > 1 else ''
        if self.tty:
            done = int(_BAR_WIDTH * played_s / total_s) if total_s > 0 else _BAR_WIDTH
            bar = '#' * done + '-' * (_BAR_WIDTH - done)
            # \x1b[K clears what a longer previous line left.
            self.stream.write(f'\r[{bar}] {played_s:.1f}/{total_s:.1f} s  {rate:.2f}x  '
                              f'{messages} msgs  ETA {_clock_text(eta_s)}{looping}\x1b[K')
            self._drawn = True
        else:
            percent = 100.0 * played_s / total_s if total_s > 0 else 100.0
            self.stream.write(f'bag_replay: {played_s:.1f} / {total_s:.1f} s of bag '
                              f'({percent:.0f} %), {rate:.2f}x real time, {messages} messages, '
                              f'ETA {_clock_text(eta_s)}{looping}\n')
        self.stream.flush()

    def finish(self) -> None:
        """End the bar's line, so that what follows starts on a line of its own."""
        if self._drawn:
            self.stream.write('\n')
            self.stream.flush()
            self._drawn = False
        self.next_s = float('inf')


# -- the node -----------------------------------------------------------------

class BagPlayerNode(Node):
    """Publishers for the played topics (and ``/clock``); counters for the summary.

    Parameters
    ----------
    topics : list of TopicInfo
        Topics to publish (see :func:`select_topics`).
    clock_hz : float or None
        Rate of the generated ``/clock``; None: no ``/clock`` publisher.
    """

    def __init__(self, topics: list[TopicInfo], clock_hz: Optional[float]):
        super().__init__(NODE_NAME)
        self.publishers_by_topic = {
            t.name: self.create_publisher(get_message_class(t.type_name), t.name,
                                          replay_qos(t.offered_qos_profiles))
            for t in topics}
        self.clock_publisher = None
        if clock_hz is not None:
            self.clock_publisher = self.create_publisher(Clock, CLOCK, CLOCK_QOS)
        self.counts = dict.fromkeys(self.publishers_by_topic, 0)
        self.clock_count = 0
        self.passes = 0
        self.max_late_s = 0.0
        self.elapsed_s = 0.0
        self.bag_s = 0.0                  # bag time played, all passes
        self.acknowledged = True

    def publish_clock(self, time_ns: int) -> None:
        """Publish ``/clock`` at playback time `time_ns`."""
        self.clock_publisher.publish(clock_msg(time_ns))
        self.clock_count += 1

    def unmatched_topics(self) -> list[str]:
        """Topics no subscriber listens to yet."""
        return [name for name, pub in self.publishers_by_topic.items()
                if pub.get_subscription_count() == 0]

    def wait_for_acknowledgements(self) -> bool:
        """Wait (bounded) until reliable subscribers have every message; False on timeout."""
        deadline = time.monotonic() + ACK_TIMEOUT_S
        publishers = list(self.publishers_by_topic.values())
        if self.clock_publisher is not None:
            publishers.append(self.clock_publisher)
        for pub in publishers:
            left = max(0.0, deadline - time.monotonic())
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                return False
        return True

    def summary(self) -> dict[str, Any]:
        """Counts printed as the ``QUAD_SUMMARY`` line."""
        return {
            'node': self.get_name(), 'messages': sum(self.counts.values()),
            'topics': dict(self.counts), 'clock_messages': self.clock_count,
            'passes': self.passes, 'elapsed_s': round(self.elapsed_s, 3),
            'bag_s': round(self.bag_s, 3),
            'max_late_ms': round(self.max_late_s * 1e3, 3),
            'acknowledged': self.acknowledged,
        }

    def summary_line(self) -> str:
        """``bag_replay: published N messages, B s of bag in T s: /topic n, ...``.

        Printed at exit by :func:`~quad_common.node_base.run_node`.
        """
        counts = ', '.join(f'{name} {n}' for name, n in self.counts.items())
        clock = f'; /clock (generated) {self.clock_count}' if self.clock_publisher else ''
        return (f'bag_replay: published {sum(self.counts.values())} messages, '
                f'{self.bag_s:.2f} s of bag in {self.elapsed_s:.2f} s: '
                f'{counts or "none"}{clock}')


class Player:
    """The playback loop: timing, ``/clock``, loop, delay, stop.

    Parameters
    ----------
    bag : Bag
        The opened bag.
    node : BagPlayerNode
        Publishers.
    args : argparse.Namespace
        Parsed command line.
    stop : quad_common.node_base.StopRequest
        Set by SIGINT/SIGTERM.
    """

    def __init__(self, bag: Bag, node: BagPlayerNode, args: argparse.Namespace, stop):
        self.bag = bag
        self.node = node
        self.args = args
        self.stop = stop
        self.clock_period_s = 1.0 / args.clock if args.clock is not None else None
        self._next_clock_s = 0.0
        self._schedule: Optional[Schedule] = None
        self._last_log_ns = 0
        self.progress = None if args.quiet else Progress(sys.stdout, bag.end_ns,
                                                         sys.stdout.isatty())

    def run(self) -> int:
        """Play (each pass after ``--delay``) until the end, or forever with ``--loop``."""
        started = time.monotonic()
        sys.setswitchinterval(_SWITCH_INTERVAL_S)
        try:
            if self.args.wait_for_subscribers and not self._wait_for_subscribers():
                return 0
            while self._play_once() and self.args.loop:
                pass
        finally:
            self.node.elapsed_s = time.monotonic() - started
        if not self.stop:
            self.node.acknowledged = self.node.wait_for_acknowledgements()
            if not self.node.acknowledged:
                print(f'bag_replay: warning: not every message was acknowledged within '
                      f'{ACK_TIMEOUT_S:g} s', file=sys.stderr, flush=True)
        return 0

    def _wait_for_subscribers(self) -> bool:
        next_report = time.monotonic() + _WAIT_REPORT_S
        while not self.stop:
            unmatched = self.node.unmatched_topics()
            if not unmatched:
                return True
            if time.monotonic() >= next_report:
                self.node.get_logger().info(f'waiting for subscribers on {unmatched}')
                next_report += _WAIT_REPORT_S
            time.sleep(0.02)
        return False

    def _play_once(self) -> bool:
        """One pass over the bag; False if stopped or if the pass had nothing to play."""
        self._schedule = None
        if self.args.delay > 0 and not self._sleep_until(time.monotonic() + self.args.delay):
            return False
        self.node.passes += 1
        publishers = self.node.publishers_by_topic
        offset_ns = round(self.args.start_offset * 1e9)
        messages = ReadAhead(self.bag.messages(list(publishers), start_offset_ns=offset_ns))
        messages.prefill()
        try:
            for message in messages:
                if self._schedule is None:
                    self._start_schedule(message.log_time_ns)
                due_s = self._schedule.wall_time_s(message.log_time_ns)
                if not self._sleep_until(due_s):
                    return False
                self.node.max_late_s = max(self.node.max_late_s, time.monotonic() - due_s)
                publishers[message.topic].publish(message.data)
                self.node.counts[message.topic] += 1
                self._last_log_ns = message.log_time_ns
        finally:
            messages.close()
            if self.progress is not None:
                self.progress.finish()      # nothing more until the next pass starts
            if self._schedule is not None:
                self.node.bag_s += (self._last_log_ns - self._schedule.first_log_ns) * 1e-9
        return self._schedule is not None and not self.stop

    def _start_schedule(self, first_log_ns: int) -> None:
        now = time.monotonic()
        self._schedule = Schedule(first_log_ns, now, self.args.rate)
        self._last_log_ns = first_log_ns
        if self.progress is not None:
            self.progress.start(self._schedule)
        if self.clock_period_s is not None:
            self._next_clock_s = now  # /clock starts with the first message's time

    def _sleep_until(self, target_s: float) -> bool:
        """Sleep until steady time `target_s`, publishing ``/clock`` when due; False if stopped."""
        progress = self.progress
        while not self.stop:
            now = time.monotonic()
            if progress is not None and now >= progress.next_s:
                progress.update(now, self._last_log_ns, sum(self.node.counts.values()),
                                self.node.passes)
            wake_s = target_s
            if self.clock_period_s is not None and self._schedule is not None:
                if now >= self._next_clock_s:
                    self.node.publish_clock(self._schedule.playback_ns(now))
                    # Fixed grid, no drift; skip ticks missed while busy.
                    missed = int((now - self._next_clock_s) / self.clock_period_s)
                    self._next_clock_s += (missed + 1) * self.clock_period_s
                wake_s = min(wake_s, self._next_clock_s)
            remaining = wake_s - now
            if now >= target_s:
                return True
            time.sleep(min(max(remaining, 0.0), _MAX_SLEEP_S))
        return False


def _nonnegative(text: str) -> float:
    value = float(text)
    if not value >= 0.0:
        raise argparse.ArgumentTypeError(f'must be >= 0, got {text}')
    return value


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f'must be > 0, got {text}')
    return value


def build_parser() -> argparse.ArgumentParser:
    """Command-line interface of ``bag_replay`` (ROS arguments are removed first)."""
    parser = argparse.ArgumentParser(
        prog='bag_replay',
        description='Publish the messages of a rosbag2 MCAP bag with their original timing, '
                    'like "ros2 bag play".')
    parser.add_argument('bag', help='bag directory or .mcap file')
    parser.add_argument('-r', '--rate', type=_positive, default=1.0,
                        help='playback rate factor (default 1; 2 = twice as fast)')
    parser.add_argument('-l', '--loop', action='store_true', help='play again until SIGINT')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='play only these topics (default: all)')
    parser.add_argument('--start-offset', type=_nonnegative, default=0.0, metavar='S',
                        help='skip the first S seconds of the bag')
    parser.add_argument('--clock', type=_positive, nargs='?', const=DEFAULT_CLOCK_HZ,
                        metavar='HZ', help='publish /clock with the playback time at HZ '
                        f'(default {DEFAULT_CLOCK_HZ:g}) instead of the recorded /clock')
    parser.add_argument('-d', '--delay', type=_nonnegative, default=0.0, metavar='S',
                        help='wait S seconds before playing (each pass)')
    parser.add_argument('--wait-for-subscribers', action='store_true',
                        help='wait until every played topic has a subscriber')
    parser.add_argument('--recover', action='store_true',
                        help='play a truncated/damaged bag (e.g. a killed recorder) up to '
                             'its last intact chunk')
    parser.add_argument('-q', '--quiet', action='store_true',
                        help='no progress while playing (the final line is printed)')
    return parser


def main(args: Optional[list[str]] = None) -> int:
    """Entry point of ``bag_replay``; returns the exit status."""
    argv = list(sys.argv if args is None else ['bag_replay', *args])
    cli = build_parser().parse_args(remove_ros_args(argv)[1:])
    try:
        bag = open_bag(cli.bag, recover=cli.recover)
        topics = select_topics(bag, cli.topics, clock=cli.clock is not None)
    except (OSError, BagCorruptError, UnsupportedBagError, ReplayError) as err:
        # OSError: missing or unreadable bag (BagNotFoundError is one).
        print(f'bag_replay: error: {err}', file=sys.stderr, flush=True)
        return 1
    for report in bag.recovery:
        print(f'bag_replay: recovered damaged bag file {report}', file=sys.stderr, flush=True)

    player: list[Player] = []

    def spin(node: BagPlayerNode, executor, stop) -> int:
        player.append(Player(bag, node, cli, stop))
        try:
            return player[0].run()
        except BagCorruptError as err:  # damage found only when a chunk is read
            print(f'bag_replay: error: {err}', file=sys.stderr, flush=True)
            return 1

    return run_node(lambda: BagPlayerNode(topics, cli.clock), argv, spin=spin)


if __name__ == '__main__':
    sys.exit(main())
