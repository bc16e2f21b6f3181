"""Bad input on every subscribed topic during a real lockstep flight.

``run_scenario constant_mass --controller fo_ib`` hovers at (1, 1, 1); the
test joins the run's ROS domain and, once the vehicle hovers, publishes
several messages of each kind of bad input on every topic a node subscribes
(non-finite fields, wrong frames, values out of range, messages out of time
order). Afterwards it checks, from the bag and the node logs, that every
one was refused with a line naming the topic and field, and that the
vehicle stayed within 5 cm of its setpoint with every state finite.

Stream messages are stamped at a position-controller tick at or just before
the newest ``/clock`` seen, plus 1 us: off the tick grid, so that the bag
tells the simulator's odometry (on the grid) from the injected one, and so
that none of them can stand in for a tick's own message.
"""

from __future__ import annotations

import math
import re

from geometry_msgs.msg import (InertiaStamped, PoseStamped, QuaternionStamped, Vector3Stamped,
                               WrenchStamped)
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import JointTrajectory, MultiDOFJointTrajectory

from quad_common import topics
from quad_common.config import load_schedule
from quad_common.conversions import (inertia_msg, odometry_msg, payload_drop_msg,
                                     payload_flow_msg, pose_setpoint_msg, quaternion_msg,
                                     stamp_to_ns, vector3_msg, wrench_msg)
from quad_common.isolation import RosTestHarness
from quad_common.qos import CLOCK_QOS, EVENT_QOS, STREAM_QOS

from ib_position_controller.conversions import trajectory_msg
from ib_position_controller.reference import TrajectoryPoint
from quad_sim.bag import open_bag

from system_helpers import load_summaries, start_run_scenario, wait_for_file_text

SCHEDULE = load_schedule()
TICK_NS = SCHEDULE.tick_ns
PERIOD_NS = TICK_NS * SCHEDULE.position_every_ticks
DURATION_S = 8.0
INJECT_FROM_S = 3.0          # hovering within 5 cm from ~1.5 s (constant_mass, fo_ib)
INJECT_UNTIL_S = 6.0
SETPOINT_M = (1.0, 1.0, 1.0)
OFF_GRID_NS = 1_000
NAN, INF = math.nan, math.inf
LEVEL = (0.0, 0.0, 0.0, 1.0)

SIM, POSITION, ATTITUDE, ESTIMATOR = ('quad_sim', 'position_controller', 'attitude_controller',
                                      'mass_estimator')

#: topic -> (message type, QoS, the nodes of this run that subscribe it)
TOPICS = {
    topics.ODOM: (Odometry, STREAM_QOS, (POSITION, ATTITUDE, ESTIMATOR)),
    topics.MASS_ESTIMATE: (InertiaStamped, STREAM_QOS, (POSITION, ATTITUDE)),
    topics.ATTITUDE_SETPOINT: (QuaternionStamped, STREAM_QOS, (ATTITUDE,)),
    topics.THRUST_SETPOINT: (Vector3Stamped, STREAM_QOS, (ATTITUDE,)),
    topics.POSITION_CTRL_ALTITUDE_TERMS: (Vector3Stamped, STREAM_QOS, (ESTIMATOR,)),
    topics.WRENCH_CMD: (WrenchStamped, STREAM_QOS, (SIM,)),
    topics.PAYLOAD_DROP: (InertiaStamped, EVENT_QOS, (SIM,)),
    topics.PAYLOAD_FLOW: (JointTrajectory, EVENT_QOS, (SIM,)),
    topics.DISTURBANCE_FORCE: (WrenchStamped, EVENT_QOS, (SIM,)),
    topics.SETPOINT_POSE: (PoseStamped, EVENT_QOS, (POSITION,)),
    topics.SETPOINT_TRAJECTORY: (MultiDOFJointTrajectory, EVENT_QOS, (POSITION,)),
}


