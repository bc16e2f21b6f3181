"""``make_paper``: fly every scenario of the paper and rebuild its figures and claims.

    make_paper [--out DIR] [--reuse]

For each of :data:`quad_sim.analysis.paper.SCENARIOS` and each conditions
(``ideal``, ``realistic``) it runs ``run_scenario SCENARIO --compare
--conditions C`` (``spraying_known_rate``, which only the proposed set can
fly, without ``--compare``; lockstep, every node its own process, recorded; the
command's own output goes to ``DIR/logs/``), then reads the bags and writes
``DIR/fig*.png`` (``ideal``), ``DIR/realistic/fig*.png`` and ``DIR/paper.md``
(:mod:`quad_sim.analysis.paper`). ``--reuse`` keeps the runs whose reports
exist and flies only the rest. A progress line per run, and the total wall
time, go to standard output.

Exit status: 0 when every run flew and the paper was written (a controller
that fails a scenario's criteria is a result, not an error); 1 if a run
failed (its log is named) or a run's bag or report cannot be read (the
message names it); 2 for bad arguments.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path
from typing import Optional, Sequence

from quad_common.isolation import find_executable

from quad_sim.analysis import paper
from quad_sim.analysis.report import REPORT_ERRORS


def _clock(seconds: float) -> str:
    minutes, s = divmod(int(round(seconds)), 60)
    return f'{minutes}:{s:02d}'


def fly(out: Path, scenario: str, conditions: str, log: Path) -> int:
    """``run_scenario SCENARIO --compare`` into ``flight_dir`` (a scenario flown by one set:
    ``run_scenario SCENARIO`` into its directory there); its exit status."""
    target = paper.flight_dir(out, scenario, conditions)
    sets = paper.sets_of(scenario)
    command = [str(find_executable('quad_sim', 'run_scenario')), scenario,
               *(('--compare',) if len(sets) > 1 else ()),
               '--conditions', conditions, '--no-fail-on-criteria',
               '--out', str(target if len(sets) > 1 else target / sets[0])]
    log.parent.mkdir(parents=True, exist_ok=True)
    with open(log, 'w', encoding='utf-8') as stream:
        stream.write('$ ' + ' '.join(command) + '\n')
        stream.flush()
        return subprocess.run(command, stdout=stream, stderr=subprocess.STDOUT,
                              stdin=subprocess.DEVNULL).returncode


def _flown(out: Path, scenario: str, conditions: str) -> bool:
    d = paper.flight_dir(out, scenario, conditions)
    return all((d / s / 'report.json').is_file() for s in paper.sets_of(scenario))


def run(out: Path, scenarios: Sequence[str], conditions: Sequence[str], reuse: bool,
        stream=None) -> int:
    """Fly what is missing, then write the figures and ``paper.md``; the exit status."""
    stream = stream or sys.stdout
    jobs = [(s, c) for s in scenarios for c in conditions]
    start = time.monotonic()
    for n, (scenario, cond) in enumerate(jobs, 1):
        head = f'[{n}/{len(jobs)}] {scenario}, {cond}'
        if reuse and _flown(out, scenario, cond):
            stream.write(f'{head}: kept (--reuse)\n')
            continue
        stream.write(f'{head}: flying {" and ".join(paper.sets_of(scenario))} ...')
        stream.flush()
        t0 = time.monotonic()
        log = out / 'logs' / f'{scenario}-{cond}.log'
        status = fly(out, scenario, cond, log)
        if status != 0:
            stream.write(f' failed (exit {status}); see {log}\n')
            return 1
        elapsed = time.monotonic() - start
        stream.write(f' {time.monotonic() - t0:.0f} s (total {_clock(elapsed)})\n')
        stream.flush()
    flights = paper.load_flights(out, scenarios, conditions)
    written = paper.write_figures(out, flights, conditions)
    total = time.monotonic() - start
    flown = (f'Flown by `make paper` (`make_paper --out {out}`): {len(jobs)} `run_scenario` '
             f'runs, {sum(len(paper.sets_of(s)) for s, _ in jobs)} flights.')
    (out / 'paper.md').write_text(paper.paper_markdown(flights, conditions, flown),
                                  encoding='utf-8')
    stream.write(f'wrote {len(written)} figures and {out / "paper.md"} in {_clock(total)} '
                 f'({total:.0f} s of wall time)\n')
    return 0


def main(argv: Optional[list[str]] = None) -> int:
    """Entry point of ``make_paper``."""
    parser = argparse.ArgumentParser(
        prog='make_paper', description='Fly every scenario of the paper under ideal and '
        'realistic conditions and write its figures and claims table from the bags.')
    parser.add_argument('--out', default='runs/paper', help='output directory '
                        '(default: runs/paper)')
    parser.add_argument('--reuse', action='store_true',
                        help='keep the runs already flown into --out; fly only the rest')
    args = parser.parse_args(argv)
    try:
        return run(Path(args.out), paper.SCENARIOS, paper.CONDITIONS, args.reuse)
    except (paper.PaperError, *REPORT_ERRORS) as exc:
        print(f'make_paper: error: {exc}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print('\nmake_paper: interrupted; `make_paper --reuse` flies only the missing runs',
              file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
