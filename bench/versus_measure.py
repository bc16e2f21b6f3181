#!/usr/bin/env python3
"""The measurement ``bench_versus.py`` runs against each install (not a test).

It uses only the API both revisions share (``OfflineRun``, ``BatchRun``,
the stages' ``step``, the node executables, ``run_scenario``), so that the
same code measures both. Run with a tree's ``scripts/env.sh`` sourced.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import benchlib  # noqa: E402   (standard library only: measures either tree)

DURATION_S = 10.0


def stage_costs(controller_set: str, estimator: str) -> dict:
    """Median us per step() of each stage in one 10 s constant_mass flight."""
    return {kind: r['median_us'] for kind, r in
            benchlib.stage_step_costs(controller_set, estimator, duration_s=DURATION_S).items()}


def engine_rates() -> dict:
    """Vehicle-steps per second of the offline engine and the batch (CPU time)."""
    from quad_common.config import load_schedule, load_vehicle
    from quad_sim.engine import OfflineRun
    try:
        from quad_sim.engine import BatchRun
    except ImportError:                  # before the engine was one package
        from quad_sim.batch.engine import BatchRun
    from quad_sim.scenario import load_scenario
    vehicle = load_vehicle()
    ticks = round(DURATION_S / load_schedule().tick_period_s)
    scenario = load_scenario('constant_mass', vehicle)

    def offline() -> OfflineRun:
        return OfflineRun(scenario, 'fo_ib', duration_s=DURATION_S, vehicle=vehicle)

    start = time.process_time()
    offline().run()
    figures = {'offline_steps_s': ticks / (time.process_time() - start)}
    for vehicles in (1, 64):
        batch = BatchRun([offline() for _ in range(vehicles)])
        batch.run()                                    # compile or cache load
        best = float('inf')
        for _ in range(3):
            start = time.process_time()
            batch.run()
            best = min(best, time.process_time() - start)
        figures[f'batch{vehicles}_steps_s'] = vehicles * ticks / best
    return figures


def help_time(package: str, executable: str) -> float:
    """Wall s of ``EXECUTABLE --help`` (best of 3)."""
    exe = shutil.which(executable) or str(
        Path(os.environ['COLCON_PREFIX_PATH'].split(os.pathsep)[0]) / package / 'lib' /
        package / executable)
    best = float('inf')
    for _ in range(3):
        start = time.monotonic()
        subprocess.run([exe, '--help'], check=True, capture_output=True, timeout=120)
        best = min(best, time.monotonic() - start)
    return best


def lockstep_run(out_dir: Path) -> dict:
    """run_scenario constant_mass --duration 10: RTF while ticking, whole wall time."""
    start = time.monotonic()
    subprocess.run(['scripts/ros2run', 'quad_sim', 'run_scenario', 'constant_mass',
                    '--duration', f'{DURATION_S:g}', '--out', str(out_dir)], check=True,
                   capture_output=True, timeout=600)
    wall_s = time.monotonic() - start
    summaries = json.loads(next(out_dir.rglob('summaries.json')).read_text())
    return {'lockstep_rtf': DURATION_S / summaries['quad_sim']['wall_ticking_s'],
            'lockstep_wall_s': wall_s}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--json', type=Path, required=True)
    parser.add_argument('--out', type=Path, required=True, help='run directory')
    args = parser.parse_args(argv)
    fo = stage_costs('fo_ib', 'lyapunov')
    kalman = stage_costs('fo_ib', 'kalman')
    pid = stage_costs('pid', 'lyapunov')
    figures = {'attitude_fo_us': fo['attitude'], 'attitude_pid_us': pid['attitude'],
               'position_ib_us': fo['position'], 'position_pid_us': pid['position'],
               'estimator_lyapunov_us': fo['estimator'],
               'estimator_kalman_us': kalman['estimator'], **engine_rates(),
               'help_quad_sim_s': help_time('quad_sim', 'quad_sim_node'),
               'help_attitude_s': help_time('fo_attitude_controller', 'attitude_controller_node'),
               'help_position_s': help_time('ib_position_controller', 'position_controller_node'),
               'help_estimator_s': help_time('mass_estimator', 'mass_estimator_node'),
               **lockstep_run(args.out)}
    args.json.write_text(json.dumps(figures))
    return 0


if __name__ == '__main__':
    sys.exit(main())
