"""``tune_gains``: metaheuristic tuning of the attitude cascades on the ITAE criterion.

The paper's section 3.1 / Fig. 4 as a tool: every algorithm of
:mod:`quad_sim.tuning.optimizers` minimises the batched objective of
:mod:`quad_sim.tuning.objective` for the FOPI/FOPD cascade and, with the
same budget and seeds, for the PID baseline, so the comparison is fair.

Usage::

    tune_gains [--stage attitude|flight] [--algorithm abc|gwo|cs|msa|mfpa|de|all]
               [--budget N] [--seed S] [--runs R] [--controller NAME[,NAME...]|both|ablation]
               [--jobs J] [--out DIR] [--config FILE] [--conditions NAME] [--digits D]
               [--no-verify] [--quiet]

``--conditions`` flies every experiment under other flight conditions than
the tuning file's (``experiment.conditions``, default ``ideal``, for the
attitude stage; ``flight.conditions``, ``realistic``, for the flight stage).

``--stage flight`` tunes every gain of the controller sets ``fo_ib`` and
``pid`` that ``tuning.flight.bounds`` lists (the shipped file: the attitude
cascade, the position loop and the estimator, in one search) on whole
scenarios (:mod:`quad_sim.tuning.flight`), with the same algorithms,
budget, seeds and cost for both, and writes ``flight_gains_<set>.yaml``
(``run_scenario --params-file``) and a fairness check: the tuned PID against
a PID hand-set to the backstepping gains' PID equivalents. ``--controller``
names the ablation's combinations too (``fo_pid``, ``pid_ib_kalman``...,
comma-separated, or ``ablation`` for all eight; :mod:`quad_sim.analysis.ablation`
flies their files with ``--gains DIR``).

Writes into DIR:

* ``attitude_gains_<controller>.yaml``: the best gains found, a ROS 2
  parameter file for ``attitude_controller_node --ros-args --params-file``
  (also read by ``quad_common.param_spec.load_node_parameters``);
* ``convergence.png``: best cost vs evaluations, every algorithm on one axis
  (median over the seeds, min-max band), one panel per controller;
* ``results.txt`` (also printed) and ``results.json``: best, median, spread
  and standard deviation over the seeds and the wall time per algorithm;
  the winners' ITAE terms, verified with the scalar controller on the full
  6-DOF plant; the FOPID vs PID comparison; every run's convergence history.

Progress (evaluations, best cost, ETA) goes to stderr. Ctrl-C stops the
search, keeps the best found so far and still writes every output (exit
status 130). Exit status 2: configuration error.
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import os
import queue
import shlex
import signal
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from quad_common.config import ConfigError, load_vehicle

from quad_sim.analysis.ablation import COMBINATIONS
from quad_sim.conditions import DEFAULT_CONDITIONS
from quad_sim.tuning.config import (CONTROLLERS, SETS, TuningConfig, load_tuning_config,
                                    with_conditions)
from quad_sim.tuning.flight import FlightObjective, hand_set_candidate, ib_equivalent_pid
from quad_sim.tuning.objective import AttitudeObjective, TuningModelError, evaluate_scalar
from quad_sim.tuning.optimizers import ALGORITHMS, Progress, Result, StopSearch, minimize
from quad_sim.tuning.output import (parameter_file_text, parameter_sections_text,
                                    plot_convergence, round_significant, summarize, text_table)

STAGES = ('attitude', 'flight')
#: The controllers each stage tunes.
STAGE_CONTROLLERS = {'attitude': CONTROLLERS, 'flight': SETS}
#: What else --controller names in the flight stage: one ablation combination, or
#: ``ablation``, all of them (quad_sim.analysis.ablation.COMBINATIONS).
FLIGHT_COMBINATIONS = tuple(c.name for c in COMBINATIONS)


@dataclass(frozen=True)
class Job:
    """One optimiser run."""

    index: int
    controller: str
    algorithm: str
    seed: int
    budget: int
    stage: str = 'attitude'

    @property
    def label(self) -> str:
        """``'fopid abc seed 3'``."""
        return f'{self.controller} {self.algorithm} seed {self.seed}'


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return '?'
    seconds = int(round(seconds))
    return f'{seconds // 60}:{seconds % 60:02d}'


class ProgressPrinter:
    """Progress of all runs on stderr: evaluations, best cost, elapsed, ETA.

    On a terminal one line is rewritten in place (at most 5 times a second);
    otherwise a line is printed at most every 10 s and at each run's end.
    """

    def __init__(self, jobs: list[Job], quiet: bool = False, stream=None):
        self.jobs = {j.index: j for j in jobs}
        self.total = sum(j.budget for j in jobs)
        self.evals = {j.index: 0 for j in jobs}
        self.finished: set[int] = set()
        self.start = time.perf_counter()
        self.quiet = quiet
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, 'isatty', lambda: False)())
        self._last = 0.0

    @property
    def done_evaluations(self) -> int:
        """Evaluations of all runs so far."""
        return sum(self.evals.values())

    def update(self, index: int, progress: Progress, final: bool = False) -> None:
        """Record a run's progress; print if it is time."""
        self.evals[index] = progress.evaluations
        if final:
            self.finished.add(index)
        now = time.perf_counter()
        if self.quiet or (not final and now - self._last < (0.2 if self.tty else 10.0)):
            return
        self._last = now
        elapsed = now - self.start
        done = self.done_evaluations
        eta = elapsed * (self.total - done) / done if done else math.inf
        job = self.jobs[index]
        line = (f'[{len(self.finished)}/{len(self.jobs)} runs] {job.label}: '
                f'{progress.evaluations}/{progress.budget} evals, best {progress.best_f:.4g} | '
                f'total {done}/{self.total} ({100.0 * done / self.total:.0f} %), '
                f'{_duration(elapsed)} elapsed, ETA {_duration(eta)}')
        if self.tty:
            self.stream.write('\r\033[K' + line)
            if final and len(self.finished) == len(self.jobs):
                self.stream.write('\n')
        else:
            self.stream.write(line + '\n')
        self.stream.flush()

    def note(self, text: str) -> None:
        """A message on its own line."""
        if self.tty:
            self.stream.write('\r\033[K')
        self.stream.write(text + '\n')
        self.stream.flush()


