"""The chain odometry -> mass_estimator_node -> position_controller_node as real processes.

The test process plays the simulator (and, for the ``kalman`` method, the
attitude controller): in lockstep it publishes odometry stamped t_k, waits
for the outputs due at tick k (the mass estimate, then the position
controller's setpoints), then publishes the wrench command stamped t_k, and
goes on to the next tick.
"""

import json
import math
import statistics
import time

import pytest
from geometry_msgs.msg import (InertiaStamped, PoseStamped, QuaternionStamped, Vector3Stamped,
                               WrenchStamped)
from nav_msgs.msg import Odometry
from trajectory_msgs.msg import JointTrajectory

from quad_common import topics
from quad_common.config import load_schedule, load_vehicle
from quad_common.conversions import (mass_from_msg, odometry_msg, payload_flow_msg,
                                     stamp_to_ns, vector3_from_msg, wrench_command_msg)
from quad_common.node_base import SUMMARY_MARKER
from quad_common.qos import EVENT_QOS, STREAM_QOS
from quad_common.rotations import euler_to_quaternion
from quad_common.isolation import RosTestHarness, start_node

from mass_estimator.config import LyapunovMassParams
from mass_estimator.conversions import status_from_msg
from mass_estimator.node import STATUS_TOPIC

SCHEDULE = load_schedule()
VEHICLE = load_vehicle()
G = VEHICLE.gravity_m_s2
ESTIMATOR_EVERY = SCHEDULE.estimator_every_ticks
POSITION_EVERY = SCHEDULE.position_every_ticks
ESTIMATOR_DT_S = SCHEDULE.tick_period_s * ESTIMATOR_EVERY


def t(k):
    """Stamp of tick k, ns."""
    return SCHEDULE.tick_time_ns(k)


def level_odom(stamp_ns, z, vz):
    return odometry_msg(stamp_ns, (0.0, 0.0, z), euler_to_quaternion(0.0, 0.0, 0.0),
                        (0.0, 0.0, vz), (0.0, 0.0, 0.0))


def pose_msg(stamp_ns, position):
    msg = PoseStamped()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.header.frame_id = topics.WORLD_FRAME
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = position
    msg.pose.orientation.w = 1.0
    return msg


class Harness(RosTestHarness):
    """Plays the simulator (and the attitude controller); records estimates and setpoints."""

    OUTPUTS = {
        'mass': (InertiaStamped, topics.MASS_ESTIMATE),
        'status': (Vector3Stamped, STATUS_TOPIC),
        'attitude': (QuaternionStamped, topics.ATTITUDE_SETPOINT),
        'thrust': (Vector3Stamped, topics.THRUST_SETPOINT),
        'terms': (Vector3Stamped, topics.POSITION_CTRL_ALTITUDE_TERMS),
    }

    def __init__(self, domain_id):
        super().__init__(domain_id, 'estimator_harness', namespace=topics.NAMESPACE)
        self.play_simulator_time_mode('lockstep')
        self.pub_odom = self.node.create_publisher(Odometry, topics.ODOM, STREAM_QOS)
        self.pub_wrench = self.node.create_publisher(WrenchStamped, topics.WRENCH_CMD,
                                                     STREAM_QOS)
        self.pub_pose = self.node.create_publisher(PoseStamped, topics.SETPOINT_POSE, EVENT_QOS)
        self.received = {name: [] for name in self.OUTPUTS}
        self.receive_times = {name: [] for name in self.OUTPUTS}
        self.subscriptions = {
            name: self.node.create_subscription(
                msg_type, topic, lambda msg, name=name: self._on_output(name, msg), STREAM_QOS)
            for name, (msg_type, topic) in self.OUTPUTS.items()}

    def _on_output(self, name, msg):
        self.received[name].append(msg)
        self.receive_times[name].append(time.monotonic())

    def stamps(self, name):
        return [stamp_to_ns(m.header.stamp) for m in self.received[name]]

    def by_stamp(self, name):
        return {stamp_to_ns(m.header.stamp): m for m in self.received[name]}

    def wait_matched(self, odom_subscribers, wrench_subscribers, outputs, links=()):
        """Our publishers and subscriptions matched, the nodes' links in the graph.

        ``links`` are (topic, subscribers) between the two node processes (the
        harness itself is one of the subscribers): we can only see that both
        ends are in the graph, so, as the simulator's start barrier does, the
        harness then lets discovery settle before tick 0.
        """
        def matched():
            return (self.pub_odom.get_subscription_count() >= odom_subscribers and
                    self.pub_wrench.get_subscription_count() >= wrench_subscribers and
                    all(self.subscriptions[n].get_publisher_count() for n in outputs) and
                    all(self.node.count_subscribers(topics.absolute(topic)) >= count
                        for topic, count in links))
        if not self.spin_until(matched, 20.0):
            return False
        self.settle(0.5)
        return True

    def run_lockstep(self, ticks, odom_for, wrench_for=None, with_controller=True):
        """Odometry t_k; wait for the outputs due at k; then the wrench command t_k."""
        for k in ticks:
            self.pub_odom.publish(odom_for(k))
            due = []
            if k % ESTIMATOR_EVERY == 0:
                due.append('mass')
            if with_controller and k % POSITION_EVERY == 0:
                due += ['attitude', 'thrust']
            if not self.spin_until(lambda: all(t(k) in self.stamps(n) for n in due), 10.0):
                return False
            if wrench_for is not None:
                self.pub_wrench.publish(wrench_command_msg(t(k), (wrench_for(k), 0.0, 0.0,
                                                                  0.0)))
        return True

    def settle(self, seconds):
        self.spin_for(seconds)


