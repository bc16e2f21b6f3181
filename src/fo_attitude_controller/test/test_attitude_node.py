"""attitude_controller_node as a real process, in lockstep and realtime."""

import json
import math
import statistics
import time

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import InertiaStamped, QuaternionStamped, Vector3Stamped, WrenchStamped
from nav_msgs.msg import Odometry

from quad_common import scheduling, topics
from quad_common.config import load_schedule, load_vehicle
from quad_common.diagnostics import DIAGNOSTICS_TOPIC
from quad_common.conversions import (inertia_msg, odometry_msg, quaternion_msg, stamp_to_ns,
                                     vector3_msg, wrench_command_from_msg)
from quad_common.node_base import SUMMARY_MARKER
from quad_common.qos import STREAM_QOS
from quad_common.rotations import euler_to_quaternion
from quad_common.isolation import RosTestHarness, start_node

SCHEDULE = load_schedule()
VEHICLE = load_vehicle()
G = VEHICLE.gravity_m_s2
HOVER_THRUST_N = 25.0 * 9.81


class Harness(RosTestHarness):
    """Plays the simulator (odometry) and the position controller (setpoints)."""

    def __init__(self, domain_id):
        super().__init__(domain_id, 'attitude_harness', namespace=topics.NAMESPACE)
        self.play_simulator_time_mode('lockstep')
        self.pub_odom = self.node.create_publisher(Odometry, topics.ODOM, STREAM_QOS)
        self.pub_att = self.node.create_publisher(QuaternionStamped, topics.ATTITUDE_SETPOINT,
                                                  STREAM_QOS)
        self.pub_thrust = self.node.create_publisher(Vector3Stamped, topics.THRUST_SETPOINT,
                                                     STREAM_QOS)
        self.pub_mass = self.node.create_publisher(InertiaStamped, topics.MASS_ESTIMATE,
                                                   STREAM_QOS)
        self.wrenches = []
        self.receive_times = []
        self.node.create_subscription(WrenchStamped, topics.WRENCH_CMD, self._on_wrench,
                                      STREAM_QOS)

    def _on_wrench(self, msg):
        self.wrenches.append(msg)
        self.receive_times.append(time.monotonic())

    def wait_matched(self):
        pubs = (self.pub_odom, self.pub_att, self.pub_thrust, self.pub_mass)
        if not self.spin_until(lambda: all(p.get_subscription_count() for p in pubs) and
                               self.node.count_publishers(topics.absolute(topics.WRENCH_CMD)),
                               20.0):
            return False
        # Matching is seen from each end separately: let the node's side catch up.
        self.spin_for(0.5)
        return True


@pytest.fixture
def harness(lease):
    harness = Harness(lease.domain_id)
    yield harness
    harness.close()