def odom(stamp_ns, position=SETPOINT_M, quaternion=LEVEL, frame='world', child='base_link'):
    msg = odometry_msg(stamp_ns, position, quaternion, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    msg.header.frame_id, msg.child_frame_id = frame, child
    return msg


def with_frame(msg, frame):
    msg.header.frame_id = frame
    return msg


def flow(stamp_ns, points, joint='payload_flow'):
    msg = payload_flow_msg(stamp_ns, points)
    msg.joint_names = [joint]
    return msg


def trajectory(stamp_ns, *points):
    return trajectory_msg(stamp_ns, [TrajectoryPoint(*p) for p in points])


def stream_attacks(now_ns):
    """(topic, field named in the refusal, message) of each bad stream input.

    ``now_ns`` is a position tick at or before the simulator's time; an
    "old" stamp is a second before it: older than the newest valid message
    and the newest tick computed, so out of time order.
    """
    s = now_ns + OFF_GRID_NS
    old = now_ns - 1_000_000_000 + OFF_GRID_NS
    body, world = topics.BODY_FRAME, topics.WORLD_FRAME
    return [
        (topics.ODOM, 'pose.pose.position[0] is nan', odom(s, position=(NAN, 1.0, 1.0))),
        (topics.ODOM, 'twist.twist.linear', with_frame(
            odometry_msg(s, SETPOINT_M, LEVEL, (0.0, INF, 0.0), (0.0, 0.0, 0.0)), world)),
        (topics.ODOM, 'pose.pose.orientation has norm 0', odom(s, quaternion=(0, 0, 0, 0))),
        (topics.ODOM, "header.frame_id is 'map'", odom(s, frame='map')),
        (topics.ODOM, "child_frame_id is 'imu'", odom(s, child='imu')),
        (topics.ODOM, 'header.stamp is', odom(old, position=(5.0, 5.0, 5.0))),
        (topics.MASS_ESTIMATE, 'inertia.m is nan', inertia_msg(s, body, NAN)),
        (topics.MASS_ESTIMATE, 'inertia.m is 3.0 kg', inertia_msg(s, body, 3.0)),
        (topics.MASS_ESTIMATE, "header.frame_id is 'world'", inertia_msg(s, world, 20.0)),
        (topics.MASS_ESTIMATE, 'header.stamp is', inertia_msg(old, body, 12.0)),
        (topics.ATTITUDE_SETPOINT, 'quaternion[1] is nan',
         quaternion_msg(s, world, (0.0, NAN, 0.0, 1.0))),
        (topics.ATTITUDE_SETPOINT, 'quaternion has norm 0',
         quaternion_msg(s, world, (0.0, 0.0, 0.0, 0.0))),
        (topics.ATTITUDE_SETPOINT, 'quaternion has norm 2',
         quaternion_msg(s, world, (0.0, 0.0, 0.0, 2.0))),
        (topics.ATTITUDE_SETPOINT, "header.frame_id is 'base_link'",
         quaternion_msg(s, body, LEVEL)),
        (topics.ATTITUDE_SETPOINT, 'header.stamp is',
         quaternion_msg(old, world, (0.2474, 0.0, 0.0, 0.9689))),     # 0.5 rad of roll
        (topics.THRUST_SETPOINT, 'vector[2] is inf', vector3_msg(s, body, (0.0, 0.0, INF))),
        (topics.THRUST_SETPOINT, 'vector.z is -10.0 N', vector3_msg(s, body, (0, 0, -10.0))),
        (topics.THRUST_SETPOINT, 'vector is (5.0, 0.0, 245.0)',
         vector3_msg(s, body, (5.0, 0.0, 245.0))),
        (topics.THRUST_SETPOINT, "header.frame_id is 'world'",
         vector3_msg(s, world, (0.0, 0.0, 245.0))),
        (topics.THRUST_SETPOINT, 'header.stamp is', vector3_msg(old, body, (0.0, 0.0, 0.0))),
        (topics.POSITION_CTRL_ALTITUDE_TERMS, 'vector[1] is nan',
         vector3_msg(s, world, (0.0, NAN, 0.0))),
        (topics.POSITION_CTRL_ALTITUDE_TERMS, "header.frame_id is 'base_link'",
         vector3_msg(s, body, (0.0, 9.81, 0.0))),
        (topics.POSITION_CTRL_ALTITUDE_TERMS, 'header.stamp is',
         vector3_msg(old, world, (5.0, 100.0, 1.0))),
        (topics.WRENCH_CMD, 'wrench.force[2] is nan',
         wrench_msg(s, body, (0.0, 0.0, NAN), (0.0, 0.0, 0.0))),
        (topics.WRENCH_CMD, 'wrench.torque[1] is inf',
         wrench_msg(s, body, (0.0, 0.0, 245.0), (0.0, INF, 0.0))),
        (topics.WRENCH_CMD, 'wrench.force.z is -50.0 N',
         wrench_msg(s, body, (0.0, 0.0, -50.0), (0.0, 0.0, 0.0))),
        (topics.WRENCH_CMD, 'wrench.force.z is 100000.0 N',
         wrench_msg(s, body, (0.0, 0.0, 1e5), (0.0, 0.0, 0.0))),
        (topics.WRENCH_CMD, 'wrench.force is (10.0, 0.0, 245.0)',
         wrench_msg(s, body, (10.0, 0.0, 245.0), (0.0, 0.0, 0.0))),
        (topics.WRENCH_CMD, "header.frame_id is 'world'",
         wrench_msg(s, world, (0.0, 0.0, 245.0), (0.0, 0.0, 0.0))),
        (topics.WRENCH_CMD, 'header.stamp is',
         wrench_msg(old, body, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))),        # motors off
    ]


