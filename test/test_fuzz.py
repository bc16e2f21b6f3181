"""Hostile input while a lockstep run flies; the oracle is determinism.

A lockstep run is deterministic, so if every node refuses every invalid
message, and a foreign publisher's valid copy of a stream sample never
displaces the real one, the fuzzed run's ``/quad/odom`` is byte for byte the
clean run's. The test flies ``constant_mass`` (fo_ib, Lyapunov estimator)
twice: once clean, once while a second process on the run's ROS domain
publishes seeded invalid messages (:class:`quad_sim.fuzz.HostileMessages`)
on every input topic of every node, and echoes a perturbed but valid copy
of every ``ECHO_EVERY``-th stream sample with the sample's own stamp, sent
once the simulator's clock is past that stamp (so every consumer has taken
the real sample: the copy must not displace it). It requires

- the simulator's odometry in the fuzzed bag (the bag less every message
  the fuzzer published) to equal the clean run's, byte for byte;
- every node alive to the end, with no missed deadline and no core fault;
- each node's ``rejected_messages`` to equal what the fuzzer sent it:
  every invalid message and every echoed copy, once per subscribing node
  (odometry of ticks a 100 Hz node does not compute at is skipped unread by
  it, which the count models).

``make fuzz`` runs the same test for ``QUAD_FUZZ_DURATION_S`` (150 s by
default) of simulated flight; ``QUAD_FUZZ_SEED`` picks the seed. Both print
the seed, the message counts and the rate.
"""

from __future__ import annotations

import collections
import os
import re
import time

import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock

from quad_common import topics
from quad_common.config import load_schedule, load_vehicle
from quad_common.conversions import stamp_to_ns
from quad_common.isolation import RosTestHarness
from quad_common.qos import EVENT_QOS, STREAM_QOS

from quad_sim.bag import open_bag
from quad_sim.fuzz import INPUT_TOPICS, MESSAGE_TYPES, STREAM_TOPICS, HostileMessages

from system_helpers import load_summaries, run_scenario, start_run_scenario, wait_for_file_text

SCHEDULE = load_schedule()
VEHICLE = load_vehicle()
SEED = int(os.environ.get('QUAD_FUZZ_SEED', '20261220'))
LONG_S = float(os.environ.get('QUAD_FUZZ_DURATION_S', '0'))
DURATION_S = LONG_S or 8.0
FUZZ_FROM_S = 0.1
#: Stop this much sim time before the end, so that the last messages arrive before the
#: nodes stop: a sample the transport dropped is re-sent after the next heartbeat
#: (100 ms, config/fastdds.xml), and a node descheduled on a busy machine takes its
#: backlog late, and the nodes do not drain their queues when stopped. With 0.5 s
#: (0.13 s of wall time at 3-4x real time) a run on a busy machine ended with 152 of
#: the attitude controller's 2,388 invalid messages uncounted (the file alone passed).
FUZZ_MARGIN_S = 2.0
#: Invalid messages per batch, one batch every BATCH_EVERY_TICKS of simulated time
#: (600 per simulated second): paced by the run's clock, so a seed gives the same
#: messages with the same stamps at the same ticks on any machine.
BATCH = 12
BATCH_EVERY_TICKS = 10
ECHO_EVERY = 7
SCENARIO_ARGS = ('constant_mass', '--controller', 'fo_ib', '--duration', f'{DURATION_S:g}',
                 '--no-report')
#: The 100 Hz nodes skip odometry of the ticks they do not compute at, unread.
SKIPS_UNDUE_ODOMETRY = ('position_controller', 'mass_estimator')
NODES = ('quad_sim', 'position_controller', 'attitude_controller', 'mass_estimator')


def _qos(topic):
    return STREAM_QOS if topic in STREAM_TOPICS else EVENT_QOS


#: The fuzzer's own subscriptions keep every sample even when it falls behind the
#: run (a dropped /clock would drop a batch, a dropped sample change the echoes).
KEEP_UP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20_000,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)


