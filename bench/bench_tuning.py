#!/usr/bin/env python3
"""Benchmark of the tuning objective and of ``tune_gains`` (not a test).

1. Candidate evaluations per second, in one run, on the same candidates
   (random points of the ``config/tuning.yaml`` search box, both
   controllers, all experiments):

   * batched: ``AttitudeObjective.evaluate`` on the whole population at once
     (compiled kernels, ``quad_sim.tuning.compiled``);
   * loop (batched code, one candidate per call): the same objective called
     once per candidate;
   * loop (scalar reference): ``evaluate_scalar``, the node's controller on
     the full 6-DOF plant in Python, one candidate at a time (what a tuner
     without the compiled kernels would run).

2. Wall time of the full comparison ``tune_gains --algorithm all`` at the
   default budget and runs (both controllers), in worker processes
   (``--jobs``, default the number of CPUs), unless ``--skip-full``;
   ``--full-only`` runs just this (``make bench-tuning``, about 10-20 min),
   and ``--json F`` writes its wall time, the command and the date to F
   (``bench/results/tuning_full.json``, which ``make bench`` quotes).

Usage::

    . scripts/env.sh && python bench/bench_tuning.py [--population N] [--scalar N]
                                                     [--skip-full | --full-only]
                                                     [--jobs J] [--json F]
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# Benchmark the checkout's sources even when the workspace is not built.
_ROOT = Path(__file__).resolve().parents[1]
for _pkg in ('quad_common', 'quad_sim', 'fo_attitude_controller', 'ib_position_controller',
             'mass_estimator'):
    sys.path.insert(0, str(_ROOT / 'src' / _pkg))

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import benchlib  # noqa: E402

from quad_sim.tuning.config import load_tuning_config  # noqa: E402
from quad_sim.tuning.objective import AttitudeObjective, evaluate_scalar  # noqa: E402


def _rate(n: int, seconds: float) -> str:
    return f'{n / seconds:8.1f} /s  ({seconds:7.2f} s for {n})'


def bench_objective(controller: str, population: int, n_scalar: int) -> dict:
    """Evaluations per second of the three ways, on the same random candidates."""
    obj = AttitudeObjective(controller, load_tuning_config())
    lo, hi = obj.space.bounds.T
    x = lo + np.random.default_rng(1).random((population, lo.size)) * (hi - lo)
    obj.evaluate(x[:2])                           # imports, caches warm
    t0 = time.perf_counter()
    batched = obj.evaluate(x).cost
    t_batch = time.perf_counter() - t0
    t0 = time.perf_counter()
    looped = np.array([obj.evaluate(xi[None]).cost[0] for xi in x])
    t_loop = time.perf_counter() - t0
    t0 = time.perf_counter()
    scalar = np.array([evaluate_scalar(obj, xi).cost[0] for xi in x[:n_scalar]])
    t_scalar = time.perf_counter() - t0
    assert np.array_equal(batched, looped), 'a candidate must not depend on its batch'
    rel = np.max(np.abs(scalar - batched[:n_scalar]) / np.abs(scalar))
    print(f'\n{controller}: {obj.space.dimension} parameters, {len(obj.experiments)} '
          f'experiments x {obj.n_ticks} ticks of {obj.control_dt_s * 1e3:g} ms')
    print(f'  batched (population {population:3d})        {_rate(population, t_batch)}')
    print(f'  loop, batched code, 1 per call   {_rate(population, t_loop)}  '
          f'-> batched is {t_loop / t_batch:.1f}x')
    print(f'  loop, scalar plant + controller  {_rate(n_scalar, t_scalar)}  '
          f'-> batched is {(t_scalar / n_scalar) / (t_batch / population):.1f}x; '
          f'max rel. cost difference {rel:.1e}')
    return {'batched': population / t_batch, 'loop': population / t_loop,
            'scalar': n_scalar / t_scalar}


def bench_full(jobs: int | None) -> dict:
    """Wall time of ``tune_gains --algorithm all`` at the default budget: the figures."""
    with tempfile.TemporaryDirectory() as out:
        cmd = [sys.executable, '-m', 'quad_sim.tuning.cli', '--algorithm', 'all', '--out', out]
        if jobs:
            cmd += ['--jobs', str(jobs)]
        env = dict(os.environ)
        env['PYTHONPATH'] = os.pathsep.join(
            [p for p in sys.path if p.startswith(str(_ROOT))] + [env.get('PYTHONPATH', '')])
        print(f'\nfull comparison: {" ".join(cmd[1:])}')
        load_at_start = os.getloadavg()[0]
        t0 = time.perf_counter()
        subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
        elapsed = time.perf_counter() - t0
    print(f'  wall time {elapsed:.1f} s ({elapsed / 60:.1f} min) on {os.cpu_count()} CPUs')
    shown = ['tune_gains', *cmd[3:]]
    shown[shown.index('--out') + 1] = 'DIR'
    return {'command': ' '.join(shown), 'wall_s': elapsed, 'jobs': jobs or os.cpu_count(),
            'cpus': os.cpu_count(), 'load_average_at_start': load_at_start,
            'finished': datetime.datetime.now(datetime.timezone.utc).isoformat()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--population', type=int, default=30, help='candidates per batch')
    parser.add_argument('--scalar', type=int, default=6,
                        help='candidates for the (slow) scalar-reference loop')
    parser.add_argument('--skip-full', action='store_true',
                        help='skip the tune_gains --algorithm all timing')
    parser.add_argument('--full-only', action='store_true',
                        help='only the tune_gains --algorithm all timing')
    parser.add_argument('--jobs', type=int, default=None, help='tune_gains --jobs')
    parser.add_argument('--json', type=Path, help='write the full timing here')
    args = parser.parse_args(argv)
    if args.skip_full and args.full_only:
        parser.error('--skip-full and --full-only exclude each other')
    print(f'python {platform.python_version()}, numpy {np.__version__}, '
          f'{platform.machine()}, {os.cpu_count()} CPUs')
    if not args.full_only:
        for controller in ('fopid', 'pid'):
            bench_objective(controller, args.population, args.scalar)
    if not args.skip_full:
        full = bench_full(args.jobs)
        benchlib.write_json(args.json, full)
    return 0


if __name__ == '__main__':
    sys.exit(main())