@pytest.fixture
def harness(lease):
    harness = Harness(lease.domain_id)
    yield harness
    harness.close()


def summary_of(node):
    (line,) = [ln for ln in node.log().splitlines() if ln.startswith(SUMMARY_MARKER)]
    return json.loads(line[len(SUMMARY_MARKER):])


def start_chain(lease, tmp_path, method):
    estimator = start_node(lease, 'mass_estimator', 'mass_estimator_node', tmp_path,
                           params={'method': method})
    controller = start_node(lease, 'ib_position_controller', 'position_controller_node',
                            tmp_path)
    return estimator, controller


def stop_all(*nodes):
    codes = [node.stop() for node in nodes]
    for node, code in zip(nodes, codes):
        assert code == 0, node.log()


def check_chain_outputs(harness, ticks):
    """One estimate and status per estimator tick, one setpoint pair per controller tick."""
    estimator_due = [t(k) for k in ticks if k % ESTIMATOR_EVERY == 0]
    position_due = [t(k) for k in ticks if k % POSITION_EVERY == 0]
    assert harness.stamps('mass') == estimator_due
    assert harness.stamps('status') == estimator_due
    assert harness.stamps('attitude') == position_due
    assert harness.stamps('thrust') == position_due
    # 100 Hz: consecutive setpoints are 10 ms of simulation time apart.
    assert all(b - a == 10_000_000 for a, b in zip(position_due, position_due[1:]))
    masses = [mass_from_msg(m) for m in harness.received['mass']]
    assert all(math.isfinite(m) and VEHICLE.airframe_mass_kg <= m <= VEHICLE.max_takeoff_mass_kg
               for m in masses)
    for msg in harness.received['mass']:
        assert msg.header.frame_id == topics.BODY_FRAME
    return masses


def fly_lyapunov_chain(harness, estimator, controller, ticks, before_ticks=lambda: None):
    """Reference 0.2 m above a vehicle that stays at 1 m: it "sinks below its reference",
    the thrust was too small, and m_hat must grow. ``before_ticks`` publishes what else
    the run needs once everything is matched. Returns the estimates and terms by stamp."""
    try:
        assert harness.wait_matched(2, 0, ['mass', 'thrust', 'attitude', 'terms'],
                                    links=[(topics.MASS_ESTIMATE, 2),
                                           (topics.POSITION_CTRL_ALTITUDE_TERMS, 2)]), \
            estimator.log() + controller.log()
        harness.pub_pose.publish(pose_msg(0, (0.0, 0.0, 1.2)))
        before_ticks()
        harness.settle(0.3)
        assert harness.run_lockstep(ticks, lambda k: level_odom(t(k), 1.0, 0.0)), \
            estimator.log() + controller.log()
        harness.settle(0.3)
    finally:
        stop_all(estimator, controller)
    return check_chain_outputs(harness, ticks), harness.by_stamp('terms')


