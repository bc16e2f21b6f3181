"""Start-up readiness: a lockstep node says when its own links are matched.

DDS matching is one-sided: a writer sends a sample only to the readers it has
matched, and a reader accepts samples only from the writers it has matched.
Each side matches when its participant receives the other side's endpoint
announcement, and on a busy machine the two can be seconds apart. A third
node's view of the graph (the simulator's) therefore does not tell that a
link between two other nodes carries data yet: the first sample on a
half-matched link is lost, and with volatile durability (docs/design.md section
3) it is never re-sent, which in lockstep is a missed deadline at tick 0.

So each lockstep node checks its own ends (its inputs have matched a
publisher, its outputs have matched the subscriptions the run wires to
them) and then publishes ``True`` once on the latched topic
``/quad/<node>/ready`` (``std_msgs/Bool``); the simulator's start barrier
waits for the flag of every node it was told to expect.

A matched link does not say that what was sent on it before has arrived.
The scenario player publishes a lockstep run's setpoints (and flows) once,
stamped, before tick 0; a node that needs them at its first tick counts
them in too (``start_barrier.received``), so that its flag also means "the
program is in".
"""

from __future__ import annotations

from typing import Callable, Optional, Sequence

from quad_common.config import ConfigError

#: The latched readiness flag, relative to the node's namespace (``~/ready``).
READY_TOPIC = '~/ready'


def ready_topic_of(node_name: str) -> str:
    """Where node ``node_name`` (in the /quad namespace) publishes its flag."""
    return f'{node_name}/ready'


def parse_link_counts(entries: Sequence[str], parameter: str) -> dict[str, int]:
    """``['attitude_setpoint=2', ...]`` -> ``{'attitude_setpoint': 2, ...}``.

    The form of the ``start_barrier.subscribers`` and ``start_barrier.publishers``
    parameters: how many matched endpoints a topic needs at this end.

    Empty entries are ignored (a ROS string-array parameter cannot be empty).
    Raises ConfigError naming the parameter and the entry.
    """
    counts: dict[str, int] = {}
    for entry in entries:
        if not entry:
            continue
        topic, sep, count = entry.rpartition('=')
        try:
            value = int(count)
        except ValueError:
            value = -1
        if not sep or not topic or value < 0:
            raise ConfigError('parameters', parameter,
                              f'entry {entry!r} is not <topic>=<count>')
        counts[topic] = value
    return counts


class LinkCheck:
    """The local ends of a node's lockstep links, and what is still unmatched."""

    def __init__(self):
        self._inputs: list[tuple[str, object, int]] = []
        self._outputs: list[tuple[str, object, int]] = []
        self._messages: list[tuple[str, Callable[[], int], int]] = []

    def expect_publishers(self, topic: str, subscription, count: int = 1) -> None:
        """``subscription`` must have matched at least ``count`` publishers."""
        self._inputs.append((topic, subscription, count))

    def expect_subscribers(self, topic: str, publisher, count: int) -> None:
        """``publisher`` must have matched at least ``count`` subscriptions."""
        self._outputs.append((topic, publisher, count))

    def expect_messages(self, topic: str, received: Callable[[], int], count: int) -> None:
        """``received()`` (messages taken on ``topic`` so far) must reach ``count``."""
        self._messages.append((topic, received, count))

    def missing(self) -> Optional[str]:
        """None when every link is matched at this end (and every expected message
        arrived), else the first that is not."""
        for topic, subscription, count in self._inputs:
            matched = subscription.get_publisher_count()
            if matched < count:
                return (f'a publisher of {topic}' if count == 1 else
                        f'{count} publishers of {topic} ({matched} matched)')
        for topic, publisher, count in self._outputs:
            matched = publisher.get_subscription_count()
            if matched < count:
                return f'{count} subscriptions of {topic} ({matched} matched)'
        for topic, received, count in self._messages:
            got = received()
            if got < count:
                return f'{count} messages on {topic} ({got} received)'
        return None