# --------------------------------------------------------------------------
# Running the jobs (in this process or in worker processes)
# --------------------------------------------------------------------------

_OBJECTIVES: dict[tuple, object] = {}
_WORKER: dict = {}


def _objective(controller: str, config_path: str, conditions: Optional[str] = None,
               stage: str = 'attitude'):
    """The objective of ``controller`` in ``stage`` (``conditions``: override of the file's).

    An :class:`AttitudeObjective` (``fopid``, ``pid``) or a
    :class:`~quad_sim.tuning.flight.FlightObjective` (``fo_ib``, ``pid``).
    """
    key = (controller, config_path, conditions, stage)
    if key not in _OBJECTIVES:
        config = with_conditions(load_tuning_config(config_path, load_vehicle()), conditions)
        if stage == 'flight':
            if config.flight is None:
                raise ConfigError(config.source, 'tuning.flight', 'missing: --stage flight '
                                  'needs the flight section')
            _OBJECTIVES[key] = FlightObjective(controller, config)
        else:
            _OBJECTIVES[key] = AttitudeObjective(controller, config)
    return _OBJECTIVES[key]


def _run(job: Job, config_path: str, params: dict, callback,
         conditions: Optional[str] = None) -> Result:
    objective = _objective(job.controller, config_path, conditions, job.stage)
    return minimize(job.algorithm, objective, objective.space.bounds, job.budget, job.seed,
                    callback, **params.get(job.algorithm, {}))


def _worker_init(progress_queue, stop_event) -> None:
    # The parent owns Ctrl-C: it sets stop_event, and each run returns its best so far.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _WORKER['queue'] = progress_queue
    _WORKER['stop'] = stop_event


def _worker_run(job: Job, config_path: str, params: dict,
                conditions: Optional[str] = None) -> Result:
    last = [0.0]

    def callback(progress: Progress) -> None:
        now = time.perf_counter()
        if now - last[0] > 0.2:
            last[0] = now
            _WORKER['queue'].put((job.index, progress))
        if _WORKER['stop'].is_set():
            raise StopSearch

    return _run(job, config_path, params, callback, conditions)