def test_lyapunov_chain_integrates_the_previous_controller_terms(lease, harness, tmp_path):
    """m_hat_k = m_hat_(k-5) + dt gamma z8 B_z of the controller's tick k-5 (Eq. 34)."""
    estimator, controller = start_chain(lease, tmp_path, 'lyapunov')
    ticks = range(201)
    masses, terms = fly_lyapunov_chain(harness, estimator, controller, ticks)
    assert sorted(terms) == [t(k) for k in ticks if k % POSITION_EVERY == 0]
    gamma = LyapunovMassParams().gamma
    assert masses[0] == VEHICLE.airframe_mass_kg   # tick 0: no controller terms yet
    for i, k in enumerate(range(ESTIMATOR_EVERY, 201, ESTIMATOR_EVERY)):
        z8, bracket, _ = vector3_from_msg(terms[t(k - POSITION_EVERY)], (topics.WORLD_FRAME,))
        expected = masses[i] + ESTIMATOR_DT_S * gamma * z8 * bracket
        assert masses[i + 1] == pytest.approx(
            min(expected, VEHICLE.max_takeoff_mass_kg), abs=1e-9)
    assert masses[-1] > masses[0] + 1.0
    statuses = [status_from_msg(m) for m in harness.received['status']]
    assert all(math.isnan(s.std_kg) for s in statuses)
    assert statuses[-1].rate_kg_s > 0.0
    for node in (estimator, controller):
        assert summary_of(node)['missed_deadlines'] == 0


def flow_msg(stamp_ns, rate_kg_s, joint=topics.PAYLOAD_FLOW_JOINT):
    msg = payload_flow_msg(stamp_ns, [(0.0, rate_kg_s)])
    msg.joint_names = [joint]
    return msg


def test_lyapunov_chain_with_a_from_the_commanded_flow(lease, harness, tmp_path):
    """mass_rate_from_flow: m_hat_k = m_hat_(k-5) + dt gamma z8 B_z - (what the flow
    released over the period) (Eq. 33-34); a malformed flow, or one beyond the node's
    limits.max_flow_rate_kg_s (the simulator's limit, here below the 5 kg/s default),
    is refused, counted, unused."""
    estimator = start_node(lease, 'mass_estimator', 'mass_estimator_node', tmp_path,
                           params={'method': 'lyapunov', 'mass_rate_from_flow': True,
                                   'initial_mass_kg': 20.0,
                                   'limits.max_flow_rate_kg_s': 2.0})
    controller = start_node(lease, 'ib_position_controller', 'position_controller_node',
                            tmp_path)
    pub_flow = harness.node.create_publisher(JointTrajectory, topics.PAYLOAD_FLOW, EVENT_QOS)
    rate_kg_s, flow_start_ns = 0.5, t(50)

    def send_flows():
        assert harness.spin_until(lambda: pub_flow.get_subscription_count() >= 1, 10.0)
        pub_flow.publish(flow_msg(flow_start_ns, rate_kg_s, joint='nozzle'))   # refused
        pub_flow.publish(flow_msg(flow_start_ns, 3.0))                          # refused
        pub_flow.publish(flow_msg(flow_start_ns, rate_kg_s))
    masses, terms = fly_lyapunov_chain(harness, estimator, controller, range(201), send_flows)
    gamma = LyapunovMassParams().gamma
    assert masses[0] == 20.0
    for i, k in enumerate(range(ESTIMATOR_EVERY, 201, ESTIMATOR_EVERY)):
        z8, bracket, _ = vector3_from_msg(terms[t(k - POSITION_EVERY)], (topics.WORLD_FRAME,))
        released = rate_kg_s * max(0, t(k) - max(t(k - ESTIMATOR_EVERY), flow_start_ns)) * 1e-9
        expected = masses[i] + ESTIMATOR_DT_S * gamma * z8 * bracket - released
        assert masses[i + 1] == pytest.approx(expected, abs=1e-9), k
    summary = summary_of(estimator)
    assert summary['flows_applied'] == 1
    assert summary['rejected_messages'] == 2
    assert 'rejected message on /quad/payload/flow: joint_names' in estimator.log()
    assert 'is 3.0 kg/s (must be in [0, 2])' in estimator.log()
    assert summary['missed_deadlines'] == 0


