"""Benchmark: where a lockstep run's start-up goes, process by process.

    . scripts/env.sh && python bench/bench_startup.py [SCENARIO] [--runs N] [--json FILE]

Each run is ``run_scenario SCENARIO --duration 1 --no-report``: every node in
its own process and the recorder on, as ``make run`` flies. These marks are
taken from wall-clock time. The nodes' ROS log stamps are wall-clock time
too, so the marks can be compared.

- **invoke**: just before ``run_scenario`` is started. Every other time is
  counted from it.
- **spawned**: ``pids.json`` exists, so the orchestrator has started every node.
- per node:
  - **first log line**: the interpreter, the imports, ``rclpy.init`` and the
    node's constructor up to its first line;
  - **up**: the line that says the node is set up. For the simulator this is
    "waiting for the start barrier". For a ticked node it is its rate line,
    after its compiled kernels loaded;
  - **ready**: its "links matched: ready" line (the start barrier's flags).
    For the recorder it is "recording", for the player "published";
  - **CPU at tick 0**: its user + system CPU time when the simulator logs
    "start barrier met". This is sampled from ``/proc`` every 20 ms.
- **tick 0**: the simulator's "start barrier met" line.

It prints the median over the runs of each mark. It also prints the sum of
the CPU at tick 0: divided by the cores, that sum is the least wall time the
start-up could take here if it were bound by CPU alone. The #18 goal is
invoke to tick 0 in at most 3 s on this 2-core machine.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Optional

from benchlib import ROOT, cpu_s, machine_facts, write_json

#: A ROS log line: [LEVEL] [wall time s] [logger]: message.
LOG_LINE = re.compile(r'^\[\w+\] \[(\d+\.\d+)\] \[([^\]]+)\]: (.*)$')
#: Per node log: (the message that says it is set up, the one that says it is ready).
MARKS = {
    'bag_recorder': ('recording', 'recording'),
    'quad_sim': ('waiting for the start barrier', 'start barrier met'),
    'mass_estimator': (' Hz from ', 'links matched: ready'),
    'position_controller': ('position control at', 'links matched: ready'),
    'attitude_controller': ('attitude control at', 'links matched: ready'),
    'scenario_player': ('published', 'published'),
}
TICK0 = 'start barrier met'


def log_times(path: Path, up: str, ready: str) -> dict:
    """Wall times of a node log's first line and of its ``up`` and ``ready`` messages."""
    first = up_s = ready_s = None
    for line in path.read_text(errors='replace').splitlines():
        match = LOG_LINE.match(line)
        if not match:
            continue
        t = float(match.group(1))
        message = match.group(3)
        first = t if first is None else first
        if up_s is None and up in message:
            up_s = t
        if ready_s is None and ready in message:
            ready_s = t
    return {'first_s': first, 'up_s': up_s, 'ready_s': ready_s}


def one_run(scenario: str, out: Path) -> dict:
    """One ``run_scenario``: the marks, relative to invoke, and each process's CPU at tick 0."""
    exe = ROOT / 'install' / 'quad_sim' / 'lib' / 'quad_sim' / 'run_scenario'
    cmd = [str(exe), scenario, '--duration', '1', '--out', str(out), '--no-report']
    invoke = time.time()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
    pids: dict = {}
    spawned = None
    cpu_at_tick0: dict = {}
    sim_log = out / 'logs' / 'quad_sim.log'
    while proc.poll() is None:
        if not pids and (out / 'pids.json').exists():
            try:
                pids = json.loads((out / 'pids.json').read_text())
                spawned = time.time()
            except ValueError:
                pids = {}
        if pids and not cpu_at_tick0:
            cpu = {name: cpu_s(pid) for name, pid in {**pids, 'run_scenario': proc.pid}.items()}
            try:
                at_tick0 = TICK0 in sim_log.read_text(errors='replace')
            except OSError:
                at_tick0 = False
            if at_tick0:
                cpu_at_tick0 = {n: v for n, v in cpu.items() if v is not None}
        time.sleep(0.02)
    if proc.returncode != 0:
        raise SystemExit(f'run_scenario exited with {proc.returncode}; logs in {out}/logs')
    nodes = {}
    for name, (up, ready) in MARKS.items():
        path = out / 'logs' / f'{name}.log'
        if path.exists():
            marks = log_times(path, up, ready)
            nodes[name] = {k: None if v is None else v - invoke for k, v in marks.items()}
            nodes[name]['cpu_at_tick0_s'] = cpu_at_tick0.get(name)
    tick0 = nodes['quad_sim']['ready_s']
    return {'spawned_s': None if spawned is None else spawned - invoke, 'tick0_s': tick0,
            'orchestrator_cpu_at_tick0_s': cpu_at_tick0.get('run_scenario'), 'nodes': nodes}


def _median(values) -> Optional[float]:
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


def _fmt(value: Optional[float]) -> str:
    return '-' if value is None else f'{value:.2f}'


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('scenario', nargs='?', default='constant_mass')
    parser.add_argument('--runs', type=int, default=3)
    parser.add_argument('--json', type=Path, help='also write the figures here')
    args = parser.parse_args()
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.runs):
            runs.append(one_run(args.scenario, Path(tmp) / f'run{i}'))
    names = [n for n in MARKS if all(n in r['nodes'] for r in runs)]
    table = {n: {k: _median(r['nodes'][n][k] for r in runs)
                 for k in ('first_s', 'up_s', 'ready_s', 'cpu_at_tick0_s')} for n in names}
    cores = os.cpu_count() or 1
    cpu_total = sum(v['cpu_at_tick0_s'] or 0.0 for v in table.values())
    orchestrator_cpu = _median(r['orchestrator_cpu_at_tick0_s'] for r in runs) or 0.0
    figures = {'scenario': args.scenario, 'runs': args.runs,
               'spawned_s': _median(r['spawned_s'] for r in runs),
               'tick0_s': _median(r['tick0_s'] for r in runs),
               'tick0_all_s': [r['tick0_s'] for r in runs],
               'nodes': table, 'node_cpu_at_tick0_s': cpu_total,
               'orchestrator_cpu_at_tick0_s': orchestrator_cpu, 'cores': cores,
               'machine': machine_facts()}
    print(f'start-up of `run_scenario {args.scenario}` (lockstep, every node its own process, '
          f'recorder on), median of {args.runs} runs; seconds from invoke')
    print(f'{"process":<22}{"first log line":>15}{"up":>8}{"ready":>8}{"CPU at tick 0":>15}')
    for name, v in table.items():
        print(f'{name:<22}{_fmt(v["first_s"]):>15}{_fmt(v["up_s"]):>8}{_fmt(v["ready_s"]):>8}'
              f'{_fmt(v["cpu_at_tick0_s"]):>15}')
    print(f'{"run_scenario":<22}{"":>15}{"":>8}{"":>8}{_fmt(orchestrator_cpu):>15}')
    print(f'every node spawned at {_fmt(figures["spawned_s"])} s; tick 0 at '
          f'{_fmt(figures["tick0_s"])} s (runs: '
          f'{", ".join(_fmt(t) for t in figures["tick0_all_s"])}); goal <= 3 s')
    print(f'CPU spent before tick 0: {cpu_total + orchestrator_cpu:.2f} s, over {cores} cores '
          f'at least {(cpu_total + orchestrator_cpu) / cores:.2f} s of wall time')
    write_json(args.json, figures)


if __name__ == '__main__':
    main()