def event_attacks(now_ns):
    """(topic, field, message) of each bad event or setpoint (zero stamp or just ahead)."""
    ahead = now_ns + 20_000_000
    body, world = topics.BODY_FRAME, topics.WORLD_FRAME
    attacks = []
    for s in (0, ahead):
        attacks += [
            (topics.PAYLOAD_DROP, 'inertia.m is -1.0', payload_drop_msg(s, -1.0)),
            (topics.PAYLOAD_DROP, 'inertia.m is nan', payload_drop_msg(s, NAN)),
            (topics.PAYLOAD_DROP, 'inertia.m is 40.0 kg', payload_drop_msg(s, 40.0)),
            (topics.PAYLOAD_DROP, "header.frame_id is 'world'",
             with_frame(payload_drop_msg(s, 1.0), world)),
            (topics.PAYLOAD_FLOW, 'points[0].positions[0] is 50.0 kg/s',
             flow(s, [(0.0, 50.0)])),
            (topics.PAYLOAD_FLOW, 'points[1].positions[0] is nan',
             flow(s, [(0.0, 0.1), (1.0, NAN)])),
            (topics.PAYLOAD_FLOW, 'points[1].time_from_start is 0.5 s',
             flow(s, [(1.0, 0.1), (0.5, 0.1)])),
            (topics.PAYLOAD_FLOW, "joint_names is ['nozzle']", flow(s, [(0.0, 0.1)], 'nozzle')),
            (topics.PAYLOAD_FLOW, 'points is empty', flow(s, [])),
            (topics.DISTURBANCE_FORCE, 'wrench.force has magnitude 10000 N',
             wrench_msg(s, world, (0.0, 1e4, 0.0), (0.0, 0.0, 0.0))),
            (topics.DISTURBANCE_FORCE, 'wrench.force[0] is nan',
             wrench_msg(s, world, (NAN, 0.0, 0.0), (0.0, 0.0, 0.0))),
            (topics.DISTURBANCE_FORCE, 'wrench.torque is (0.0, 0.0, 5.0)',
             wrench_msg(s, world, (0.0, 0.0, 0.0), (0.0, 0.0, 5.0))),
            (topics.DISTURBANCE_FORCE, "header.frame_id is 'base_link'",
             wrench_msg(s, body, (1.0, 0.0, 0.0), (0.0, 0.0, 0.0))),
            (topics.SETPOINT_POSE, 'pose.position.z is 100 m (outside the flight box',
             pose_setpoint_msg(s, (1.0, 1.0, 100.0), 0.0)),
            (topics.SETPOINT_POSE, 'pose.position[0] is nan',
             pose_setpoint_msg(s, (NAN, 1.0, 1.0), 0.0)),
            (topics.SETPOINT_POSE, 'pose.orientation has norm 2',
             with_q(pose_setpoint_msg(s, SETPOINT_M, 0.0), (0.0, 0.0, 0.0, 2.0))),
            (topics.SETPOINT_POSE, "header.frame_id is 'base_link'",
             with_frame(pose_setpoint_msg(s, SETPOINT_M, 0.0), body)),
            (topics.SETPOINT_TRAJECTORY,
             'points[1].transforms[0].translation.x is -80 m (outside the flight box',
             trajectory(s, (0.0, SETPOINT_M), (5.0, (-80.0, 1.0, 1.0)))),
            (topics.SETPOINT_TRAJECTORY, 'points[0].velocities[0].linear[2] is inf',
             trajectory(s, (0.0, SETPOINT_M, (0.0, 0.0, INF)))),
            (topics.SETPOINT_TRAJECTORY, 'points[1].time_from_start is 1 s',
             trajectory(s, (2.0, SETPOINT_M), (1.0, SETPOINT_M))),
            (topics.SETPOINT_TRAJECTORY, 'points is empty', trajectory(s)),
            (topics.SETPOINT_TRAJECTORY, "header.frame_id is 'base_link'",
             with_frame(trajectory(s, (0.0, SETPOINT_M)), body)),
        ]
    return attacks


