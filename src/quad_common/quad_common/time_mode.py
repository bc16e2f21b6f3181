"""Whether a controller may command: its time mode against the simulator's.

A node flying in a time mode different from the simulator's commands
nonsense: a ``lockstep`` controller beside a ``realtime`` simulator gets
odometry but no ``/clock`` and misses every deadline; a ``realtime``
controller beside a ``lockstep`` simulator answers none of its ticks. So
the simulator announces its mode on the latched ``/quad/time_mode``
(std_msgs/String) and every controller and estimator commands only once it
has heard the same mode there (:class:`TimeModeCheck`).

The check decides before the first command and not after: once a node
commands, a contradicting announcement (a second simulator, or anyone
publishing on the topic) is logged and ignored, because stopping the
controllers of a flying vehicle is worse than the mismatch it reports.

Pure module (no ROS), so the rules are tested without a graph.
"""

from __future__ import annotations

import enum
from typing import Optional

MODES = ('lockstep', 'realtime')


class ModeState(enum.Enum):
    """What a node knows about the simulator's time mode."""

    UNKNOWN = 'unknown'         # nothing heard yet: not commanding
    MATCHED = 'matched'         # the simulator's mode is this node's: commanding
    MISMATCHED = 'mismatched'   # the simulator runs in the other mode: not commanding


class TimeModeCheck:
    """One node's verdict on the simulator's announced mode.

    Parameters
    ----------
    node_name:
        Named in the log lines, so that a user knows which node to restart.
    node_mode:
        This node's ``mode`` parameter, one of :data:`MODES`.
    """

    def __init__(self, node_name: str, node_mode: str):
        if node_mode not in MODES:
            raise ValueError(f'mode must be one of {MODES}, got {node_mode!r}')
        self.node_name = node_name
        self.node_mode = node_mode
        self.state = ModeState.UNKNOWN
        self.simulator_mode: Optional[str] = None
        #: Times this node found the simulator in the other mode (summary counter).
        self.refusals = 0

    @property
    def commanding(self) -> bool:
        """True once the simulator announced this node's mode."""
        return self.state is ModeState.MATCHED

    def announce(self, simulator_mode: str) -> tuple[str, str]:
        """Take one announcement; return ``(level, log line)`` to log, ``level`` '' for none.

        ``level`` is 'info', 'warning' or 'error'.

        Raises
        ------
        ValueError
            ``simulator_mode`` is not one of :data:`MODES` (the caller
            refuses the message like any invalid input).
        """
        if simulator_mode not in MODES:
            raise ValueError(f'data is {simulator_mode!r}, not one of {", ".join(MODES)}')
        previous = self.state
        if simulator_mode == self.node_mode:
            self.simulator_mode = simulator_mode
            self.state = ModeState.MATCHED
            if previous is ModeState.MATCHED:
                return '', ''
            return 'info', (f'the simulator runs in {simulator_mode} mode, like this node: '
                            'commanding')
        if previous is ModeState.MATCHED:
            return 'warning', (
                f'ignored a time mode announcement of {simulator_mode!r} on /quad/time_mode '
                f'while commanding in {self.node_mode} mode (a second simulator, or another '
                'publisher on the topic?)')
        self.simulator_mode = simulator_mode
        self.state = ModeState.MISMATCHED
        if previous is ModeState.MISMATCHED:
            return '', ''
        self.refusals += 1
        return 'error', refusal_line(self.node_name, self.node_mode, simulator_mode)

    def waiting_line(self, topic: str) -> str:
        """Why inputs on ``topic`` are not used while no mode was heard."""
        return (f'{self.node_name} receives {topic} but no simulator has announced its time '
                'mode on /quad/time_mode: not commanding until quad_sim_node runs (a replayed '
                'bag does not fly the controllers)')


def refusal_line(node_name: str, node_mode: str, simulator_mode: str) -> str:
    """The one line that says a node refuses to command, and what to change."""
    return (f'{node_name} refuses to command: it runs in {node_mode} mode but the simulator '
            f'runs in {simulator_mode} mode; restart {node_name} with '
            f'`--ros-args -p mode:={simulator_mode}` (or the simulator with '
            f'`-p mode:={node_mode}`)')