def test_kalman_chain_moves_toward_the_mass_implied_by_thrust_and_acceleration(
        lease, harness, tmp_path):
    """Level climb with U1 = 200 N and a_z = U1 / m - g for m = 20 kg: m_hat -> 20 kg."""
    true_mass_kg = 20.0
    thrust_n = 200.0
    accel = thrust_n / true_mass_kg - G
    estimator, controller = start_chain(lease, tmp_path, 'kalman')
    ticks = range(201)

    def odom_for(k):
        time_s = t(k) * 1e-9
        return level_odom(t(k), 1.0 + 0.5 * accel * time_s ** 2, accel * time_s)

    try:
        assert harness.wait_matched(2, 1, ['mass', 'thrust', 'attitude'],
                                    links=[(topics.MASS_ESTIMATE, 2)]), \
            estimator.log() + controller.log()
        assert harness.run_lockstep(ticks, odom_for, lambda k: thrust_n), \
            estimator.log() + controller.log()
        harness.settle(0.3)
    finally:
        stop_all(estimator, controller)
    masses = check_chain_outputs(harness, ticks)
    assert masses[0] == VEHICLE.airframe_mass_kg
    errors = [abs(m - true_mass_kg) for m in masses]
    assert errors[-1] < 0.2
    assert all(b <= a + 1e-9 for a, b in zip(errors, errors[1:]))   # never moves away
    statuses = [status_from_msg(m) for m in harness.received['status']]
    assert all(math.isfinite(s.std_kg) and s.std_kg > 0.0 for s in statuses)
    assert statuses[-1].std_kg < statuses[0].std_kg
    for node in (estimator, controller):
        assert summary_of(node)['missed_deadlines'] == 0


def test_realtime_estimator_publishes_at_100_hz(lease, harness, tmp_path):
    harness.play_simulator_time_mode('realtime')
    estimator = start_node(lease, 'mass_estimator', 'mass_estimator_node', tmp_path,
                           params={'method': 'kalman', 'mode': 'realtime'})
    try:
        assert harness.wait_matched(1, 1, ['mass']), estimator.log()
        start = time.monotonic()
        while time.monotonic() - start < 1.5:
            stamp = harness.node.get_clock().now().nanoseconds
            harness.pub_odom.publish(level_odom(stamp, 1.0, 0.0))
            harness.pub_wrench.publish(wrench_command_msg(stamp, (20.0 * G, 0.0, 0.0, 0.0)))
            harness.spin_until(lambda: False, 0.002)
    finally:
        stop_all(estimator)
    # The node's period from its own stamps (the harness's receive times would
    # also measure how busy the machine is): 10 ms.
    stamps = [stamp_to_ns(m.header.stamp) for tt, m in
              zip(harness.receive_times['mass'], harness.received['mass']) if tt - start > 0.5]
    assert 8e6 < statistics.median(b - a for a, b in zip(stamps, stamps[1:])) < 12e6
    masses = [mass_from_msg(m) for m in harness.received['mass']]
    assert all(math.isfinite(m) for m in masses)
    # Hovering with 20 g N of thrust: the estimate heads from 9 kg toward 20 kg.
    assert masses[-1] > masses[0] + 5.0


@pytest.mark.parametrize('line, key, detail', [
    ('lyapunov.gamma: -1.0', 'lyapunov.gamma', '-1.0'),
    ('kalman.accel_noise_std_m_s2: 0.0', 'kalman.accel_noise_std_m_s2', '0.0'),
    ('gama: 1.0', 'gama', 'unknown parameter'),
])
def test_bad_parameter_file_fails_at_start_naming_the_key(lease, tmp_path, line, key, detail):
    params = tmp_path / 'bad.yaml'
    params.write_text(f'/quad/mass_estimator:\n  ros__parameters:\n    {line}\n')
    node = start_node(lease, 'mass_estimator', 'mass_estimator_node', tmp_path,
                      args=['--ros-args', '--params-file', str(params)])
    assert node.process.wait(30) == 2, node.log()
    log = node.log()
    assert 'configuration error' in log and key in log and detail in log, log
