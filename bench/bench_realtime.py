#!/usr/bin/env python3
"""Benchmark: realtime mode, the attitude loop's period jitter and latency (not a test).

Three ``run_scenario SCENARIO --mode realtime --duration 60`` in one
invocation (on wall-clock timers, the recorder on): every node its own
process under the normal scheduler (the baseline), then with
``--rt-priority 50`` (the simulator, controllers and estimator under
SCHED_FIFO, :mod:`quad_common.scheduling`; where that is not permitted the
nodes say so and the second run is marked "NOT APPLIED"), then
``--compose`` (every node in one process, one executor, normal scheduler).
From the bag (the attitude node stamps each ``/quad/wrench_cmd`` with the
wall time its 500 Hz timer fired; the recorder stores each message's DDS
source timestamp as ``publish_time`` and its reception as ``log_time``):

* control period jitter: |t_k - t_k-1 - 2 ms| of the wrench stamps, p50,
  p99, max; a period longer than 2 ticks is a missed deadline (a tick that
  came a whole period late), as are the nodes' own counts;
* compute latency: wrench publish time - its stamp (tick fired -> command
  sent: decode, control law, serialize, write);
* state-to-command latency: wrench publish time - publish time of the
  newest odometry sent before the tick fired (the age of the state the
  command is computed from; it includes the phase between the simulator's
  and the controller's free-running timers, 0-2 ms);
* transport: recorder reception - publish time of ``/quad/odom``.

Usage::

    . scripts/env.sh && python bench/bench_realtime.py [SCENARIO] [--duration S]
                                                       [--rt-priority P] [--json F]
"""

from __future__ import annotations

import argparse
import bisect
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import benchlib  # noqa: E402

PERIOD_NS = 2_000_000