def with_q(msg, quaternion):
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = quaternion
    return msg


class Injector(RosTestHarness):
    """Joins the run's domain: a publisher per attacked topic, and the run's /clock."""

    def __init__(self, domain_id):
        super().__init__(domain_id, 'bad_input_injector')
        self.publishers = {topic: self.node.create_publisher(msg_type, topic, qos)
                           for topic, (msg_type, qos, _) in TOPICS.items()}
        self.sim_ns = -1
        self.published: dict[str, int] = {topic: 0 for topic in TOPICS}
        self.node.create_subscription(Clock, topics.CLOCK, self._on_clock, CLOCK_QOS)

    def _on_clock(self, msg):
        self.sim_ns = max(self.sim_ns, stamp_to_ns(msg.clock))

    def matched(self) -> bool:
        # Each of the run's subscribers, and the recorder.
        return all(self.publishers[topic].get_subscription_count() >= len(nodes) + 1
                   for topic, (_, _, nodes) in TOPICS.items())

    def publish(self, topic, msg):
        self.publishers[topic].publish(msg)
        self.published[topic] += 1

    def wait_for_sim(self, time_ns, timeout_s=60.0) -> bool:
        return self.spin_until(lambda: self.sim_ns >= time_ns, timeout_s)


def test_bad_messages_on_every_topic_are_refused_and_the_vehicle_keeps_hovering(tmp_path):
    run = start_run_scenario(tmp_path, 'constant_mass', '--controller', 'fo_ib',
                             '--duration', f'{DURATION_S:g}', '--no-report')
    injector = None
    attacked = {}               # (topic, field) -> times published
    rounds = 0
    try:
        assert wait_for_file_text(tmp_path / 'run.log', 'nodes on ROS domain', 120.0), \
            (tmp_path / 'run.log').read_text()
        domain = int(re.search(r'nodes on ROS domain (\d+)',
                               (tmp_path / 'run.log').read_text()).group(1))
        injector = Injector(domain)
        assert injector.spin_until(injector.matched, 60.0), (tmp_path / 'run.log').read_text()
        assert injector.wait_for_sim(int(INJECT_FROM_S * 1e9), 120.0), \
            (tmp_path / 'run.log').read_text()
        # Superseded commands, each sent once the command it is older than was applied
        # (both would be obvious in flight: a 300 N push, a 50 cm step).
        injection_start_ns = injector.sim_ns
        first_ns = (injector.sim_ns // PERIOD_NS) * PERIOD_NS + 20 * PERIOD_NS
        injector.publish(topics.DISTURBANCE_FORCE,
                         wrench_msg(first_ns, topics.WORLD_FRAME, (0, 0, 0), (0, 0, 0)))
        injector.publish(topics.SETPOINT_POSE, pose_setpoint_msg(first_ns, SETPOINT_M, 0.0))
        while injector.sim_ns < INJECT_UNTIL_S * 1e9 and rounds < 8:
            now_ns = (injector.sim_ns // PERIOD_NS) * PERIOD_NS
            for topic, field, msg in stream_attacks(now_ns) + event_attacks(now_ns):
                injector.publish(topic, msg)
                attacked[(topic, field)] = attacked.get((topic, field), 0) + 1
            rounds += 1
            injector.spin_for(0.2)
        assert rounds >= 3, f'only {rounds} rounds before {INJECT_UNTIL_S} s of sim time'
        assert injector.wait_for_sim(first_ns + 10 * PERIOD_NS)
        older_ns = first_ns - 5 * PERIOD_NS
        injector.publish(topics.DISTURBANCE_FORCE,
                         wrench_msg(older_ns, topics.WORLD_FRAME, (300.0, 0, 0), (0, 0, 0)))
        injector.publish(topics.SETPOINT_POSE, pose_setpoint_msg(older_ns, (1.0, 1.0, 1.5), 0.0))
        attacked[(topics.DISTURBANCE_FORCE, 'header.stamp is')] = 1
        attacked[(topics.SETPOINT_POSE, 'header.stamp is')] = 1
        injection_end_ns = injector.sim_ns
        code = run.wait(180)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
        if injector is not None:
            injector.close()
    run_log = (tmp_path / 'run.log').read_text()
    assert code == 0, run_log

    # Every node refused every attack with a line naming the topic, the field and the
    # value. One line per topic and field and second: of the kinds that share a field
    # (a drop of -1 kg and of 40 kg: inertia.m) at least one is in the log.
    logs = {node: (tmp_path / 'logs' / f'{node}.log').read_text() for node in
            (SIM, POSITION, ATTITUDE, ESTIMATOR)}
    by_field: dict = {}
    for topic, text in attacked:
        by_field.setdefault((topic, text.split(' ', 1)[0]), []).append(text)
    missing = [(node, topic, field) for (topic, field), texts in by_field.items()
               for node in TOPICS[topic][2]
               if not any(f'rejected message on {topics.absolute(topic)}: {text}' in logs[node]
                          for text in texts)]
    assert not missing, missing
    # ... and counted every one of them, and nothing else, in rejected_messages.
    counters = load_summaries(tmp_path)
    for node in (SIM, POSITION, ATTITUDE, ESTIMATOR):
        expected = sum(count for (topic, _), count in attacked.items()
                       if node in TOPICS[topic][2])
        assert counters[node]['rejected_messages'] == expected, (node, counters[node])
        # ... and the run said so where the user looks.
        assert f'WARNING: {node}: refused {expected} invalid message' in run_log, run_log
    assert counters[SIM]['failsafe_activations'] == 0   # the simulator never lost command

    # From the bag: the simulator's states (on the tick grid) are all there and finite, and
    # the vehicle held its setpoint throughout the injection; the injected odometry
    # (off the grid) is in the bag too, so it really was on the run's topics.
    bag = open_bag(tmp_path / 'bag')
    states, injected = [], 0
    for message in bag.messages(topics=[topics.absolute(topics.ODOM)]):
        msg = message.deserialize()
        stamp_ns = stamp_to_ns(msg.header.stamp)
        if stamp_ns % TICK_NS:
            injected += 1
            continue
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        v, w = msg.twist.twist.linear, msg.twist.twist.angular
        values = (p.x, p.y, p.z, q.x, q.y, q.z, q.w, v.x, v.y, v.z, w.x, w.y, w.z)
        assert all(math.isfinite(c) for c in values), (stamp_ns, values)
        states.append((stamp_ns, (p.x, p.y, p.z)))
    assert [s for s, _ in states] == [SCHEDULE.tick_time_ns(k) for k in
                                      range(round(DURATION_S / SCHEDULE.tick_period_s) + 1)]
    assert injected >= 4 * rounds
    # From the first bad message to the end of the flight, which came well after the last.
    assert injection_end_ns + 500_000_000 < DURATION_S * 1e9
    window = [(s, p) for s, p in states if s >= injection_start_ns]
    assert window and window[0][0] - injection_start_ns < TICK_NS
    worst_m = max(math.dist(p, SETPOINT_M) for _, p in window)
    assert worst_m < 0.05, worst_m
    for message in bag.messages(topics=[topics.absolute(topics.ROTOR_SPEEDS)]):
        assert all(math.isfinite(c) for c in message.deserialize().velocity)
