#!/usr/bin/env python3
"""Benchmark: microseconds per update of each controller stage in closed loop (not a test).

Complements ``bench_attitude.py`` (the attitude cascades alone, per
fractional method, on synthetic inputs): here each stage is timed on the
inputs it really gets, those of one offline-engine flight of
``constant_mass`` (10 s), stepped as its node steps it
(:func:`benchlib.stage_step_costs`): the attitude stage (500 Hz), the
position stage (100 Hz) and the mass estimator (100 Hz; Lyapunov law
Eq. 34 and the hover-thrust Kalman filter) of the ``fo_ib`` set, and the
attitude and position stages of the ``pid`` set. ``step()`` of each stage
is wrapped by a ``perf_counter`` pair; the figure is the median over its
calls (the stage's decode-free work: what the node does between decoding
and publishing, the compiled kernel and the call into it). Ratios are
against the PID stage of the same kind.

Usage::

    . scripts/env.sh && python bench/bench_controllers.py [--json F]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import benchlib  # noqa: E402


def time_set(controller_set: str, estimator: str = 'lyapunov') -> dict:
    return {kind: r for kind, r in benchlib.stage_step_costs(controller_set, estimator).items()
            if r['calls']}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--json', type=Path, help='write the figures here')
    args = parser.parse_args(argv)
    results = {'fo_ib (Lyapunov)': time_set('fo_ib', 'lyapunov'),
               'fo_ib (Kalman)': time_set('fo_ib', 'kalman'),
               'pid': time_set('pid')}
    pid = results['pid']
    rows = [('attitude stage: FOPI/FOPD cascade (Oustaloup)', results['fo_ib (Lyapunov)'],
             'attitude'),
            ('attitude stage: cascade PID', pid, 'attitude'),
            ('position stage: integral backstepping', results['fo_ib (Lyapunov)'], 'position'),
            ('position stage: PID', pid, 'position'),
            ('mass estimator: Lyapunov law (Eq. 34)', results['fo_ib (Lyapunov)'], 'estimator'),
            ('mass estimator: hover-thrust Kalman', results['fo_ib (Kalman)'], 'estimator')]
    print(f'{"stage (in closed loop, constant_mass 10 s)":<48}{"us/update":>10}{"x PID":>7}'
          f'{"calls":>7}')
    table = []
    for label, res, key in rows:
        r = res[key]
        base = pid.get(key)
        ratio = r['median_us'] / base['median_us'] if base else None
        table.append({'stage': label, 'median_us': r['median_us'], 'x_pid': ratio,
                      'calls': r['calls']})
        print(f'{label:<48}{r["median_us"]:>10.1f}'
              f'{(f"{ratio:.2f}" if ratio else "-"):>7}{r["calls"]:>7}')
    benchlib.write_json(args.json, table)
    return 0


if __name__ == '__main__':
    sys.exit(main())
