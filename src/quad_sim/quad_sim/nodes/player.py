"""``scenario_player``: publishes a scenario's setpoints and events on the contract topics.

Publishes (reliable, volatile; docs/design.md section 3)
    ``/quad/setpoint/pose`` (PoseStamped), ``/quad/setpoint/trajectory``
    (MultiDOFJointTrajectory), ``/quad/payload/drop`` (InertiaStamped),
    ``/quad/payload/flow`` (JointTrajectory), ``/quad/disturbance/force``
    (WrenchStamped, ``world``), and
    ``/quad/scenario_player/published_events`` (std_msgs/UInt32, transient
    local): how many payload/disturbance events it sent to the simulator.

Lockstep: every message is stamped with the scenario time at which it takes
effect and all are published at start, once each topic's subscribers are
matched; receivers buffer them and apply each at the first tick at or after
its stamp, so the run is deterministic. The simulator's start barrier waits
for the ``published_events`` count and for that many events to arrive
before tick 0, so no event can be late.

A subscriber of the setpoint topics that matches after that (a position
controller restarted by ``run_scenario --restart-on-failure``) gets the
setpoints again, with their original stamps, half a second after it matched
(time for its side of the link to match too): past ones are applied at its
first tick, in order, so it flies the program from where the run is. Only the
setpoints: events must not reach the simulator twice. The recorder records
the repeated setpoints too (same stamps).

Realtime: each message is published when its time comes (wall clock from
the player's start) with a zero stamp, meaning "at the next tick".

Usage: ``scenario_player --ros-args -p scenario:=airdrop``.
"""

from __future__ import annotations

import sys
import time

from geometry_msgs.msg import InertiaStamped, PoseStamped, WrenchStamped
from rclpy.event_handler import PublisherEventCallbacks
from rclpy.node import Node
from std_msgs.msg import UInt32
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from quad_common import topics
from quad_common.config import ConfigError, load_vehicle
from quad_common.conversions import (payload_drop_msg, payload_flow_msg, pose_setpoint_msg,
                                     trajectory_setpoint_msg, wrench_msg)
from quad_common.node_base import (MODES, STEADY_CLOCK, declare_realtime_priority, run_node,
                                   spin_until_stopped)
from quad_common.params import declare, reject_unknown_overrides
from quad_common.qos import EVENT_QOS, LATCHED_QOS
from quad_common.readiness import parse_link_counts

from quad_sim.scenario import (DropEvent, FlowEvent, ForceEvent, PoseSetpoint,
                               TrajectorySetpoint, load_scenario)


def _ns(t_s: float) -> int:
    return int(round(t_s * 1e9))


