#!/usr/bin/env python3
"""The physical floor of the lockstep chain: one message's round trip between two rclpy processes.

A pinger (this process) publishes std_msgs/Float64 on ``/bench/ping`` and
waits for an echo process to send it back on ``/bench/pong`` (reliable, depth
10, a private ROS domain with localhost discovery, the EventsExecutor as in
the nodes), ``--samples`` times after ``--warmup`` round trips. Prints the
median, p99 and max in microseconds; ``--json`` prints them as one JSON line.

``--wake`` measures the machine under it all, without ROS: the round trip
of one byte through a pipe to a child process, back to back and with the
child left idle for 1 ms before each (what waking an idle process costs).

``--stream HZ`` measures instead what one message costs in CPU: an
odometry stream at HZ from this process to a reader process, each side's
CPU time (all threads) per message. It is what every delivery of a lockstep
tick costs (the deliveries per tick times this, over the cores, bounds the
ticks per second).

Usage::

    . scripts/env.sh && python bench/roundtrip.py [--samples N] [--stream HZ | --wake]
                                                  [--json]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / 'src' / 'quad_common'))


def _qos(depth: int = 10):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    return QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)


def echo() -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental import EventsExecutor
    from std_msgs.msg import Float64
    rclpy.init()
    node = rclpy.create_node('bench_echo')
    pub = node.create_publisher(Float64, '/bench/pong', _qos())
    node.create_subscription(Float64, '/bench/ping', pub.publish, _qos())
    executor = EventsExecutor()
    executor.add_node(node)
    deadline = time.monotonic() + 120.0
    try:
        while time.monotonic() < deadline and rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (ExternalShutdownException, KeyboardInterrupt):
        pass    # terminated by the pinger: the normal end
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


@contextlib.contextmanager
def _with_peer(child_args: list[str], node_name: str, **popen):
    """(this process's node, the child process) on a ROS domain of their own.

    The child is this script with ``child_args``; on leaving, the node and
    rclpy are shut down, a child still running is terminated (killed if it
    hangs) and the domain released.
    """
    import rclpy

    from quad_common.isolation import DomainLease
    lease = DomainLease()
    child = subprocess.Popen([sys.executable, __file__, *child_args], env=lease.env(), **popen)
    os.environ.update({k: v for k, v in lease.env().items()
                       if k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE')})
    rclpy.init()
    node = rclpy.create_node(node_name)
    try:
        yield node, child
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        if child.poll() is None:
            child.terminate()       # the echo ends on SIGTERM; a reader that hangs is killed
            try:
                child.wait(timeout=10)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()
        lease.release()


def ping(samples: int, warmup: int) -> dict:
    with _with_peer(['--echo'], 'bench_ping') as (node, _child):
        rtts = _ping_echo(node, samples, warmup)
    rtts.sort()
    return {'executor': 'EventsExecutor', 'samples': len(rtts),
            'median_us': rtts[len(rtts) // 2], 'p99_us': rtts[int(0.99 * (len(rtts) - 1))],
            'max_us': rtts[-1]}


def _ping_echo(node, samples: int, warmup: int) -> list[float]:
    """Round trips (us) of ``samples`` Float64 pings to the echo process, after ``warmup``."""
    from rclpy.experimental import EventsExecutor
    from std_msgs.msg import Float64
    got = []
    pub = node.create_publisher(Float64, '/bench/ping', _qos())
    node.create_subscription(Float64, '/bench/pong', lambda m: got.append(m.data), _qos())
    executor = EventsExecutor()
    executor.add_node(node)
    start = time.monotonic()
    while (pub.get_subscription_count() < 1 or node.count_publishers('/bench/pong') < 1):
        executor.spin_once(timeout_sec=0.05)
        if time.monotonic() - start > 30.0:
            raise SystemExit('roundtrip: the echo process did not appear in 30 s')
    time.sleep(0.5)
    rtts = []
    for i in range(warmup + samples):
        got.clear()
        t0 = time.perf_counter()
        pub.publish(Float64(data=float(i)))
        while not got:
            executor.spin_once(timeout_sec=1.0)
            if time.perf_counter() - t0 > 5.0:
                raise SystemExit(f'roundtrip: no echo for message {i} in 5 s')
        if i >= warmup:
            rtts.append((time.perf_counter() - t0) * 1e6)
    return rtts


def _cpu_s() -> float:
    import resource
    usage = resource.getrusage(resource.RUSAGE_SELF)     # every thread of the process
    return usage.ru_utime + usage.ru_stime


def stream_reader(count: int) -> int:
    """Child of :func:`stream`: take ``count`` odometry messages, print CPU per message."""
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.experimental import EventsExecutor
    rclpy.init()
    node = rclpy.create_node('bench_stream_reader')
    got = [0, 0.0]

    def on_message(data):
        if got[0] == 0:
            got[1] = _cpu_s()
        got[0] += 1

    node.create_subscription(Odometry, '/bench/stream', on_message, _qos(500), raw=True)
    executor = EventsExecutor()
    executor.add_node(node)
    deadline = time.monotonic() + 120.0
    while got[0] < count and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.1)      # as the nodes spin
    print(json.dumps({'messages': got[0] - 1,
                      'cpu_us_per_message': (_cpu_s() - got[1]) / max(1, got[0] - 1) * 1e6}),
          flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def stream(rate_hz: float, count: int) -> dict:
    """CPU per message of one reliable /quad/odom-sized stream at ``rate_hz`` (a tick's hop).

    The writer publishes serialized ``nav_msgs/Odometry`` at a steady rate to
    one reader process (raw subscription, EventsExecutor, as the nodes); each
    side measures the CPU time of all its threads per message. At 500 Hz
    each message finds the reader idle, as a lockstep hop does.
    """
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    with _with_peer(['--stream-reader', str(count)], 'bench_stream_writer',
                    stdout=subprocess.PIPE, text=True) as (node, child):
        pub = node.create_publisher(Odometry, '/bench/stream', _qos(500))
        data = serialize_message(Odometry())
        start = time.monotonic()
        while pub.get_subscription_count() < 1:
            time.sleep(0.05)
            if time.monotonic() - start > 30.0:
                raise SystemExit('roundtrip: the stream reader did not appear in 30 s')
        time.sleep(1.0)     # the reader's side of the match too
        period = 1.0 / rate_hz
        cpu0, t0 = _cpu_s(), time.monotonic()
        sent = 0
        while child.poll() is None and sent < count + 5 * rate_hz:
            pause = t0 + sent * period - time.monotonic()
            if pause > 0:
                time.sleep(pause)
            pub.publish(data)
            sent += 1
        writer_cpu_us = (_cpu_s() - cpu0) / sent * 1e6
        out, _ = child.communicate(timeout=30)
    reader = json.loads(out.strip().splitlines()[-1])
    return {'rate_hz': rate_hz, 'messages': reader['messages'],
            'reader_cpu_us': reader['cpu_us_per_message'], 'writer_cpu_us': writer_cpu_us}


def pipe_wake(samples: int, pause_s: float) -> dict:
    """Median round trip (us) of one byte through two pipes to a child process and back.

    No ROS: the machine's own cost of waking a process. With ``pause_s`` the
    parent busy-waits that long between round trips, so the child's CPU
    goes idle each time, as a lockstep peer does between its ticks.
    """
    to_child, from_parent = os.pipe()
    to_parent, from_child = os.pipe()
    pid = os.fork()
    if pid == 0:        # the child: echo each byte
        for _ in range(samples):
            os.read(to_child, 1)
            os.write(from_child, b'x')
        os._exit(0)
    rtts = []
    for _ in range(samples):
        t0 = time.perf_counter()
        while time.perf_counter() - t0 < pause_s:
            pass
        t1 = time.perf_counter()
        os.write(from_parent, b'x')
        os.read(to_parent, 1)
        rtts.append((time.perf_counter() - t1) * 1e6)
    os.waitpid(pid, 0)
    for fd in (to_child, from_parent, to_parent, from_child):
        os.close(fd)
    rtts.sort()
    return {'pause_ms': pause_s * 1e3, 'median_us': rtts[len(rtts) // 2],
            'p99_us': rtts[int(0.99 * (len(rtts) - 1))]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--samples', type=int, default=2000)
    parser.add_argument('--warmup', type=int, default=200)
    parser.add_argument('--json', action='store_true', help='one JSON line')
    parser.add_argument('--stream', type=float, metavar='HZ',
                        help='instead: CPU per message of an odometry stream at HZ')
    parser.add_argument('--wake', action='store_true',
                        help='instead: a pipe round trip to a child process (no ROS), '
                        'back to back and with the child idle 1 ms between round trips')
    parser.add_argument('--echo', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--stream-reader', type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.echo:
        return echo()
    if args.stream_reader:
        return stream_reader(args.stream_reader)
    if args.wake:
        result = {'back_to_back': pipe_wake(args.samples, 0.0),
                  'peer_idle_1ms': pipe_wake(args.samples, 0.001)}
        a, b = result['back_to_back'], result['peer_idle_1ms']
        print(json.dumps(result) if args.json else
              f'pipe round trip to a child process (no ROS): back to back median '
              f'{a["median_us"]:.0f} us, with the child idle 1 ms before each '
              f'{b["median_us"]:.0f} us')
        return 0
    if args.stream:
        result = stream(args.stream, args.samples)
        print(json.dumps(result) if args.json else
              f'odometry stream at {result["rate_hz"]:g} Hz, 2 rclpy processes: reader '
              f'{result["reader_cpu_us"]:.0f} us CPU per message, writer '
              f'{result["writer_cpu_us"]:.0f} us per message ({result["messages"]} messages)')
        return 0
    result = ping(args.samples, args.warmup)
    if args.json:
        print(json.dumps(result))
    else:
        print(f'Float64 round trip, 2 rclpy processes ({result["executor"]}): median '
              f'{result["median_us"]:.0f} us, p99 {result["p99_us"]:.0f} us, max '
              f'{result["max_us"]:.0f} us over {result["samples"]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
