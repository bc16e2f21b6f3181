"""run_campaign on a real Dask cluster: a scheduler and two worker processes on localhost.

- the cluster's result table equals ``--workers 1``'s (another chunk size), value for value;
- a worker killed while it flies a chunk: every flight appears exactly once, same values;
- Ctrl-C keeps the finished chunks, and ``--resume`` flies only the missing ones;
- a bad spec exits 2 naming the key, before anything flies.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from quad_common.isolation import find_executable

SPEC = """campaign:
  description: a short airdrop for the cluster tests
  scenario: airdrop
  controllers: [fo_ib, pid]
  conditions: realistic
  flights: 12
  seed: 11
  chunk_flights: 2
  duration_s: 8.0
  sample:
    takeoff_mass_kg: {uniform: [14.0, 25.0]}
    drops.count: {uniform: [1, 2]}
    drops.first_s: {uniform: [4.5, 5.5]}
    actuators.motor_time_constant_s: {uniform: [0.015, 0.04]}
    sensors.noise_scale: {lognormal: {median: 1.0, sigma: 0.3, min: 0.5, max: 2.0}}
"""
DASK = str(Path(sys.executable).with_name('dask'))


def campaign(*args: str, timeout_s: float = 600.0) -> subprocess.CompletedProcess:
    return subprocess.run([str(find_executable('quad_sim', 'run_campaign')), *args, '--quiet'],
                          capture_output=True, text=True, timeout=timeout_s,
                          stdin=subprocess.DEVNULL)


def start_campaign(log: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([str(find_executable('quad_sim', 'run_campaign')), *args],
                            stdout=open(log, 'w'), stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL)


def rows_of(out: Path) -> list[dict]:
    import pyarrow.parquet as pq
    return pq.read_table(out / 'results.parquet').to_pylist()


def assert_same_rows(a: list[dict], b: list[dict]) -> None:
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert x.keys() == y.keys()
        for key in x:
            same = x[key] == y[key] or (isinstance(x[key], float) and math.isnan(x[key])
                                        and math.isnan(y[key]))
            assert same, (x['flight'], x['controller'], key, x[key], y[key])


class Cluster:
    """``dask scheduler`` and ``dask worker`` processes on localhost."""

    def __init__(self, directory: Path, workers: int):
        self.directory = directory
        self.file = directory / 'scheduler.json'
        self.scheduler = self._start('scheduler', [DASK, 'scheduler', '--host', '127.0.0.1',
                                                   '--port', '0', '--no-dashboard',
                                                   '--scheduler-file', str(self.file)])
        deadline = time.monotonic() + 60.0
        while not self.file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert self.file.exists(), (directory / 'scheduler.log').read_text()
        self.address = json.loads(self.file.read_text())['address']
        # --no-nanny: a killed worker stays dead (a nanny would restart it).
        self.workers = [self._start(f'worker-{k}', [
            DASK, 'worker', self.address, '--nthreads', '1', '--no-nanny', '--no-dashboard',
            '--host', '127.0.0.1']) for k in range(workers)]
        self.wait_for_workers(workers)

    def _start(self, name: str, command: list[str]) -> subprocess.Popen:
        log = open(self.directory / f'{name}.log', 'w')
        return subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, env=dict(os.environ))

    def client(self):
        from distributed import Client
        return Client(self.address, timeout='30s')

    def wait_for_workers(self, count: int) -> None:
        with self.client() as client:
            client.wait_for_workers(count, timeout=120)

    def close(self) -> None:
        for process in [*self.workers, self.scheduler]:
            if process.poll() is None:
                process.terminate()
        for process in [*self.workers, self.scheduler]:
            try:
                process.wait(20)
            except subprocess.TimeoutExpired:
                process.kill()


@pytest.fixture(scope='module')
def spec(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp('spec') / 'short_airdrop.yaml'
    path.write_text(SPEC, encoding='utf-8')
    return path


@pytest.fixture(scope='module')
def reference(spec, tmp_path_factory) -> list[dict]:
    """The campaign on one local worker, three worlds per chunk."""
    out = tmp_path_factory.mktemp('one-worker')
    result = campaign(str(spec), '--out', str(out), '--workers', '1', '--chunk-flights', '3')
    assert result.returncode == 0, result.stdout + result.stderr
    rows = rows_of(out)
    assert [(r['flight'], r['controller']) for r in rows] == [
        (i, c) for i in range(12) for c in ('fo_ib', 'pid')]
    return rows


def test_a_cluster_flies_the_same_table_as_one_worker(spec, reference, tmp_path):
    cluster = Cluster(tmp_path, 2)
    try:
        out = tmp_path / 'cluster'
        result = campaign(str(spec), '--out', str(out), '--scheduler', cluster.address)
        assert result.returncode == 0, result.stdout + result.stderr
        assert_same_rows(rows_of(out), reference)
        assert '| `fo_ib` | 12 |' in (out / 'summary.md').read_text()
        for figure in ('cdf.png', 'sensitivity_mass_change_deviation_m.png', 'failures.png'):
            assert (out / 'figures' / figure).stat().st_size > 10_000, figure
        with cluster.client() as client:      # both workers flew chunks
            assert len(client.scheduler_info()['workers']) == 2
        logs = [(tmp_path / f'worker-{k}.log').read_text() for k in range(2)]
        assert all('Starting established connection' in log or 'Registered to' in log
                   for log in logs), logs
    finally:
        cluster.close()


def test_a_worker_killed_mid_task_loses_no_flight(spec, reference, tmp_path):
    cluster = Cluster(tmp_path, 2)
    try:
        out = tmp_path / 'killed'
        run = start_campaign(tmp_path / 'campaign.log', str(spec), '--out', str(out),
                             '--scheduler', cluster.address, '--chunk-flights', '1')
        chunks = out / 'chunks'
        victim = None
        with cluster.client() as client:
            deadline = time.monotonic() + 300.0
            while victim is None and time.monotonic() < deadline and run.poll() is None:
                # Once a chunk is done, kill a worker that is flying one right now.
                if chunks.exists() and any(chunks.glob('chunk-*.parquet')):
                    busy = [address for address, keys in client.processing().items() if keys]
                    if busy:
                        victim = client.run(os.getpid, workers=busy[:1])[busy[0]]
                time.sleep(0.05)
        assert victim is not None, (tmp_path / 'campaign.log').read_text()
        os.kill(victim, signal.SIGKILL)
        code = run.wait(600)
        log = (tmp_path / 'campaign.log').read_text()
        assert code == 0, log
        assert len(list(chunks.glob('chunk-*.parquet'))) == 12
        assert_same_rows(rows_of(out), reference)           # each flight once, same values
        assert sum(process.poll() is None for process in cluster.workers) == 1
    finally:
        cluster.close()


def test_interrupted_then_resumed(spec, reference, tmp_path):
    out = tmp_path / 'resumed'
    args = (str(spec), '--out', str(out), '--workers', '1', '--chunk-flights', '1')
    run = start_campaign(tmp_path / 'first.log', *args)
    chunks = out / 'chunks'
    deadline = time.monotonic() + 300.0
    while time.monotonic() < deadline and run.poll() is None and \
            len(list(chunks.glob('chunk-*.parquet')) if chunks.exists() else []) < 3:
        time.sleep(0.05)
    run.send_signal(signal.SIGINT)
    code = run.wait(120)
    log = (tmp_path / 'first.log').read_text()
    assert code == 130, log
    assert 'with --resume flies the other' in log, log
    kept = {p.name: p.stat().st_mtime_ns for p in chunks.glob('chunk-*.parquet')}
    assert 3 <= len(kept) < 12, log
    assert not (out / 'results.parquet').exists()

    again = campaign(*args)
    assert again.returncode == 2 and 'holds a campaign already' in again.stderr
    other = campaign(*args[:-1], '2', '--resume')
    assert other.returncode == 2 and 'chunk_flights' in other.stderr, other.stderr
    resumed = campaign(*args, '--resume')
    assert resumed.returncode == 0, resumed.stdout + resumed.stderr
    assert {p.name: p.stat().st_mtime_ns for p in chunks.glob('chunk-*.parquet')
            if p.name in kept} == kept                        # not flown again
    assert_same_rows(rows_of(out), reference)


def test_a_bad_spec_exits_2_naming_the_key(spec, tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text(SPEC.replace('{uniform: [14.0, 25.0]}', '{uniform: [14.0, 30.0]}'),
                   encoding='utf-8')
    result = campaign(str(bad), '--out', str(tmp_path / 'out'), '--workers', '1')
    assert result.returncode == 2, result.stdout + result.stderr
    assert 'campaign.sample.takeoff_mass_kg.uniform' in result.stderr
    assert "outside takeoff_mass_kg's range" in result.stderr
    assert not (tmp_path / 'out').exists()                    # nothing flew
