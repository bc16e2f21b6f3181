"""bag_replay as a real process: order, bytes, timing, options, re-recording, damaged bags.

The bags replayed here are written from bytes serialized by ``rosbags`` (an
independent CDR implementation), not by rclpy's ``serialize_message``, whose
output can carry an alignment tail that never goes on the wire. The test
subscribes with ``raw=True`` and compares the bytes it receives.
"""

import io
import json
import re
import shutil
import statistics
import time

import numpy as np
import pytest
from geometry_msgs.msg import InertiaStamped, PoseStamped
from mcap.reader import make_reader
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
from rosbags.rosbag2 import StoragePlugin, Writer as RosbagsWriter
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from quad_common.node_base import SUMMARY_MARKER
from quad_common.qos import EVENT_QOS
from quad_common.isolation import RosTestHarness, start_node

from quad_sim.bag.reader import open_bag
from quad_sim.bag.writer import BagWriter, OfferedQos
from quad_sim.nodes.replay import Progress, Schedule, replay_qos

STORE = get_typestore(Stores.ROS2_JAZZY)
T = STORE.types
T0_NS = 5_000_000_000          # the bag starts at sim time 5 s
ODOM_PERIOD_NS = 20_000_000    # 50 Hz
CLOCK_PERIOD_NS = 10_000_000   # 100 Hz
MASS_PERIOD_NS = 100_000_000   # 10 Hz
DURATION_NS = 1_000_000_000
TOPIC_CLASSES = {'/clock': Clock, '/quad/odom': Odometry, '/quad/mass_estimate': InertiaStamped,
                 '/quad/setpoint/pose': PoseStamped}


def stamp(t_ns):
    return T['builtin_interfaces/msg/Time'](sec=t_ns // 1_000_000_000,
                                            nanosec=t_ns % 1_000_000_000)


def header(t_ns, frame):
    return T['std_msgs/msg/Header'](stamp=stamp(t_ns), frame_id=frame)


