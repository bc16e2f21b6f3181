"""The lockstep tick helper every node shares (docs/design.md section 4). Pure.

In lockstep mode the simulator owns time: it publishes odometry stamped t_k
and waits for the commands stamped t_k. Every other node does the mirror
image: it learns that tick k exists from an input stamped t_k (its *trigger*,
normally odometry), waits until the inputs that are due for tick k have
arrived, computes once, and stamps its outputs t_k. This module holds that
logic once:

- :class:`InputRule` says which stamp of an input a computation at tick k
  needs: the same tick (``SAME_TICK``) or the producer's previous due tick
  (``PREVIOUS_DUE``, e.g. the estimator reading the position controller's
  terms from the last control period), and whether it must wait for it.
- :class:`TickGate` buffers inputs by stamp, opens due ticks, releases each
  one in order once its inputs are present, and, when a wall-clock deadline
  passes, releases it anyway with the newest inputs it has and counts a
  missed deadline. It never blocks: callers offer messages and poll.
- :class:`EventQueue` buffers stamped commands and events (setpoints,
  payload drops) and hands each out at the first tick at or after its stamp.

Messages out of time order (docs/design.md section 3):

- a stream input stamped before both the newest valid message of that input
  and the newest tick already released cannot be used by any tick to come
  and would rewind the input: :meth:`TickGate.offer` refuses it
  (:attr:`Arrival.OUT_OF_ORDER`, not buffered, counted);
- one stamped at the tick a released tick waited for (after a missed
  deadline) is late: kept as the newest value (:attr:`Arrival.LATE`, counted);
- an event stamped before the newest event of the same kind already handed
  out is superseded by it: :meth:`EventQueue.push` raises
  :class:`OutOfOrderEvent`; one that is merely late (its time has passed,
  but it is newer than any applied) is due at once and reported late.

Times are integer nanoseconds of simulation time so that "stamped t_k" is an
exact comparison. Wall-clock time is passed in by the caller (seconds, any
monotonic origin), which keeps the gate deterministic and testable.
"""

from __future__ import annotations

import bisect
import enum
from dataclasses import dataclass, field
from typing import Any, Generic, Iterable, Optional, Sequence, TypeVar

from quad_common.config import Schedule
from quad_common.limits import MAX_STREAM_LEAD_S

MAX_STREAM_LEAD_NS = round(MAX_STREAM_LEAD_S * 1e9)

T = TypeVar('T')


class Offset(enum.Enum):
    """Which producer tick an input rule refers to."""

    SAME_TICK = 'same_tick'
    PREVIOUS_DUE = 'previous_due'


class Arrival(enum.Enum):
    """How :meth:`TickGate.offer` took a message."""

    ON_TIME = 'on_time'
    #: The stamp a tick already released (missed deadline) waited for: kept as newest.
    LATE = 'late'
    #: Older than the input's newest valid message and the newest released tick: refused.
    OUT_OF_ORDER = 'out_of_order'
    #: A valid message for a stamp that already has one: the first stays, this is refused.
    DUPLICATE = 'duplicate'


def out_of_order(stamp_ns: int, newer: str) -> str:
    """The refusal text of a message stamped before ``newer`` (what was newer, and when)."""
    return f'header.stamp is {stamp_ns * 1e-9:.6f} s: older than {newer} (out of time order)'


def duplicate_stamp(stamp_ns: int) -> str:
    """The refusal text of a second valid message for a stamp (the first one stays)."""
    return (f'header.stamp is {stamp_ns * 1e-9:.6f} s: a valid message with this stamp '
            'was taken already (the first per stamp wins)')


def lead_refusal(stamp_ns: int, now_ns: int, clock: str) -> Optional[str]:
    """The refusal text of a stream message stamped too far ahead of ``now_ns``; None if not.

    ``MAX_STREAM_LEAD_S`` (:mod:`quad_common.limits`) is how far ahead of its
    receiver's clock a producer's stamp can be; ``clock`` names that clock.
    """
    if stamp_ns <= now_ns + MAX_STREAM_LEAD_NS:
        return None
    return (f'header.stamp is {stamp_ns * 1e-9:.6f} s: more than {MAX_STREAM_LEAD_S:g} s '
            f'after {clock}, {now_ns * 1e-9:.6f} s')


class OutOfOrderEvent(ValueError):
    """An event is stamped before a newer event of the same kind already applied.

    The text starts with ``header.stamp`` and names both times.
    """


