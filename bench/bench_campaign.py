#!/usr/bin/env python3
"""Monte Carlo campaign throughput: flights/s on 1 and 2 local Dask workers (not a test).

Runs ``run_campaign`` (the installed executable) on the first ``--worlds``
worlds of a shipped campaign, once with ``--workers 1`` and once with
``--workers 2``, and reads each run's own timings from its
``campaign.json`` (cluster start-up apart from flying). From them:

- flights/s and the speed-up of 2 workers over 1, in this invocation;
- the CPU cost of one flight (worker-seconds per flight of the 2-worker run);
- what the shipped campaign (all its worlds) costs here, projected from
  that rate, and, if ``docs/results/campaign_<name>/campaign.json`` holds
  a measured run, its wall time;
- the projected wall time of a 100,000-flight campaign on a 32-worker
  cluster, assuming workers as fast as these cores and the parallel
  efficiency measured here for 2.

A flight is one vehicle flown: a world times a controller set.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import benchlib  # noqa: E402

ROOT = benchlib.ROOT


def fly(spec: str, worlds: int, workers: int, out: Path) -> dict:
    from quad_common.isolation import find_executable
    command = [str(find_executable('quad_sim', 'run_campaign')), spec, '--out', str(out),
               '--flights', str(worlds), '--workers', str(workers), '--quiet']
    result = subprocess.run(command, capture_output=True, text=True, stdin=subprocess.DEVNULL)
    if result.returncode != 0:
        raise SystemExit(f'bench_campaign: {" ".join(command)} failed:\n{result.stderr}')
    return json.loads((out / 'campaign.json').read_text())


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split('\n', 1)[0])
    p.add_argument('--spec', default='airdrop_robustness')
    p.add_argument('--worlds', type=int, default=48)
    p.add_argument('--json', type=Path)
    args = p.parse_args()
    runs = {}
    with tempfile.TemporaryDirectory(prefix='bench_campaign_') as tmp:
        for workers in (1, 2):
            runs[workers] = fly(args.spec, args.worlds, workers, Path(tmp) / str(workers))
    options = runs[1]['options']
    sets = len(options['controllers'])
    flights = args.worlds * sets
    rate = {w: flights / r['last_run']['flying_s'] for w, r in runs.items()}
    speedup = rate[2] / rate[1]
    cpu_per_flight = 2 / rate[2]
    from quad_sim.campaign.spec import load_campaign
    from quad_common.config import load_vehicle
    shipped = load_campaign(args.spec, load_vehicle())
    shipped_flights = shipped.flights * sets
    start_s = runs[2]['last_run']['cluster_start_s']
    projected_shipped_s = start_s + shipped_flights / rate[2]
    measured = ROOT / 'docs' / 'results' / f'campaign_{args.spec}' / 'campaign.json'
    measured_s = json.loads(measured.read_text())['last_run']['wall_s'] \
        if measured.exists() else None
    efficiency = speedup / 2.0
    big_s = 100_000 * cpu_per_flight / (32 * efficiency)
    print(f'campaign {args.spec}: {args.worlds} worlds x {sets} sets = {flights} flights of '
          f'{options["duration_s"]:g} s ({options["conditions"]} conditions, sampled), chunks '
          f'of {options["chunk_flights"]} worlds')
    print(f'{"workers":>8} {"cluster start s":>16} {"flying s":>9} {"flights/s":>10}')
    for w, r in runs.items():
        print(f'{w:>8} {r["last_run"]["cluster_start_s"]:>16.1f} '
              f'{r["last_run"]["flying_s"]:>9.1f} {rate[w]:>10.1f}')
    print(f'speed-up, 2 workers over 1 (same invocation): {speedup:.2f}x '
          f'(parallel efficiency {100 * efficiency:.0f} %)')
    print(f'cost of one flight: {cpu_per_flight * 1e3:.0f} worker-ms')
    print(f'shipped campaign ({shipped.flights} worlds, {shipped_flights} flights) here with 2 '
          f'workers: projected {projected_shipped_s:.0f} s'
          + (f'; measured {measured_s:.0f} s ({measured.relative_to(ROOT)})'
             if measured_s is not None else ''))
    print(f'100,000 flights on 32 workers (as fast as these cores, {100 * efficiency:.0f} % '
          f'efficiency): projected {big_s / 60:.1f} min')
    benchlib.write_json(args.json, {
        'spec': args.spec, 'worlds': args.worlds, 'flights': flights,
        'flights_per_s_1': rate[1], 'flights_per_s_2': rate[2], 'speedup': speedup,
        'cluster_start_s': start_s, 'cpu_ms_per_flight': cpu_per_flight * 1e3,
        'shipped_flights': shipped_flights, 'shipped_projected_s': projected_shipped_s,
        'shipped_measured_s': measured_s, 'projected_100k_32_workers_s': big_s})
    return 0


if __name__ == '__main__':
    sys.exit(main())
