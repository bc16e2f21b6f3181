"""position_controller_node as a real process, in lockstep and realtime.

The test process plays the simulator (odometry stamped t_k every tick) and,
for ``controller: ib``, the mass estimator (an estimate stamped t_k at each
estimator tick); it waits for the setpoints due at a tick before the next.
"""

import json
import math
import statistics
import time

import pytest
from geometry_msgs.msg import InertiaStamped, PoseStamped, QuaternionStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_common import topics
from quad_common.config import load_schedule, load_vehicle
from quad_common.conversions import (inertia_msg, odometry_msg, pose_setpoint_msg,
                                     quaternion_from_msg, stamp_to_ns, vector3_from_msg)
from quad_common.node_base import SUMMARY_MARKER
from quad_common.qos import EVENT_QOS, STREAM_QOS
from quad_common.rotations import euler_to_quaternion, quaternion_to_euler
from quad_common.isolation import RosTestHarness, start_node

from ib_position_controller.conversions import trajectory_msg
from ib_position_controller.reference import TrajectoryPoint

SCHEDULE = load_schedule()
VEHICLE = load_vehicle()
G = VEHICLE.gravity_m_s2
EVERY = SCHEDULE.position_every_ticks
PACKAGE, EXECUTABLE = 'ib_position_controller', 'position_controller_node'


def t(k):
    """Stamp of tick k, ns."""
    return SCHEDULE.tick_time_ns(k)


def odom_at(stamp_ns, position=(0.0, 0.0, 0.0), yaw=0.0, velocity_body=(0.0, 0.0, 0.0)):
    return odometry_msg(stamp_ns, position, euler_to_quaternion(0.0, 0.0, yaw), velocity_body,
                        (0.0, 0.0, 0.0))


class Harness(RosTestHarness):
    """Plays the simulator and the mass estimator; records the controller's outputs."""

    OUTPUTS = {
        'attitude': (QuaternionStamped, topics.ATTITUDE_SETPOINT),
        'thrust': (Vector3Stamped, topics.THRUST_SETPOINT),
        'disturbance': (Vector3Stamped, topics.DISTURBANCE_ESTIMATE),
        'terms': (Vector3Stamped, topics.POSITION_CTRL_ALTITUDE_TERMS),
        'errors': (Vector3Stamped, topics.POSITION_CTRL_ERRORS),
    }

    def __init__(self, domain_id):
        super().__init__(domain_id, 'position_harness', namespace=topics.NAMESPACE)
        self.play_simulator_time_mode('lockstep')
        self.pub_odom = self.node.create_publisher(Odometry, topics.ODOM, STREAM_QOS)
        self.pub_mass = self.node.create_publisher(InertiaStamped, topics.MASS_ESTIMATE,
                                                   STREAM_QOS)
        self.pub_pose = self.node.create_publisher(PoseStamped, topics.SETPOINT_POSE, EVENT_QOS)
        self.pub_trajectory = self.node.create_publisher(
            MultiDOFJointTrajectory, topics.SETPOINT_TRAJECTORY, EVENT_QOS)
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

    def at(self, name, stamp_ns):
        """The one message of output ``name`` stamped ``stamp_ns``."""
        (msg,) = [m for m in self.received[name] if stamp_to_ns(m.header.stamp) == stamp_ns]
        return msg

    def wait_matched(self, with_mass=True):
        pubs = [self.pub_odom, self.pub_pose, self.pub_trajectory]
        if with_mass:
            pubs.append(self.pub_mass)

        outputs = ('attitude', 'thrust', 'disturbance', 'errors')

        def matched():
            return (all(p.get_subscription_count() for p in pubs) and
                    all(self.subscriptions[n].get_publisher_count() for n in outputs))
        if not self.spin_until(matched, 20.0):
            return False
        # Matching is seen from each end separately: let the node's side catch
        # up, or a sample sent now waits for the writer's next heartbeat (3 s).
        self.spin_for(0.5)
        return True

    def run_ticks(self, ticks, odom_for, mass_kg=None):
        """Lockstep: odometry (and m_hat) stamped t_k; wait for the setpoints due at k."""
        for k in ticks:
            if mass_kg is not None and k % SCHEDULE.estimator_every_ticks == 0:
                self.pub_mass.publish(inertia_msg(t(k), topics.BODY_FRAME, mass_kg))
            self.pub_odom.publish(odom_for(k))
            if k % EVERY == 0:
                def arrived(k=k):
                    return (t(k) in self.stamps('thrust') and t(k) in self.stamps('attitude')
                            and t(k) in self.stamps('errors'))
                if not self.spin_until(arrived, 10.0):
                    return False
        return True

    def settle(self, seconds):
        """Process callbacks for a while (so nothing is in flight)."""
        self.spin_for(seconds)