@dataclass(frozen=True)
class InputRule:
    """How a computation at tick k depends on one input.

    Attributes
    ----------
    name : str
        Input name (used in logs and to offer messages).
    producer_every_ticks : int
        The producer runs at ticks that are multiples of this.
    offset : Offset
        ``SAME_TICK``: at a tick where the producer is due, the input stamped
        t_k is needed; at other ticks the newest one at or before t_k is used.
        ``PREVIOUS_DUE``: the input stamped at the producer's last due tick
        strictly before k is needed (none at the very first ticks).
    wait : bool
        Whether the computation waits for the needed stamp. ``False`` inputs
        are used as they are (newest at or before t_k), e.g. optional ones.
    """

    name: str
    producer_every_ticks: int = 1
    offset: Offset = Offset.SAME_TICK
    wait: bool = True

    def needed_tick(self, tick: int) -> Optional[int]:
        """Producer tick whose output a computation at ``tick`` must wait for."""
        if not self.wait:
            return None
        n = self.producer_every_ticks
        if self.offset is Offset.SAME_TICK:
            return tick if tick % n == 0 else None
        previous = ((tick - 1) // n) * n
        return previous if previous >= 0 else None


@dataclass
class Release:
    """One computation released by the gate.

    Attributes
    ----------
    tick : int
        The tick k to compute for.
    stamp_ns : int
        t_k, the stamp the outputs must carry.
    inputs : tuple
        Per rule, in rule order: the message to use (the one stamped at the
        needed tick, else the newest at or before t_k), or ``None`` if no
        such message has arrived yet.
    missing : tuple of str
        Names of inputs whose needed stamp had not arrived (non-empty only
        for a missed deadline).
    """

    tick: int
    stamp_ns: int
    inputs: tuple
    missing: tuple[str, ...] = ()

    @property
    def missed_deadline(self) -> bool:
        """True if the gate released this tick without all needed inputs."""
        return bool(self.missing)


@dataclass
class _Buffer:
    stamps: list[int] = field(default_factory=list)
    messages: list[Any] = field(default_factory=list)

    def insert(self, stamp_ns: int, message: Any) -> None:
        """Insert by stamp (the caller has refused a stamp that is already here)."""
        i = bisect.bisect_left(self.stamps, stamp_ns)
        self.stamps.insert(i, stamp_ns)
        self.messages.insert(i, message)

    def has(self, stamp_ns: int) -> bool:
        i = bisect.bisect_left(self.stamps, stamp_ns)
        return i < len(self.stamps) and self.stamps[i] == stamp_ns

    def at_or_before(self, stamp_ns: int) -> Any:
        i = bisect.bisect_right(self.stamps, stamp_ns)
        return self.messages[i - 1] if i else None

    def newest(self) -> Any:
        return self.messages[-1] if self.messages else None

    def prune_before(self, stamp_ns: int) -> None:
        """Drop all but the newest message older than ``stamp_ns``."""
        i = bisect.bisect_left(self.stamps, stamp_ns)
        if i > 1:
            del self.stamps[:i - 1]
            del self.messages[:i - 1]


class TickGate:
    """Release a node's computations tick by tick once their inputs are in.

    Parameters
    ----------
    schedule : Schedule
        The shared schedule (tick length, deadline timeout).
    every_ticks : int
        The consumer computes at ticks that are multiples of this.
    rules : sequence of InputRule
        Its inputs; ``inputs`` of a :class:`Release` follow this order.
    trigger : str or None
        Name of the input whose stamps announce new ticks (odometry). With
        ``None`` the owner opens ticks itself with :meth:`open_tick`.
    deadline_timeout_s : float or None
        Wall-clock wait before a tick is released without its inputs;
        default ``schedule.deadline_timeout_s``.
    """

    def __init__(self, schedule: Schedule, every_ticks: int,
                 rules: Sequence[InputRule], trigger: Optional[str] = None,
                 deadline_timeout_s: Optional[float] = None):
        if every_ticks < 1:
            raise ValueError(f'every_ticks must be >= 1, got {every_ticks}')
        names = [rule.name for rule in rules]
        if len(set(names)) != len(names):
            raise ValueError(f'input names must be unique, got {names}')
        if trigger is not None and trigger not in names:
            raise ValueError(f'trigger {trigger!r} is not one of the inputs {names}')
        self.schedule = schedule
        self.every_ticks = every_ticks
        self.rules = tuple(rules)
        self.trigger = trigger
        self.deadline_timeout_s = (schedule.deadline_timeout_s
                                   if deadline_timeout_s is None else deadline_timeout_s)
        self._index = {rule.name: i for i, rule in enumerate(self.rules)}
        self._buffers = [_Buffer() for _ in self.rules]
        self._pending: list[int] = []          # due ticks opened, oldest first
        self._pending_since_s: dict[int, float] = {}
        self._last_released = -1
        self._newest_valid_ns = [-1] * len(self.rules)
        self.missed_deadlines = 0
        self.late_inputs = 0
        self.duplicate_inputs = 0
        self.out_of_order_inputs = 0

    # -- feeding ---------------------------------------------------------
    def offer(self, name: str, stamp_ns: int, message: Any, wall_s: float) -> Arrival:
        """Buffer one input message stamped ``stamp_ns``; say how it was taken.

        Who sent a message is not known here (rclpy's message info names no
        publisher), so the rules keep a foreign publisher on the topic from
        deciding what a tick computes:

        - Only valid messages are offered: one the caller refused (invalid)
          answers nothing, not even its own stamp, and opens no tick. A
          producer that sends only invalid messages therefore costs its
          consumer a missed deadline.
        - The first valid message per stamp wins: a second one is refused,
          counted in :attr:`duplicate_inputs` (:attr:`Arrival.DUPLICATE`).
        - A valid message stamped before both the newest valid message of
          its input and the newest released tick is refused: not buffered,
          counted in :attr:`out_of_order_inputs` (:attr:`Arrival.OUT_OF_ORDER`).
        - A message for a tick that was already released (after a missed
          deadline) is counted in :attr:`late_inputs` and kept only as the
          newest value (:attr:`Arrival.LATE`).
        """
        i = self._index[name]
        rule = self.rules[i]
        arrival = Arrival.ON_TIME
        released_ns = (self.schedule.tick_time_ns(self._last_released)
                       if self._last_released >= 0 else -1)
        if stamp_ns < self._newest_valid_ns[i] and stamp_ns < released_ns:
            self.out_of_order_inputs += 1
            return Arrival.OUT_OF_ORDER
        if self._buffers[i].has(stamp_ns) or stamp_ns == self._newest_valid_ns[i]:
            self.duplicate_inputs += 1
            return Arrival.DUPLICATE
        self._newest_valid_ns[i] = max(self._newest_valid_ns[i], stamp_ns)
        if self._last_released >= 0:
            # Late: the stamp a released tick waited for, arriving after the release.
            needed = rule.needed_tick(self._last_released)
            if needed is not None and stamp_ns <= self.schedule.tick_time_ns(needed):
                self.late_inputs += 1
                arrival = Arrival.LATE
        self._buffers[i].insert(stamp_ns, message)
        if name == self.trigger:
            self.open_through(stamp_ns, wall_s)
        return arrival

    def open_tick(self, tick: int, wall_s: float) -> None:
        """Declare that tick ``tick`` exists (owner-driven gates)."""
        if tick <= self._last_released or tick in self._pending_since_s:
            return
        if tick % self.every_ticks:
            return
        bisect.insort(self._pending, tick)
        self._pending_since_s[tick] = wall_s

    def open_through(self, stamp_ns: int, wall_s: float) -> None:
        """Open every due tick up to the one at ``stamp_ns``.

        The first call opens from the tick of ``stamp_ns`` on (not from 0).
        """
        newest = stamp_ns // self.schedule.tick_ns
        if self._last_released < 0 and not self._pending:
            # The first trigger starts the gate at its own tick: at a normal
            # start that is tick 0; a node restarted mid-run (run_scenario
            # --restart-on-failure) picks up at the current tick instead of
            # opening every tick since 0, whose inputs will never come.
            first = newest
        else:
            first = max(self._last_released + 1,
                        self._pending[-1] + 1 if self._pending else 0)
        # Start at the first multiple of every_ticks at or after `first`.
        tick = -(-first // self.every_ticks) * self.every_ticks
        while tick <= newest:
            self.open_tick(tick, wall_s)
            tick += self.every_ticks

    # -- releasing -------------------------------------------------------
    def _missing(self, tick: int) -> tuple[str, ...]:
        missing = []
        for rule, buffer in zip(self.rules, self._buffers):
            needed = rule.needed_tick(tick)
            if needed is not None and not buffer.has(self.schedule.tick_time_ns(needed)):
                missing.append(rule.name)
        return tuple(missing)

    def _release(self, tick: int, missing: tuple[str, ...]) -> Release:
        stamp_ns = self.schedule.tick_time_ns(tick)
        if missing:
            self.missed_deadlines += 1
            # Go on with the newest input there is, as docs/design.md section 4 says.
            inputs = tuple(self._newest_usable(b, stamp_ns) for b in self._buffers)
        else:
            inputs = tuple(b.at_or_before(stamp_ns) for b in self._buffers)
        self._pending.pop(0)
        del self._pending_since_s[tick]
        self._last_released = tick
        # Keep history just long enough for PREVIOUS_DUE rules.
        horizon = stamp_ns - self.schedule.tick_ns * max(
            r.producer_every_ticks for r in self.rules) if self.rules else stamp_ns
        for buffer in self._buffers:
            buffer.prune_before(horizon)
        return Release(tick, stamp_ns, inputs, missing)

    @staticmethod
    def _newest_usable(buffer: _Buffer, stamp_ns: int) -> Any:
        message = buffer.at_or_before(stamp_ns)
        return buffer.newest() if message is None else message

    def poll(self, wall_s: float) -> list[Release]:
        """Release, in tick order, every pending tick that can go now.

        A tick goes when all its needed inputs are present, or when it has
        waited longer than the deadline (then :attr:`Release.missing` names
        what was absent). Ticks never go out of order.
        """
        released = []
        while self._pending:
            tick = self._pending[0]
            missing = self._missing(tick)
            if missing and wall_s - self._pending_since_s[tick] < self.deadline_timeout_s:
                break
            released.append(self._release(tick, missing))
        return released

    # -- state -----------------------------------------------------------
    @property
    def pending_ticks(self) -> tuple[int, ...]:
        """Due ticks opened and not yet released."""
        return tuple(self._pending)

    @property
    def last_released_tick(self) -> int:
        """The newest tick released, -1 before the first."""
        return self._last_released

    def waiting_for(self) -> tuple[str, ...]:
        """Inputs the oldest pending tick still needs (empty if none pending)."""
        return self._missing(self._pending[0]) if self._pending else ()

    def newest(self, name: str) -> Any:
        """Newest message buffered for an input, or None (realtime mode)."""
        return self._buffers[self._index[name]].newest()

    def newest_all(self) -> tuple:
        """Newest message per rule, in rule order (realtime mode)."""
        return tuple(b.newest() for b in self._buffers)


@dataclass(order=True)
class _Event(Generic[T]):
    due_ns: int
    sequence: int
    item: Any = field(compare=False)
    key: Optional[str] = field(default=None, compare=False)
    stamp_ns: int = field(default=0, compare=False)


class EventQueue(Generic[T]):
    """Stamped commands and events, handed out at the first tick at or after their stamp.

    A zero stamp means "at the next tick" (live use from a terminal). An event
    whose stamp is already in the past when it arrives is due at once and
    reported as late by :meth:`push`. Events with equal stamps keep their
    arrival order, which makes replaying a scenario deterministic.
    """

    def __init__(self):
        self._events: list[_Event] = []
        self._sequence = 0
        self._applied_ns: dict[str, int] = {}    # key -> stamp of the newest handed out

    def push(self, stamp_ns: int, item: T, processed_ns: int,
             key: Optional[str] = None) -> bool:
        """Buffer ``item``; return True if it arrived after its time (late).

        ``processed_ns`` is the time of the newest tick the receiver has
        already handled (-1 before the first). An event stamped at or before
        it can no longer take effect on time: it is due at the next tick and
        reported late, like a zero-stamped one (which is not late).

        ``key`` names the kind of a state-setting event (a disturbance force,
        a flow profile, a setpoint): each one replaces the previous of its
        kind, so one stamped before the newest of that kind already handed
        out would undo a newer command. It raises :class:`OutOfOrderEvent`
        and nothing is buffered. A zero stamp is never out of order.
        """
        if key is not None and stamp_ns != 0 and stamp_ns < self._applied_ns.get(key, -1):
            applied_s = self._applied_ns[key] * 1e-9
            raise OutOfOrderEvent(out_of_order(
                stamp_ns, f'the {key} stamped {applied_s:.6f} s already applied'))
        late = stamp_ns != 0 and stamp_ns <= processed_ns
        due_ns = processed_ns + 1 if (stamp_ns == 0 or late) else stamp_ns
        self._sequence += 1
        # A zero-stamped event counts as stamped at the tick it is applied at.
        bisect.insort(self._events, _Event(due_ns, self._sequence, item, key,
                                           stamp_ns or due_ns))
        return late

    def pop_due(self, tick_time_ns: int) -> list[T]:
        """Remove and return, in order, the events due at or before ``tick_time_ns``."""
        i = 0
        while i < len(self._events) and self._events[i].due_ns <= tick_time_ns:
            i += 1
        due, self._events = self._events[:i], self._events[i:]
        for event in due:
            if event.key is not None:
                self._applied_ns[event.key] = max(self._applied_ns.get(event.key, -1),
                                                  event.stamp_ns)
        return [event.item for event in due]

    def __len__(self) -> int:
        return len(self._events)

    def clear(self) -> int:
        """Discard every event not yet handed out; return how many there were."""
        discarded = len(self._events)
        self._events = []
        return discarded

    def pending(self) -> Iterable[tuple[int, T]]:
        """(due time ns, item) of the events not yet handed out."""
        return [(event.due_ns, event.item) for event in self._events]
