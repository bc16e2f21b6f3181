"""Benchmark: the offline engine vs the lockstep ROS run, same scenario, one invocation.

    . scripts/env.sh && python bench/bench_system.py [SCENARIO] [--duration S]

Prints the offline engine's ticks per second and real-time factor, the
lockstep run's real-time factor with every node in its own process at the
default rates (recorder on), start-up excluded and included, and the ratio
of the two. Both are measured here, now, on this machine: the ratio is the
figure to compare across machines.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

from quad_common.config import load_schedule, load_vehicle
from quad_common.isolation import find_executable

from quad_sim.engine.offline import OfflineRun
from quad_sim.scenario import load_scenario


def bench_offline(name: str, duration_s: float, controller_set: str) -> dict:
    """Time one offline run (building the controllers excluded)."""
    vehicle = load_vehicle()
    run = OfflineRun(load_scenario(name, vehicle), controller_set, duration_s=duration_s)
    start = time.perf_counter()
    run.run()
    wall_s = time.perf_counter() - start
    ticks = round(duration_s / load_schedule().tick_period_s)
    return {'wall_s': wall_s, 'ticks_per_s': ticks / wall_s, 'rtf': duration_s / wall_s}


def bench_lockstep(name: str, duration_s: float, controller_set: str) -> dict:
    """Time one ``run_scenario`` (all nodes as processes, recorder on, no report)."""
    import subprocess
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'run'
        start = time.perf_counter()
        subprocess.run([str(find_executable('quad_sim', 'run_scenario')), name,
                        '--controller', controller_set, '--duration', str(duration_s),
                        '--out', str(out), '--no-report'], check=True,
                       stdout=subprocess.DEVNULL)
        total_s = time.perf_counter() - start
        sim = None
        for line in (out / 'logs' / 'quad_sim.log').read_text().splitlines():
            if line.startswith('QUAD_SUMMARY'):
                sim = json.loads(line.split(' ', 1)[1])
    ticking_s = sim['wall_ticking_s']
    return {'wall_s': total_s, 'ticking_s': ticking_s, 'rtf': duration_s / ticking_s,
            'rtf_with_startup': duration_s / total_s,
            'ticks_per_s': sim['ticks'] / ticking_s,
            'missed_deadlines': sim['missed_deadlines']}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('scenario', nargs='?', default='constant_mass')
    parser.add_argument('--duration', type=float, default=10.0)
    parser.add_argument('--controller', default='fo_ib', choices=('fo_ib', 'pid'))
    args = parser.parse_args()
    offline = bench_offline(args.scenario, args.duration, args.controller)
    lockstep = bench_lockstep(args.scenario, args.duration, args.controller)
    print(f'scenario {args.scenario}, {args.controller}, {args.duration:g} s simulated '
          f'(500 Hz ticks)')
    print(f'{"":28s} {"ticks/s":>10s} {"real-time factor":>17s}')
    print(f'{"offline engine":28s} {offline["ticks_per_s"]:10.0f} {offline["rtf"]:17.2f}')
    print(f'{"lockstep ROS, ticking":28s} {lockstep["ticks_per_s"]:10.0f} {lockstep["rtf"]:17.2f}')
    print(f'{"lockstep ROS, with start-up":28s} {"":10s} {lockstep["rtf_with_startup"]:17.2f}')
    print(f'offline / lockstep: {offline["ticks_per_s"] / lockstep["ticks_per_s"]:.1f}x; '
          f'missed deadlines in the ROS run: {lockstep["missed_deadlines"]}')


if __name__ == '__main__':
    main()
