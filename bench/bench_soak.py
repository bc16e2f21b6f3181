#!/usr/bin/env python3
"""Soak benchmark (not a test): long lockstep runs, nothing may leak or drop.

For each scenario (default ``spraying`` and ``spiral``), one ``run_scenario
NAME --duration 600`` in lockstep with every node a process and the recorder
on. Reports, per scenario:

* the resident memory (RSS) of every node process once ticking started and
  at the end of the flight (and the largest sample), MiB, and the growth;
* per topic, messages recorded in the bag and the stamps missing from the
  topic's periodic sequence (published but not recorded), next to each
  publisher's own tick count;
* missed deadlines (every node's summary).

Writes the result as JSON (``--json``) for ``bench/make_bench.py``.

Usage::

    . scripts/env.sh && python bench/bench_soak.py [--duration 600] [--scenarios spraying spiral]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import benchlib  # noqa: E402

TICK_NS = 2_000_000          # config/schedule.yaml tick_period_s (500 Hz)
PERIODIC = {                 # topic -> publishing period in ticks (config/schedule.yaml)
    '/clock': 1, '/quad/odom': 1, '/quad/rotor_speeds': 1, '/quad/wrench_cmd': 1,
    '/quad/mass_estimate': 5, '/quad/attitude_setpoint': 5, '/quad/thrust_setpoint': 5,
    '/quad/disturbance_estimate': 5, '/quad/position_controller/tracking_errors': 5,
    '/quad/position_controller/altitude_terms': 5, '/quad/true_mass': 10,
    '/quad/true_disturbance': 10}
PUBLISHER = {'/clock': 'quad_sim', '/quad/odom': 'quad_sim', '/quad/rotor_speeds': 'quad_sim',
             '/quad/wrench_cmd': 'attitude_controller', '/quad/mass_estimate': 'mass_estimator',
             '/quad/attitude_setpoint': 'position_controller',
             '/quad/thrust_setpoint': 'position_controller',
             '/quad/disturbance_estimate': 'position_controller',
             '/quad/position_controller/tracking_errors': 'position_controller',
             '/quad/position_controller/altitude_terms': 'position_controller'}


def soak(name: str, duration_s: float, root: Path) -> dict:
    run = benchlib.run_scenario(name, root / name, duration_s, sample_period_s=2.0)
    if run.returncode != 0:
        print(run.stdout[-3000:], file=sys.stderr)
        raise SystemExit(f'bench_soak: run_scenario {name} failed (exit {run.returncode})')
    audit = benchlib.stream_audit(root / name / 'bag',
                                  {t: n * TICK_NS for t, n in PERIODIC.items()})
    sim = run.summaries.get('quad_sim', {})
    last_tick_s = sim.get('sim_time_s')
    for topic, entry in audit.items():
        node = PUBLISHER.get(topic)
        if node and node in run.summaries:
            entry['publisher_ticks'] = run.summaries[node].get('ticks')
        if topic in PERIODIC:
            entry['reaches_end'] = (last_tick_s is not None
                                    and abs(entry['last_s'] - last_tick_s) < 0.0105)
    missed = {n: s.get('missed_deadlines', 0) for n, s in run.summaries.items()
              if 'missed_deadlines' in s}
    return {'scenario': name, 'duration_s': duration_s, 'wall_s': run.wall_s,
            'ticking_s': sim.get('wall_ticking_s'), 'rss_start_mib': run.rss_start_mib,
            'rss_end_mib': run.rss_end_mib, 'rss_max_mib': run.rss_max_mib,
            'topics': audit, 'missed_deadlines': missed,
            'recorder': run.summaries.get('bag_recorder', {}).get('topics', {})}


def _yes(flag) -> str:
    return '-' if flag is None else 'yes' if flag else 'NO'


def print_result(r: dict) -> None:
    print(f'\n{r["scenario"]}: {r["duration_s"]:g} s simulated in {r["wall_s"]:.0f} s wall '
          f'(ticking {r["ticking_s"]} s)')
    print(f'  {"process":<22}{"RSS start MiB":>14}{"end":>9}{"max":>9}{"growth":>9}')
    for node, start in sorted(r['rss_start_mib'].items()):
        end = r['rss_end_mib'].get(node, float('nan'))
        print(f'  {node:<22}{start:>14.1f}{end:>9.1f}{r["rss_max_mib"].get(node, 0):>9.1f}'
              f'{end - start:>+9.1f}')
    print(f'  {"topic":<44}{"recorded":>9}{"missing":>8}{"pub. ticks":>11}{"to end":>7}')
    for topic, e in r['topics'].items():
        print(f'  {topic:<44}{e["recorded"]:>9}{str(e.get("missing", "-")):>8}'
              f'{str(e.get("publisher_ticks", "-")):>11}{_yes(e.get("reaches_end")):>7}')
    print(f'  missed deadlines: {r["missed_deadlines"]}')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=600.0, help='simulated s per run')
    parser.add_argument('--scenarios', nargs='+', default=['spraying', 'spiral'])
    parser.add_argument('--json', type=Path, help='write the results here')
    args = parser.parse_args(argv)
    results = []
    with tempfile.TemporaryDirectory(prefix='quad_soak_') as tmp:
        for name in args.scenarios:
            results.append(soak(name, args.duration, Path(tmp)))
            print_result(results[-1])
    benchlib.write_json(args.json, results)
    return 0


if __name__ == '__main__':
    sys.exit(main())