def _final_progress(job: Job, result: Result) -> Progress:
    return Progress(job.algorithm, result.evaluations, job.budget, result.best_f,
                    result.best_x, result.wall_time_s)


def run_jobs(jobs: list[Job], config_path: str, params: dict, workers: int,
             printer: ProgressPrinter,
             conditions: Optional[str] = None) -> tuple[dict[int, Result], bool]:
    """Run every job; return ({job index: Result}, interrupted).

    ``conditions``: flight conditions instead of the tuning file's.

    Each run is seeded on its own, so the results do not depend on
    ``workers``. On Ctrl-C the running searches stop after their current
    batch and return their best so far; runs not yet started are skipped.
    """
    results: dict[int, Result] = {}
    if workers <= 1:
        for job in jobs:
            try:
                result = _run(job, config_path, params,
                              lambda p, i=job.index: printer.update(i, p), conditions)
            except KeyboardInterrupt:
                return results, True
            results[job.index] = result
            printer.update(job.index, _final_progress(job, result), final=True)
            if result.interrupted:
                return results, True
        return results, False

    ctx = multiprocessing.get_context('spawn')
    progress_queue = ctx.Queue()
    stop = ctx.Event()
    interrupted = False
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init,
                             initargs=(progress_queue, stop)) as pool:
        futures = {pool.submit(_worker_run, job, config_path, params, conditions): job
                   for job in jobs}
        pending = set(futures)
        while pending:
            try:
                try:
                    index, progress = progress_queue.get(timeout=0.2)
                    printer.update(index, progress)
                except queue.Empty:
                    pass
                done, pending = wait(pending, timeout=0, return_when=FIRST_COMPLETED)
                for future in done:
                    job = futures[future]
                    if future.cancelled():
                        continue
                    result = future.result()
                    results[job.index] = result
                    printer.update(job.index, _final_progress(job, result), final=True)
            except KeyboardInterrupt:
                if not interrupted:
                    interrupted = True
                    stop.set()
                    for future in pending:
                        future.cancel()
                    printer.note('tune_gains: interrupted; keeping the best so far '
                                 '(running searches stop after their current batch)')
    return results, interrupted


# --------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------

def _exported_vector(objective: AttitudeObjective, x: np.ndarray, digits: int) -> np.ndarray:
    """``x`` as written to the parameter file: orders on their grid, gains rounded."""
    params = objective.space.parameters(x)
    lower, upper = objective.space.bounds.T
    values = np.array([round_significant(v, digits) for v in params.values()])
    return objective.space.vector(objective.space.parameters(np.clip(values, lower, upper)))


def _parameter_values(objective: AttitudeObjective, x: np.ndarray) -> dict:
    """The section to write: the base file's values, then the tuned ones."""
    values = {'controller': objective.controller}
    for name, value in objective.base_parameters().items():
        if name != 'controller' and name not in objective.space.names:
            values[name] = value
    values.update(objective.space.parameters(x))
    return values


def _history_list(result: Result) -> list:
    return [[int(e), float(f) if math.isfinite(f) else None] for e, f in result.history]


def _finite(v: float) -> Optional[float]:
    return float(v) if math.isfinite(v) else None


def versus_shipped(best_cost: float, shipped_cost: float, shipped_file: str) -> str:
    """One plain sentence: is the best found better than the gains the project ships?"""
    if best_cost < shipped_cost:
        return (f'better than the shipped {shipped_file} gains: cost {best_cost:.4g} vs '
                f'{shipped_cost:.4g} ({100 * (1 - best_cost / shipped_cost):.1f} % lower)')
    ratio = best_cost / shipped_cost if shipped_cost > 0 else math.inf
    return (f'WORSE than the shipped {shipped_file} gains: cost {best_cost:.4g} vs '
            f'{shipped_cost:.4g} ({ratio:.3g} times higher); keep the shipped gains (a larger '
            '--budget or more --runs may find better ones); the file is written to be '
            'inspected, not flown')