@pytest.fixture
def harness(lease):
    harness = Harness(lease.domain_id)
    yield harness
    harness.close()


def thrust_of(msg):
    x, y, z = vector3_from_msg(msg, (topics.BODY_FRAME,))
    assert x == 0.0 and y == 0.0
    return z


def rpy_of(msg):
    return quaternion_to_euler(*quaternion_from_msg(msg))


def errors_of(msg):
    return vector3_from_msg(msg, (topics.WORLD_FRAME,))


def summary_of(node):
    (line,) = [ln for ln in node.log().splitlines() if ln.startswith(SUMMARY_MARKER)]
    return json.loads(line[len(SUMMARY_MARKER):])


def test_lockstep_one_setpoint_per_due_tick_hover_thrust_and_signs(lease, harness, tmp_path):
    """At rest the reference holds the first odometry (U1 = m_hat g); a pose pulls its way."""
    node = start_node(lease, PACKAGE, EXECUTABLE, tmp_path)
    mass_kg = 20.0
    # Small enough in z that U1 stays below its ceiling (vertical priority would
    # leave no thrust for the horizontal demand).
    goal = (1.0, 2.0, 0.3)
    step_tick = 20
    ticks = 40
    try:
        assert harness.wait_matched(), node.log()
        # Published ahead of its time, as the scenario player does.
        harness.pub_pose.publish(pose_setpoint_msg(t(step_tick), goal))
        harness.settle(0.2)
        assert harness.run_ticks(range(ticks + 1), lambda k: odom_at(t(k)), mass_kg), node.log()
        harness.settle(0.3)   # anything extra would arrive now
    finally:
        assert node.stop() == 0, node.log()

    due = [t(k) for k in range(0, ticks + 1, EVERY)]
    assert all(stamp % 10_000_000 == 0 for stamp in due)
    for name in ('attitude', 'thrust', 'disturbance', 'terms', 'errors'):
        assert harness.stamps(name) == due, name
    for k in range(0, ticks + 1, EVERY):
        thrust = thrust_of(harness.at('thrust', t(k)))
        roll, pitch, yaw = rpy_of(harness.at('attitude', t(k)))
        z8, bracket, z7 = vector3_from_msg(harness.at('terms', t(k)), (topics.WORLD_FRAME,))
        errors = errors_of(harness.at('errors', t(k)))
        assert all(math.isfinite(v) for v in
                   vector3_from_msg(harness.at('disturbance', t(k)), (topics.WORLD_FRAME,)))
        if k < step_tick:
            # Holding the first odometry: equilibrium, U1 = m_hat g, level.
            assert thrust == pytest.approx(mass_kg * G, rel=1e-12)
            assert (roll, pitch, yaw) == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
            assert errors == pytest.approx((0.0, 0.0, 0.0), abs=1e-12)
            assert (z8, bracket, z7) == pytest.approx((0.0, G, 0.0), abs=1e-12)
        else:
            # The goal is up, +x and +y of the vehicle.
            assert errors == pytest.approx(goal, abs=1e-12)
            assert z7 == pytest.approx(goal[2], abs=1e-12) and z8 > 0.0 and bracket > G
            assert mass_kg * G < thrust < VEHICLE.max_thrust_n
            assert pitch > 0.0          # +x demand: nose down in FLU
            assert roll < 0.0           # +y demand: negative roll
            assert yaw == pytest.approx(0.0, abs=1e-12)