def percentiles(values: list[float]) -> dict:
    v = sorted(values)
    if not v:
        return {'p50': float('nan'), 'p99': float('nan'), 'max': float('nan'), 'n': 0}
    return {'p50': v[len(v) // 2], 'p99': v[int(0.99 * (len(v) - 1))], 'max': v[-1],
            'n': len(v)}


def analyse(bag_dir: Path) -> dict:
    from quad_sim.bag.reader import open_bag
    bag = open_bag(bag_dir)
    wrench, odom = [], []
    for m in bag.messages(topics=['/quad/wrench_cmd', '/quad/odom']):
        if m.topic == '/quad/wrench_cmd':
            wrench.append((benchlib._stamp_ns(m.data), m.publish_time_ns, m.log_time_ns))
        else:
            odom.append((benchlib._stamp_ns(m.data), m.publish_time_ns, m.log_time_ns))
    wrench.sort()
    odom.sort()
    odom_pub = sorted(o[1] for o in odom)
    # Realtime has no start barrier and nodes stop one by one: judge the loop
    # only while the simulator was publishing and the controller commanding.
    lo = max(odom_pub[0], wrench[0][0])
    hi = min(odom_pub[-1], wrench[-1][0])
    controller_start_delay_s = (wrench[0][0] - odom_pub[0]) * 1e-9
    sim_span_nominal_s = (odom[-1][0] - odom[0][0]) * 1e-9
    sim_span_wall_s = (odom_pub[-1] - odom_pub[0]) * 1e-9
    wrench = [w for w in wrench if lo <= w[0] <= hi]
    stamps = [w[0] for w in wrench]
    periods = [b - a for a, b in zip(stamps, stamps[1:])]
    jitter_ms = [abs(p - PERIOD_NS) * 1e-6 for p in periods]
    missed = sum(1 for p in periods if p > 2 * PERIOD_NS)
    compute_ms = [(w[1] - w[0]) * 1e-6 for w in wrench]
    state_ms = []
    for stamp, pub, _ in wrench:
        i = bisect.bisect_right(odom_pub, stamp) - 1
        if i >= 0:
            state_ms.append((pub - odom_pub[i]) * 1e-6)
    transport_ms = [(o[2] - o[1]) * 1e-6 for o in odom if lo <= o[1] <= hi]
    span_s = (stamps[-1] - stamps[0]) * 1e-9 if stamps else 0.0
    return {'wrench_messages': len(wrench), 'span_s': span_s,
            'controller_start_delay_s': controller_start_delay_s,
            'simulator_realtime_factor': sim_span_nominal_s / sim_span_wall_s,
            'expected_ticks': int(round(span_s / (PERIOD_NS * 1e-9))) + 1,
            'jitter_ms': percentiles(jitter_ms), 'missed_periods': missed,
            'compute_latency_ms': percentiles(compute_ms),
            'state_to_command_ms': percentiles(state_ms),
            'odom_transport_ms': percentiles(transport_ms)}


def fly_and_analyse(scenario: str, duration_s: float, rt_priority: int,
                    compose: bool = False) -> dict:
    """One realtime run (``--rt-priority`` when > 0; ``--compose``) and its figures."""
    extra = ('--rt-priority', str(rt_priority)) if rt_priority else ()
    extra += ('--compose',) if compose else ()
    with tempfile.TemporaryDirectory(prefix='quad_realtime_') as tmp:
        run = benchlib.run_scenario(scenario, Path(tmp) / 'run', duration_s, mode='realtime',
                                    sample_period_s=1.0, extra_args=extra)
        if run.returncode != 0:
            print(run.stdout[-3000:], file=sys.stderr)
            raise SystemExit(f'bench_realtime: run_scenario failed (exit {run.returncode})')
        result = analyse(Path(tmp) / 'run' / 'bag')
        logs = ''.join(log.read_text(errors='replace')
                       for log in (Path(tmp) / 'run' / 'logs').glob('*.log'))
    result['rt_priority'] = rt_priority
    # A node that may not use SCHED_FIFO says so and runs on: the run then
    # measured the normal scheduler, and the table says it.
    result['sched_fifo'] = bool(rt_priority) and 'threads under SCHED_FIFO' in logs \
        and 'running under the normal scheduler' not in logs
    result['node_missed_deadlines'] = {n: s.get('missed_deadlines') for n, s in
                                       run.summaries.items() if 'missed_deadlines' in s}
    result['attitude_ticks'] = run.summaries.get('attitude_controller', {}).get('ticks')
    return result


def print_result(scenario: str, duration_s: float, label: str, result: dict) -> None:
    print(f'{scenario}, realtime, {duration_s:g} s, {label}: {result["wrench_messages"]} '
          f'wrench commands over {result["span_s"]:.1f} s (expected '
          f'{result["expected_ticks"]} at 500 Hz)')
    print(f'window: while the simulator published and the attitude loop commanded (the '
          f'loop started {result["controller_start_delay_s"]:.1f} s after the simulator; '
          f'the simulator\'s timer kept {result["simulator_realtime_factor"]:.2f}x real time)')
    print(f'{"":36s}{"p50 ms":>9s}{"p99 ms":>9s}{"max ms":>9s}')
    for key, name in (('jitter_ms', 'attitude period jitter |dt - 2 ms|'),
                      ('compute_latency_ms', 'tick -> command sent'),
                      ('state_to_command_ms', 'state sent -> command sent'),
                      ('odom_transport_ms', 'odometry sent -> recorder received')):
        p = result[key]
        print(f'{name:36s}{p["p50"]:9.3f}{p["p99"]:9.3f}{p["max"]:9.3f}')
    print(f'missed deadlines: {result["missed_periods"]} periods > 2 ticks; nodes: '
          f'{result["node_missed_deadlines"]}\n')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('scenario', nargs='?', default='constant_mass')
    parser.add_argument('--duration', type=float, default=60.0, help='wall/sim s per run')
    parser.add_argument('--rt-priority', type=int, default=50,
                        help='SCHED_FIFO priority of the second run (0: only the first)')
    parser.add_argument('--json', type=Path, help='write the figures here')
    args = parser.parse_args(argv)
    results = {'normal': fly_and_analyse(args.scenario, args.duration, 0)}
    print_result(args.scenario, args.duration, 'normal scheduler', results['normal'])
    if args.rt_priority:
        fifo = fly_and_analyse(args.scenario, args.duration, args.rt_priority)
        results['fifo'] = fifo
        label = (f'--rt-priority {args.rt_priority} (SCHED_FIFO)' if fifo['sched_fifo'] else
                 f'--rt-priority {args.rt_priority} NOT APPLIED (not permitted here: '
                 'normal scheduler)')
        print_result(args.scenario, args.duration, label, fifo)
        ratio = results['normal']['jitter_ms']['p99'] / fifo['jitter_ms']['p99']
        print(f'p99 jitter, normal / SCHED_FIFO: {ratio:.1f}x\n')
    results['composed'] = composed = fly_and_analyse(args.scenario, args.duration, 0,
                                                     compose=True)
    print_result(args.scenario, args.duration, 'composed (--compose: every node in one '
                 'process, one executor), normal scheduler', composed)
    print(f'p99 jitter, every node a process / composed (normal scheduler): '
          f'{results["normal"]["jitter_ms"]["p99"] / composed["jitter_ms"]["p99"]:.1f}x')
    benchlib.write_json(args.json, results)
    return 0


if __name__ == '__main__':
    sys.exit(main())
