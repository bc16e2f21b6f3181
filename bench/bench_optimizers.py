#!/usr/bin/env python3
"""Cross-check of the tuner's optimisers on closed-form functions (not a test).

Every algorithm of ``quad_sim.tuning.optimizers`` (``de`` is scipy's
differential evolution, the baseline) minimises sphere, Rosenbrock,
Rastrigin, Ackley and Griewank in ``--dim`` dimensions (default 10), bounds
[-5, 5], at each budget of ``--budgets`` (default 5,000 and 20,000
evaluations) and each seed of ``--seeds`` (default 0-9); printed per
function and algorithm: median and best of the best values over the seeds
and how many runs reached ``SOLVED`` (1e-6).

Where the minimum sits (``--placements``):

* ``shifted``: at a random point of U(-4, 4)^d, drawn per seed from its own
  generator (the same for every algorithm), bounds [-5, 5]: the main table;
* ``centre``: at the origin, the centre of the bounds;
* ``origin_off_centre``: at the origin, the bounds moved by minus the
  ``shifted`` point (the origin is where that point was in the box);
* ``centre_off_origin``: at the ``shifted`` point, the bounds moved by it
  (the minimum at the centre of the box, away from the origin).

The last two tell a bias towards the coordinate origin from one towards the
centre of the box (they coincide in ``centre``). By default ``shifted`` and
``centre`` are run at every budget, the other two at the first.

An algorithm may be given with parameters, ``name:key=value,key=value``
(``mfpa:switch_probability=0.2``). ``--baseline FILE`` also runs the
``--baseline-algorithms`` of another version of ``optimizers.py`` (e.g.
``git show REV:src/quad_sim/quad_sim/tuning/optimizers.py > /tmp/before.py``),
labelled ``name@before``, for a before/after comparison in one table.
One process, one core.

Usage::

    . scripts/env.sh && python bench/bench_optimizers.py [--budgets 5000 20000]
        [--seeds 10] [--algorithms abc gwo ...] [--functions sphere ...]
        [--placements shifted centre ...] [--baseline FILE
        --baseline-algorithms gwo mfpa] [--json F]
"""

from __future__ import annotations

import argparse
import datetime
import hashlib
import importlib.util
import math
import sys
import time
from pathlib import Path

# Benchmark the checkout's sources even when the workspace is not built.
_ROOT = Path(__file__).resolve().parents[1]
for _pkg in ('quad_common', 'quad_sim'):
    sys.path.insert(0, str(_ROOT / 'src' / _pkg))

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
import benchlib  # noqa: E402

#: A run "solves" a function when its best value is at most this.
SOLVED = 1e-6
#: Seeds the per-seed optimum shifts (independent of the algorithms' seeds).
SHIFT_SEED = 7919
HALF_WIDTH = 5.0
SHIFT_HALF_WIDTH = 4.0


def sphere(z):
    return np.sum(z * z, axis=1)


def rosenbrock(z):
    y = z + 1.0                   # minimum 0 at z = 0
    return np.sum(100.0 * (y[:, 1:] - y[:, :-1] ** 2) ** 2 + (y[:, :-1] - 1.0) ** 2, axis=1)


def rastrigin(z):
    return 10.0 * z.shape[1] + np.sum(z * z - 10.0 * np.cos(2.0 * math.pi * z), axis=1)


def ackley(z):
    d = z.shape[1]
    return (-20.0 * np.exp(-0.2 * np.sqrt(np.sum(z * z, axis=1) / d))
            - np.exp(np.sum(np.cos(2.0 * math.pi * z), axis=1) / d) + 20.0 + math.e)


def griewank(z):
    i = np.sqrt(np.arange(1, z.shape[1] + 1))
    return 1.0 + np.sum(z * z, axis=1) / 4000.0 - np.prod(np.cos(z / i), axis=1)


FUNCTIONS = {'sphere': sphere, 'rosenbrock': rosenbrock, 'rastrigin': rastrigin,
             'ackley': ackley, 'griewank': griewank}
PLACEMENTS = ('shifted', 'centre', 'origin_off_centre', 'centre_off_origin')


def shift_of(seed: int, dim: int) -> np.ndarray:
    """The ``shifted`` placement's minimum for ``seed``, U(-4, 4)^dim."""
    return np.random.default_rng([SHIFT_SEED, seed]).uniform(-SHIFT_HALF_WIDTH,
                                                              SHIFT_HALF_WIDTH, dim)


def problem(function: str, placement: str, seed: int, dim: int):
    """(objective_batch, bounds (dim, 2)) of one run; the minimum value is 0."""
    fn = FUNCTIONS[function]
    s = shift_of(seed, dim)
    box = np.array([[-HALF_WIDTH, HALF_WIDTH]] * dim)
    if placement == 'shifted':
        return (lambda x: fn(x - s)), box
    if placement == 'centre':
        return fn, box
    if placement == 'origin_off_centre':
        return fn, box - s[:, None]
    if placement == 'centre_off_origin':
        return (lambda x: fn(x - s)), box + s[:, None]
    raise ValueError(placement)


def parse_algorithm(spec: str) -> tuple[str, dict]:
    """``'mfpa:switch_probability=0.2'`` -> ``('mfpa', {'switch_probability': 0.2})``."""
    name, _, rest = spec.partition(':')
    params = {}
    for item in filter(None, rest.split(',')):
        key, _, value = item.partition('=')
        try:
            params[key] = int(value)
        except ValueError:
            params[key] = float(value)
    return name, params