def level_odom(stamp_ns, roll=0.0):
    return odometry_msg(stamp_ns, (0.0, 0.0, 1.0), euler_to_quaternion(roll, 0.0, 0.0),
                        (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


@pytest.mark.parametrize('controller', ['fopid', 'pid'])
def test_lockstep_one_command_per_tick_with_the_right_signs(lease, harness, tmp_path,
                                                            controller):
    node = start_node(lease, 'fo_attitude_controller', 'attitude_controller_node', tmp_path,
                      params={'controller': controller})
    try:
        assert harness.wait_matched(), node.log()
        roll_setpoint = math.radians(10.0)
        nan_tick = 10
        for k in range(30):
            stamp = SCHEDULE.tick_time_ns(k)
            if k % SCHEDULE.position_every_ticks == 0:
                q = euler_to_quaternion(roll_setpoint, 0.0, 0.0)
                if k == nan_tick:
                    q = (math.nan, 0.0, 0.0, 1.0)
                harness.pub_att.publish(quaternion_msg(stamp, topics.WORLD_FRAME, q))
                harness.pub_thrust.publish(vector3_msg(stamp, topics.BODY_FRAME,
                                                       (0.0, 0.0, HOVER_THRUST_N)))
            harness.pub_odom.publish(level_odom(stamp))
            assert harness.spin_until(lambda: len(harness.wrenches) == k + 1, 10.0), node.log()
    finally:
        assert node.stop() == 0, node.log()
    stamps = [stamp_to_ns(w.header.stamp) for w in harness.wrenches]
    assert stamps == [SCHEDULE.tick_time_ns(k) for k in range(30)]
    for wrench in harness.wrenches:
        u1, u2, u3, u4 = wrench_command_from_msg(wrench)   # finite, valid frame
        assert u1 == HOVER_THRUST_N
        assert u2 > 0.0                 # positive roll torque toward +10 degrees
        assert abs(u3) < 1e-9 and abs(u4) < 1e-9
    log = node.log()
    assert 'rejected message on /quad/attitude_setpoint: quaternion[0] is nan' in log


def test_in_lockstep_the_node_clock_is_its_newest_tick_without_a_clock_topic(lease, harness,
                                                                            tmp_path):
    """No /clock subscription (each sample would wake the process): the ticks set the time."""
    statuses = []
    harness.node.create_subscription(
        DiagnosticArray, DIAGNOSTICS_TOPIC,
        lambda msg: statuses.extend((stamp_to_ns(msg.header.stamp), s.name) for s in msg.status),
        10)
    node = start_node(lease, 'fo_attitude_controller', 'attitude_controller_node', tmp_path)
    try:
        assert harness.wait_matched(), node.log()
        assert harness.node.count_subscribers('/clock') == 0
        ticks = 12
        for k in range(ticks):
            stamp = SCHEDULE.tick_time_ns(k)
            if k % SCHEDULE.position_every_ticks == 0:
                harness.pub_att.publish(quaternion_msg(stamp, topics.WORLD_FRAME, (0, 0, 0, 1)))
                harness.pub_thrust.publish(vector3_msg(stamp, topics.BODY_FRAME,
                                                       (0.0, 0.0, HOVER_THRUST_N)))
            harness.pub_odom.publish(level_odom(stamp))
            assert harness.spin_until(lambda: len(harness.wrenches) == k + 1, 10.0), node.log()
        statuses.clear()
        # Its next status (once per wall second) is stamped with the node's clock.
        assert harness.spin_until(lambda: any('attitude_controller' in name
                                              for _, name in statuses), 5.0), node.log()
    finally:
        assert node.stop() == 0, node.log()
    stamp_ns = next(stamp for stamp, name in statuses if 'attitude_controller' in name)
    assert stamp_ns == SCHEDULE.tick_time_ns(ticks - 1)


def test_realtime_publishes_at_500_hz_and_fails_safe_without_setpoints(lease, harness,
                                                                       tmp_path):
    harness.play_simulator_time_mode('realtime')
    node = start_node(lease, 'fo_attitude_controller', 'attitude_controller_node', tmp_path,
                      params={'mode': 'realtime', 'setpoint_timeout_s': 0.2})
    try:
        assert harness.wait_matched(), node.log()
        now = harness.node.get_clock().now().nanoseconds
        harness.pub_att.publish(quaternion_msg(now, topics.WORLD_FRAME,
                                               euler_to_quaternion(0.2, 0.0, 0.0)))
        harness.pub_thrust.publish(vector3_msg(now, topics.BODY_FRAME,
                                               (0.0, 0.0, HOVER_THRUST_N)))
        start = time.monotonic()
        while time.monotonic() - start < 1.5:
            # The vehicle holds the commanded 0.2 rad roll.
            harness.pub_odom.publish(level_odom(harness.node.get_clock().now().nanoseconds,
                                                roll=0.2))
            harness.spin_for(0.01)
    finally:
        assert node.stop() == 0, node.log()
    # The node's period from its own stamps (the harness's receive times would
    # also measure how busy the machine is): 2 ms.
    stamps = [stamp_to_ns(m.header.stamp) for t, m in zip(harness.receive_times, harness.wrenches)
              if t - start > 0.5]
    assert 1.6e6 < statistics.median(b - a for a, b in zip(stamps, stamps[1:])) < 2.4e6
    # After the setpoint went stale: back to level (negative roll torque), at the hover
    # thrust of the default nominal mass (25 kg; no estimate here).
    last = wrench_command_from_msg(harness.wrenches[-1])
    assert last[0] == 25.0 * G and last[1] < -0.5
    assert 'commanding level attitude' in node.log()


@pytest.mark.parametrize('controller, estimate_kg, hover_kg, source', [
    ('fopid', 20.0, 20.0, 'm_hat'),            # fo_ib set: the newest valid m_hat
    ('pid', None, 14.0, 'nominal_mass_kg'),    # pid set: no estimator, the nominal mass
])
def test_lockstep_watchdog_commands_level_at_the_hover_thrust_of_the_mass_estimate(
        lease, harness, tmp_path, controller, estimate_kg, hover_kg, source):
    """No valid setpoint for setpoint_timeout_s: level attitude, m_hat g, not the last thrust."""
    node = start_node(lease, 'fo_attitude_controller', 'attitude_controller_node', tmp_path,
                      params={'controller': controller, 'setpoint_timeout_s': 0.02,
                              'nominal_mass_kg': 14.0, 'deadline_timeout_s': 0.05})
    last_setpoint_tick, ticks, thrust_n = 5, 40, 230.0
    try:
        assert harness.wait_matched(), node.log()
        if estimate_kg is not None:
            # Out of range and NaN estimates are refused; the valid one is used.
            for bad in (5.0, 60.0, math.nan):
                harness.pub_mass.publish(inertia_msg(0, topics.BODY_FRAME, bad))
            harness.pub_mass.publish(inertia_msg(0, topics.BODY_FRAME, estimate_kg))
            # One log line per topic and field and second; the count is in the summary.
            assert node.wait_for_log(lambda text: 'inertia.m is 5.0 kg' in text, 10.0), \
                node.log()
            harness.spin_for(0.5)        # reliable, in order: the valid one is in too
        for k in range(ticks):
            stamp = SCHEDULE.tick_time_ns(k)
            if k % SCHEDULE.position_every_ticks == 0:
                if k <= last_setpoint_tick:
                    q = euler_to_quaternion(0.1, 0.0, 0.0)
                else:
                    # Refused, and answering nothing: each of these ticks waits for a
                    # valid setpoint until its deadline, then the setpoints go stale.
                    q = (0.0, 0.0, 0.0, 0.0)
                harness.pub_att.publish(quaternion_msg(stamp, topics.WORLD_FRAME, q))
                harness.pub_thrust.publish(vector3_msg(stamp, topics.BODY_FRAME,
                                                       (0.0, 0.0, thrust_n)))
            harness.pub_odom.publish(level_odom(stamp, roll=0.1))
            # The node never waits for m_hat: one command per odometry regardless.
            assert harness.spin_until(lambda: len(harness.wrenches) == k + 1, 10.0), node.log()
    finally:
        assert node.stop() == 0, node.log()
    stale_after = last_setpoint_tick + round(0.02 / SCHEDULE.tick_period_s)
    for k, wrench in enumerate(harness.wrenches):
        u1, u2, _, _ = wrench_command_from_msg(wrench)
        if k <= stale_after:
            assert u1 == thrust_n, k
        else:
            assert u1 == hover_kg * G, k         # m_hat g exactly, not the last 230 N
            assert u2 < 0.0                      # rolling back from 0.1 rad toward level
    log = node.log()
    assert log.count('commanding level attitude') == 1
    assert f'hover thrust {hover_kg * G:.1f} N = {hover_kg:g} kg ({source}) x g' in log
    summary = json.loads(log.split(SUMMARY_MARKER, 1)[1].splitlines()[0])
    if estimate_kg is not None:
        assert 'rejected message on /quad/mass_estimate: inertia.m is 5.0 kg' in log
    # Three bad estimates (fopid), and the zero quaternions of the stale period.
    bad_attitudes = sum(1 for k in range(last_setpoint_tick + 1, ticks)
                        if k % SCHEDULE.position_every_ticks == 0)
    assert summary['rejected_messages'] == bad_attitudes + (3 if estimate_kg else 0)
    assert summary['missed_deadlines'] == bad_attitudes


def test_bad_gain_file_fails_at_start(lease, tmp_path):
    params = tmp_path / 'bad.yaml'
    params.write_text('/quad/attitude_controller:\n  ros__parameters:\n'
                      '    fopid.roll_angle.lambda: 2.5\n')
    node = start_node(lease, 'fo_attitude_controller', 'attitude_controller_node', tmp_path,
                      args=['--ros-args', '--params-file', str(params)])
    assert node.process.wait(30) == 2, node.log()
    assert 'roll_angle.lambda' in node.log() and '2.5' in node.log()


def test_ready_flag_waits_for_every_link_at_this_end(lease, tmp_path):
    """~/ready is raised only once odometry, setpoints and the wrench reader are matched."""
    watcher = RosTestHarness(lease.domain_id, 'ready_watcher')
    flags = watcher.watch_ready('attitude_controller')
    node = start_node(lease, 'fo_attitude_controller', 'attitude_controller_node', tmp_path,
                      params={'start_barrier.subscribers': [f'{topics.WRENCH_CMD}=1']})
    harness = None
    try:
        # The node is up (its flag publisher is matched) but nothing feeds it.
        assert watcher.spin_until(
            lambda: watcher.node.count_publishers('/quad/attitude_controller/ready'), 20.0)
        watcher.spin_for(1.5)
        assert flags == [], node.log()
        harness = Harness(lease.domain_id)
        assert watcher.spin_until(lambda: flags, 20.0), node.log()
        assert flags == [True]
    finally:
        assert node.stop() == 0, node.log()
        if harness is not None:
            harness.close()
        watcher.close()
    assert 'links matched: ready' in node.log()


def _thread_priorities_of_running_node(lease, harness, tmp_path, params):
    """(SCHED_FIFO priority of each thread, log) of the node once its links matched."""
    node = start_node(lease, 'fo_attitude_controller', 'attitude_controller_node', tmp_path,
                      params=params)
    try:
        assert harness.wait_matched(), node.log()
        priorities = [scheduling.fifo_priority_of(tid)
                      for tid in scheduling.thread_ids(node.process.pid)]
    finally:
        assert node.stop() == 0, node.log()
    return priorities, node.log()


def test_realtime_priority_puts_every_thread_of_the_node_under_sched_fifo(lease, harness,
                                                                          tmp_path):
    harness.play_simulator_time_mode('realtime')
    priorities, log = _thread_priorities_of_running_node(
        lease, harness, tmp_path, {'mode': 'realtime', 'realtime.priority': 9})
    # Every thread: the executor's and the middleware's (more than a handful).
    assert len(priorities) > 3
    if 'running under the normal scheduler' in log:
        # An unprivileged user: the node says why and flies on.
        assert 'CAP_SYS_NICE' in log and set(priorities) == {0}
    else:
        # Threads the middleware starts later (discovery) inherit the scheduler.
        assert 'threads under SCHED_FIFO priority 9' in log
        assert priorities == [9] * len(priorities)


def test_realtime_priority_is_ignored_in_lockstep(lease, harness, tmp_path):
    priorities, log = _thread_priorities_of_running_node(
        lease, harness, tmp_path, {'realtime.priority': 9})
    assert set(priorities) == {0}
    assert 'realtime.priority applies to realtime mode only' in log