def _summarize_runs(lines: list, data: dict, jobs: list[Job], results: dict[int, Result],
                    objectives: dict, seed_count: int, cost_unit: str, current_line):
    """Per controller: the table of every algorithm's runs, the shipped gains' cost line
    (``current_line(objective, row)``); fills ``data``; returns (histories, winners)."""
    histories: dict[str, dict[str, list]] = {}
    winners = {}
    for controller, objective in objectives.items():
        histories[controller] = {}
        rows = []
        for algorithm in dict.fromkeys(j.algorithm for j in jobs if j.controller == controller):
            runs = [(j, results[j.index]) for j in jobs
                    if j.controller == controller and j.algorithm == algorithm
                    and j.index in results]
            if not runs:
                continue
            histories[controller][algorithm] = [r.history for _, r in runs]
            stats = summarize([r.best_f for _, r in runs])
            wall = [r.wall_time_s for _, r in runs]
            rows.append((algorithm, stats['runs'], stats['best'], stats['median'],
                         stats['worst'], stats['spread'], stats['std'],
                         sum(wall) / len(wall), sum(r.evaluations for _, r in runs)))
            data['summary'].setdefault(controller, {})[algorithm] = {
                **{k: _finite(v) if isinstance(v, float) else v for k, v in stats.items()},
                'wall_time_s_mean': sum(wall) / len(wall), 'wall_time_s_total': sum(wall)}
            for job, r in runs:
                data['runs'].append({
                    'controller': controller, 'algorithm': algorithm, 'seed': job.seed,
                    'best_cost': _finite(r.best_f), 'evaluations': r.evaluations,
                    'wall_time_s': r.wall_time_s, 'interrupted': r.interrupted,
                    'best_parameters': objective.space.parameters(r.best_x),
                    'history': _history_list(r)})
                if controller not in winners or r.best_f < winners[controller][1].best_f:
                    winners[controller] = (job, r)
        lines.append('')
        lines.append(text_table(
            f'{controller.upper()}: {objective.space.dimension} parameters, cost over '
            f'{seed_count} seed(s) ({cost_unit})',
            ('algorithm', 'runs', 'best', 'median', 'worst', 'spread', 'std', 'wall_s/run',
             'evals'), rows))
        current = objective.evaluate(objective.current_vector()).row(0)
        data['summary'].setdefault(controller, {})['current_config'] = current
        lines.append(current_line(objective, current))
    return histories, winners