class Fuzzer(RosTestHarness):
    """Joins a run's domain; publishes hostile messages and valid copies, counting them."""

    def __init__(self, domain_id: int, seed: int):
        super().__init__(domain_id, 'fuzzer')
        self.hostile = HostileMessages(seed, VEHICLE, tick_ns=SCHEDULE.tick_ns)
        self.publishers = {topic: self.node.create_publisher(MESSAGE_TYPES[topic], topic,
                                                             _qos(topic))
                           for topic in INPUT_TOPICS}
        self.sim_ns = -1
        self.published = collections.Counter()        # topic -> invalid messages
        self.echoed = collections.Counter()           # topic -> valid copies
        self.expected = collections.Counter()         # node -> refusals it owes
        self.sent_bytes: dict[str, collections.Counter] = collections.defaultdict(
            collections.Counter)
        self._seen = collections.Counter()
        self._pending_echo: dict[str, tuple] = {}
        self.fuzz_until_ns = -1
        self.fuzzing = False           # sending invalid messages and copies
        self.node.create_subscription(Clock, topics.CLOCK, self._on_clock, KEEP_UP_QOS)
        for topic in STREAM_TOPICS:
            self.node.create_subscription(
                MESSAGE_TYPES[topic], topic,
                lambda data, topic=topic: self._on_stream(topic, data), KEEP_UP_QOS, raw=True)

    def _on_clock(self, msg):
        self.sim_ns = max(self.sim_ns, stamp_to_ns(msg.clock))
        if not self.fuzzing or self.sim_ns >= self.fuzz_until_ns:
            self.fuzzing = False
            self._pending_echo.clear()
            return
        if (self.sim_ns // SCHEDULE.tick_ns) % BATCH_EVERY_TICKS == 0:
            self.publish_batch(self.sim_ns)
        # A tick after a sample's own: every consumer has taken the real one.
        for topic, (stamp_ns, msg) in list(self._pending_echo.items()):
            if stamp_ns < self.sim_ns:
                del self._pending_echo[topic]
                perturb(topic, msg)
                self._send(topic, msg)
                self.echoed[topic] += 1

    def matched(self) -> bool:
        """Every subscriber of the run (and the recorder) matched each publisher."""
        return all(self.publishers[topic].get_subscription_count() >= len(nodes) + 1
                   for topic, nodes in INPUT_TOPICS.items())

    def _send(self, topic: str, msg) -> None:
        data = serialize_message(msg)
        self.publishers[topic].publish(data)
        self.sent_bytes[topic][data] += 1
        stamp_ns = stamp_to_ns(msg.header.stamp)
        every = SCHEDULE.position_every_ticks
        for node in INPUT_TOPICS[topic]:
            if (topic == topics.ODOM and node in SKIPS_UNDUE_ODOMETRY
                    and (stamp_ns // SCHEDULE.tick_ns) % every):
                continue
            self.expected[node] += 1

    def publish_batch(self, now_ns: int) -> None:
        """``BATCH`` invalid messages on topics drawn at random, near tick ``now_ns``."""
        names = list(INPUT_TOPICS)
        for _ in range(BATCH):
            topic = names[int(self.hostile.rng.integers(len(names)))]
            msg, _fields = self.hostile.message(topic, now_ns)
            self._send(topic, msg)
            self.published[topic] += 1

    def _on_stream(self, topic: str, data: bytes) -> None:
        """Keep every ECHO_EVERY-th real sample, to echo once the next tick is seen."""
        if not self.fuzzing or data in self.sent_bytes[topic] or topic in self._pending_echo:
            return
        self._seen[topic] += 1
        if self._seen[topic] % ECHO_EVERY:
            return
        msg = deserialize_message(data, MESSAGE_TYPES[topic])
        self._pending_echo[topic] = (stamp_to_ns(msg.header.stamp), msg)

    def wait_for_sim(self, time_ns: int, timeout_s: float = 120.0) -> bool:
        return self.spin_until(lambda: self.sim_ns >= time_ns, timeout_s)


def perturb(topic: str, msg) -> None:
    """Change a stream sample's numbers so that it stays valid but would change the flight."""
    if topic == topics.ODOM:
        msg.pose.pose.position.z += 0.25
    elif topic == topics.MASS_ESTIMATE:
        msg.inertia.m = 9.0 if msg.inertia.m > 17.0 else 25.0
    elif topic == topics.ATTITUDE_SETPOINT:
        msg.quaternion.x, msg.quaternion.y, msg.quaternion.z, msg.quaternion.w = (
            0.0998, 0.0, 0.0, 0.9950)                  # 0.2 rad of roll
    elif topic == topics.THRUST_SETPOINT:
        msg.vector.z = 0.5 * msg.vector.z
    elif topic == topics.POSITION_CTRL_ALTITUDE_TERMS:
        msg.vector.x += 1.0
    elif topic == topics.WRENCH_CMD:
        msg.wrench.force.z = 0.5 * msg.wrench.force.z
        msg.wrench.torque.x = 1.0


def simulator_odometry(bag_dir, injected: collections.Counter) -> list[bytes]:
    """``/quad/odom`` of a bag in order, less the messages the fuzzer published."""
    left = collections.Counter(injected)
    kept = []
    for message in open_bag(bag_dir).messages(topics=[topics.absolute(topics.ODOM)]):
        if left[message.data]:
            left[message.data] -= 1
            continue
        kept.append(message.data)
    assert not +left, f'{sum(left.values())} injected odometry messages missing from the bag'
    return kept


@pytest.fixture(scope='module')
def clean_odometry(tmp_path_factory):
    out = tmp_path_factory.mktemp('clean')
    result = run_scenario(out, *SCENARIO_ARGS, timeout_s=600.0 + 3 * DURATION_S)
    assert result.returncode == 0, f'{result.stdout}\n{result.stderr}'
    return simulator_odometry(out / 'bag', collections.Counter())


def test_fuzzed_run_flies_exactly_like_a_clean_one(tmp_path, clean_odometry):
    # --fuzzer: the start barrier counts the fuzzer besides every real peer. Without
    # it, the fuzzer's match could satisfy a node's "my input has a publisher" (or
    # the simulator's subscriber counts) before the real peer's, and tick 0's sample
    # on that half-matched link was lost: odometry differed from tick 1 in 2 of 3
    # fresh-clone runs.
    run = start_run_scenario(tmp_path, *SCENARIO_ARGS, '--fuzzer')
    fuzzer = None
    try:
        assert wait_for_file_text(tmp_path / 'run.log', 'nodes on ROS domain', 120.0), \
            (tmp_path / 'run.log').read_text()
        domain = int(re.search(r'nodes on ROS domain (\d+)',
                               (tmp_path / 'run.log').read_text()).group(1))
        fuzzer = Fuzzer(domain, SEED)
        assert fuzzer.spin_until(fuzzer.matched, 60.0), (tmp_path / 'run.log').read_text()
        assert fuzzer.wait_for_sim(int(FUZZ_FROM_S * 1e9)), (tmp_path / 'run.log').read_text()
        start_wall = time.monotonic()
        fuzzer.fuzz_until_ns = int((DURATION_S - FUZZ_MARGIN_S) * 1e9)
        fuzzer.fuzzing = True          # from here on, the clock's callback fuzzes
        while fuzzer.fuzzing and run.poll() is None:
            fuzzer.spin_for(0.1)
        fuzz_wall_s = time.monotonic() - start_wall
        code = run.wait(300)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
        if fuzzer is not None:
            fuzzer.close()
    run_log = (tmp_path / 'run.log').read_text()
    invalid, echoed = sum(fuzzer.published.values()), sum(fuzzer.echoed.values())
    print(f'fuzz seed {SEED}: {invalid} invalid messages ({dict(fuzzer.published)}) and '
          f'{echoed} valid copies ({dict(fuzzer.echoed)}) in {fuzz_wall_s:.1f} s of wall time '
          f'({(invalid + echoed) / fuzz_wall_s:.0f} messages/s), {DURATION_S:g} s simulated')
    assert code == 0, run_log[-6000:]
    assert set(fuzzer.published) == set(INPUT_TOPICS), fuzzer.published   # every topic
    assert set(fuzzer.echoed) == set(STREAM_TOPICS), fuzzer.echoed

    fuzzed = simulator_odometry(tmp_path / 'bag', fuzzer.sent_bytes[topics.ODOM])
    assert len(fuzzed) == len(clean_odometry) == round(DURATION_S / SCHEDULE.tick_period_s) + 1
    first_difference = next((k for k, (a, b) in enumerate(zip(fuzzed, clean_odometry))
                             if a != b), None)
    assert first_difference is None, \
        f'odometry differs from tick {first_difference} (t = ' \
        f'{first_difference * SCHEDULE.tick_period_s:.3f} s) on'

    counters = load_summaries(tmp_path)
    assert set(NODES) <= set(counters), (counters, run_log[-4000:])
    print('refusals (node: counted / sent):', {node: (counters[node]['rejected_messages'],
                                                      fuzzer.expected[node]) for node in NODES})
    for node in NODES:
        assert counters[node]['missed_deadlines'] == 0, (node, counters[node])
        assert counters[node].get('core_faults', 0) == 0, (node, counters[node])
        assert counters[node]['rejected_messages'] == fuzzer.expected[node], \
            (node, counters[node], fuzzer.expected[node])
    assert counters['quad_sim']['failsafe_activations'] == 0

    # Each node named the second publisher on each stream topic it reads as an input
    # (the attitude controller reads m_hat outside its inputs, for its failsafe only).
    for topic in STREAM_TOPICS:
        for node in INPUT_TOPICS[topic]:
            if (topic, node) == (topics.MASS_ESTIMATE, 'attitude_controller'):
                continue
            log = (tmp_path / 'logs' / f'{node}.log').read_text()
            assert f'2 publishers on {topics.absolute(topic)} (' in log, (node, topic)
            assert '/quad/fuzzer' in log, (node, topic)
