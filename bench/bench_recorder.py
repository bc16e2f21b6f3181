#!/usr/bin/env python3
"""Benchmark: how many messages per second ``bag_record`` sustains without loss (not a test).

A publisher process (this one) sends the contract's topics with their own
message types at ``scale`` times the contract rates (x1: /clock, odometry,
rotor speeds and the wrench command at 500 Hz; the six 100 Hz controller
outputs; the two 50 Hz ground-truth topics: 2,700 messages/s) for
``--seconds`` wall seconds, pre-serialized (``publish(bytes)``, as the
simulator publishes odometry), to a ``bag_record --mode realtime`` process
on a private domain with the orchestrator's settings. Then it waits until
the recorder acknowledged every sample, stops it, and compares, per topic,
messages published with messages recorded (the recorder's summary, and the
bag). Reports messages/s offered, recorded, lost, and the recorder's CPU
(its own ``process_time``: share of one core).

Usage::

    . scripts/env.sh && python bench/bench_recorder.py [--scales 1 2 4 8] [--seconds S]
                                                       [--json F]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import benchlib  # noqa: E402

# topic -> rate Hz at scale 1 (docs/design.md section 3, config/schedule.yaml).
RATES_HZ = {'/clock': 500, '/quad/odom': 500, '/quad/rotor_speeds': 500,
            '/quad/wrench_cmd': 500, '/quad/mass_estimate': 100,
            '/quad/disturbance_estimate': 100, '/quad/attitude_setpoint': 100,
            '/quad/thrust_setpoint': 100, '/quad/position_controller/tracking_errors': 100,
            '/quad/position_controller/altitude_terms': 100, '/quad/true_mass': 50,
            '/quad/true_disturbance': 50}


def _messages(time_ns: int) -> dict:
    """One message of each topic, serialized, stamped ``time_ns``."""
    from rclpy.serialization import serialize_message

    from quad_common import conversions as c
    from quad_common.cdr import encode_odometry
    v3 = (0.1, 0.2, 0.3)
    typed = {
        '/clock': c.clock_msg(time_ns),
        '/quad/rotor_speeds': c.rotor_speeds_msg(time_ns, (600.0, 601.0, 602.0, 603.0)),
        '/quad/wrench_cmd': c.wrench_command_msg(time_ns, (245.0, 0.01, -0.02, 0.003)),
        '/quad/mass_estimate': c.inertia_msg(time_ns, 'base_link', 25.0),
        '/quad/disturbance_estimate': c.vector3_msg(time_ns, 'world', v3),
        '/quad/attitude_setpoint': c.quaternion_msg(time_ns, 'world', (0.0, 0.0, 0.0, 1.0)),
        '/quad/thrust_setpoint': c.vector3_msg(time_ns, 'base_link', (0.0, 0.0, 245.0)),
        '/quad/position_controller/tracking_errors': c.vector3_msg(time_ns, 'world', v3),
        '/quad/position_controller/altitude_terms': c.vector3_msg(time_ns, 'world', v3),
        '/quad/true_mass': c.inertia_msg(time_ns, 'base_link', 25.0),
        '/quad/true_disturbance': c.wrench_msg(time_ns, 'world', v3, (0.0, 0.0, 0.0)),
    }
    out = {k: (type(m), serialize_message(m)) for k, m in typed.items()}
    from nav_msgs.msg import Odometry
    out['/quad/odom'] = (Odometry, encode_odometry(time_ns, 'world', 'base_link', v3,
                                                   (0.0, 0.0, 0.0, 1.0), v3, v3))
    return out


def offer(scale: float, seconds: float, root: Path) -> dict:
    import rclpy
    from rclpy.duration import Duration

    from quad_common.isolation import DomainLease, start_node
    from quad_common.qos import CLOCK_QOS, STREAM_QOS
    lease = DomainLease()
    bag_dir = root / f'x{scale:g}' / 'bag'
    log_dir = bag_dir.parent
    log_dir.mkdir(parents=True)
    recorder = start_node(lease, 'quad_sim', 'bag_record', log_dir,
                          params={'use_sim_time': False},
                          args=['-o', str(bag_dir), '--mode', 'realtime'], name='bag_recorder')
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=lease.domain_id)
    node = rclpy.create_node('bench_recorder_publisher', context=context)
    try:
        messages = _messages(1)
        pubs = {t: node.create_publisher(cls, t, CLOCK_QOS if t == '/clock' else STREAM_QOS)
                for t, (cls, _) in messages.items()}
        deadline = time.monotonic() + 60.0
        while any(p.get_subscription_count() < 1 for p in pubs.values()):
            if time.monotonic() > deadline or recorder.process.poll() is not None:
                raise SystemExit(f'bench_recorder: the recorder did not subscribe:\n'
                                 f'{recorder.log()[-2000:]}')
            time.sleep(0.05)
        time.sleep(1.0)                 # the recorder declares its topics
        published = dict.fromkeys(pubs, 0)
        period = {t: 1.0 / (RATES_HZ[t] * scale) for t in pubs}
        start = time.monotonic()
        due = dict.fromkeys(pubs, start)
        cpu0 = benchlib.cpu_s(recorder.process.pid)
        end = start + seconds
        lag_max = 0.0
        while True:
            now = time.monotonic()
            if now >= end:
                break
            for topic, when in due.items():
                while when <= now and when < end:
                    pubs[topic].publish(messages[topic][1])
                    published[topic] += 1
                    when += period[topic]
                lag_max = max(lag_max, now - when)
                due[topic] = when
            time.sleep(0.0005)
        offered_s = time.monotonic() - start
        for p in pubs.values():
            p.wait_for_all_acked(Duration(seconds=20))
        cpu1 = benchlib.cpu_s(recorder.process.pid)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
    recorder.stop(timeout_s=30.0)
    lease.release()
    summary = {}
    for line in recorder.log().splitlines():
        if line.startswith('QUAD_SUMMARY '):
            summary = json.loads(line.split(' ', 1)[1])
    recorded = summary.get('topics', {})
    audit = benchlib.stream_audit(bag_dir, {})
    total_pub = sum(published.values())
    total_rec = sum(int(recorded.get(t, 0)) for t in published)
    in_bag = sum(audit.get(t, {}).get('recorded', 0) for t in published)
    return {'scale': scale, 'seconds': offered_s, 'published': total_pub,
            'recorded': total_rec, 'in_bag': in_bag, 'lost': total_pub - total_rec,
            'offered_per_s': total_pub / offered_s, 'recorded_per_s': total_rec / offered_s,
            'recorder_cpu_share': (cpu1 - cpu0) / offered_s if cpu0 is not None else None,
            'per_topic': {t: [published[t], int(recorded.get(t, 0))] for t in published}}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--scales', type=float, nargs='+', default=[1, 2, 4, 8])
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--json', type=Path, help='write the figures here')
    args = parser.parse_args(argv)
    results = []
    with tempfile.TemporaryDirectory(prefix='quad_recorder_') as tmp:
        print(f'{"rate":>6}{"offered msg/s":>15}{"recorded msg/s":>16}{"published":>11}'
              f'{"recorded":>10}{"in bag":>10}{"lost":>9}{"recorder CPU":>14}')
        for scale in args.scales:
            r = offer(scale, args.seconds, Path(tmp))
            results.append(r)
            cpu = f'{100 * r["recorder_cpu_share"]:.0f}% core' if r['recorder_cpu_share'] \
                is not None else '-'
            print(f'{"x" + format(scale, "g"):>6}{r["offered_per_s"]:>15.0f}'
                  f'{r["recorded_per_s"]:>16.0f}{r["published"]:>11}{r["recorded"]:>10}'
                  f'{r["in_bag"]:>10}{r["lost"]:>9}{cpu:>14}')
    benchlib.write_json(args.json, results)
    return 0


if __name__ == '__main__':
    sys.exit(main())