def write_report(out: Path, command: str, config: TuningConfig, jobs: list[Job],
                 results: dict[int, Result], objectives: dict[str, AttitudeObjective],
                 budget: int, digits: int, verify: bool, interrupted: bool) -> str:
    """Write the parameter files, plot, table and JSON; return the table text."""
    seeds = sorted({j.seed for j in jobs})
    labels = ', '.join(e.label for e in next(iter(objectives.values())).experiments)
    conditions = config.experiment.conditions
    # Ideal (the default) says nothing, as before conditions existed.
    under = '' if conditions == DEFAULT_CONDITIONS else f', under {conditions} conditions'
    lines = [f'tune_gains: {command}',
             f'budget {budget} evaluations per run, seeds {seeds}, experiments {labels} '
             f'({config.experiment.duration_s:g} s each{under}, {config.source})']
    if interrupted:
        lines.append('INTERRUPTED: results are the best found before Ctrl-C')
    data = {'command': command, 'config': config.source, 'conditions': conditions,
            'budget': budget, 'seeds': seeds,
            'interrupted': interrupted, 'runs': [], 'summary': {}, 'winners': {}}
    histories, winners = _summarize_runs(
        lines, data, jobs, results, objectives, len(seeds), 'rad s^2',
        lambda objective, current: (
            f'current {objective.params_path.name} gains: cost {current["cost"]:.4g}, '
            f'steps ITAE {current["step_itae"]:.4g}, moments ITAE '
            f'{current["moment_itae"]:.4g}'))
    comparison = []
    for controller, (job, result) in winners.items():
        objective = objectives[controller]
        x = _exported_vector(objective, result.best_x, digits)
        batched = objective.evaluate(x).row(0)
        scalar = evaluate_scalar(objective, x).row(0) if verify else None
        values = _parameter_values(objective, x)
        verdict = versus_shipped(batched['cost'],
                                 data['summary'][controller]['current_config']['cost'],
                                 objective.params_path.name)
        header = [
            f'attitude_controller_node parameters ({controller}): the best of tune_gains.',
            verdict,
            f'Command: {command}',
            f'Winner: {job.algorithm}, seed {job.seed}, {result.evaluations} evaluations; '
            f'cost {batched["cost"]:.6g} rad s^2 (steps ITAE {batched["step_itae"]:.6g}, '
            f'moments ITAE {batched["moment_itae"]:.6g}).',
            f'Experiments and bounds: {config.source}; untuned values from '
            f'{objective.params_path.name}.',
            'Use: attitude_controller_node --ros-args --params-file <this file>',
        ]
        path = out / f'attitude_gains_{controller}.yaml'
        path.write_text(parameter_file_text(values, header), encoding='utf-8')
        data['winners'][controller] = {
            'algorithm': job.algorithm, 'seed': job.seed, 'file': str(path),
            'search_cost': _finite(result.best_f), 'parameters': objective.space.parameters(x),
            'batched': batched, 'scalar_plant': scalar,
            'better_than_shipped': batched['cost'] < data['summary'][controller][
                'current_config']['cost'], 'versus_shipped': verdict}
        verified = (f'{scalar["cost"]:.6g} (rel. diff '
                    f'{abs(scalar["cost"] - batched["cost"]) / abs(batched["cost"]):.1e})'
                    if scalar is not None else 'not run')
        comparison.append((controller, job.algorithm, job.seed, batched['cost'],
                           batched['step_itae'], batched['moment_itae'], verified, path.name))
    if comparison:
        lines.append('')
        lines.append(text_table(
            'best gains (as written, rounded to the file), ITAE in rad s^2',
            ('controller', 'algorithm', 'seed', 'cost', 'steps_ITAE', 'moments_ITAE',
             'cost on the full plant (scalar)', 'file'), comparison))
        for controller, winner in data['winners'].items():
            lines.append(f'{controller}: {winner["versus_shipped"]}')
    if 'fopid' in winners and 'pid' in winners:
        f_step = data['winners']['fopid']['batched']['step_itae']
        p_step = data['winners']['pid']['batched']['step_itae']
        f_cost = data['winners']['fopid']['batched']['cost']
        p_cost = data['winners']['pid']['batched']['cost']
        data['fopid_vs_pid'] = {'fopid_step_itae': f_step, 'pid_step_itae': p_step,
                                'step_itae_ratio': f_step / p_step,
                                'fopid_cost': f_cost, 'pid_cost': p_cost}
        lines.append(f'FOPID vs PID, same budget and seeds: steps ITAE {f_step:.4g} vs '
                     f'{p_step:.4g} rad s^2 (FOPID/PID = {f_step / p_step:.3f}); cost '
                     f'{f_cost:.4g} vs {p_cost:.4g}')
    return _write_results(out, lines, data, histories, budget, seeds)


def _flight_figures(row: dict) -> str:
    """The figures of a :class:`~quad_sim.tuning.flight.FlightEvaluation` row, in words."""
    words = {'takeoff_itae': ('take-off ITAE', 1.0, '.4g', 'm s^2'),
             'drop_deviation': ('drop', 1e3, '.1f', 'mm'),
             'disturbance_deviation': ('disturbance', 1e3, '.1f', 'mm'),
             'path_error': ('path RMS', 1e3, '.1f', 'mm'),
             'heading_itae': ('heading ITAE', 1.0, '.4g', 'rad s^2')}
    parts = []
    for key, value in row.items():        # a flight's label: TERM or TERM/SCENARIO
        term, _, scenario = key.partition('/')
        if term in words:
            label, scale, spec, unit = words[term]
            parts.append(f'{label}{" " + scenario if scenario else ""} '
                         f'{scale * value:{spec}} {unit}')
    parts += [f'thrust chatter {row["chatter_n"]:.2f} N']
    if 'torque_chatter_n_m' in row:
        parts += [f'torque chatter {row["torque_chatter_n_m"]:.2f} N m',
                  f'take-off and heading overshoot {row["overshoot_excess_pct"]:.1f} % '
                  'beyond the bound']
    parts += [f'{row["tilt_limit_s"]:.2f} s at the tilt limit', f'{row["diverged"]} diverged']
    if math.isfinite(row.get('mass_error', math.nan)):
        parts.append(f'm-hat {100 * row["mass_error"]:.1f} % off at a flight\'s end (worst)')
    if 'ideal' in row:
        parts.append(f'[under ideal, in the cost: {row["ideal"]["cost"]:.4g}: '
                     f'{_flight_figures(row["ideal"])}]')
    return ', '.join(parts)


