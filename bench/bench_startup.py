"""Benchmark: where a lockstep run's start-up goes, node by node, composed or not.

    . scripts/env.sh && python bench/bench_startup.py [SCENARIO] [--runs N] [--json FILE]

Each run is ``run_scenario SCENARIO --duration 1 --no-report``, the recorder
on, three ways, alternated: every node in its own process, as ``make run``
flies (each forked from ``run_scenario``'s pre-imported fork server,
:mod:`quad_sim.forkserver`); every node in its own process afresh
(``QUAD_FORKSERVER=0``, the way before the fork server: an interpreter and
its imports each); and ``--compose`` (every node in one process). These marks are taken
from wall-clock time. The nodes' ROS log stamps are wall-clock time too, so
the marks can be compared (composed, every node's lines are in the
container's log, told apart by their logger names).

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
    "start barrier met". This is sampled from ``/proc`` every 20 ms (per
    process: composed, the container's; forked, the fork server's apart).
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

from benchlib import CONTAINER, ROOT, cpu_s, machine_facts, write_json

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


def log_times(path: Path, node: str, up: str, ready: str) -> dict:
    """Wall times of a node's first log line and of its ``up`` and ``ready`` messages."""
    first = up_s = ready_s = None
    for line in path.read_text(errors='replace').splitlines():
        match = LOG_LINE.match(line)
        if not match or match.group(2).rsplit('.', 1)[-1] != node:
            continue
        t = float(match.group(1))
        message = match.group(3)
        first = t if first is None else first
        if up_s is None and up in message:
            up_s = t
        if ready_s is None and ready in message:
            ready_s = t
    return {'first_s': first, 'up_s': up_s, 'ready_s': ready_s}


#: How a run starts its nodes -> (run_scenario's extra arguments, its environment's).
WIRINGS = {'multi-process': ((), {}),
           'multi-process, afresh': ((), {'QUAD_FORKSERVER': '0'}),
           'composed': (('--compose',), {})}
#: The processes run_scenario started besides the nodes (the fork server), by name.
FORK_SERVER = 'fork server'


def children_of(pid: int) -> list[int]:
    """The child processes of ``pid`` (Linux ``/proc``)."""
    try:
        text = Path(f'/proc/{pid}/task/{pid}/children').read_text()
    except OSError:
        return []
    return [int(c) for c in text.split()]


def one_run(scenario: str, out: Path, wiring: str) -> dict:
    """One ``run_scenario``: the marks, relative to invoke, and each process's CPU at tick 0."""
    exe = ROOT / 'install' / 'quad_sim' / 'lib' / 'quad_sim' / 'run_scenario'
    extra_args, extra_env = WIRINGS[wiring]
    cmd = [str(exe), scenario, '--duration', '1', '--out', str(out), '--no-report',
           *extra_args]
    composed = wiring == 'composed'
    invoke = time.time()
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
                            env={**os.environ, **extra_env})
    pids: dict = {}
    spawned = None
    cpu_at_tick0: dict = {}
    sim_log = out / 'logs' / f'{CONTAINER if composed else "quad_sim"}.log'
    while proc.poll() is None:
        if not pids and (out / 'pids.json').exists():
            try:
                pids = json.loads((out / 'pids.json').read_text())
                spawned = time.time()
            except ValueError:
                pids = {}
        if pids and not cpu_at_tick0:
            others = [c for c in children_of(proc.pid) if c not in pids.values()]
            cpu = {name: cpu_s(pid) for name, pid in {**pids, 'run_scenario': proc.pid}.items()}
            cpu[FORK_SERVER] = sum(cpu_s(c) or 0.0 for c in others) if others else None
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
        path = out / 'logs' / f'{CONTAINER if composed else name}.log'
        if path.exists():
            marks = log_times(path, name, up, ready)
            nodes[name] = {k: None if v is None else v - invoke for k, v in marks.items()}
            nodes[name]['cpu_at_tick0_s'] = None if composed else cpu_at_tick0.get(name)
    tick0 = nodes['quad_sim']['ready_s']
    return {'spawned_s': None if spawned is None else spawned - invoke, 'tick0_s': tick0,
            'orchestrator_cpu_at_tick0_s': cpu_at_tick0.get('run_scenario'),
            'fork_server_cpu_at_tick0_s': cpu_at_tick0.get(FORK_SERVER),
            'container_cpu_at_tick0_s': cpu_at_tick0.get(CONTAINER), 'nodes': nodes}