def odometry(t_ns, z):
    g = T
    point = g['geometry_msgs/msg/Point'](x=0.0, y=0.0, z=z)
    pose = g['geometry_msgs/msg/Pose'](position=point, orientation=g[
        'geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))
    zero = g['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0)
    twist = g['geometry_msgs/msg/Twist'](linear=zero, angular=zero)
    return g['nav_msgs/msg/Odometry'](
        header=header(t_ns, 'world'), child_frame_id='base_link',
        pose=g['geometry_msgs/msg/PoseWithCovariance'](pose=pose,
                                                        covariance=np.zeros(36)),
        twist=g['geometry_msgs/msg/TwistWithCovariance'](twist=twist,
                                                          covariance=np.zeros(36)))


def mass_estimate(t_ns, mass_kg):
    zero = T['geometry_msgs/msg/Vector3'](x=0.0, y=0.0, z=0.0)
    inertia = T['geometry_msgs/msg/Inertia'](m=mass_kg, com=zero, ixx=0.0, ixy=0.0, ixz=0.0,
                                             iyy=0.0, iyz=0.0, izz=0.0)
    return T['geometry_msgs/msg/InertiaStamped'](header=header(t_ns, 'base_link'),
                                                 inertia=inertia)


def pose_setpoint(t_ns, x):
    g = T
    pose = g['geometry_msgs/msg/Pose'](
        position=g['geometry_msgs/msg/Point'](x=x, y=1.0, z=1.0),
        orientation=g['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))
    return g['geometry_msgs/msg/PoseStamped'](header=header(t_ns, 'world'), pose=pose)


def source_messages():
    """(log_time, topic, type, cdr bytes) of a 1 s lockstep-like run, in log-time order."""
    out = []
    for t in range(T0_NS, T0_NS + DURATION_NS + 1, CLOCK_PERIOD_NS):
        out.append((t, '/clock', 'rosgraph_msgs/msg/Clock',
                    T['rosgraph_msgs/msg/Clock'](clock=stamp(t))))
        k = (t - T0_NS) // CLOCK_PERIOD_NS
        if (t - T0_NS) % ODOM_PERIOD_NS == 0:
            out.append((t, '/quad/odom', 'nav_msgs/msg/Odometry', odometry(t, 0.01 * k)))
        if (t - T0_NS) % MASS_PERIOD_NS == 0:
            out.append((t, '/quad/mass_estimate', 'geometry_msgs/msg/InertiaStamped',
                        mass_estimate(t, 25.0 - 0.1 * k)))
    for i, t in enumerate((T0_NS + 250_000_000, T0_NS + 750_000_000)):
        out.append((t, '/quad/setpoint/pose', 'geometry_msgs/msg/PoseStamped',
                    pose_setpoint(t, float(i + 1))))
    out.sort(key=lambda item: item[0])
    return [(t, topic, type_name, bytes(STORE.serialize_cdr(msg, type_name)))
            for t, topic, type_name, msg in out]


SOURCE = source_messages()
LOG_TIME_OF = {data: t for t, _, _, data in SOURCE}   # each message's bytes are unique


def write_source_bag(bag_dir, chunk_size_bytes=1024 * 1024):
    qos = {'/clock': OfferedQos(depth=100), '/quad/setpoint/pose': OfferedQos(depth=1000)}
    with BagWriter(bag_dir, chunk_size_bytes=chunk_size_bytes) as writer:
        for _, topic, type_name, _ in SOURCE:
            writer.add_topic(topic, type_name, qos.get(topic, OfferedQos(depth=500)))
        for t, topic, _, data in SOURCE:
            writer.write(topic, data, log_time_ns=t)
    return bag_dir


def expected(topics=None, start_ns=0):
    return [(topic, data) for t, topic, _, data in SOURCE
            if (topics is None or topic in topics) and t >= start_ns]


class Receiver(RosTestHarness):
    """Raw subscriptions on the bag's topics; keeps bytes and DDS reception times."""

    class _Callback:
        def __init__(self, receiver, topic):
            self.receiver, self.topic = receiver, topic

        def __call__(self, data, info):
            self.receiver.received.append((self.topic, data, info['received_timestamp']))

    def __init__(self, domain_id, topic_classes=TOPIC_CLASSES):
        super().__init__(domain_id, 'replay_test_receiver', namespace=None)
        self.received = []
        for topic, cls in topic_classes.items():
            self.node.create_subscription(cls, topic, self._Callback(self, topic),
                                          EVENT_QOS, raw=True)

    def spin_while(self, process, timeout_s=30.0):
        """Spin until `process` exits (and a little longer for the last messages)."""
        deadline = time.monotonic() + timeout_s
        while process.poll() is None and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)
        end = time.monotonic() + 0.3
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def of(self, topic):
        return [r for r in self.received if r[0] == topic]


@pytest.fixture
def receiver(lease):
    receiver = Receiver(lease.domain_id)
    yield receiver
    receiver.close()


@pytest.fixture(scope='module')
def source_bag(tmp_path_factory):
    return write_source_bag(tmp_path_factory.mktemp('source') / 'bag')


def summary_of(log):
    (line,) = [ln for ln in log.splitlines() if ln.startswith(SUMMARY_MARKER)]
    return json.loads(line[len(SUMMARY_MARKER):])


def replay(lease, tmp_path, *args, name='bag_replay'):
    return start_node(lease, 'quad_sim', 'bag_replay', tmp_path, args=[str(a) for a in args],
                      name=name)


def play_and_receive(lease, receiver, tmp_path, *args, name='bag_replay'):
    player = replay(lease, tmp_path, *args, '--wait-for-subscribers', name=name)
    receiver.spin_while(player.process)
    code = player.stop()
    assert code == 0, player.log()
    return player


def median_gap_s(received):
    """Median time between consecutive arrivals, s."""
    return statistics.median((b[2] - a[2]) * 1e-9 for a, b in zip(received, received[1:]))


def on_schedule(received, rate, tolerance_s=0.01):
    """Fraction of messages that arrived within `tolerance_s` of the log-time schedule.

    The schedule is t0 + (log_time - first) / rate; t0 (start and latency) is
    the median offset, so a few messages delayed by a busy machine do not
    shift it.
    """
    first = LOG_TIME_OF[received[0][1]]
    offsets = [r * 1e-9 - (LOG_TIME_OF[d] - first) * 1e-9 / rate for _, d, r in received]
    t0 = statistics.median(offsets)
    return sum(abs(o - t0) < tolerance_s for o in offsets) / len(offsets)


# -- QoS adaptation (pure) ---------------------------------------------------------

def test_replay_qos_follows_the_recorded_offers():
    fallback = replay_qos(())
    assert (fallback.reliability, fallback.durability, fallback.depth) == \
        (ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE, 1000)
    graph = replay_qos([OfferedQos(history='unknown', depth=0)])   # as ros2 bag record saw it
    assert graph.reliability == ReliabilityPolicy.RELIABLE and graph.depth == 1000
    latched = replay_qos([OfferedQos(durability='transient_local', depth=3)])
    assert latched.durability == DurabilityPolicy.TRANSIENT_LOCAL and latched.depth == 3
    mixed = replay_qos([OfferedQos(reliability='best_effort'), OfferedQos()])
    assert mixed.reliability == ReliabilityPolicy.RELIABLE      # matches what both matched
    lossy = replay_qos([OfferedQos(reliability='best_effort', deadline_ns=5_000_000)])
    assert lossy.reliability == ReliabilityPolicy.BEST_EFFORT
    assert lossy.deadline.nanoseconds == 5_000_000


# -- playback --------------------------------------------------------------------

def test_same_messages_same_order_original_timing(lease, receiver, source_bag, tmp_path):
    player = play_and_receive(lease, receiver, tmp_path, source_bag, name='rate1')
    got = receiver.received
    assert sorted((t, d) for t, d, _ in got) == sorted(expected())
    for topic in TOPIC_CLASSES:     # per topic: the bag's order, bytes unchanged
        assert [d for _, d, _ in receiver.of(topic)] == \
            [d for t, d in expected([topic])], topic
    in_arrival_order = [LOG_TIME_OF[d] for _, d, _ in sorted(got, key=lambda r: r[2])]
    assert in_arrival_order == sorted(in_arrival_order)   # across topics too
    summary = summary_of(player.log())
    assert summary['messages'] == len(SOURCE) and summary['acknowledged']
    assert 'bag_replay: published %d messages' % len(SOURCE) in player.log()

    gap_1 = median_gap_s(receiver.of('/quad/odom'))
    assert 0.015 < gap_1 < 0.025, gap_1                  # 20 ms between odometry messages
    assert on_schedule(receiver.of('/quad/odom'), rate=1.0) >= 0.8

    receiver.received.clear()
    play_and_receive(lease, receiver, tmp_path, source_bag, '--rate', 2, name='rate2')
    odom = receiver.of('/quad/odom')
    assert [d for _, d, _ in odom] == [d for t, d in expected(['/quad/odom'])]
    gap_2 = median_gap_s(odom)
    assert 0.4 < gap_2 / gap_1 < 0.6, (gap_1, gap_2)     # twice as fast
    assert on_schedule(odom, rate=2.0) >= 0.8


def test_topic_filter_start_offset_and_delay(lease, receiver, source_bag, tmp_path):
    player = play_and_receive(lease, receiver, tmp_path, source_bag,
                              '--topics', '/quad/odom', '/quad/setpoint/pose',
                              '--start-offset', 0.5, '--delay', 0.5)
    start_ns = T0_NS + 500_000_000
    assert {t for t, _, _ in receiver.received} == {'/quad/odom', '/quad/setpoint/pose'}
    for topic in ('/quad/odom', '/quad/setpoint/pose'):
        assert [d for _, d, _ in receiver.of(topic)] == \
            [d for t, d in expected([topic], start_ns)], topic
    assert len(receiver.of('/quad/setpoint/pose')) == 1     # the one at 0.25 s is skipped
    summary = summary_of(player.log())
    assert summary['topics'] == {'/quad/odom': 26, '/quad/setpoint/pose': 1}
    assert summary['elapsed_s'] >= 0.5 + 0.5                # delay + the rest of the bag


def test_loop_and_generated_clock(lease, receiver, source_bag, tmp_path):
    player = replay(lease, tmp_path, source_bag, '--loop', '--clock', 25,
                    '--topics', '/quad/mass_estimate', '/clock', '--wait-for-subscribers')
    deadline = time.monotonic() + 60.0
    while len(receiver.of('/quad/mass_estimate')) < 25 and time.monotonic() < deadline:
        receiver.executor.spin_once(timeout_sec=0.01)
    code = player.stop()
    receiver.spin_while(player.process, timeout_s=1.0)
    log = player.log()
    assert code == 0, log
    summary = summary_of(log)
    assert summary['passes'] >= 3, log                 # 11 estimates per pass
    masses = [d for _, d, _ in receiver.of('/quad/mass_estimate')]
    pass_bytes = [d for t, d in expected(['/quad/mass_estimate'])]
    assert masses[:22] == pass_bytes * 2
    # /clock is generated at 25 Hz from the playback time; the bag's 100 Hz
    # /clock is not replayed.
    assert summary['topics'] == {'/quad/mass_estimate': summary['topics']['/quad/mass_estimate']}
    clocks = receiver.of('/clock')
    stamps = [STORE.deserialize_cdr(d, 'rosgraph_msgs/msg/Clock').clock for _, d, _ in clocks]
    values = [c.sec * 1_000_000_000 + c.nanosec for c in stamps]
    assert all(T0_NS <= v <= T0_NS + DURATION_NS + 50_000_000 for v in values)
    recorded = {t for t, topic, _, _ in SOURCE if topic == '/clock'}
    assert sum(v not in recorded for v in values) > len(values) // 2   # not the bag's values
    assert 0.032 < median_gap_s(clocks) < 0.048           # 25 Hz, passes included


def test_replay_recorded_again_gives_the_same_messages(lease, source_bag, tmp_path):
    # Original (as a lockstep recording: log time = stamp) -> replay -> bag_record.
    recorded = tmp_path / 'recorded'
    recorder = start_node(lease, 'quad_sim', 'bag_record', tmp_path, args=['-o', str(recorded)])
    player = replay(lease, tmp_path, source_bag, '--wait-for-subscribers')
    try:
        assert player.process.wait(60) == 0, player.log()
    finally:
        player.stop()
        code = recorder.stop(timeout_s=30.0)
    assert code == 0, recorder.log()
    original = open_bag(source_bag)
    again = open_bag(recorded)
    for topic, info in original.topics.items():
        assert again.topics[topic].type_name == info.type_name
        assert again.topics[topic].message_count == info.message_count, topic
        (offer,) = again.topics[topic].offered_qos_profiles
        assert (offer.reliability, offer.durability) == ('reliable', 'volatile')
    first = [(m.topic, m.log_time_ns, m.data) for m in original.messages()]
    second = [(m.topic, m.log_time_ns, m.data) for m in again.messages()]
    # Same bytes, and (stamps as log times) the same log times, so the same order.
    assert sorted(second) == sorted(first)
    for topic in original.topics:
        assert [m for m in second if m[0] == topic] == [m for m in first if m[0] == topic]


def test_bags_written_by_rosbags_and_bare_mcap_files(lease, tmp_path):
    bag_dir = tmp_path / 'foreign'
    with RosbagsWriter(bag_dir, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection('/chatter', 'std_msgs/msg/String', typestore=STORE)
        payloads = [bytes(STORE.serialize_cdr(T['std_msgs/msg/String'](data=f'hello {i}'),
                                              'std_msgs/msg/String')) for i in range(10)]
        for i, data in enumerate(payloads):
            writer.write(connection, T0_NS + i * 50_000_000, data)
    chatter = Receiver(lease.domain_id, {'/chatter': String})
    try:
        for target in (bag_dir, next(bag_dir.glob('*.mcap'))):
            player = replay(lease, tmp_path, target, '--wait-for-subscribers',
                            name=f'foreign_{target.suffix or "dir"}')
            chatter.spin_while(player.process)
            assert player.stop() == 0, player.log()
            assert [d for _, d, _ in chatter.received] == payloads, target
            chatter.received.clear()
    finally:
        chatter.close()


def test_damaged_bags_and_unknown_topics_are_refused(lease, source_bag, tmp_path):
    chunked = write_source_bag(tmp_path / 'chunked', chunk_size_bytes=2048)
    mcap = next(chunked.glob('*.mcap'))
    with mcap.open('rb') as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    middle = chunks[len(chunks) // 2].chunk_start_offset + 20   # inside a chunk
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(mcap.read_bytes()[:middle])
    cut_dir = tmp_path / 'cut_dir'
    shutil.copytree(chunked, cut_dir)
    (cut_dir / mcap.name).write_bytes(cut.read_bytes())
    for target in (cut, cut_dir):
        player = replay(lease, tmp_path, target, name=f'refuse_{target.name}')
        assert player.process.wait(30) == 1
        player.stop()
        (line,) = player.log().strip().splitlines()
        assert line.startswith('bag_replay: error: ') and 'truncated' in line, line
        assert 'cut' in line
    # --recover plays what is intact: a prefix of the bag.
    player = replay(lease, tmp_path, cut, '--recover', '--rate', 10, name='recover')
    assert player.process.wait(60) == 0, player.log()
    player.stop()
    played = summary_of(player.log())['messages']
    assert 0 < played < len(SOURCE)
    assert 'recovered damaged bag file' in player.log()

    player = replay(lease, tmp_path, source_bag, '--topics', '/no/such', name='unknown')
    assert player.process.wait(30) == 1
    player.stop()
    (line,) = player.log().strip().splitlines()
    assert "topics ['/no/such'] are not in the bag" in line


# -- progress ------------------------------------------------------------------------

PROGRESS_LINE = re.compile(r'bag_replay: (\d+\.\d) / 1\.0 s of bag \((\d+) %\), '
                           r'(\d+\.\d\d)x real time, (\d+) messages, ETA \d+:\d\d$')


def test_progress_lines_and_final_line_when_stdout_is_not_a_terminal(lease, source_bag,
                                                                     tmp_path):
    # 1 s of bag at rate 0.4: 2.5 s of wall time, so two or three lines at 1 s intervals.
    player = replay(lease, tmp_path, source_bag, '--rate', 0.4, name='progress')
    assert player.process.wait(60) == 0, player.log()
    player.stop()
    lines = player.log().splitlines()
    progress = [PROGRESS_LINE.match(line) for line in lines if ' s of bag (' in line]
    assert 2 <= len(progress) <= 3 and all(progress), lines
    played = [float(m.group(1)) for m in progress]
    counts = [int(m.group(4)) for m in progress]
    assert played == sorted(played) and counts == sorted(counts) and counts[-1] < len(SOURCE)
    assert 0.3 <= played[0] <= 0.5, played                  # 1 s of wall time at rate 0.4
    assert all(0.3 <= float(m.group(3)) <= 0.45 for m in progress), lines
    (final,) = [line for line in lines if line.startswith('bag_replay: published')]
    match = re.match(r'bag_replay: published (\d+) messages, (\d+\.\d\d) s of bag in '
                     r'(\d+\.\d\d) s: ', final)
    assert match, final
    assert int(match.group(1)) == len(SOURCE) == summary_of(player.log())['messages']
    assert float(match.group(2)) == DURATION_NS * 1e-9
    assert 2.4 <= float(match.group(3)) < 10.0, final
    assert lines.index(final) > lines.index(progress[-1].string)

    quiet = replay(lease, tmp_path, source_bag, '--rate', 0.4, '--quiet', name='quiet')
    assert quiet.process.wait(60) == 0, quiet.log()
    quiet.stop()
    assert ' s of bag (' not in quiet.log()
    assert f'bag_replay: published {len(SOURCE)} messages, 1.00 s of bag in' in quiet.log()


def test_progress_on_a_terminal_is_one_bar_redrawn_in_place():
    out = io.StringIO()
    progress = Progress(out, end_ns=T0_NS + DURATION_NS, tty=True)
    assert progress.next_s == float('inf')                  # nothing before a pass starts
    progress.start(Schedule(T0_NS, start_wall_s=100.0, rate=1.0))
    assert progress.next_s == pytest.approx(100.2)           # redrawn every 0.2 s
    progress.update(100.3, T0_NS + 300_000_000, 40, 1)
    progress.update(100.6, T0_NS + 600_000_000, 80, 1)
    progress.finish()
    text = out.getvalue()
    assert text.startswith('\r') and text.endswith('\n')
    assert text.count('\r') == 2 and text.count('\n') == 1
    first, second = text[1:-1].split('\r')
    assert first == '[#######-----------------] 0.3/1.0 s  1.00x  40 msgs  ETA 0:01\x1b[K'
    assert second == '[##############----------] 0.6/1.0 s  1.00x  80 msgs  ETA 0:00\x1b[K'
