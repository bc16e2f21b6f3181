#!/usr/bin/env python3
"""``make bench``: run every benchmark, write ``docs/benchmarks.md`` (not a test).

Each benchmark runs as its own process (the commands are written into the
page verbatim), prints its table (kept in the page) and, where it has one,
writes its figures as JSON for the summary table. Every figure is a ratio
against a baseline measured in the same invocation. The soak benchmark
(``make soak``, ~20 min) and the full tuning comparison (``make
bench-tuning``, 10-20 min) are not re-run here: their last results,
``bench/results/soak.json`` and ``bench/results/tuning_full.json``, are
included with their dates. The figures of a
full run are kept in ``bench/results/bench.json``; ``--doc-only`` rewrites
the page from them (e.g. after a new soak run) without running anything.

Usage::

    make bench            # or: . scripts/env.sh && python bench/make_bench.py [--quick]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import benchlib  # noqa: E402

ROOT = benchlib.ROOT
BENCH_SITE = ROOT / '.bench-site'
SOAK_JSON = ROOT / 'bench' / 'results' / 'soak.json'
LAST_RUN = ROOT / 'bench' / 'results' / 'bench.json'   # every figure of the last full run
DOC = ROOT / 'docs' / 'benchmarks.md'
TUNING_FULL_JSON = ROOT / 'bench' / 'results' / 'tuning_full.json'   # make bench-tuning


def run(label: str, args: list[str], json_path: Path | None, bench_site: bool = False) -> dict:
    """Run one benchmark script; its stdout, wall time and JSON figures."""
    env = dict(os.environ)
    if bench_site:
        env['PYTHONPATH'] = os.pathsep.join([str(BENCH_SITE), env.get('PYTHONPATH', '')])
    cmd = [sys.executable, *args] + (['--json', str(json_path)] if json_path else [])
    shown = ('PYTHONPATH=.bench-site:$PYTHONPATH ' if bench_site else '') + 'python ' + \
        ' '.join(shlex.quote(a) for a in args)
    print(f'== {label}: {shown}', flush=True)
    t0 = time.monotonic()
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True)
    wall = time.monotonic() - t0
    sys.stdout.write(proc.stdout)
    if proc.returncode != 0:
        sys.stderr.write(proc.stderr[-4000:])
        raise SystemExit(f'make_bench: {label} failed (exit {proc.returncode})')
    figures = json.loads(json_path.read_text()) if json_path else None
    return {'label': label, 'command': shown, 'stdout': proc.stdout.rstrip(), 'wall_s': wall,
            'figures': figures}


def _f(value, spec: str = '.0f') -> str:
    return '-' if value is None else format(value, spec)


def summary_rows(r: dict) -> list[tuple]:
    """(benchmark, measured, baseline in the same invocation, ratio, goal)."""
    rows = []
    e = r['engine']['figures']
    rotorpy = f'rotorpy {_f(e["rotorpy_steps_per_s"])}'
    rows.append(('compiled batch engine vs rotorpy, 1 vehicle (steps/s, CPU time)',
                 _f(e['compiled_steps_per_s']), rotorpy, f'{e["compiled_ratio"]:.0f}x', '>= 20x'))
    rows.append(('OfflineRun.run() vs rotorpy, 1 vehicle (steps/s, CPU time, with set-up)',
                 _f(e['engine_steps_per_s']), rotorpy, f'{e["ratio"]:.1f}x', ''))
    if 'batch_vehicle_steps_per_s' in e:
        rows.append((f'compiled batch engine, {e["batch_vehicles"]} vehicles (vehicle-steps/s)',
                     _f(e['batch_vehicle_steps_per_s']), rotorpy, f'{e["batch_ratio"]:.0f}x',
                     '>= 500,000 vehicle-steps/s'))
    if 'batch_realistic_vehicle_steps_per_s' in e:
        rows.append((f'compiled batch engine, {e["batch_vehicles"]} vehicles, realistic '
                     'conditions (vehicle-steps/s)', _f(e['batch_realistic_vehicle_steps_per_s']),
                     f'ideal {_f(e["batch_vehicle_steps_per_s"])}',
                     f'{e["batch_realistic_vs_ideal"]:.2f}x', '>= 1,000,000 vehicle-steps/s'))
    ls = r['lockstep']['figures']
    best, ratio = ls['best'], ls['ratios']
    multi, clock = best['multi-process'], best['clock topic']
    composed, single = best['composed'], best['single executor']
    rows.append(('lockstep ROS run, every node a process, real-time factor (start-up '
                 'excluded): node clocks on their ticks vs on /clock',
                 f'{multi["rtf"]:.2f}', f'{clock["rtf"]:.2f} (on /clock)',
                 f'{ratio["ticks_over_clock_topic"]:.2f}x', '>= 3x real time'))
    if 'cpu_clock_topic_over_ticks' in ratio:
        cpu = ls['cpu_ms_per_tick_mean']
        rows.append(('lockstep ROS run, every node a process, CPU ms per tick (all processes, '
                     'mean of the runs): node clocks on their ticks vs on /clock',
                     f'{cpu["multi-process"]:.3f}', f'{cpu["clock topic"]:.3f} (on /clock)',
                     f'{ratio["cpu_clock_topic_over_ticks"]:.2f}x less', ''))
    rows.append(('lockstep ROS run, composed (--compose: one process, one executor), '
                 'real-time factor (start-up excluded)', f'{composed["rtf"]:.2f}',
                 f'{multi["rtf"]:.2f} (every node a process)',
                 f'{ratio["composed_over_multi_process"]:.2f}x', '>= 10x real time'))
    rows.append(('lockstep ROS run, every node a process: EventsExecutor vs '
                 'SingleThreadedExecutor, real-time factor', f'{multi["rtf"]:.2f}',
                 f'{single["rtf"]:.2f} (SingleThreaded)', f'{ratio["events_over_single"]:.2f}x',
                 ''))
    rows.append(('lockstep ROS run, real-time factor, start-up included: composed vs every '
                 'node a process', f'{composed["rtf_with_startup"]:.2f}',
                 f'{multi["rtf_with_startup"]:.2f}',
                 f'{composed["rtf_with_startup"] / multi["rtf_with_startup"]:.2f}x', ''))
    su = r.get('startup', {}).get('figures')
    if su:
        rows.append(('start-up: run_scenario invoked to tick 0 (s, median), composed vs every '
                     'node a process', f'{su["composed"]["tick0_s"]:.2f}',
                     f'{su["multi-process"]["tick0_s"]:.2f}',
                     f'{su["multi-process"]["tick0_s"] / su["composed"]["tick0_s"]:.2f}x '
                     'faster', '<= 3 s'))
    afresh = (su or {}).get('multi-process, afresh')
    if afresh:
        rows.append(('start-up: run_scenario invoked to tick 0 (s, median), every node a '
                     'process: forked from the pre-imported fork server vs each afresh',
                     f'{su["multi-process"]["tick0_s"]:.2f}', f'{afresh["tick0_s"]:.2f}',
                     f'{afresh["tick0_s"] / su["multi-process"]["tick0_s"]:.2f}x faster',
                     '<= 3 s'))
    rt_floor = ls['roundtrip']
    rows.append(('one message round trip between 2 rclpy processes (us, median)',
                 _f(rt_floor['median_us']), '2,000 us tick', f'{rt_floor["median_us"] / 2000:.2f}'
                 ' of a tick', 'floor of the lockstep chain'))
    rts = r['realtime']['figures']
    for key, name in (('normal', 'normal scheduler'), ('fifo', '--rt-priority 50 (SCHED_FIFO)'),
                      ('composed', 'composed (--compose), normal scheduler')):
        rt = rts.get(key)
        if rt is None:
            continue
        if key == 'fifo' and not rt['sched_fifo']:
            name = '--rt-priority 50 NOT APPLIED (not permitted)'
        j = rt['jitter_ms']
        base = rts['normal']['jitter_ms']['p99']
        baseline = 'multi-process, normal scheduler' if key == 'composed' else 'normal scheduler'
        rows.append((f'realtime, {name}: attitude period jitter p50 / p99 / max (ms)',
                     f'{j["p50"]:.3f} / {j["p99"]:.3f} / {j["max"]:.2f}',
                     '2 ms period' if key == 'normal' else f'{baseline} p99 {base:.3f}',
                     f'p99 = {j["p99"] / 2:.2f} period' if key == 'normal'
                     else f'p99 {base / j["p99"]:.1f}x lower', 'p99 < 1 ms'))
        s2c = rt['state_to_command_ms']
        rows.append((f'realtime, {name}: state-to-command latency p50 / p99 (ms)',
                     f'{s2c["p50"]:.3f} / {s2c["p99"]:.3f}', '2 ms period',
                     f'{s2c["p50"] / 2:.2f} period', ''))
        rows.append((f'realtime, {name}: missed deadlines (periods > 2 ticks; node counts)',
                     f'{rt["missed_periods"]} of {rt["wrench_messages"]}; '
                     f'{sum(v or 0 for v in rt["node_missed_deadlines"].values())}', '-', '-',
                     '0'))
    c = {row['stage']: row for row in r['controllers']['figures']}
    fo = c['attitude stage: FOPI/FOPD cascade (Oustaloup)']
    pid = c['attitude stage: cascade PID']
    rows.append(('attitude stage, FOPI/FOPD vs PID (us/update)', f'{fo["median_us"]:.1f}',
                 f'PID {pid["median_us"]:.1f}', f'{fo["x_pid"]:.2f}x', ''))
    ib = c['position stage: integral backstepping']
    pp = c['position stage: PID']
    rows.append(('position stage, integral backstepping vs PID (us/update)',
                 f'{ib["median_us"]:.1f}', f'PID {pp["median_us"]:.1f}', f'{ib["x_pid"]:.2f}x',
                 ''))
    for controller, t in parse_tuning(r['tuning']['stdout']).items():
        if 'batched' in t and 'scalar' in t:
            rows.append((f'tuning: compiled ITAE evaluations/s ({controller}, population 30)',
                         f'{t["batched"]:.1f}', f'scalar Python reference {t["scalar"]:.1f}',
                         f'{t["scalar_ratio"]:.0f}x', ''))
    if 'versus' in r:
        versus = {row['figure']: row for row in r['versus']['figures']['rows']}
        for key in ('attitude_fo_us', 'batch64_steps_s', 'batch1_steps_s', 'lockstep_rtf',
                    'help_attitude_s'):
            row = versus[key]
            if row['this_tree'] is None or row['baseline'] is None:
                continue
            def num(v):
                return _f(v, ',.0f' if v >= 1000 else '.3g')
            rows.append((f'{row["label"]}, this tree', num(row['this_tree']),
                         f'{r["versus"]["figures"]["baseline"]}: {num(row["baseline"])}',
                         f'{row["ratio"]:.2f}x', ''))
    rec = r['recorder']['figures']
    lossless = [x for x in rec if x['lost'] == 0]
    if lossless:
        best = max(lossless, key=lambda x: x['recorded_per_s'])
        rows.append(('recorder: most messages/s recorded without loss (tried up to x'
                     f'{max(x["scale"] for x in rec):g})', _f(best['recorded_per_s']),
                     f'contract rate {_f(rec[0]["offered_per_s"])}',
                     f'{best["recorded_per_s"] / rec[0]["offered_per_s"]:.1f}x',
                     'published = recorded'))
    w = r.get('bag_writer', {}).get('figures')
    if w:
        us = w['us_per_message']
        rows.append(('bag writer: us per recorded message (a lockstep tick\'s mix, zstd)',
                     f'{us["McapWriter"]:.2f}', f'mcap package Writer {us["mcap Writer"]:.2f}',
                     f'{w["speedup"]:.2f}x', 'same bytes'))
    c = r.get('campaign', {}).get('figures')
    if c:
        rows.append((f'run_campaign {c["spec"]}: flights/s, 2 local Dask workers vs 1',
                     f'{c["flights_per_s_2"]:.1f}', f'1 worker {c["flights_per_s_1"]:.1f}',
                     f'{c["speedup"]:.2f}x', ''))
        rows.append((f'run_campaign {c["spec"]}: the shipped {c["shipped_flights"]} flights '
                     '(s, 2 workers)', _f(c['shipped_measured_s']),
                     f'projected {c["shipped_projected_s"]:.0f}', '', ''))
    return rows


def parse_tuning(stdout: str) -> dict:
    """Per controller (fopid, pid): evaluations/s batched, one per call and scalar (its text)."""
    out: dict = {}
    section = None
    for line in stdout.splitlines():
        if line and not line.startswith(' '):
            head = line.split(':', 1)[0]
            section = head if head in ('fopid', 'pid') else None
            continue
        if section is None:
            continue
        text = line.strip()
        if text.startswith('batched'):
            out.setdefault(section, {})['batched'] = float(
                text.split(')', 1)[1].split('/s')[0])
        elif text.startswith('loop, batched code'):
            out.setdefault(section, {})['loop'] = float(text.split('call', 1)[1].split('/s')[0])
        elif text.startswith('loop, scalar plant'):
            out.setdefault(section, {})['scalar'] = float(
                text.split('controller', 1)[1].split('/s')[0])
            # The benchmark's own ratio, of the unrounded times.
            out[section]['scalar_ratio'] = float(text.split('batched is ', 1)[1].split('x')[0])
    return out


def tuning_full_sentence() -> str:
    """The full ``tune_gains --algorithm all`` timing of ``make bench-tuning``, if run."""
    if not TUNING_FULL_JSON.exists():
        return ('Tuning, the full comparison: not timed yet. `make bench-tuning` (about 10-20 '
                'min) writes `bench/results/tuning_full.json`, which the next `make bench` '
                'quotes here.')
    t = json.loads(TUNING_FULL_JSON.read_text())
    return (f'Tuning, the full comparison (not re-run by `make bench`): `{t["command"]}` '
            f'(default budget and runs from `config/tuning.yaml`, both controllers, '
            f'{t["jobs"]} worker processes on {t["cpus"]} CPUs) took **{t["wall_s"]:.0f} s '
            f'({t["wall_s"] / 60:.1f} min)** of wall time, measured by `make bench-tuning` '
            '(`python bench/bench_tuning.py --full-only --json '
            f'{TUNING_FULL_JSON.relative_to(ROOT)}`) '
            f'on {t["finished"][:16].replace("T", " ")} UTC, load average '
            f'{t["load_average_at_start"]:.2f} at its start.')


def soak_section() -> str:
    if not SOAK_JSON.exists():
        return ('Not run yet: `make soak` runs it (about 20 minutes) and writes '
                '`bench/results/soak.json`, which the next `make bench` includes here.\n')
    data = json.loads(SOAK_JSON.read_text())
    when = datetime.datetime.fromtimestamp(SOAK_JSON.stat().st_mtime, datetime.timezone.utc)
    lines = [f'From `make soak` (`python bench/bench_soak.py --json bench/results/soak.json`), '
             f'finished {when:%Y-%m-%d %H:%M} UTC on this machine: each scenario '
             f'`run_scenario NAME --duration 600` in lockstep, every node a process, the '
             f'recorder on. "Missing" counts the stamps absent from a periodic topic\'s '
             f'sequence (a message published but not recorded leaves a hole); the '
             f'simulator publishes odometry, /clock and rotor speeds at ticks 0..N (N + 1 '
             f'messages) and integrates N ticks (its tick count); a controller publishes '
             f'once per tick it computes.', '']
    for r in data:
        lines.append(f'**{r["scenario"]}**: {r["duration_s"]:g} s simulated in '
                     f'{r["wall_s"]:.0f} s wall; missed deadlines '
                     f'{sum(r["missed_deadlines"].values())} ({r["missed_deadlines"]}).')
        lines.append('')
        lines.append('| process | RSS once ticking, MiB | RSS at the end, MiB | max, MiB | '
                     'growth, MiB |')
        lines.append('|---|---|---|---|---|')
        for node, start in sorted(r['rss_start_mib'].items()):
            end = r['rss_end_mib'].get(node)
            growth = f'{end - start:+.1f}' if end is not None else '-'
            lines.append(f'| {node} | {start:.1f} | {_f(end, ".1f")} | '
                         f'{_f(r["rss_max_mib"].get(node), ".1f")} | {growth} |')
        lines.append('')
        lines.append('| topic | recorded | missing from its periodic sequence | publisher '
                     'ticks | last stamp = last tick |')
        lines.append('|---|---|---|---|---|')
        for topic, e in r['topics'].items():
            reaches = e.get('reaches_end')
            lines.append(f'| `{topic}` | {e["recorded"]} | {e.get("missing", "- (events)")} | '
                         f'{e.get("publisher_ticks", "-")} | '
                         f'{"-" if reaches is None else "yes" if reaches else "NO"} |')
        lines.append('')
    return '\n'.join(lines) + '\n'


def write_doc(results: dict, facts: dict, started: datetime.datetime, total_s: float) -> None:
    rows = summary_rows(results)
    out = [
        '# Benchmarks',
        '',
        f'Written by `make bench` (`bench/make_bench.py`) on {started:%Y-%m-%d %H:%M} UTC '
        f'in {total_s / 60:.1f} min. Do not edit by hand: run `make bench` again.',
        '',
        '**Machine.** '
        f'{facts["cpus"]} CPUs ({facts["cpus_usable"]} usable), {facts["cpu_model"]}, '
        f'{facts["memory"]}, Linux {facts["kernel"]}, Python {facts["python"]}; load average '
        f'at the start {facts["load_average"]}. The machine is shared: other engineers\' test '
        'runs were going on at the same time, so absolute figures are noisy and low; every '
        'figure below is therefore set against a baseline measured in the same invocation '
        '(interleaved where it is a repeat), and the ratio is what carries over to another '
        'machine. CPU-bound single-process figures (engine, rotorpy) are in CPU time of the '
        'process, which other processes do not inflate; ROS figures are wall time.',
        '',
        '## Summary',
        '',
        '| benchmark | measured | baseline (same invocation) | ratio | goal |',
        '|---|---|---|---|---|',
    ]
    out += [f'| {a} | {b} | {c} | {d} | {e} |' for a, b, c, d, e in rows]
    out += ['', tuning_full_sentence(), '']
    out += ['## Details', '']
    for key in ('engine', 'controllers', 'attitude', 'lockstep', 'startup', 'realtime',
                'recorder', 'bag_writer',
                'tuning', 'campaign', 'versus'):
        if key not in results:      # a saved run from before the benchmark existed
            continue
        r = results[key]
        out += [f'### {r["label"]}', '', f'`{r["command"]}` ({r["wall_s"]:.0f} s)', '']
        if r.get('note'):       # a benchmark re-run on its own after the invocation
            out += [r['note'], '']
        out += ['```', r['stdout'], '```', '']
    out += ['### Soak', '', soak_section()]
    out += ['## Reading the figures', '', (ROOT / 'bench' / 'NOTES.md').read_text().strip()
            if (ROOT / 'bench' / 'NOTES.md').exists() else '', '']
    DOC.write_text('\n'.join(out).rstrip() + '\n')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true',
                        help='shorter runs (for trying the script; not for the page)')
    parser.add_argument('--doc-only', action='store_true',
                        help=f'rewrite the page from the last run\'s {LAST_RUN.name} and the '
                             f'current soak result, running nothing')
    args = parser.parse_args(argv)
    if args.doc_only:
        saved = json.loads(LAST_RUN.read_text())
        write_doc(saved['results'], saved['facts'],
                  datetime.datetime.fromisoformat(saved['started']), saved['total_s'])
        print(f'rewrote {DOC.relative_to(ROOT)} from {LAST_RUN.relative_to(ROOT)}')
        return 0
    if not (BENCH_SITE / 'rotorpy').is_dir():
        raise SystemExit('make_bench: rotorpy is not in .bench-site/: run `make bench-deps`')
    started = datetime.datetime.now(datetime.timezone.utc)
    facts = benchlib.machine_facts()
    t0 = time.monotonic()
    q = args.quick
    results = {}
    with tempfile.TemporaryDirectory(prefix='quad_bench_') as tmp:
        j = Path(tmp)
        results['engine'] = run('Offline engine vs rotorpy', [
            'bench/bench_engine.py', '--repeats', '2' if q else '3', '--vehicles',
            '8' if q else '64', '--profile', '--top', '16'], j / 'engine.json', bench_site=True)
        results['controllers'] = run('Controller stages in closed loop', [
            'bench/bench_controllers.py'], j / 'controllers.json')
        results['attitude'] = run('Attitude cascades per fractional method', [
            'bench/bench_attitude.py'] + (['--updates', '5000'] if q else []), None)
        results['lockstep'] = run('Lockstep ROS run', [
            'bench/bench_lockstep.py', 'constant_mass', '--duration', '4' if q else '10',
            '--repeats', '1' if q else '3'], j / 'lockstep.json')
        results['startup'] = run('Start-up', [
            'bench/bench_startup.py', 'constant_mass', '--runs', '1' if q else '3'],
            j / 'startup.json')
        results['realtime'] = run('Realtime mode', [
            'bench/bench_realtime.py', 'constant_mass', '--duration', '10' if q else '60'],
            j / 'realtime.json')
        results['recorder'] = run('Recorder throughput', [
            'bench/bench_recorder.py', '--seconds', '3' if q else '10', '--scales', '1', '4',
            '8', '16'], j / 'recorder.json')
        results['bag_writer'] = run('Bag writer per message', [
            'bench/bench_bag_writer.py', '--ticks', '5000' if q else '20000'],
            j / 'bag_writer.json')
        results['tuning'] = run('Tuning objective', [
            'bench/bench_tuning.py', '--skip-full'], None)
        results['campaign'] = run('Monte Carlo campaign on local Dask workers', [
            'bench/bench_campaign.py', '--worlds', '16' if q else '48'], j / 'campaign.json')
        results['versus'] = run('This tree against the last commit with Python cores', [
            'bench/bench_versus.py', '--repeats', '1' if q else '2'], j / 'versus.json')
    total_s = time.monotonic() - t0
    if not q:
        LAST_RUN.parent.mkdir(parents=True, exist_ok=True)
        LAST_RUN.write_text(json.dumps({'started': started.isoformat(), 'facts': facts,
                                        'total_s': total_s, 'results': results}, indent=1))
    write_doc(results, facts, started, total_s)
    print(f'\nwrote {DOC.relative_to(ROOT)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
