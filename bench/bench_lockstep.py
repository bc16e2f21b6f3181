#!/usr/bin/env python3
"""Benchmark: the lockstep ROS run, its wirings compared, where the time goes (not a test).

1. Real-time factor of ``run_scenario SCENARIO`` (the recorder on, default
   rates: 500 Hz odometry and attitude, 100 Hz position and estimator),
   start-up excluded (the simulator's ticking wall time) and included (the
   whole command), for each wiring, alternated ``--repeats`` times in this
   invocation; the best of each and the ratios:

   - ``composed``: ``--compose``, every node in one process under one
     executor (:mod:`quad_sim.nodes.container`);
   - ``multi-process``: every node its own process (the default);
   - ``clock topic``: the same with ``QUAD_CLOCK_TOPIC=1``, every lockstep
     node's clock on rclpy's ``/clock`` subscription (500 deliveries a second
     to each; the wiring before their clocks followed their ticks);
   - ``single executor``: the same with ``QUAD_EXECUTOR=single``
     (SingleThreadedExecutor instead of rclpy's EventsExecutor).
2. One more multi-process run with ``QUAD_PROFILE_DIR`` set: per node, the share of its
   wall time spent waiting in the executor (``spin_once``: the wait, and the
   take and deserialization of typed messages, which rclpy does in C++; for
   the recorder, on the SingleThreadedExecutor, its wait set and its 2 ms
   batching sleep),
   publishing (serialization + DDS write), building message objects, and in
   the node's own Python code (callbacks, control math).
3. CPU per tick: each process's CPU time (``/proc``, all threads) while the
   best multi-process and composed runs ticked, per tick, and what that
   allows on this machine's cores even if the chain never waited (the CPU
   bound).
4. The physical floor: round-trip time of one message between two rclpy
   processes here, the CPU one delivery costs at 500 Hz, and, without ROS,
   what waking an idle process costs (``bench/roundtrip.py``, ``--stream
   500``, ``--wake``).

Usage::

    . scripts/env.sh && python bench/bench_lockstep.py [SCENARIO] [--duration S]
                                                       [--repeats R] [--json F]
"""

from __future__ import annotations

import argparse
import json
import os
import pstats
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import benchlib  # noqa: E402

CATEGORIES = ('waiting', 'publish', 'message objects', 'node code')


#: wiring -> (environment, run_scenario arguments)
WIRINGS = {
    'composed': ({}, ('--compose',)),
    'multi-process': ({}, ()),
    'clock topic': ({'QUAD_CLOCK_TOPIC': '1'}, ()),
    'single executor': ({'QUAD_EXECUTOR': 'single'}, ()),
}


def rtf_run(name: str, duration_s: float, wiring: str, root: Path, tag: str,
            profile_dir: Path | None = None) -> dict:
    env, args = WIRINGS[wiring]
    env = dict(env)
    if profile_dir is not None:
        env['QUAD_PROFILE_DIR'] = str(profile_dir)
    run = benchlib.run_scenario(name, root / tag, duration_s, env=env, sample_period_s=0.5,
                                extra_args=args)
    if run.returncode != 0:
        print(run.stdout[-3000:], file=sys.stderr)
        raise SystemExit(f'bench_lockstep: run_scenario failed (exit {run.returncode})')
    sim = run.summaries['quad_sim']
    missed = sum(int(s.get('missed_deadlines', 0)) for s in run.summaries.values())
    ticks_per_s = sim['ticks'] / sim['wall_ticking_s']
    return {'rtf': duration_s / sim['wall_ticking_s'], 'rtf_with_startup': duration_s / run.wall_s,
            'ticks_per_s': ticks_per_s, 'missed_deadlines': missed,
            'wall_s': run.wall_s, 'cpu_cores': run.cpu_cores,
            'cpu_ms_per_tick': {n: 1e3 * c / ticks_per_s for n, c in run.cpu_cores.items()}}