def _flight_sections(objective: FlightObjective, x: np.ndarray) -> dict:
    """``{'/quad/<node>': values}``: the set file's values of the tuned nodes, then x's."""
    tuned = objective.node_values(x)
    sections = {}
    for node, base in objective.base_parameters().items():
        if not base and node not in tuned:
            continue                      # the pid set has no estimator
        values = dict(base)
        values.update(tuned.get(node, {}))
        sections[f'/quad/{node}'] = values
    return sections


def write_flight_report(out: Path, command: str, config: TuningConfig, jobs: list[Job],
                        results: dict[int, Result], objectives: dict[str, FlightObjective],
                        budget: int, digits: int, interrupted: bool) -> str:
    """The flight stage's parameter files, fairness check, plot, table and JSON."""
    seeds = sorted({j.seed for j in jobs})
    flight = next(iter(objectives.values())).flight
    flights = ', '.join(f'{f.scenario} {f.duration_s:g} s ({f.term} x {f.weight:g})'
                        for f in flight.flights)
    lines = [f'tune_gains: {command}',
             f'budget {budget} evaluations per run, seeds {seeds}; flights {flights}; under '
             f'{flight.conditions} conditions, noise seeds {list(flight.noise_seeds)} '
             f'({config.source})']
    if interrupted:
        lines.append('INTERRUPTED: results are the best found before Ctrl-C')
    data = {'command': command, 'stage': 'flight', 'config': config.source,
            'conditions': flight.conditions, 'noise_seeds': list(flight.noise_seeds),
            'budget': budget, 'seeds': seeds, 'interrupted': interrupted, 'runs': [],
            'summary': {}, 'winners': {}}
    histories, winners = _summarize_runs(
        lines, data, jobs, results, objectives, len(seeds), 'cost units',
        lambda objective, current: (f'current {objective.params_path.name} gains: cost '
                                    f'{current["cost"]:.4g}: {_flight_figures(current)}'))
    rows = []
    for controller, (job, result) in winners.items():
        objective = objectives[controller]
        x = _exported_vector(objective, result.best_x, digits)
        tuned = objective.evaluate(x).row(0)
        ideal = _objective(controller, config.source, 'ideal', 'flight').evaluate(x).row(0)
        shipped = data['summary'][controller]['current_config']['cost']
        verdict = versus_shipped(tuned['cost'], shipped, objective.params_path.name)
        within = (f' (the flights under {flight.conditions} plus {flight.ideal_weight:g} x '
                  'their cost under ideal)' if 'ideal' in tuned else
                  f' under {flight.conditions}')
        header = [f'gains of the {controller} set: the best of '
                  'tune_gains --stage flight.', verdict, f'Command: {command}',
                  f'Winner: {job.algorithm}, seed {job.seed}, {result.evaluations} evaluations; '
                  f'cost {tuned["cost"]:.6g}{within}; {ideal["cost"]:.6g} under ideal.',
                  f'Flights, cost and bounds: {config.source}; other values '
                  f'from {objective.params_path.name}.',
                  f'Use: run_scenario SCENARIO --controller {controller} --params-file '
                  '<this file>']
        path = out / f'flight_gains_{controller}.yaml'
        path.write_text(parameter_sections_text(_flight_sections(objective, x), header),
                        encoding='utf-8')
        data['winners'][controller] = {
            'algorithm': job.algorithm, 'seed': job.seed, 'file': str(path),
            'search_cost': _finite(result.best_f),
            'parameters': {k: v for node in objective.node_values(x).values()
                           for k, v in node.items()},
            'tuned': tuned, 'ideal': ideal, 'versus_shipped': verdict}
        rows.append((controller, job.algorithm, job.seed, tuned['cost'], ideal['cost'],
                     _flight_figures(tuned), path.name))
    if rows:
        lines.append('')
        lines.append(text_table(
            f'best gains (as written), figures under {flight.conditions} (mean over the '
            'noise seeds); cost under ideal beside (in the cost times ideal_weight '
            f'{flight.ideal_weight:g})', (
                'set', 'algorithm', 'seed', 'cost', 'cost_ideal', 'figures', 'file'), rows))
        for controller, winner in data['winners'].items():
            lines.append(f'{controller}: {winner["versus_shipped"]}')
    if 'fo_ib' in winners and 'pid' in winners:
        lines.append('')
        lines.append(_fairness_check(data, objectives, config, digits))
    return _write_results(out, lines, data, histories, budget, seeds)