class ScenarioPlayer(Node):
    """Publishes one scenario's program."""

    def __init__(self, **kwargs):
        super().__init__('scenario_player', namespace=topics.NAMESPACE, **kwargs)
        self.mode = declare(self, 'mode', 'lockstep', 'time mode of the run', choices=MODES)
        declare_realtime_priority(self)
        name = declare(self, 'scenario', '', 'scenario name (config/scenarios/<name>.yaml) '
                       'or path to a scenario file')
        config_dir = declare(self, 'config_dir', '', 'directory with vehicle.yaml; empty = '
                             '$QUAD_CONFIG_DIR or the installed copy')
        self.min_subscribers = declare(self, 'min_subscribers', 1,
                                       'matched subscriptions each topic needs before '
                                       'publishing (2 with a recorder: receiver + recorder)',
                                       1, 100)
        exceptions = parse_link_counts(declare(
            self, 'subscribers', [''], 'per-topic exceptions to min_subscribers, '
            '<topic>=<count> (payload/flow=3 when the estimator takes the flows too)'),
            'subscribers')
        # By full name, the publishers' topic_name.
        self.topic_subscribers = {self.resolve_topic_name(topic): count
                                  for topic, count in exceptions.items()}
        self.match_timeout_s = declare(self, 'match_timeout_s', 30.0,
                                       'wall time to wait for subscribers, s', 0.1, 3600.0)
        reject_unknown_overrides(self)
        if not name:
            raise ConfigError(f'node {self.get_name()}', 'scenario', 'is required '
                              '(--ros-args -p scenario:=<name>)')
        vehicle = load_vehicle(f'{config_dir}/vehicle.yaml' if config_dir else None)
        self.scenario = load_scenario(name, vehicle)
        program = self.scenario.program

        self.delivered = False      # lockstep: the whole program was published
        self.matched_at_delivery: dict[str, int] = {}
        self.resent = 0

        def setpoint_publisher(msg_type, topic):
            callbacks = PublisherEventCallbacks(
                matched=lambda status, topic=topic: self._on_setpoint_match(topic, status))
            return self.create_publisher(msg_type, topic, EVENT_QOS,
                                         event_callbacks=callbacks)

        pub = {
            'pose': setpoint_publisher(PoseStamped, topics.SETPOINT_POSE),
            'trajectory': setpoint_publisher(MultiDOFJointTrajectory,
                                             topics.SETPOINT_TRAJECTORY),
            'drop': self.create_publisher(InertiaStamped, topics.PAYLOAD_DROP, EVENT_QOS),
            'flow': self.create_publisher(JointTrajectory, topics.PAYLOAD_FLOW, EVENT_QOS),
            'force': self.create_publisher(WrenchStamped, topics.DISTURBANCE_FORCE, EVENT_QOS),
        }
        self.pub_pose, self.pub_trajectory = pub['pose'], pub['trajectory']
        self.pub_ready = self.create_publisher(UInt32, topics.PLAYER_PUBLISHED_EVENTS,
                                               LATCHED_QOS)
        # (time s, publisher, message factory taking the stamp in ns), in time order.
        self.items = []
        for setpoint in program.setpoints:
            if isinstance(setpoint, PoseSetpoint):
                self.items.append((setpoint.t_s, pub['pose'], lambda ns, s=setpoint:
                                   pose_setpoint_msg(ns, s.position_m, s.yaw_rad)))
            elif isinstance(setpoint, TrajectorySetpoint):
                self.items.append((setpoint.t_s, pub['trajectory'], lambda ns, s=setpoint:
                                   trajectory_setpoint_msg(ns, s.points)))
        for event in program.drops + program.flows + program.forces:
            self.items.append((event.t_s, pub[_kind(event)],
                               lambda ns, e=event: _event_msg(ns, e)))
        self.items.sort(key=lambda item: item[0])
        self.sim_events = len(program.drops) + len(program.flows) + len(program.forces)
        self.published = 0
        self._start = None

    def wait_for_subscribers(self, executor, stop) -> bool:
        """Block until every publisher with something to send is matched."""
        needed = {id(p): p for _, p, _ in self.items}.values()
        deadline = time.monotonic() + self.match_timeout_s
        while not stop:
            missing = [p.topic_name for p in needed
                       if p.get_subscription_count()
                       < self.topic_subscribers.get(p.topic_name, self.min_subscribers)]
            if not missing:
                return True
            if time.monotonic() > deadline:
                self.get_logger().error(f'no subscriber after {self.match_timeout_s:g} s on '
                                        f'{", ".join(missing)}')
                return False
            executor.spin_once(timeout_sec=0.05)
        return False

    def publish_all_stamped(self) -> None:
        """Lockstep: everything now, each stamped with its scenario time."""
        for t_s, publisher, make in self.items:
            publisher.publish(make(_ns(t_s)))
            self.published += 1
        self.pub_ready.publish(UInt32(data=self.sim_events))
        self.matched_at_delivery = {
            topic: publisher.get_subscription_count() for topic, publisher in
            ((topics.SETPOINT_POSE, self.pub_pose),
             (topics.SETPOINT_TRAJECTORY, self.pub_trajectory))}
        self.delivered = True
        self.get_logger().info(f'scenario {self.scenario.name}: published {self.published} '
                               f'stamped setpoints and events ({self.sim_events} for the '
                               'simulator)')

    def _on_setpoint_match(self, topic: str, status) -> None:
        """Lockstep: a new setpoint subscriber after delivery gets the setpoints again."""
        # Only a subscriber newer than the delivery: match events of the ones it
        # waited for can still be queued when it is done (total_count counts
        # every match so far).
        if (self.mode != 'lockstep' or not self.delivered or status.current_count_change <= 0
                or status.total_count <= self.matched_at_delivery.get(topic, 0)):
            return
        publisher = next((p for _, p, _ in self.items if p.topic_name.endswith(topic)), None)
        if publisher is None:
            return      # this scenario has no setpoint of that kind

        def resend():
            timer.cancel()
            count = 0
            for t_s, item_publisher, make in self.items:
                if item_publisher is publisher:
                    publisher.publish(make(_ns(t_s)))
                    count += 1
            self.resent += count
            self.get_logger().info(f'new subscriber on {publisher.topic_name}: sent its '
                                   f'{count} stamped setpoints again')
        timer = self.create_timer(0.5, resend, clock=STEADY_CLOCK)

    def start_realtime(self) -> None:
        """Realtime: publish each item when its time comes, zero-stamped."""
        self._start = time.monotonic()
        self.pub_ready.publish(UInt32(data=self.sim_events))
        self.create_timer(0.01, self._realtime_tick, clock=STEADY_CLOCK)

    def _realtime_tick(self) -> None:
        elapsed = time.monotonic() - self._start
        while self.published < len(self.items) and self.items[self.published][0] <= elapsed:
            _, publisher, make = self.items[self.published]
            publisher.publish(make(0))
            self.published += 1

    def summary(self) -> dict:
        """Counters reported at shutdown."""
        return {'node': self.get_name(), 'scenario': self.scenario.name,
                'published': self.published, 'total': len(self.items),
                'resent_setpoints': self.resent}


def _kind(event) -> str:
    return {DropEvent: 'drop', FlowEvent: 'flow', ForceEvent: 'force'}[type(event)]


def _event_msg(time_ns: int, event):
    if isinstance(event, DropEvent):
        return payload_drop_msg(time_ns, event.mass_kg)
    if isinstance(event, FlowEvent):
        return payload_flow_msg(time_ns, event.points_kg_s)
    return wrench_msg(time_ns, topics.WORLD_FRAME, event.force_n, (0.0, 0.0, 0.0))


def start(node: ScenarioPlayer, executor, stop) -> bool:
    """Wait for the subscribers, then deliver the program (lockstep) or start its clock
    (realtime); False if they did not match (or a stop was requested first)."""
    if not node.wait_for_subscribers(executor, stop):
        return False
    if node.mode == 'lockstep':
        node.publish_all_stamped()
    else:
        node.start_realtime()
    return True


def _run(node: ScenarioPlayer, executor, stop) -> int:
    if not start(node, executor, stop):
        return 0 if stop else 1
    return spin_until_stopped(node, executor, stop)


def main(args=None) -> int:
    """Entry point of ``scenario_player``."""
    return run_node(ScenarioPlayer, args, spin=_run)


if __name__ == '__main__':
    sys.exit(main())
