#!/usr/bin/env python3
"""Does the tuner's result depend on where the search bounds sit? (not a test).

The attitude tuning of ``tune_gains`` (the objective of
``config/tuning.yaml``, :class:`quad_sim.tuning.objective.AttitudeObjective`)
is run by every algorithm with the shipped bounds and with the bounds moved
so that the shipped optimum (the gains of ``config/pid.yaml`` /
``config/fo_ib.yaml``, the winners of the documented ``tune_gains`` run)
sits at another fraction of each range: a method biased towards the centre
of the box, or towards any point of it, would do better or worse when the
box moves while the problem does not.

Each dimension keeps its width ``w``; the range becomes
``[v - q w, v + (1 - q) w]`` for the shipped value ``v`` and the fraction
``q`` (``--fractions``, default 0.25 and 0.75), moved back as far as needed
to keep gains >= 0 and fractional orders in [0.001, 1.999]: where that
limit binds, the optimum sits as close to ``q`` as it allows (printed per
setting: the fractions reached). The shipped optimum is inside every
setting's bounds, so every setting has the same minimum.

Printed per setting: each algorithm's best cost per seed and the winner.
One process; the budget and seeds are small (``--budget``, default the
``search.budget`` of tuning.yaml, 800; ``--seeds``, default 1 2), so the
spread over seeds is the scale against which a difference between settings
is judged.

Usage::

    . scripts/env.sh && python bench/bench_tuning_bounds_shift.py [--controller pid]
        [--budget 800] [--seeds 1 2] [--fractions 0.25 0.75] [--algorithms ...]
        [--no-shipped] [--json F]
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import sys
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

from quad_common.config import load_vehicle  # noqa: E402

from quad_sim.tuning.config import ORDERS, load_tuning_config  # noqa: E402
from quad_sim.tuning.objective import AttitudeObjective  # noqa: E402
from quad_sim.tuning.optimizers import ALGORITHMS, minimize  # noqa: E402

#: Limits a moved range must respect: gains >= 0, fractional orders in (0, 2).
GAIN_FLOOR = 0.0
ORDER_FLOOR, ORDER_CEILING = 0.001, 1.999


def moved_bounds(names, bounds: np.ndarray, v: np.ndarray, q: float) -> np.ndarray:
    """Each range moved (width kept) so that ``v`` sits at fraction ``q``, within the limits."""
    lo, hi = bounds[:, 0], bounds[:, 1]
    w = hi - lo
    order = np.array([n.rsplit('.', 1)[1] in ORDERS for n in names])
    floor = np.where(order, ORDER_FLOOR, GAIN_FLOOR)
    ceiling = np.where(order, ORDER_CEILING, np.inf)
    new_lo = np.clip(v - q * w, floor, ceiling - w)
    return np.column_stack((new_lo, new_lo + w))


def objective_with_bounds(controller: str, config, bounds: np.ndarray) -> AttitudeObjective:
    space = config.spaces[controller]
    moved = dataclasses.replace(space, lower=tuple(bounds[:, 0].tolist()),
                                upper=tuple(bounds[:, 1].tolist()))
    return AttitudeObjective(controller,
                             dataclasses.replace(config, spaces={**config.spaces,
                                                                 controller: moved}))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--controller', default='pid', choices=('pid', 'fopid'))
    parser.add_argument('--budget', type=int, default=None)
    parser.add_argument('--seeds', type=int, nargs='+', default=[1, 2])
    parser.add_argument('--fractions', type=float, nargs='+', default=[0.25, 0.75])
    parser.add_argument('--algorithms', nargs='+', default=list(ALGORITHMS),
                        choices=list(ALGORITHMS))
    parser.add_argument('--no-shipped', action='store_true',
                        help='only the moved bounds (not the shipped ones)')
    parser.add_argument('--json', type=Path)
    args = parser.parse_args(argv)
    config = load_tuning_config(None, load_vehicle())
    budget = args.budget or config.budget
    base = AttitudeObjective(args.controller, config)
    names, bounds0 = base.space.names, base.space.bounds
    v = base.current_vector()
    shipped_cost = float(base(v[None])[0])
    settings = ([] if args.no_shipped else [('shipped bounds', bounds0)]) + \
        [(f'optimum at {q:.0%}', moved_bounds(names, bounds0, v, q)) for q in args.fractions]
    print(f'{args.controller}: {len(names)} parameters, budget {budget}, seeds {args.seeds}; '
          f'shipped gains cost {shipped_cost:.6g} rad s^2')
    out = {'controller': args.controller, 'budget': budget, 'seeds': args.seeds,
           'parameters': list(names), 'shipped_vector': v.tolist(),
           'shipped_cost': shipped_cost, 'machine': benchlib.machine_facts(), 'settings': []}
    start = time.perf_counter()
    for label, bounds in settings:
        assert np.all(bounds[:, 0] <= v) and np.all(v <= bounds[:, 1])
        objective = base if bounds is bounds0 else objective_with_bounds(args.controller,
                                                                         config, bounds)
        frac = (v - bounds[:, 0]) / (bounds[:, 1] - bounds[:, 0])
        print(f'\n{label}: optimum at fractions (median {np.median(frac):.2f}, '
              f'min {frac.min():.2f}, max {frac.max():.2f}): '
              + ' '.join(f'{f:.2f}' for f in frac))
        runs = []
        for algorithm in args.algorithms:
            costs = []
            for seed in args.seeds:
                r = minimize(algorithm, objective, bounds, budget, seed,
                             **config.algorithm_params.get(algorithm, {}))
                costs.append(r.best_f)
                runs.append({'algorithm': algorithm, 'seed': seed, 'cost': r.best_f,
                             'evaluations': r.evaluations, 'wall_s': r.wall_time_s,
                             'best_fraction': ((r.best_x - bounds[:, 0])
                                               / (bounds[:, 1] - bounds[:, 0])).tolist(),
                             'best_parameters': objective.space.parameters(r.best_x)})
            print(f'  {algorithm:5s} ' + '  '.join(f'{c:.5g}' for c in costs)
                  + f'   median {np.median(costs):.5g}', flush=True)
        win = min(runs, key=lambda r: r['cost'])
        print(f'  winner: {win["algorithm"]} seed {win["seed"]}, cost {win["cost"]:.6g} '
              f'({win["cost"] / shipped_cost:.3f} x the shipped gains)')
        out['settings'].append({'label': label, 'bounds': bounds.tolist(),
                                'optimum_fraction': frac.tolist(), 'runs': runs,
                                'winner': {k: win[k] for k in ('algorithm', 'seed', 'cost')}})
    out['wall_s'] = time.perf_counter() - start
    out['finished'] = datetime.datetime.now(datetime.timezone.utc).isoformat()
    print(f'\nwall time {out["wall_s"]:.0f} s')
    benchlib.write_json(args.json, out)
    return 0


if __name__ == '__main__':
    sys.exit(main())