def _fairness_check(data: dict, objectives: dict, config: TuningConfig, digits: int) -> str:
    """The tuned PID against a PID hand-set to the tuned backstepping gains' equivalents.

    A tuned PID worse than that hand-set one means the PID search was not
    fair yet (its budget or bounds), not that backstepping is better.
    """
    pid = objectives['pid']
    ib = data['winners']['fo_ib']['parameters']
    equivalent = {k: round_significant(v, digits) for k, v in ib_equivalent_pid(ib).items()}
    hand = pid.evaluate(hand_set_candidate(pid, equivalent)).row(0)
    tuned = data['winners']['pid']['tuned']
    holds = tuned['cost'] <= hand['cost']
    data['fairness'] = {'ib_equivalent_pid': equivalent, 'hand_set': hand,
                        'tuned_pid_cost': tuned['cost'], 'holds': holds}
    gains = ', '.join(f'{k.split(".", 1)[1]} {v:.4g}' for k, v in equivalent.items())
    return (f'fairness: the tuned PID (cost {tuned["cost"]:.4g}) is '
            f'{"at least as good as" if holds else "WORSE than"} a PID hand-set to the tuned '
            f'backstepping gains\' PID equivalents ({gains}; integral limits as '
            f'{pid.params_path.name}): cost {hand["cost"]:.4g}, {_flight_figures(hand)}'
            + ('' if holds else '. The PID search is not fair yet: raise its budget or '
               'widen its bounds before comparing.'))


def _write_results(out: Path, lines: list, data: dict, histories: dict, budget: int,
                   seeds: list) -> str:
    """convergence.png, results.txt and results.json; return the text."""
    if histories:
        plot_convergence(out / 'convergence.png', histories, budget,
                         f'tune_gains: best cost vs evaluations (budget {budget}, '
                         f'seeds {seeds[0]}..{seeds[-1]})')
    text = '\n'.join(lines) + '\n'
    (out / 'results.txt').write_text(text, encoding='utf-8')
    (out / 'results.json').write_text(json.dumps(data, indent=1) + '\n', encoding='utf-8')
    return text


# --------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------

def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog='tune_gains', description='Tune the FOPI/FOPD attitude cascade (and the PID '
        'baseline with the same budget) on the ITAE criterion with metaheuristics.')
    p.add_argument('--stage', default='attitude', choices=STAGES,
                   help='attitude: the cascades on attitude experiments (default); flight: '
                   'every gain tuning.flight.bounds lists of each set, on whole scenarios')
    p.add_argument('--algorithm', default='all', choices=[*ALGORITHMS, 'all'],
                   help='optimiser, or all of them (default: all)')
    p.add_argument('--budget', type=int, default=None,
                   help='objective evaluations per run (default: tuning.yaml search.budget)')
    p.add_argument('--seed', type=int, default=1, help='first seed (default 1)')
    p.add_argument('--runs', type=int, default=None,
                   help='seeds per algorithm: seed, seed+1, ... (default: search.runs)')
    p.add_argument('--controller', default='both', metavar='NAME[,NAME...]',
                   help='controller to tune: fopid or pid (attitude stage), fo_ib or pid '
                   '(flight stage); default both, with the same budget. The flight stage '
                   'also tunes the ablation\'s combinations (fo_pid, pid_ib_kalman..., '
                   'comma-separated) or, with ablation, all eight')
    p.add_argument('--jobs', type=int, default=None,
                   help='worker processes (default: the number of CPUs)')
    p.add_argument('--out', default='runs/tune_gains', help='output directory')
    p.add_argument('--config', default=None, help='tuning file (default config/tuning.yaml)')
    p.add_argument('--conditions', default=None, metavar='NAME',
                   help='flight conditions of every experiment: a name of config/conditions/ '
                   '(ideal, realistic) or a file (default: the tuning file\'s '
                   'experiment.conditions, ideal)')
    p.add_argument('--digits', type=int, default=6,
                   help='significant digits of the gains written (default 6)')
    p.add_argument('--no-verify', dest='verify', action='store_false',
                   help='skip re-flying the winners with the scalar controller on the full plant')
    p.add_argument('--quiet', action='store_true', help='no progress on stderr')
    return p