def test_invalid_poses_are_refused_and_the_last_valid_reference_kept(lease, harness, tmp_path):
    node = start_node(lease, PACKAGE, EXECUTABLE, tmp_path)
    hover = (0.0, 0.0, 1.0)
    valid = (0.5, 0.0, 1.5)
    try:
        assert harness.wait_matched(), node.log()
        harness.pub_pose.publish(pose_setpoint_msg(t(10), valid, yaw_rad=0.3))
        harness.pub_pose.publish(pose_setpoint_msg(t(20), (math.nan, 0.0, 1.0)))
        harness.pub_pose.publish(pose_setpoint_msg(t(30), (0.0, 0.0, 40.0)))
        harness.settle(0.2)
        assert harness.run_ticks(range(41), lambda k: odom_at(t(k), hover), 20.0), node.log()
        # Stamped in the past (tick 15): applied at the next due tick, logged as late.
        late = (-0.5, 0.0, 1.0)
        harness.pub_pose.publish(pose_setpoint_msg(t(15), late))
        harness.settle(0.5)
        assert harness.run_ticks(range(41, 51), lambda k: odom_at(t(k), hover), 20.0), \
            node.log()
    finally:
        assert node.stop() == 0, node.log()

    def reference_at(k):
        return tuple(e + p for e, p in zip(errors_of(harness.at('errors', t(k))), hover))

    for k in range(0, 10, EVERY):
        assert reference_at(k) == pytest.approx(hover, abs=1e-12)
    for k in range(10, 41, EVERY):
        assert reference_at(k) == pytest.approx(valid, abs=1e-12)
        assert rpy_of(harness.at('attitude', t(k)))[2] == pytest.approx(0.3, abs=1e-9)
    assert reference_at(45) == pytest.approx(late, abs=1e-12)
    log = node.log()
    assert ('rejected message on /quad/setpoint/pose: pose.position[0] is nan '
            '(must be finite)') in log
    assert ('rejected message on /quad/setpoint/pose: pose.position.z is 40 m (outside the '
            'flight box z in [0, 30] m)') in log
    assert 'late setpoint on /quad/setpoint/pose' in log
    summary = summary_of(node)
    assert summary['rejected_messages'] == 2
    assert summary['late_setpoints'] == 1
    assert summary['setpoints_applied'] == 2
    assert summary['missed_deadlines'] == 0