def _median(values) -> Optional[float]:
    values = [v for v in values if v is not None]
    return statistics.median(values) if values else None


def _fmt(value: Optional[float]) -> str:
    return '-' if value is None else f'{value:.2f}'


def summarise(runs: list[dict]) -> dict:
    """The medians of one wiring's runs."""
    names = [n for n in MARKS if all(n in r['nodes'] for r in runs)]
    table = {n: {k: _median(r['nodes'][n][k] for r in runs)
                 for k in ('first_s', 'up_s', 'ready_s', 'cpu_at_tick0_s')} for n in names}
    return {'spawned_s': _median(r['spawned_s'] for r in runs),
            'tick0_s': _median(r['tick0_s'] for r in runs),
            'tick0_all_s': [r['tick0_s'] for r in runs], 'nodes': table,
            'node_cpu_at_tick0_s': sum(v['cpu_at_tick0_s'] or 0.0 for v in table.values())
            + (_median(r['container_cpu_at_tick0_s'] for r in runs) or 0.0),
            'orchestrator_cpu_at_tick0_s': _median(r['orchestrator_cpu_at_tick0_s']
                                                   for r in runs) or 0.0,
            'fork_server_cpu_at_tick0_s': _median(r['fork_server_cpu_at_tick0_s']
                                                  for r in runs) or 0.0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('scenario', nargs='?', default='constant_mass')
    parser.add_argument('--runs', type=int, default=3, help='runs per wiring (alternated)')
    parser.add_argument('--json', type=Path, help='also write the figures here')
    args = parser.parse_args()
    runs = {wiring: [] for wiring in WIRINGS}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.runs):
            for wiring in WIRINGS:
                runs[wiring].append(one_run(args.scenario, Path(tmp) / f'{wiring}{i}', wiring))
    cores = os.cpu_count() or 1
    figures = {'scenario': args.scenario, 'runs': args.runs, 'cores': cores,
               'machine': machine_facts()}
    for wiring, wiring_runs in runs.items():
        f = figures[wiring] = summarise(wiring_runs)
        print(f'start-up of `run_scenario {args.scenario}` (lockstep, recorder on), '
              f'{wiring}, median of {args.runs} runs; seconds from invoke')
        print(f'{"node":<22}{"first log line":>15}{"up":>8}{"ready":>8}{"CPU at tick 0":>15}')
        for name, v in f['nodes'].items():
            print(f'{name:<22}{_fmt(v["first_s"]):>15}{_fmt(v["up_s"]):>8}'
                  f'{_fmt(v["ready_s"]):>8}{_fmt(v["cpu_at_tick0_s"]):>15}')
        if wiring == 'composed':
            print(f'{"(node_container)":<22}{"":>15}{"":>8}{"":>8}'
                  f'{_fmt(f["node_cpu_at_tick0_s"]):>15}')
        print(f'{"run_scenario":<22}{"":>15}{"":>8}{"":>8}'
              f'{_fmt(f["orchestrator_cpu_at_tick0_s"]):>15}')
        if f['fork_server_cpu_at_tick0_s']:
            print(f'{"(its fork server)":<22}{"":>15}{"":>8}{"":>8}'
                  f'{_fmt(f["fork_server_cpu_at_tick0_s"]):>15}')
        cpu = (f['node_cpu_at_tick0_s'] + f['orchestrator_cpu_at_tick0_s']
               + f['fork_server_cpu_at_tick0_s'])
        print(f'nodes spawned at {_fmt(f["spawned_s"])} s; tick 0 at {_fmt(f["tick0_s"])} s '
              f'(runs: {", ".join(_fmt(t) for t in f["tick0_all_s"])}); goal <= 3 s')
        print(f'CPU spent before tick 0: {cpu:.2f} s, over {cores} cores at least '
              f'{cpu / cores:.2f} s of wall time\n')
    tick0 = {wiring: figures[wiring]['tick0_s'] for wiring in WIRINGS}
    print(f'tick 0, every node a process afresh / forked: '
          f'{tick0["multi-process, afresh"] / tick0["multi-process"]:.2f}x; '
          f'forked / composed: {tick0["multi-process"] / tick0["composed"]:.2f}x')
    write_json(args.json, figures)


if __name__ == '__main__':
    main()