def main(argv: Optional[list[str]] = None) -> int:
    """Entry point of ``tune_gains``."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = _parser().parse_args(argv)
    for name in ('budget', 'runs', 'jobs', 'digits'):
        value = getattr(args, name)
        if value is not None and value < 1:
            print(f'tune_gains: --{name} must be >= 1, got {value}', file=sys.stderr)
            return 2
    if args.seed < 0:
        print(f'tune_gains: --seed must be >= 0, got {args.seed}', file=sys.stderr)
        return 2
    stage_controllers = STAGE_CONTROLLERS[args.stage]
    known = (*stage_controllers, 'both') if args.stage == 'attitude' else (
        *FLIGHT_COMBINATIONS, 'both', 'ablation')
    names = args.controller.split(',')
    unknown = [name for name in names if name not in known]
    if unknown or (len(names) > 1 and {'both', 'ablation'} & set(names)):
        print(f'tune_gains: --controller {args.controller} is not tuned by the {args.stage} '
              f'stage (its controllers: {", ".join(known)}; several comma-separated)',
              file=sys.stderr)
        return 2
    controllers = {'both': list(stage_controllers),
                   'ablation': list(FLIGHT_COMBINATIONS)}.get(args.controller,
                                                              list(dict.fromkeys(names)))
    algorithms = list(ALGORITHMS) if args.algorithm == 'all' else [args.algorithm]
    try:
        config = with_conditions(load_tuning_config(args.config, load_vehicle()),
                                 args.conditions)
        config_path = config.source
        objectives = {c: _objective(c, config_path, args.conditions, args.stage)
                      for c in controllers}
    except ConfigError as exc:
        print(f'tune_gains: configuration error: {exc}', file=sys.stderr)
        return 2
    budget = args.budget if args.budget is not None else config.budget
    runs = args.runs if args.runs is not None else config.runs
    jobs = [(c, a, args.seed + r) for c in controllers for a in algorithms for r in range(runs)]
    jobs = [Job(i, c, a, seed, budget, args.stage) for i, (c, a, seed) in enumerate(jobs)]
    workers = min(args.jobs if args.jobs is not None else (os.cpu_count() or 1), len(jobs))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    command = shlex.join(['tune_gains', *argv])
    printer = ProgressPrinter(jobs, args.quiet)
    printer.note(f'tune_gains: {len(jobs)} runs ({", ".join(controllers)} x '
                 f'{", ".join(algorithms)} x {runs} seed(s)), {budget} evaluations each, '
                 f'{workers} process(es) -> {out}')
    start = time.perf_counter()
    results, interrupted = run_jobs(jobs, config_path, config.algorithm_params, workers,
                                    printer, args.conditions)
    elapsed = time.perf_counter() - start
    try:
        if args.stage == 'flight':
            text = write_flight_report(out, command, config, jobs, results, objectives,
                                       budget, args.digits, interrupted)
        else:
            text = write_report(out, command, config, jobs, results, objectives, budget,
                                args.digits, args.verify, interrupted)
    except TuningModelError as exc:
        print(f'tune_gains: verification on the full plant failed: {exc}', file=sys.stderr)
        return 1
    print(text + f'wall time {_duration(elapsed)} ({elapsed:.1f} s) with {workers} '
          f'process(es); outputs in {out}')
    return 130 if interrupted else 0


if __name__ == '__main__':
    sys.exit(main())