def test_trajectory_is_followed_through_its_points(lease, harness, tmp_path):
    node = start_node(lease, PACKAGE, EXECUTABLE, tmp_path)
    hover = (0.0, 0.0, 1.0)
    start_tick = 20
    points = [
        TrajectoryPoint(0.05, (0.1, 0.0, 1.1), (2.0, 0.0, 2.0), (0.0, 0.0, 0.0), 0.1),
        TrajectoryPoint(0.10, (0.2, 0.1, 1.2), (2.0, 2.0, 2.0), (1.0, 0.0, 0.0), 0.2),
        TrajectoryPoint(0.20, (0.4, 0.2, 1.4), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.3),
    ]
    bad = [TrajectoryPoint(0.05, (0.1, 0.0, 1.1)), TrajectoryPoint(0.04, (0.2, 0.0, 1.2))]
    try:
        assert harness.wait_matched(), node.log()
        harness.pub_trajectory.publish(trajectory_msg(t(start_tick), points))
        harness.pub_trajectory.publish(trajectory_msg(t(start_tick + 5), bad))
        harness.settle(0.2)
        assert harness.run_ticks(range(131), lambda k: odom_at(t(k), hover), 20.0), node.log()
    finally:
        assert node.stop() == 0, node.log()

    def reference_at(k):
        return tuple(e + p for e, p in zip(errors_of(harness.at('errors', t(k))), hover))

    # Before its start, and at it (a prepended point: no jump), the hold.
    for k in range(0, start_tick + 1, EVERY):
        assert reference_at(k) == pytest.approx(hover, abs=1e-9)
    start_s = t(start_tick) * 1e-9
    for point in points:
        k = round((start_s + point.time_s) / SCHEDULE.tick_period_s)
        assert k % EVERY == 0
        assert reference_at(k) == pytest.approx(point.position_m, abs=1e-9)
        assert rpy_of(harness.at('attitude', t(k)))[2] == pytest.approx(point.yaw_rad, abs=1e-9)
    # Between the points the reference moves monotonically toward the next one.
    zs = [reference_at(k)[2] for k in range(start_tick, 121, EVERY)]
    assert all(b >= a - 1e-12 for a, b in zip(zs, zs[1:]))
    # After the last point: held.
    assert reference_at(130) == pytest.approx(points[-1].position_m, abs=1e-9)
    assert ('rejected message on /quad/setpoint/trajectory: points[1].time_from_start is '
            '0.04 s') in node.log()


def test_pid_needs_no_mass_estimate(lease, harness, tmp_path):
    nominal_kg = 15.0
    node = start_node(lease, PACKAGE, EXECUTABLE, tmp_path,
                      params={'controller': 'pid', 'nominal_mass_kg': nominal_kg})
    try:
        assert harness.wait_matched(with_mass=False), node.log()
        harness.pub_pose.publish(pose_setpoint_msg(t(20), (0.0, 0.0, 1.0)))
        harness.settle(0.2)
        assert harness.run_ticks(range(41), lambda k: odom_at(t(k))), node.log()
        harness.settle(0.3)
        # Nobody waits for (or even listens to) an estimator.
        assert harness.pub_mass.get_subscription_count() == 0
    finally:
        assert node.stop() == 0, node.log()
    due = [t(k) for k in range(0, 41, EVERY)]
    assert harness.stamps('thrust') == due and harness.stamps('attitude') == due
    assert harness.received['terms'] == []
    for k in range(0, 20, EVERY):
        assert thrust_of(harness.at('thrust', t(k))) == pytest.approx(nominal_kg * G,
                                                                      rel=1e-12)
    for k in range(20, 41, EVERY):
        assert thrust_of(harness.at('thrust', t(k))) > nominal_kg * G
        assert vector3_from_msg(harness.at('disturbance', t(k)),
                                (topics.WORLD_FRAME,)) == (0.0, 0.0, 0.0)
    assert summary_of(node)['missed_deadlines'] == 0


def test_realtime_publishes_at_100_hz_and_applies_a_zero_stamped_pose(lease, harness,
                                                                      tmp_path):
    harness.play_simulator_time_mode('realtime')
    node = start_node(lease, PACKAGE, EXECUTABLE, tmp_path, params={'mode': 'realtime'})
    hover = (0.0, 0.0, 1.0)
    try:
        assert harness.wait_matched(), node.log()
        start = time.monotonic()
        last_mass = 0.0
        sent_pose = False
        while time.monotonic() - start < 2.0:
            now_s = time.monotonic()
            stamp = harness.node.get_clock().now().nanoseconds
            if now_s - last_mass >= 0.01:
                harness.pub_mass.publish(inertia_msg(stamp, topics.BODY_FRAME, 20.0))
                last_mass = now_s
            if not sent_pose and now_s - start > 1.0:
                harness.pub_pose.publish(pose_setpoint_msg(0, (0.0, 0.0, 2.0)))
                sent_pose = True
            harness.pub_odom.publish(odom_at(stamp, hover))
            harness.spin_until(lambda: False, 0.002)
    finally:
        assert node.stop() == 0, node.log()
    # The node's period from its own stamps (the harness's receive times would
    # also measure how busy the machine is): 10 ms.
    stamps = [stamp_to_ns(m.header.stamp) for tt, m in
              zip(harness.receive_times['thrust'], harness.received['thrust']) if tt - start > 0.5]
    assert 8e6 < statistics.median(b - a for a, b in zip(stamps, stamps[1:])) < 12e6
    # One attitude setpoint with each thrust (the stop may fall between the two).
    assert abs(len(harness.received['attitude']) - len(harness.received['thrust'])) <= 1
    # The zero-stamped pose took effect ("at the next tick").
    last_errors = errors_of(harness.received['errors'][-1])
    assert last_errors == pytest.approx((0.0, 0.0, 1.0), abs=1e-9)
    assert thrust_of(harness.received['thrust'][-1]) > 20.0 * G


