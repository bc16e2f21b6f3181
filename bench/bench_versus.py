#!/usr/bin/env python3
"""Benchmark: this tree against an earlier revision, side by side in one invocation (not a test).

The revision (``--baseline``, default :data:`BASELINE_REV`: the last commit
whose nodes and offline engine ran the Python copies of the per-tick math)
is exported with ``git archive`` into ``.bench-baseline/REV/`` and built
there with colcon once (kept for the next invocation). Then the same
measurement (:mod:`versus_measure`, this tree's copy) runs in a clean
environment once against each install, alternately, ``--repeats`` times,
best kept:

* each controller stage's microseconds per ``step()`` in closed loop
  (``constant_mass``, 10 s on the offline engine);
* the offline engine: one vehicle's ``OfflineRun.run()`` and the compiled
  batch (``BatchRun``) for 1 and 64 vehicles, in vehicle-steps per second;
* start-up: the wall time of each node executable's ``--help`` (interpreter,
  imports, the node and its stage built from its defaults: what a node pays
  before it joins the graph);
* a lockstep ROS run, ``run_scenario constant_mass --duration 10``: the real-time
  factor while ticking and the whole command's wall time.

Usage::

    . scripts/env.sh && python bench/bench_versus.py [--baseline REV] [--repeats R] [--json F]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import benchlib  # noqa: E402

ROOT = benchlib.ROOT
#: The last commit with the Python per-tick cores beside the numba mirrors.
BASELINE_REV = '8086071'
CACHE = ROOT / '.bench-baseline'
MEASURE = Path(__file__).resolve().parent / 'versus_measure.py'
COLCON_BUILD = ('colcon --log-base log build --base-paths src --build-base build '
                '--install-base install --event-handlers console_cohesion- console_stderr- '
                'summary+ status-')


def clean_env() -> dict:
    """An environment with none of this shell's workspace paths: each tree sources its own."""
    keep = ('HOME', 'USER', 'LANG', 'TERM', 'TMPDIR', 'ROS_DOMAIN_ID')
    env = {k: os.environ[k] for k in keep if k in os.environ}
    env['PATH'] = '/usr/local/bin:/usr/bin:/bin'
    return env


def in_tree(tree: Path, command: str, **kwargs) -> subprocess.CompletedProcess:
    """``command`` in bash with ``tree``'s scripts/env.sh sourced."""
    return subprocess.run(['bash', '-c', f'. scripts/env.sh && {command}'], cwd=tree,
                          env=clean_env(), text=True, capture_output=True, **kwargs)


def baseline_tree(rev: str) -> Path:
    """``rev`` exported and built under ``.bench-baseline/`` (reused when already built)."""
    sha = subprocess.run(['git', 'rev-parse', '--short=12', f'{rev}^{{commit}}'], cwd=ROOT,
                         check=True, capture_output=True, text=True).stdout.strip()
    tree = CACHE / sha
    if (tree / 'install' / '.built').exists():
        return tree
    tree.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(['git', 'archive', sha], cwd=ROOT, check=True,
                             capture_output=True).stdout
    subprocess.run(['tar', '-x', '-C', str(tree)], input=archive, check=True)
    if not (tree / '.venv').exists():
        (tree / '.venv').symlink_to(ROOT / '.venv')     # the same pinned wheels
    print(f'building {rev} ({sha}) in {tree.relative_to(ROOT)}/ ...', flush=True)
    built = in_tree(tree, COLCON_BUILD)
    if built.returncode != 0:
        raise SystemExit(f'bench_versus: colcon build of {rev} failed:\n{built.stdout[-3000:]}')
    (tree / 'install' / '.built').touch()
    return tree


def measure(tree: Path, repeat: int) -> dict:
    with tempfile.TemporaryDirectory(prefix='quad_versus_') as tmp:
        out = Path(tmp) / 'figures.json'
        done = in_tree(tree, f'python {MEASURE} --json {out} --out {tmp}/run', timeout=1800)
        if done.returncode != 0:
            raise SystemExit(f'bench_versus: measuring {tree} (repeat {repeat}) failed:\n'
                             f'{done.stdout[-2000:]}\n{done.stderr[-3000:]}')
        return json.loads(out.read_text())


#: Per figure: its label, unit and whether more is better (for "best of").
FIGURES = (
    ('attitude_fo_us', 'attitude stage, FOPI/FOPD (Oustaloup), us/update', False),
    ('attitude_pid_us', 'attitude stage, cascade PID, us/update', False),
    ('position_ib_us', 'position stage, integral backstepping, us/update', False),
    ('position_pid_us', 'position stage, PID, us/update', False),
    ('estimator_lyapunov_us', 'mass estimator, Lyapunov law, us/update', False),
    ('estimator_kalman_us', 'mass estimator, Kalman filter, us/update', False),
    ('offline_steps_s', 'OfflineRun.run(), 1 vehicle, vehicle-steps/s', True),
    ('batch1_steps_s', 'BatchRun, 1 vehicle, vehicle-steps/s', True),
    ('batch64_steps_s', 'BatchRun, 64 vehicles, vehicle-steps/s', True),
    ('help_quad_sim_s', 'start-up: quad_sim_node --help, s', False),
    ('help_attitude_s', 'start-up: attitude_controller_node --help, s', False),
    ('help_position_s', 'start-up: position_controller_node --help, s', False),
    ('help_estimator_s', 'start-up: mass_estimator_node --help, s', False),
    ('lockstep_rtf', 'lockstep run, real-time factor while ticking', True),
    ('lockstep_wall_s', 'lockstep run of 10 s, whole command, wall s', False),
)


def show(value) -> str:
    return '-' if value is None else (f'{value:,.0f}' if value >= 1000 else f'{value:.3g}')


def best(runs: list[dict]) -> dict:
    out = {}
    for key, _, more_is_better in FIGURES:
        values = [r[key] for r in runs if r.get(key) is not None]
        out[key] = (max if more_is_better else min)(values) if values else None
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--baseline', default=BASELINE_REV, help='git revision to compare with')
    parser.add_argument('--repeats', type=int, default=2, help='measurements per tree')
    parser.add_argument('--json', type=Path, help='write the figures here')
    args = parser.parse_args(argv)
    old_tree = baseline_tree(args.baseline)
    runs: dict[str, list] = {'baseline': [], 'this tree': []}
    for repeat in range(args.repeats):
        runs['baseline'].append(measure(old_tree, repeat))
        runs['this tree'].append(measure(ROOT, repeat))
    old, new = best(runs['baseline']), best(runs['this tree'])
    this = subprocess.run(['git', 'describe', '--always', '--dirty'], cwd=ROOT,
                          capture_output=True, text=True).stdout.strip()
    print(f'best of {args.repeats} per tree; baseline {args.baseline}, this tree {this}')
    print(f'{"figure":<56}{"baseline":>12}{"this tree":>12}{"new/old":>9}')
    table = []
    for key, label, _ in FIGURES:
        a, b = old[key], new[key]
        ratio = b / a if a and b is not None else None
        table.append({'figure': key, 'label': label, 'baseline': a, 'this_tree': b,
                      'ratio': ratio})
        print(f'{label:<56}{show(a):>12}{show(b):>12}'
              f'{"-" if ratio is None else f"{ratio:.2f}":>9}')
    benchlib.write_json(args.json, {'baseline': args.baseline, 'rows': table})
    return 0


if __name__ == '__main__':
    sys.exit(main())
