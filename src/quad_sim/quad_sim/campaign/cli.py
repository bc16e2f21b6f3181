"""``run_campaign``: a Monte Carlo campaign on a Dask cluster, or on this machine.

``run_campaign SPEC --out DIR [--flights N] [--seed S] [--chunk-flights C]
[--scheduler ADDRESS | --workers N] [--resume] [--quiet]``

The campaign's worlds are cut into chunks of ``chunk_flights``; each chunk
is one Dask task (:func:`quad_sim.campaign.flights.fly_chunk`) and, once
its result is back, one Parquet file ``DIR/chunks/chunk-NNNNN.parquet``
(written to a temporary name, then renamed: a file there is whole). A
world's draws depend on (seed, index) only, so the rows do not depend on
the chunk size, the number of workers or the order the chunks finish in.

- ``--scheduler tcp://HOST:PORT`` submits to a running cluster
  (``dask scheduler``, ``dask worker tcp://HOST:PORT``); every worker must
  run this project at the same commit (the client refuses a chunk flown
  with other vehicle, schedule or gain files: :func:`config_fingerprint`).
- Without it, a ``LocalCluster`` of ``--workers`` processes (default: one
  per core), one thread each.
- A worker that dies mid-task: the scheduler gives its task to another
  worker; the chunk is written once, when its result arrives.
- Ctrl-C: every finished chunk stays on disk; ``--resume`` flies only the
  chunks that are missing (the spec and options must be the ones of the
  first run: ``DIR/campaign.json``).

Then ``DIR/results.parquet`` (one row per world and controller set),
``DIR/summary.csv``, ``DIR/summary.md`` (printed) and ``DIR/figures/``.
Exit status: 0 done, 1 a chunk failed, 2 a bad spec or option, 130 interrupted.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import time
from pathlib import Path
from typing import Optional

from quad_common.config import ConfigError, config_dir, load_vehicle
from quad_common.interrupts import DeferredInterrupt

from quad_sim.campaign.spec import CampaignSpec, load_campaign, spec_summary

CHUNK_PATTERN = 'chunk-{:05d}.parquet'


def chunks_of(spec: CampaignSpec) -> list[list[int]]:
    """The world indices of each chunk, in order."""
    n, size = spec.flights, spec.chunk_flights
    return [list(range(start, min(start + size, n))) for start in range(0, n, size)]


def config_fingerprint(spec: CampaignSpec) -> str:
    """SHA-256 of the files a worker reads to fly: vehicle, schedule, each set's gains.

    The scenario and conditions are shipped with each task (already loaded),
    so they need not match on the workers.
    """
    from quad_sim.analysis.ablation import BY_NAME
    names = ['vehicle.yaml', 'schedule.yaml',
             *sorted({f'{BY_NAME[c].base_set}.yaml' for c in spec.controllers} | {'fo_ib.yaml'})]
    digest = hashlib.sha256()
    for name in names:
        digest.update(name.encode())
        digest.update((config_dir() / name).read_bytes())
    return digest.hexdigest()


def fly_task(spec: CampaignSpec, scenario, conditions, indices: list[int]) -> tuple[str, list]:
    """One Dask task: the worker's fingerprint and the chunk's rows."""
    from quad_sim.campaign.flights import fly_chunk
    return config_fingerprint(spec), fly_chunk(spec, scenario, conditions, indices)


class Progress:
    """``worlds 120/1000 (240 flights), 8.1 flights/s, ETA 1:48`` on stderr."""

    def __init__(self, worlds_total: int, per_world: int, done: int, quiet: bool):
        self.total, self.per_world, self.quiet = worlds_total, per_world, quiet
        self.done = self.start_done = done
        self.start = time.monotonic()

    def advance(self, worlds: int) -> None:
        self.done += worlds
        if self.quiet:
            return
        elapsed = time.monotonic() - self.start
        rate = (self.done - self.start_done) * self.per_world / elapsed if elapsed > 0 else 0.0
        left = (self.total - self.done) * self.per_world
        eta = f'{int(left / rate) // 60}:{int(left / rate) % 60:02d}' if rate > 0 else '?'
        print(f'\rworlds {self.done}/{self.total} ({self.done * self.per_world} flights), '
              f'{rate:.1f} flights/s, ETA {eta}   ', end='', file=sys.stderr, flush=True)

    def close(self) -> None:
        if not self.quiet:
            print(file=sys.stderr)


def _write_chunk(path: Path, rows: list) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq
    temporary = path.with_suffix('.partial')
    pq.write_table(pa.Table.from_pylist(rows), temporary)
    os.replace(temporary, path)      # a chunk file is whole or absent


def _client(args):
    """A Dask client of ``--scheduler``, or of a LocalCluster of ``--workers``."""
    from distributed import Client, LocalCluster
    if args.scheduler:
        return Client(args.scheduler, timeout='30s'), None
    cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True,
                           dashboard_address=None)
    return Client(cluster), cluster


def fly_campaign(spec: CampaignSpec, out: Path, args, timings: dict) -> int:
    """Fly every missing chunk of ``spec`` into ``out/chunks``; the exit status.

    ``timings`` gets ``workers``, ``cluster_start_s`` (until the client is
    connected to its workers), ``flying_s`` (first submission to the last
    chunk written) and ``flown_worlds``.
    """
    from distributed import as_completed

    from quad_sim.conditions import load_conditions
    from quad_sim.scenario import load_scenario

    chunk_dir = out / 'chunks'
    chunk_dir.mkdir(parents=True, exist_ok=True)
    chunks = chunks_of(spec)
    missing = [j for j in range(len(chunks))
               if not (chunk_dir / CHUNK_PATTERN.format(j)).exists()]
    fingerprint = config_fingerprint(spec)
    scenario = load_scenario(spec.scenario, load_vehicle())
    conditions = load_conditions(spec.conditions)
    done_worlds = sum(len(chunks[j]) for j in range(len(chunks)) if j not in set(missing))
    progress = Progress(spec.flights, len(spec.controllers), done_worlds, args.quiet)
    if not missing:
        return 0
    started = time.perf_counter()
    client, cluster = _client(args)
    workers = len(client.scheduler_info()['workers'])
    timings.update(workers=workers, cluster_start_s=round(time.perf_counter() - started, 2),
                   flown_worlds=0)
    started = time.perf_counter()
    if not args.quiet:
        print(f'run_campaign: {len(missing)} of {len(chunks)} chunks to fly '
              f'({sum(len(chunks[j]) for j in missing)} worlds x {len(spec.controllers)} '
              f'sets) on {workers} worker(s) of {client.scheduler.address}', file=sys.stderr)
    futures = {}
    # Ctrl-C is recorded and acted on between results: raised inside the client's
    # waits it can be swallowed there, and the campaign flew on to its end.
    interrupt = DeferredInterrupt().arm()
    try:
        for j in missing:
            future = client.submit(fly_task, spec, scenario, conditions, chunks[j],
                                   key=f'campaign-{spec.name}-{spec.seed}-{j}', pure=False,
                                   retries=2)
            futures[future] = j
        for future in _results(as_completed(list(futures)), interrupt):
            j = futures[future]
            if future.status != 'finished':
                print(f'\nrun_campaign: chunk {j} failed: {future.exception()}',
                      file=sys.stderr)
                return 1
            theirs, rows = future.result()
            if theirs != fingerprint:
                print(f'\nrun_campaign: chunk {j} was flown with other config files '
                      '(vehicle, schedule or gains differ on a worker; run the same '
                      'commit everywhere)', file=sys.stderr)
                return 1
            _write_chunk(chunk_dir / CHUNK_PATTERN.format(j), rows)
            progress.advance(len(chunks[j]))
            timings['flown_worlds'] += len(chunks[j])
            timings['flying_s'] = round(time.perf_counter() - started, 2)
    except KeyboardInterrupt:
        progress.close()
        left = sum(not (chunk_dir / CHUNK_PATTERN.format(j)).exists() for j in missing)
        print(f'run_campaign: interrupted; {len(chunks) - left} of {len(chunks)} chunks are '
              f'in {chunk_dir}; the same command with --resume flies the other {left}',
              file=sys.stderr)
        return 130
    finally:
        interrupt.disarm()
        for future in futures:
            future.cancel()
        client.close()
        if cluster is not None:
            cluster.close()
    progress.close()
    return 0


def _results(completed, interrupt: DeferredInterrupt):
    """The futures of ``completed`` (a distributed ``as_completed``) as they finish;
    KeyboardInterrupt between them once a signal was recorded."""
    while not completed.is_empty():
        interrupt.check()
        batch = completed.next_batch(block=False)
        if not batch:
            time.sleep(0.02)
        yield from batch


def _options(spec: CampaignSpec) -> dict:
    """What a resumed campaign must share with its first run."""
    return {**spec_summary(spec), 'fingerprint': config_fingerprint(spec)}


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='run_campaign', description='Fly a Monte Carlo campaign: every sampled world '
        'with every controller set of the spec, on a Dask cluster or this machine.')
    p.add_argument('spec', help='a campaign of config/campaigns/ (e.g. airdrop_robustness; '
                   'docs/campaigns.md lists them) or a spec file')
    p.add_argument('--out', required=True, help='output directory')
    p.add_argument('--flights', type=int, help='worlds to sample (default: the spec\'s)')
    p.add_argument('--seed', type=int, help='campaign seed (default: the spec\'s)')
    p.add_argument('--chunk-flights', type=int, help='worlds per task (default: the spec\'s;'
                   ' the results do not depend on it)')
    where = p.add_mutually_exclusive_group()
    where.add_argument('--scheduler', metavar='ADDRESS',
                       help='a running Dask scheduler, e.g. tcp://10.0.0.5:8786')
    where.add_argument('--workers', type=int, default=os.cpu_count() or 1,
                       help='local worker processes (default: one per core)')
    p.add_argument('--resume', action='store_true',
                   help='fly only the chunks missing from DIR/chunks (same spec and options)')
    p.add_argument('--quiet', action='store_true', help='no progress on stderr')
    return p


def main(argv: Optional[list[str]] = None) -> int:
    """Entry point of ``run_campaign``."""
    args = _parser().parse_args(argv)
    for name in ('flights', 'chunk_flights', 'workers'):
        value = getattr(args, name)
        if value is not None and value < 1:
            print(f'run_campaign: --{name.replace("_", "-")} must be >= 1, got {value}',
                  file=sys.stderr)
            return 2
    if args.seed is not None and args.seed < 0:
        print(f'run_campaign: --seed must be >= 0, got {args.seed}', file=sys.stderr)
        return 2
    try:
        spec = load_campaign(args.spec, load_vehicle()).with_run_options(
            args.flights, args.seed, args.chunk_flights)
        options = _options(spec)
    except ConfigError as exc:
        print(f'run_campaign: configuration error: {exc}', file=sys.stderr)
        return 2
    out = Path(args.out)
    record = out / 'campaign.json'
    if record.exists():
        first = json.loads(record.read_text(encoding='utf-8'))
        if not args.resume:
            print(f'run_campaign: {out} holds a campaign already; --resume continues it, '
                  'another --out starts a new one', file=sys.stderr)
            return 2
        differs = sorted(k for k in options if first.get('options', {}).get(k) != options[k])
        if differs:
            print(f'run_campaign: --resume: {", ".join(differs)} differ from the first run\'s '
                  f'({record})', file=sys.stderr)
            return 2
    elif args.resume and (out / 'chunks').exists():
        print(f'run_campaign: --resume: {record} is missing', file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    record.write_text(json.dumps({'command': ['run_campaign', *(argv or sys.argv[1:])],
                                  'options': options}, indent=2) + '\n', encoding='utf-8')
    start = time.perf_counter()
    timings: dict = {}
    status = fly_campaign(spec, out, args, timings)
    if status:
        return status
    from quad_sim.campaign.report import write_results
    text = write_results(spec, out)
    elapsed = time.perf_counter() - start
    data = json.loads(record.read_text(encoding='utf-8'))
    data['last_run'] = {'wall_s': round(elapsed, 1), **timings}
    record.write_text(json.dumps(data, indent=2) + '\n', encoding='utf-8')
    print(text)
    print(f'wall time {elapsed:.1f} s; results in {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