@pytest.mark.parametrize('line, key, detail', [
    ('ib.c7: -1.0', 'ib.c7', '-1.0'),
    ('pid.kp_zz: 3.0', 'pid.kp_zz', 'unknown parameter'),
    ('flight_box.max_z_m: -2.0', 'flight_box.max_z_m', '-2.0'),
])
def test_bad_parameter_file_fails_at_start_naming_the_key(lease, tmp_path, line, key, detail):
    params = tmp_path / 'bad.yaml'
    params.write_text(f'/quad/position_controller:\n  ros__parameters:\n    {line}\n')
    node = start_node(lease, PACKAGE, EXECUTABLE, tmp_path,
                      args=['--ros-args', '--params-file', str(params)])
    assert node.process.wait(30) == 2, node.log()
    log = node.log()
    assert 'configuration error' in log and key in log and detail in log, log


def test_ready_flag_waits_for_the_player_s_setpoints(lease, harness, tmp_path):
    """``start_barrier.received``: matched links are not enough; the flag goes up once
    the two setpoints a run planned have arrived, and its log said what it waited for."""
    watcher = RosTestHarness(lease.domain_id, 'ready_watcher')
    flags = watcher.watch_ready('position_controller')
    node = start_node(lease, PACKAGE, EXECUTABLE, tmp_path,
                      params={'controller': 'pid', 'nominal_mass_kg': 15.0,
                              'start_barrier.received': [f'{topics.SETPOINT_POSE}=2']})
    try:
        assert harness.wait_matched(with_mass=False), node.log()
        watcher.spin_for(1.0)
        assert flags == [], node.log()
        harness.pub_pose.publish(pose_setpoint_msg(t(0), (0.0, 0.0, 1.0)))
        harness.spin_for(0.5)
        watcher.spin_for(0.5)
        assert flags == [], node.log()
        harness.pub_pose.publish(pose_setpoint_msg(t(50), (0.0, 0.0, 2.0)))
        assert watcher.spin_until(lambda: flags, 10.0), node.log()
        assert flags == [True]
        # Both are applied at their ticks: the first one at tick 0.
        assert harness.run_ticks(range(1), lambda k: odom_at(t(k))), node.log()
        assert thrust_of(harness.at('thrust', t(0))) > 15.0 * G
    finally:
        assert node.stop() == 0, node.log()
        watcher.close()
    assert 'links matched: ready' in node.log()


def test_a_received_count_on_a_topic_the_node_does_not_take_is_refused(lease, tmp_path):
    node = start_node(lease, PACKAGE, EXECUTABLE, tmp_path,
                      params={'controller': 'pid', 'start_barrier.received': ['payload/drop=1']})
    try:
        assert node.wait_for_log(lambda text: 'never ready' in text, 30.0), node.log()
    finally:
        node.stop()
    assert "start_barrier.received" in node.log() and "'payload/drop'" in node.log()
