"""Each node's live counters on ``/diagnostics`` (diagnostic_msgs/DiagnosticArray), 1 Hz.

A node's summary (ticks, missed deadlines, refused messages, failsafes)
reaches the orchestrator only when the node exits; a user flying live wants
it while it flies. So every node publishes its counters once a second on the
ROS-standard ``/diagnostics`` topic, one ``DiagnosticStatus`` named after the
node, the counters as key/value strings, and ``quad_cmd status`` shows them.
Nothing subscribes to it in the control loop and it is not recorded.
"""

from __future__ import annotations

from typing import Any, Mapping, NamedTuple

#: The ROS-standard topic (global, as in diagnostic_aggregator).
DIAGNOSTICS_TOPIC = '/diagnostics'
#: Wall-clock period of the publication, s.
DIAGNOSTICS_PERIOD_S = 1.0

OK, WARN, ERROR = 0, 1, 2


class NodeStatus(NamedTuple):
    """One node's status as read back from ``/diagnostics``."""

    name: str
    level: int
    message: str
    values: dict


def diagnostics_msg(stamp, name: str, level: int, message: str,
                    values: Mapping[str, Any]):
    """A DiagnosticArray with one status: ``values`` rendered as strings."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    msg.status = [DiagnosticStatus(
        level=bytes([level]), name=name, message=message, hardware_id='quad',
        values=[KeyValue(key=str(k), value=_render(v)) for k, v in values.items()])]
    return msg


def statuses_of(msg) -> list[NodeStatus]:
    """The statuses of a received DiagnosticArray."""
    out = []
    for status in msg.status:
        raw = status.level
        level = raw[0] if isinstance(raw, (bytes, bytearray)) else int(raw)
        out.append(NodeStatus(status.name, level, status.message,
                              {kv.key: kv.value for kv in status.values}))
    return out


def _render(value: Any) -> str:
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)