def roundtrip(*args: str) -> dict:
    """The figures of ``bench/roundtrip.py ARGS --json``, run as its own process."""
    out = subprocess.run([sys.executable, str(Path(__file__).with_name('roundtrip.py')),
                          *args, '--json'], capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def classify(profile_path: Path) -> dict:
    """Seconds per category of one node's cProfile file (own time of each function)."""
    stats = pstats.Stats(str(profile_path)).stats
    out = dict.fromkeys(CATEGORIES, 0.0)
    for (filename, _line, func), (_cc, _nc, tottime, _ct, _callers) in stats.items():
        if func.startswith(('<built-in method rclpy._rclpy_pybind11.spin',
                            '<built-in method rclpy._rclpy_pybind11.wait',
                            '<built-in method time.sleep')):
            # EventsExecutor.spin_once (C++), the SingleThreadedExecutor's wait
            # set, and the recorder's batching sleep.
            out['waiting'] += tottime
        elif func.startswith('<built-in method rclpy._rclpy_pybind11.publish'):
            out['publish'] += tottime
        elif '/msg/_' in filename or '/builtin_interfaces/' in filename:
            out['message objects'] += tottime
        else:
            out['node code'] += tottime
    out['total'] = sum(out[c] for c in CATEGORIES)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('scenario', nargs='?', default='constant_mass')
    parser.add_argument('--duration', type=float, default=10.0, help='simulated s per run')
    parser.add_argument('--repeats', type=int, default=2, help='runs per wiring')
    parser.add_argument('--json', type=Path, help='write the figures here')
    args = parser.parse_args(argv)
    result = {'scenario': args.scenario, 'duration_s': args.duration, 'runs': {}}
    with tempfile.TemporaryDirectory(prefix='quad_lockstep_') as tmp:
        root = Path(tmp)
        runs = {wiring: [] for wiring in WIRINGS}
        for i in range(args.repeats):
            for wiring in WIRINGS:
                runs[wiring].append(rtf_run(args.scenario, args.duration, wiring, root,
                                            f'{wiring.replace(" ", "_")}{i}'))
        best = {k: max(v, key=lambda r: r['rtf']) for k, v in runs.items()}
        result['runs'] = runs
        result['best'] = best
        rtf = {k: v['rtf'] for k, v in best.items()}
        # CPU per tick, all processes, mean over the wiring's runs: what a change of
        # work per tick moves, where the real-time factor also moves with the
        # machine's other load from run to run.
        cpu = result['cpu_ms_per_tick_mean'] = {
            k: sum(sum(r['cpu_ms_per_tick'].values()) for r in v) / len(v)
            for k, v in runs.items()}
        result['ratios'] = ratios = {
            'cpu_clock_topic_over_ticks': cpu['clock topic'] / cpu['multi-process'],
            'ticks_over_clock_topic': rtf['multi-process'] / rtf['clock topic'],
            'composed_over_multi_process': rtf['composed'] / rtf['multi-process'],
            'events_over_single': rtf['multi-process'] / rtf['single executor']}
        print(f'{args.scenario}, fo_ib, {args.duration:g} s simulated, recorder on, '
              f'best of {args.repeats} per wiring (alternated)')
        print(f'{"wiring":<16}{"RTF ticking":>12}{"RTF incl. start-up":>20}{"ticks/s":>9}'
              f'{"missed":>8}{"CPU ms/tick":>13}   all runs (RTF ticking; CPU ms/tick)')
        for wiring, r in best.items():
            print(f'{wiring:<16}{r["rtf"]:>12.2f}{r["rtf_with_startup"]:>20.2f}'
                  f'{r["ticks_per_s"]:>9.0f}{r["missed_deadlines"]:>8}{cpu[wiring]:>13.3f}   '
                  + ', '.join(f'{x["rtf"]:.2f}; {sum(x["cpu_ms_per_tick"].values()):.3f}'
                              for x in runs[wiring]))
        print(f'multi-process, clocks on their ticks / on /clock: '
              f'{ratios["ticks_over_clock_topic"]:.2f}x real-time factor, '
              f'{ratios["cpu_clock_topic_over_ticks"]:.2f}x less CPU per tick')
        print(f'composed / multi-process: {ratios["composed_over_multi_process"]:.2f}x')
        print(f'EventsExecutor / SingleThreadedExecutor (multi-process): '
              f'{ratios["events_over_single"]:.2f}x')

        profile_dir = root / 'profiles'
        profile_dir.mkdir()
        prof = rtf_run(args.scenario, args.duration, 'multi-process', root, 'profiled',
                       profile_dir)
        result['profiled_run'] = prof
        print(f'\nwhere the time goes (cProfile in every node, EventsExecutor; the profiler '
              f'slows the run to RTF {prof["rtf"]:.2f}):')
        print(f'{"node":<22}' + ''.join(f'{c:>21}' for c in CATEGORIES) + f'{"total s":>9}')
        shares = {}
        for path in sorted(profile_dir.glob('*.prof')):
            c = classify(path)
            shares[path.stem] = c
            print(f'{path.stem:<22}' + ''.join(f'{100 * c[k] / c["total"]:>20.0f}%'
                                               for k in CATEGORIES) + f'{c["total"]:>9.1f}')
        result['profile'] = shares

    cores = len(os.sched_getaffinity(0))
    for wiring in ('multi-process', 'composed'):
        ev = best[wiring]
        total_ms = sum(ev['cpu_ms_per_tick'].values())
        if wiring == 'composed':
            # The nodes share one interpreter: the container's own CPU is the bound.
            bound_ms, usable, what = ev['cpu_ms_per_tick']['node_container'], 1, 'the container'
        else:
            bound_ms, usable, what = total_ms, cores, 'all processes'
        result.setdefault('cpu_ms_per_tick_total', {})[wiring] = total_ms
        result.setdefault('cpu_bound_rtf', {})[wiring] = usable * 2.0 / bound_ms
        print(f'\nCPU per tick while ticking (best {wiring} run, /proc CPU time of each '
              'process, user + system, all threads):')
        for name, ms in sorted(ev['cpu_ms_per_tick'].items(), key=lambda kv: -kv[1]):
            print(f'  {name:<22}{ms:6.3f} ms/tick  ({ev["cpu_cores"][name]:.2f} cores)')
        print(f'  {"all processes":<22}{total_ms:6.3f} ms/tick; {what} on {usable} core'
              f'{"s" * (usable != 1)}: at most {usable / bound_ms * 1e3:.0f} ticks/s = RTF '
              f'{result["cpu_bound_rtf"][wiring]:.2f} even if the chain never waited')

    result['roundtrip'] = rt = roundtrip()
    print(f'\nphysical floor: Float64 round trip between two rclpy processes '
          f'({rt["executor"]}): median {rt["median_us"]:.0f} us, p99 {rt["p99_us"]:.0f} us '
          f'over {rt["samples"]} -> at most {1e6 / rt["median_us"]:.0f} ticks/s for a chain '
          f'of one round trip per tick (RTF {2000 / rt["median_us"]:.1f} at '
          f'2 ms ticks)')
    result['stream'] = st = roundtrip('--stream', '500')
    print(f'one delivery: a reliable odometry stream at 500 Hz between two rclpy processes '
          f'costs the reader {st["reader_cpu_us"]:.0f} us and the writer '
          f'{st["writer_cpu_us"]:.0f} us of CPU per message (all threads; every sample '
          f'wakes a sleeping process)')
    result['wake'] = w = roundtrip('--wake')
    print(f'under it, without ROS: a pipe round trip to a child process takes '
          f'{w["back_to_back"]["median_us"]:.0f} us back to back and '
          f'{w["peer_idle_1ms"]["median_us"]:.0f} us when the child was idle for 1 ms before '
          f'(median): waking an idle process is the expensive part here')
    benchlib.write_json(args.json, result)
    return 0


if __name__ == '__main__':
    sys.exit(main())