def load_optimizers(path):
    """The optimisers module: the checkout's, or the file ``path``."""
    if path is None:
        from quad_sim.tuning import optimizers
        return optimizers
    spec = importlib.util.spec_from_file_location('optimizers_baseline', path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module       # dataclasses look their module up
    spec.loader.exec_module(module)
    return module


def fmt(v: float) -> str:
    if v == 0.0:
        return '0'
    return f'{v:.2g}' if abs(v) >= 1e-3 else f'{v:.0e}'


def run_cell(modules, spec, function, placement, budget, seeds, dim) -> dict:
    spec, _, version = spec.partition('@')
    opt = modules[version or 'checkout']
    name, params = parse_algorithm(spec)
    values, walls = [], []
    for seed in seeds:
        fn, bounds = problem(function, placement, seed, dim)
        r = opt.minimize(name, fn, bounds, budget, seed, **params)
        values.append(float(r.best_f))
        walls.append(r.wall_time_s)
    v = np.array(values)
    return {'median': float(np.median(v)), 'best': float(np.min(v)),
            'worst': float(np.max(v)), 'solved': int(np.sum(v <= SOLVED)),
            'runs': len(v), 'values': values, 'wall_s': float(np.sum(walls))}


def table(title: str, results: dict, algorithms, functions) -> str:
    rows = [['function', *algorithms]]
    for f in functions:
        rows.append([f] + [f'{fmt(results[a][f]["median"])} / {fmt(results[a][f]["best"])} '
                           f'({results[a][f]["solved"]}/{results[a][f]["runs"]})'
                           for a in algorithms])
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = [title, f'median / best (runs with f <= {SOLVED:g} of runs)']
    for r in rows:
        lines.append(r[0].ljust(widths[0]) + ''.join('  ' + c.rjust(w)
                                                    for c, w in zip(r[1:], widths[1:])))
    return '\n'.join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--budgets', type=int, nargs='+', default=[5000, 20000])
    parser.add_argument('--seeds', type=int, default=10, help='seeds 0 .. N-1')
    parser.add_argument('--dim', type=int, default=10)
    parser.add_argument('--algorithms', nargs='+', default=None,
                        help='names, optionally name:key=value,... (default: all)')
    parser.add_argument('--functions', nargs='+', default=list(FUNCTIONS),
                        choices=list(FUNCTIONS))
    parser.add_argument('--placements', nargs='+', default=None, choices=PLACEMENTS,
                        help='default: shifted and centre at every budget, '
                        'the others at the first')
    parser.add_argument('--baseline', type=Path, default=None,
                        help='another optimizers.py, its runs labelled name@before')
    parser.add_argument('--baseline-algorithms', nargs='+', default=None,
                        help='algorithms run with --baseline (default: all)')
    parser.add_argument('--json', type=Path, help='write every run\'s value here')
    args = parser.parse_args(argv)
    modules = {'checkout': load_optimizers(None)}
    algorithms = args.algorithms or list(modules['checkout'].ALGORITHMS)
    if args.baseline is not None:
        modules['before'] = load_optimizers(args.baseline)
        algorithms += [f'{a}@before' for a in
                       args.baseline_algorithms or modules['before'].ALGORITHMS]
    seeds = list(range(args.seeds))
    if args.placements is None:
        plan = [(b, p) for p in ('shifted', 'centre') for b in args.budgets] + \
            [(args.budgets[0], p) for p in PLACEMENTS[2:]]
    else:
        plan = [(b, p) for b in args.budgets for p in args.placements]
    # The baseline file's git blob id: `git log --find-object=<id>` names its commits.
    blob = None if args.baseline is None else hashlib.sha1(
        b'blob %d\0' % len(data := args.baseline.read_bytes()) + data).hexdigest()
    out = {'baseline': None if args.baseline is None else str(args.baseline),
           'baseline_git_blob': blob, 'dim': args.dim,
           'bounds_half_width': HALF_WIDTH, 'shift': f'U(-{SHIFT_HALF_WIDTH:g}, '
           f'{SHIFT_HALF_WIDTH:g})^d, seeded [{SHIFT_SEED}, seed]', 'seeds': seeds,
           'solved_below': SOLVED, 'machine': benchlib.machine_facts(), 'tables': []}
    start = time.perf_counter()
    for budget, placement in plan:
        results = {a: {f: run_cell(modules, a, f, placement, budget, seeds, args.dim)
                       for f in args.functions} for a in algorithms}
        title = f'{placement}, {args.dim}-D, budget {budget}, {len(seeds)} seeds'
        print(table(title, results, algorithms, args.functions) + '\n', flush=True)
        evals = budget * len(seeds) * len(args.functions)
        speed = {a: 1e6 * sum(c['wall_s'] for c in results[a].values()) / evals
                 for a in algorithms}
        print('  us per evaluation (objective included): ' +
              ', '.join(f'{a} {v:.1f}' for a, v in speed.items()) + '\n', flush=True)
        out['tables'].append({'placement': placement, 'budget': budget,
                              'us_per_evaluation': speed, 'results': results})
    out['wall_s'] = time.perf_counter() - start
    out['finished'] = datetime.datetime.now(datetime.timezone.utc).isoformat()
    print(f'wall time {out["wall_s"]:.0f} s')
    benchlib.write_json(args.json, out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
