"""The paper's figures and claims, rebuilt from the bags of ``make paper``'s flights.

Pure analysis: :mod:`quad_sim.paper_cli` flies the runs (``run_scenario
SCENARIO --compare`` under each of :data:`CONDITIONS`) into
``ROOT/flights/<scenario>-<conditions>/<set>/``; this module reads each
run's bag (:func:`quad_sim.analysis.report.load_run`) and ``report.json``
and writes

- the ten figures of the paper, one file each, named by the figure
  (:data:`FIGURES`), at the width of a journal column, both controller sets
  overlaid: ``ROOT/`` under ``ideal`` (the paper's world) and
  ``ROOT/realistic/`` under ``realistic``;
- ``ROOT/paper.md``: the claims table (the paper's claim and number, ours
  under each conditions, a verdict computed by a stated rule), the numbers
  behind Fig. 7b, 9, 10 and 11, and the paper's errata and ambiguities with
  how the project resolves each (:data:`ERRATA`).

Every number is measured from a bag; the verdict rules are in the table
beside the numbers, so a reader can disagree with a rule without re-flying.
The paper: "Integral Backstepping-based Nonlinear Flight Control Strategy
for Quadrotor Aerial Robot with Unknown Mass"; its figures and equations are
referred to by number.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Optional, Sequence

import numpy as np

from quad_sim.analysis import metrics
from quad_sim.analysis.report import RunData, load_run

#: Fig. 10's scenario: the paper's "within 0.7 m" read as 0.7 m/s^2 (its YAML says why).
DISTURBANCE = 'disturbance_paper'
#: Fig. 9 again with Eq. (33)'s known rate a: the estimator told the commanded flow.
KNOWN_RATE = 'spraying_known_rate'
#: The scenarios ``make paper`` flies, in flying order (cheap ones first).
SCENARIOS = ('constant_mass', 'heading', 'airdrop', 'spraying', KNOWN_RATE, DISTURBANCE,
             'rectangle', 'spiral')
#: ``ideal``: the paper's assumptions; ``realistic``: estimated state, rotor lag, mismatch.
CONDITIONS = ('ideal', 'realistic')
#: The compared controller sets, proposed first (quad_sim.scenario.CONTROLLER_SETS).
SETS = ('fo_ib', 'pid')
#: The proposed set flying KNOWN_RATE, drawn beside the sets on Fig. 9.
KNOWN_A = 'fo_ib, a known'
LABELS = {'fo_ib': 'FOPI/FOPD + IB (proposed)', 'pid': 'PID',
          KNOWN_A: 'proposed, a = commanded flow (Eq. 33)'}
COLORS = {'fo_ib': 'tab:blue', 'pid': 'tab:red', KNOWN_A: 'tab:green'}
#: Attitude band of the Fig. 7b settling figure: |angle| within it from then on, deg.
ATTITUDE_BAND_DEG = 0.5
#: A yaw setpoint change larger than this is a step (heading scenario), rad.
YAW_STEP_RAD = 0.1
#: Position band of the Fig. 10 recovery time, m (the paper's "< 0.01 m" of Fig. 8b).
RECOVERY_BAND_M = 0.01
#: Window before the next drop over which the PID's altitude residual is averaged, s.
RESIDUAL_WINDOW_S = 1.0
PAPER_TITLE = ('Integral Backstepping-based Nonlinear Flight Control Strategy for Quadrotor '
               'Aerial Robot with Unknown Mass')
#: Mass settling of the paper's Fig. 6, s.
PAPER_MASS_SETTLING_S = 5.425
#: The paper's altitude effect of a 2.5 kg drop (Fig. 8b), m.
PAPER_DROP_EFFECT_M = 0.01

#: Column width of a two-column journal, inches; figures are drawn at it.
COLUMN_IN = 3.5
_STYLE = {'font.size': 7.5, 'axes.titlesize': 7.5, 'axes.labelsize': 7.5,
          'legend.fontsize': 6.5, 'xtick.labelsize': 6.5, 'ytick.labelsize': 6.5,
          'lines.linewidth': 1.0, 'axes.grid': True, 'grid.alpha': 0.3,
          'savefig.dpi': 250}


class PaperError(ValueError):
    """A flight ``make paper`` needs is missing or has no report."""


@dataclass(frozen=True)
class Flight:
    """One controller set's run of one scenario under one conditions."""

    run: RunData
    report: dict


Flights = Mapping[tuple[str, str], Mapping[str, Flight]]


def sets_of(scenario: str) -> tuple[str, ...]:
    """The controller sets ``make paper`` flies ``scenario`` with (KNOWN_RATE: the
    proposed only; the PID has no estimator to tell)."""
    return ('fo_ib',) if scenario == KNOWN_RATE else SETS


def flight_dir(root: Path, scenario: str, conditions: str) -> Path:
    """Where ``run_scenario SCENARIO --compare`` writes its sets' directories."""
    return Path(root) / 'flights' / f'{scenario}-{conditions}'


def load_flights(root: Path, scenarios: Sequence[str] = SCENARIOS,
                 conditions: Sequence[str] = CONDITIONS) -> dict:
    """Every set's bag and report under ``root``: ``{(scenario, conditions): {set: Flight}}``.

    Raises PaperError naming the first missing run.
    """
    flights: dict = {}
    for scenario in scenarios:
        for cond in conditions:
            runs = {}
            for name in sets_of(scenario):
                d = flight_dir(root, scenario, cond) / name
                report = d / 'report.json'
                if not report.is_file():
                    raise PaperError(f'{d}: no report.json (was {scenario} flown under {cond}?)')
                runs[name] = Flight(load_run(d / 'bag', label=LABELS[name]),
                                    json.loads(report.read_text(encoding='utf-8')))
            flights[(scenario, cond)] = runs
    return flights


# -- numbers from the bags ---------------------------------------------------------------
def _get(mapping: Optional[Mapping], *keys):
    for key in keys:
        if not isinstance(mapping, Mapping):
            return None
        mapping = mapping.get(key)
    return mapping


def attitude_settling(run: RunData, t_from_s: float = 0.0) -> dict:
    """Roll and pitch of a take-off (Fig. 7b): peak |angle| (deg) and when it stays within
    :data:`ATTITUDE_BAND_DEG` of level (s after ``t_from_s``; None: never)."""
    t = run.euler_rad.t_s
    out = {}
    sel = t >= t_from_s
    for k, name in enumerate(('roll', 'pitch')):
        deg = np.degrees(run.euler_rad.values[sel, k])
        settle = metrics.time_to_stay_within(t[sel], deg, ATTITUDE_BAND_DEG)
        out[name] = {'peak_deg': float(np.max(np.abs(deg))),
                     'settling_s': None if settle is None else settle - t_from_s}
    return out


def yaw_steps(run: RunData) -> list[dict]:
    """Each yaw setpoint step (heading scenario): size (rad), settling time (2 % band, s),
    overshoot (% of the step), from the recorded attitude setpoint and attitude."""
    sp = run.attitude_setpoint_rad
    if sp is None:
        return []
    yaw_sp = sp.values[:, 2]
    jumps = np.flatnonzero(np.abs(np.diff(yaw_sp)) > YAW_STEP_RAD) + 1
    t, yaw = run.euler_rad.t_s, run.euler_rad.values[:, 2]
    steps = []
    for n, i in enumerate(jumps):
        t_step = float(sp.t_s[i])
        t_end = float(sp.t_s[jumps[n + 1]]) if n + 1 < len(jumps) else float(t[-1])
        result = metrics.step_response(t, yaw, float(yaw_sp[i]), t_step, t_end)
        steps.append({'t_s': t_step, 'step_rad': result.step_m,
                      'settling_time_s': result.settling_time_s,
                      'overshoot_pct': result.overshoot_pct})
    return steps


def force_recovery(run: RunData) -> dict:
    """Fig. 10: per axis the peak |position error| from the first force on (m), and the
    longest time after a force change until the error stays within
    :data:`RECOVERY_BAND_M` (s; None if an interval ends outside it)."""
    t = run.signals.position.t_s
    error = run.signals.position.values - metrics.reference_signal(run.signals, t)
    # Each interval runs from one change to the next (the sample at a change is the next
    # interval's); the last one to the end of the run.
    changes = list(run.signals.force_event_times_s) + [math.inf]
    first = changes[0]
    if first == math.inf:          # no force applied: nothing to recover from
        return {axis: {'peak_m': None, 'recovery_s': None} for axis in metrics.AXES}
    out = {}
    for k, axis in enumerate(metrics.AXES):
        sel = t >= first
        worst: Optional[float] = 0.0
        for a, b in zip(changes[:-1], changes[1:]):
            win = (t >= a) & (t < b)
            back = metrics.time_to_stay_within(t[win], error[win, k], RECOVERY_BAND_M)
            worst = None if back is None or worst is None else max(worst, back - a)
        out[axis] = {'peak_m': float(np.max(np.abs(error[sel, k]))), 'recovery_s': worst}
    return out


def drop_residuals(run: RunData) -> list[float]:
    """Mean |z - z_ref| over the last :data:`RESIDUAL_WINDOW_S` before each next drop (or
    the end), m: whether a controller brings z back after each drop (Fig. 8b)."""
    t = run.signals.position.t_s
    z_err = (run.signals.position.values[:, 2]
             - metrics.reference_signal(run.signals, t)[:, 2])
    drops = [c[0] for c in metrics.mass_change_events(run.signals) if c[1] == 'drop']
    ends = drops[1:] + [float(t[-1])]
    out = []
    for end in ends:
        win = (t > end - RESIDUAL_WINDOW_S) & (t <= end)
        out.append(float(np.mean(np.abs(z_err[win]))))
    return out


# -- the claims --------------------------------------------------------------------------
@dataclass(frozen=True)
class Claim:
    """One row of the claims table: what the paper says and what we measured."""

    claim: str
    paper: str
    rule: str
    measured: Mapping[str, str]     # conditions -> our numbers, as text
    holds: Mapping[str, bool]       # conditions -> the rule's answer


def mass_tracking(run: RunData) -> Optional[tuple[float, float]]:
    """(RMS, max) of |m̂ - m| from the first flow's start to the run's end, kg; None
    without an estimate or a flow. m is the true mass interpolated at each estimate's stamp
    (a flow changes it smoothly)."""
    est, true = run.signals.mass_estimate, run.signals.true_mass
    starts = [f.start_time_s for f in run.signals.flows]
    if est is None or true is None or not starts:
        return None
    late = est.t_s >= min(starts)
    if not late.any():
        return None
    error = np.abs(est.values[late] - np.interp(est.t_s[late], true.t_s, true.values))
    return float(np.sqrt(np.mean(error ** 2))), float(np.max(error))


def _fmt(value: Optional[float], spec: str, unit: str = '', none: str = 'never') -> str:
    """``value`` as text; ``none`` for None (a time that never came, by default)."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return none
    return f'{value:{spec}}{unit}'


def _triple(values: Sequence[Optional[float]], spec: str, unit: str, none: str = 'never'
            ) -> str:
    return '/'.join(_fmt(v, spec, none=none) for v in values) + unit


def _step_values(report: Mapping, key: str) -> list[Optional[float]]:
    return [_get(report, 'step', 'axes', axis, key) for axis in metrics.AXES]


def _less(a: Sequence[Optional[float]], b: Sequence[Optional[float]]) -> bool:
    """Every a below its b (None is "never": worse than any number)."""
    return all(x is not None and (y is None or x < y) for x, y in zip(a, b))


def claims(flights: Flights, conditions: Sequence[str] = CONDITIONS) -> list[Claim]:
    """The paper's quantitative and comparative claims, each measured under ``conditions``."""
    rows: list[Claim] = []

    def per(scenario: str, measure: Callable[[Mapping[str, Flight]], tuple[str, bool]]):
        measured, holds = {}, {}
        for cond in conditions:
            measured[cond], holds[cond] = measure(flights[(scenario, cond)])
        return measured, holds

    def mass_settling(f):
        est = _get(f['fo_ib'].report, 'mass_estimate')
        t = _get(est, 'from_start', 'convergence_time_s')
        t_to = _get(est, 'from_start', 't_to_s')
        err = _get(est, 'final_relative_error')
        ok = t is not None and t <= PAPER_MASS_SETTLING_S and err is not None and abs(err) < 0.02
        return (f'within 2 % from {_fmt(t, ".2f", " s")}; error at {_fmt(t_to, ".0f", " s")}: '
                f'{_fmt(None if err is None else 100 * err, ".2f", " %")}', ok)
    rows.append(Claim('m̂ settles without steady-state error (Fig. 6, constant_mass)',
                      '5.425 s', 'settles within 2 % by 5.425 s and the final error is below 2 %',
                      *per('constant_mass', mass_settling)))

    for key, what, spec, unit, scale in (
            ('settling_time_s', 'settles faster', '.2f', ' s', 1.0),
            ('overshoot_pct', 'overshoots less', '.1f', ' %', 1.0),
            ('steady_state_error_m', 'has a smaller steady-state error', '.3g', ' mm', 1e3)):
        def position(f, key=key, spec=spec, unit=unit, scale=scale):
            a = [None if v is None else scale * v for v in _step_values(f['fo_ib'].report, key)]
            b = [None if v is None else scale * v for v in _step_values(f['pid'].report, key)]
            return (f'x/y/z {_triple(a, spec, unit)} vs PID {_triple(b, spec, unit)}',
                    _less(a, b))
        rows.append(Claim(f'the proposed position control {what} than PID (Fig. 7a, '
                          'constant_mass)', 'shown, no number',
                          'proposed below PID on each of x, y, z',
                          *per('constant_mass', position)))

    def attitude(f):
        a, b = yaw_steps(f['fo_ib'].run), yaw_steps(f['pid'].run)
        ta = [s['settling_time_s'] for s in a]
        tb = [s['settling_time_s'] for s in b]
        oa = [s['overshoot_pct'] for s in a]
        ob = [s['overshoot_pct'] for s in b]
        return (f'yaw steps ±0.5 rad: settling {_triple(ta, ".2f", " s")} vs PID '
                f'{_triple(tb, ".2f", " s")}; overshoot {_triple(oa, ".1f", " %")} vs '
                f'{_triple(ob, ".1f", " %")}', bool(a) and _less(ta, tb) and _less(oa, ob))
    rows.append(Claim('the proposed attitude control settles faster and overshoots less than '
                      'PID (Fig. 7b; heading scenario\'s yaw steps)', 'shown, no number',
                      'proposed below PID in settling and in overshoot on each step',
                      *per('heading', attitude)))

    def follows(f):
        after = _get(f['fo_ib'].report, 'mass_estimate', 'after_changes') or []
        times = [c.get('convergence_time_s') for c in after]
        worst = None if not times or any(v is None for v in times) else max(times)
        return (f'within 2 % after each of {len(times)} drops; slowest {_fmt(worst, ".2f", " s")}',
                worst is not None)
    rows.append(Claim('m̂ follows the stepped mass quickly (Fig. 8a, airdrop)', 'shown, no number',
                      'm̂ back within 2 % of m before the next drop, after every drop',
                      *per('airdrop', follows)))

    def drop_effect(f):
        mc = f['fo_ib'].report.get('mass_changes') or {}
        lp, raw = mc.get('max_altitude_deviation_lowpass_m'), mc.get('max_altitude_deviation_m')
        return (f'{_fmt(_mm(lp), ".1f", " mm")} low-passed ({_fmt(_mm(raw), ".1f", " mm")} raw '
                'peak)',
                lp is not None and lp < PAPER_DROP_EFFECT_M)
    rows.append(Claim('a 2.5 kg drop moves the altitude less than 0.01 m (Fig. 8b)', '< 0.01 m',
                      'the worst low-passed |z - z_ref| after a drop below 0.01 m '
                      '(trailing 0.5 s mean)', *per('airdrop', drop_effect)))

    def pid_drift(f):
        mc = f['pid'].report.get('mass_changes') or {}
        lp = mc.get('max_altitude_deviation_lowpass_m')
        pid = max(drop_residuals(f['pid'].run), default=None)
        ours = max(drop_residuals(f['fo_ib'].run), default=None)
        return (f'PID: {_fmt(_mm(lp), ".1f", " mm")} per drop, '
                f'{_fmt(_mm(pid), ".2f", " mm")} left before the next drop (proposed: '
                f'{_fmt(_mm(ours), ".2f", " mm")})',
                pid is not None and ours is not None and pid > PAPER_DROP_EFFECT_M
                and pid > ours)
    rows.append(Claim('"without mass estimation, classic PID cannot maintain z" (Fig. 8b)',
                      'shown, no number',
                      'the PID\'s worst mean |z - z_ref| over the second before a next drop '
                      'is above 0.01 m and above the proposed\'s', *per('airdrop', pid_drift)))

    def lower_mm(what: str, spec: str, *keys: str):
        """Proposed's report value at ``keys`` below PID's (both in mm)."""
        def measure(f):
            a, b = (_get(f[name].report, *keys) for name in SETS)
            return (f'{what} {_fmt(_mm(a), spec)} vs PID {_fmt(_mm(b), spec)} mm',
                    a is not None and b is not None and a < b)
        return measure

    rows.append(Claim('the proposed control holds the altitude while spraying 16 kg in 90 s '
                      'better than PID (Fig. 9b)', 'shown, no number',
                      'proposed\'s worst low-passed deviation below PID\'s',
                      *per('spraying', lower_mm('worst low-passed |z - z_ref|', '.2f',
                                                'mass_changes',
                                                'max_altitude_deviation_lowpass_m'))))

    def disturbance(f):
        a, b = force_recovery(f['fo_ib'].run), force_recovery(f['pid'].run)
        back = [a[x]['recovery_s'] for x in metrics.AXES]
        final = f['fo_ib'].report.get('final_position_error_m')
        peaks = [_triple([_mm(r[x]['peak_m']) for x in metrics.AXES], '.0f', ' mm', '-')
                 for r in (a, b)]
        return (f'peak x/y/z {peaks[0]} vs PID {peaks[1]};'
                f' back within 1 cm in {_triple(back, ".2f", " s")}',
                all(v is not None for v in back) and final is not None and final < 0.02)
    rows.append(Claim('the position controller compensates force disturbances and re-establishes '
                      'stability (Fig. 10)', 'shown, no number',
                      'back within 1 cm after every force change, final error below 2 cm',
                      *per(DISTURBANCE, disturbance)))

    for scenario, fig in (('rectangle', '11a'), ('spiral', '11b')):
        rows.append(Claim(f'the proposed control tracks the {scenario} path with variable mass '
                          f'(Fig. {fig})', 'shown, no number', 'proposed\'s path RMS below PID\'s',
                          *per(scenario, lower_mm('path RMS', '.1f', 'path', 'rms_error_m'))))
    return rows


def verdict(claim: Claim, conditions: Sequence[str] = CONDITIONS) -> str:
    """"holds", "does not hold", or "holds under X only", from the rule's answers."""
    held = [c for c in conditions if claim.holds[c]]
    if len(held) == len(conditions):
        return 'holds'
    if not held:
        return 'does not hold'
    return f'holds under `{"`, `".join(held)}` only'


# -- the figures -------------------------------------------------------------------------
def _figure(rows: int, height_in: float = 1.25, cols: int = 1, sharex: bool = True):
    from matplotlib.figure import Figure  # no pyplot: no global state, no GUI backend
    fig = Figure(figsize=(COLUMN_IN, 0.45 + height_in * rows), layout='constrained')
    axes = fig.subplots(rows, cols, sharex=sharex, squeeze=False)
    return fig, axes[:, 0] if cols == 1 else axes


def _reference(run: RunData) -> np.ndarray:
    return metrics.reference_signal(run.signals, run.signals.position.t_s)


def _overlay(ax, runs: Mapping[str, RunData], series: Callable[[RunData], tuple]) -> None:
    for name, run in runs.items():
        t, y = series(run)
        ax.plot(t, y, color=COLORS[name], label=LABELS[name])


def fig_mass(runs: Mapping[str, RunData]):
    """Fig. 6 / 8a: the true mass and the proposed set's estimate (PID has none)."""
    fig, (ax,) = _figure(1, 1.9)
    run = runs['fo_ib']
    m = run.signals.true_mass
    ax.step(m.t_s, m.values, where='post', color='black', label='mass $m$')
    est = run.signals.mass_estimate
    ax.plot(est.t_s, est.values, color=COLORS['fo_ib'], linewidth=0.8,
            label='estimate $\\hat{m}$ (proposed)')
    ax.set_xlabel('time (s)')
    ax.set_ylabel('mass (kg)')
    ax.legend(loc='best')
    return fig


def fig_position(runs: Mapping[str, RunData]):
    """Fig. 7a: x, y, z against the reference."""
    fig, axes = _figure(3)
    ref_run = runs['fo_ib']
    ref = _reference(ref_run)
    for k, ax in enumerate(axes):
        _overlay(ax, runs, lambda r, k=k: (r.signals.position.t_s,
                                           r.signals.position.values[:, k]))
        ax.plot(ref_run.signals.position.t_s, ref[:, k], color='black', linestyle='--',
                linewidth=0.8, label='reference')
        ax.set_ylabel(f'{metrics.AXES[k]} (m)')
    axes[0].legend(loc='lower right')
    axes[-1].set_xlabel('time (s)')
    return fig


def fig_attitude(runs: Mapping[str, RunData]):
    """Fig. 7b: roll, pitch, yaw in degrees."""
    fig, axes = _figure(3)
    for k, (ax, name) in enumerate(zip(axes, ('roll $\\varphi$', 'pitch $\\theta$',
                                               'yaw $\\psi$'))):
        _overlay(ax, runs, lambda r, k=k: (r.euler_rad.t_s, np.degrees(r.euler_rad.values[:, k])))
        ax.set_ylabel(f'{name} (deg)')
    axes[0].legend(loc='upper right')
    axes[-1].set_xlabel('time (s)')
    return fig


def fig_altitude(runs: Mapping[str, RunData]):
    """Fig. 8b / 9b: z and z - z_ref (mm) from 2 s before the first mass change, the
    changes marked (the take-off is Fig. 7a's)."""
    fig, axes = _figure(2, 1.45)
    changes = [c[0] for c in metrics.mass_change_events(runs['fo_ib'].signals)]
    t_from = max(0.0, min(changes, default=0.0) - 2.0)
    for ax, error in zip(axes, (False, True)):
        def z(r, error=error):
            t = r.signals.position.t_s
            zz = r.signals.position.values[:, 2]
            zz = 1e3 * (zz - _reference(r)[:, 2]) if error else zz
            late = t >= t_from
            return t[late], zz[late]
        _overlay(ax, runs, z)
    for t in changes:
        for ax in axes:
            ax.axvline(t, color='gray', linestyle=':', linewidth=0.6)
    axes[1].axhline(0.0, color='black', linestyle='--', linewidth=0.8)
    axes[0].set_ylabel('z (m)')
    axes[1].set_ylabel('$z - z_{ref}$ (mm)')
    axes[0].legend(loc='best')
    axes[-1].set_xlabel('time (s)')
    return fig


def fig_flow_rate(runs: Mapping[str, RunData]):
    """Fig. 9a: the commanded release rate and the estimate's rate, the mass and m̂ (and,
    when flown, the same for the estimator told the flow as Eq. 33's a)."""
    fig, axes = _figure(2, 1.45)
    run = runs['fo_ib']
    t = run.signals.position.t_s
    rate = np.zeros_like(t)
    for flow in run.signals.flows:
        rate += np.array([flow.rate_kg_s(x) for x in t])
    axes[0].plot(t, rate, color='black', label='release rate (commanded)')
    m = run.signals.true_mass
    axes[1].plot(m.t_s, m.values, color='black', label='mass $m$')
    # The mean rate of m̂ over 4 s, of its 1 s means (m̂ under `realistic` jitters by
    # tenths of a kilogram from tick to tick), from the flow's start (the take-off's m̂
    # transient, kilograms in a tenth of a second, would set the scale). Drawn at the
    # middle of the samples it averages (2.5 s before the last): a trailing mean drawn at
    # its end would show a lag that the estimate does not have.
    window_s, mean_s = 4.0, 1.0
    centre_s = 0.5 * (window_s + mean_s)
    for name in ('fo_ib', KNOWN_A):
        if name not in runs:
            continue
        est = runs[name].signals.mass_estimate
        smooth = metrics.trailing_mean(est.t_s, est.values, mean_s)
        released = (np.interp(est.t_s - window_s, est.t_s, smooth) - smooth) / window_s
        t_mid = est.t_s - centre_s
        late = t_mid >= min((f.start_time_s for f in run.signals.flows), default=0.0)
        which = 'proposed' if name == 'fo_ib' else 'a known'
        axes[0].plot(t_mid[late], released[late], color=COLORS[name], linewidth=0.8,
                     label=f'$-d\\hat{{m}}/dt$ ({which}, {window_s:g} s mean)')
        axes[1].plot(est.t_s, est.values, color=COLORS[name], linewidth=0.8,
                     label=f'$\\hat{{m}}$ ({which})')
    peak = float(np.max(rate)) or 1.0
    axes[0].set_ylim(-0.25 * peak, 1.45 * peak)
    axes[0].set_ylabel('flow (kg/s)')
    axes[0].legend(loc='upper right')
    axes[1].set_ylabel('mass (kg)')
    axes[1].legend(loc='upper right')
    axes[-1].set_xlabel('time (s)')
    return fig


def fig_disturbance(runs: Mapping[str, RunData]):
    """Fig. 10: x, y, z under the force steps (shaded, right axis), from 5 s before the
    first force (the take-off is Fig. 7a's)."""
    fig, axes = _figure(3)
    run = runs['fo_ib']
    force = run.signals.true_force
    limit = 1.1 * float(np.max(np.abs(force.values))) or 1.0
    t_from = max(0.0, min(run.signals.force_event_times_s, default=5.0) - 5.0)
    ref = _reference(run)

    def after(t, y):
        return t[t >= t_from], y[t >= t_from]
    for k, ax in enumerate(axes):
        twin = ax.twinx()
        twin.fill_between(*after(force.t_s, force.values[:, k]), step='post', color='gray',
                          alpha=0.25, linewidth=0, label='force (right axis)')
        twin.set_ylim(-limit, limit)
        twin.set_ylabel(f'$F_{metrics.AXES[k]}$ (N)', color='dimgray')
        twin.grid(False)
        ax.set_zorder(twin.get_zorder() + 1)
        ax.patch.set_visible(False)
        _overlay(ax, runs, lambda r, k=k: after(r.signals.position.t_s,
                                                r.signals.position.values[:, k]))
        ax.plot(*after(run.signals.position.t_s, ref[:, k]), color='black', linestyle='--',
                linewidth=0.8, label='reference')
        ax.set_ylabel(f'{metrics.AXES[k]} (m)')
        if k == len(axes) - 1:
            handles, names = ax.get_legend_handles_labels()
            extra, extra_names = twin.get_legend_handles_labels()
            fig.legend(handles + extra, names + extra_names, loc='outside upper center',
                       ncols=2)
    axes[-1].set_xlabel('time (s)')
    return fig


def fig_path(runs: Mapping[str, RunData]):
    """Fig. 11: the path seen from above, and the altitude, against the reference."""
    fig, axes = _figure(2, 1.6, sharex=False)
    run = runs['fo_ib']
    ref = _reference(run)
    for name, r in runs.items():
        p = r.signals.position.values
        axes[0].plot(p[:, 0], p[:, 1], color=COLORS[name], label=LABELS[name])
    axes[0].plot(ref[:, 0], ref[:, 1], color='black', linestyle='--', linewidth=0.8,
                 label='reference')
    axes[0].set_xlabel('x (m)')
    axes[0].set_ylabel('y (m)')
    axes[0].set_aspect('equal', adjustable='datalim')
    axes[0].legend(loc='best')
    _overlay(axes[1], runs, lambda r: (r.signals.position.t_s, r.signals.position.values[:, 2]))
    axes[1].plot(run.signals.position.t_s, ref[:, 2], color='black', linestyle='--',
                 linewidth=0.8)
    axes[1].set_xlabel('time (s)')
    axes[1].set_ylabel('z (m)')
    return fig


#: file name -> (scenario, figure builder, caption): the paper's ten figures.
FIGURES = {
    'fig6_mass.png': ('constant_mass', fig_mass, 'Fig. 6: mass m and its estimate m̂ '
                      '(constant 25 kg, m̂ starts at 9 kg)'),
    'fig7a_position.png': ('constant_mass', fig_position, 'Fig. 7a: position for constant '
                           'mass, step to (1, 1, 1)'),
    'fig7b_attitude.png': ('constant_mass', fig_attitude, 'Fig. 7b: attitude for constant mass'),
    'fig8a_mass.png': ('airdrop', fig_mass, 'Fig. 8a: mass stepping down 2.5 kg every 10 s, '
                       'and m̂'),
    'fig8b_altitude.png': ('airdrop', fig_altitude, 'Fig. 8b: altitude during the airdrops'),
    'fig9a_flow_rate.png': ('spraying', fig_flow_rate, 'Fig. 9a: spraying flow rate, and the '
                            'mass'),
    'fig9b_altitude.png': ('spraying', fig_altitude, 'Fig. 9b: altitude while spraying'),
    'fig10_disturbance.png': (DISTURBANCE, fig_disturbance, 'Fig. 10: position under random '
                              'force disturbances'),
    'fig11a_rectangle.png': ('rectangle', fig_path, 'Fig. 11a: rectangular path with an '
                             'airdrop at each corner'),
    'fig11b_spiral.png': ('spiral', fig_path, 'Fig. 11b: spiral (helical) path'),
}


def figure_dir(root: Path, conditions: str) -> Path:
    """``root`` for ``ideal`` (the paper's world), ``root/<conditions>`` otherwise."""
    return Path(root) if conditions == CONDITIONS[0] else Path(root) / conditions


def write_figures(root: Path, flights: Flights, conditions: Sequence[str] = CONDITIONS
                  ) -> list[Path]:
    """Write the ten figures for each conditions; return the files written."""
    from matplotlib import rc_context
    written = []
    with rc_context(_STYLE):
        for cond in conditions:
            out = figure_dir(root, cond)
            out.mkdir(parents=True, exist_ok=True)
            for name, (scenario, build, _) in FIGURES.items():
                runs = {s: f.run for s, f in flights[(scenario, cond)].items()}
                if scenario == 'spraying' and (KNOWN_RATE, cond) in flights:
                    runs[KNOWN_A] = flights[(KNOWN_RATE, cond)]['fo_ib'].run
                fig = build(runs)
                path = out / name
                fig.savefig(path)
                written.append(path)
    return written


# -- paper.md ----------------------------------------------------------------------------
#: The paper's errata and ambiguities, and how the project resolves each.
ERRATA = (
    ('Eq. 9 writes U3 = (Ω3² − Ω1²), without the l b of U2.',
     'U3 = l b (Ω3² − Ω1²), as Eq. 7 and U2 give.'),
    ('Eq. 10-11 write the ÿ term as (sin θ cos φ sin ψ − sin φ sin ψ).',
     'sin φ cos ψ, as the rotation matrix of Eq. 3 gives.'),
    ('Eq. 10 writes the roll equation\'s coupling as φ̇ψ̇, which is the pitch equation\'s.',
     'The plant integrates Euler\'s equations in body rates, ω × Iω (Eq. 5), so each axis '
     'has its own coupling (θ̇ψ̇ for roll near hover); the controllers use Eq. 11.'),
    ('Table 1 names b and d the other way round from Eq. 6 and 9 (U1 = b Σ Ω², U4 = d Σ ±Ω²).',
     'b is the thrust factor and d the drag-torque factor, as the equations use them, with '
     'Table 1\'s values: b = 3.13e-5 N s², d = 7.5e-7 N m s² (config/vehicle.yaml).'),
    ('Eq. 31 writes (cos x3 cos x1 U1 + D̂z) in one bracket of V̇8 and (cos x3 cos x1 U1 − D̂z) '
     'in the next.',
     'The law is derived afresh from m z̈ = c U1 − m g + Dz and c U1 = m̂ Bz − D̂z (Eq. 32): '
     'the brackets cancel for ṁ̂ = a + γ z8 Bz and D̂̇z = −ζz z8 (Eq. 27, 34); the '
     'mass_estimator.lyapunov docstring shows it and a test checks it numerically.'),
    ('The airdrop programme, 2.5 kg every 10 s for 1.5 min, releases 22.5 kg, more than the '
     '16 kg payload (25 kg at take-off, 9 kg empty).',
     '`airdrop` releases 2.5 kg at 10, 20, ..., 60 s (25 → 10 kg) and no more: a seventh '
     'would exceed the 1 kg left. The simulator refuses any drop beyond the payload.'),
    ('"Random disturbances (amplitude within 0.7 m)" gives a length for a force.',
     'Read as 0.7 m/s²: the disturbance enters the control laws as D/m (Eq. 24-29), an '
     'acceleration. Fig. 10 flies `disturbance_paper`: seeded force steps of 0.35-0.7 m/s² '
     'times the 25 kg take-off mass (8.75-17.5 N), one axis at a time, held 6 s. A '
     'displacement of 0.7 m is out of reach of held steps: 29.5 N moved the proposed set by '
     '57 mm. `disturbance` (10-30 N) is the harder test the tuning and the ablation use.'),
    ('Fig. 11 sets "φd = θd = 0", which cannot track a path: the position loop acts through '
     'φd and θd.',
     'The position controller commands φd and θd (Eq. 11\'s Ux, Uy) on the paths as in '
     'hover.'),
    ('In hover a mass change and a constant vertical force are not separable: m̂ and D̂z '
     'integrate the same z8.',
     'The Lyapunov law splits a change between m̂ and D̂z in the ratio γ g² : ζz; the thrust '
     'is right either way (a closed-loop test shows it). The Kalman estimator puts it all '
     'into m̂.'),
    ('Table 1\'s inertia (Ix = Iy = 6.2e-3 kg m²) belongs to a vehicle far lighter than '
     '9-25 kg.',
     'Used as given under `ideal`; `realistic` scales it, and the campaigns sample it.'),
    ('Eq. 33\'s known mass rate a is not given for any scenario.',
     'a = 0 (the estimator\'s lyapunov.known_mass_rate_kg_s) in every scenario but '
     f'`{KNOWN_RATE}`: there the estimator takes the flow commanded on /quad/payload/flow as '
     'a (its mass_rate_from_flow), the mass that flow releases over each period. Fig. 9 and '
     'its table compare it with a = 0. The estimator knows the commanded rate, not the tank: '
     'past empty, m̂ stops at the airframe mass.'),
)


def _row(*cells: str) -> str:
    return '| ' + ' | '.join(_cell(c) for c in cells) + ' |'


def _header(*names: str) -> list[str]:
    return [_row(*names), '|' + '---|' * len(names)]


def _numbers_tables(flights: Flights, conditions: Sequence[str]) -> list[str]:
    """The numbers behind Fig. 7b, 9, 10 and 11, one table each, as Markdown lines."""
    def mm(value_m: Optional[float], spec: str = '.1f', none: str = 'never') -> str:
        return _fmt(_mm(value_m), spec, ' mm', none)

    lines = ['### Fig. 7b: attitude', '',
             'Take-off of `constant_mass`: peak |roll|, |pitch| and when each stays within '
             f'{ATTITUDE_BAND_DEG:g}° of level; yaw steps of `heading`: settling (2 % band) '
             'and overshoot.', '',
             *_header('conditions', 'set', 'roll peak, settled', 'pitch peak, settled',
                      'yaw steps: settling', 'yaw steps: overshoot')]
    for cond in conditions:
        for name in SETS:
            att = attitude_settling(flights[('constant_mass', cond)][name].run)
            steps = yaw_steps(flights[('heading', cond)][name].run)
            lines.append(_row(
                cond, name,
                *(f'{att[a]["peak_deg"]:.2f}°, {_fmt(att[a]["settling_s"], ".2f", " s")}'
                  for a in ('roll', 'pitch')),
                ' / '.join(_fmt(s['settling_time_s'], '.2f', ' s') for s in steps),
                ' / '.join(_fmt(s['overshoot_pct'], '.1f', ' %') for s in steps)))
    lines += ['', '### Fig. 9: spraying, and Eq. 33\'s known mass rate a', '',
              f'`spraying` flies the estimator with a = 0; `{KNOWN_RATE}` is the same flight '
              'with the estimator told the commanded flow as a (`known_mass_rate: flow`): the '
              'Euler step of Eq. 34 then takes off what the flow released over the period, '
              'and the gradient term corrects only the rest. Deviations of z - z_ref from '
              'the flow\'s start; |m̂ - m| from the flow\'s start to the end of the flight.', '',
              *_header('conditions', 'set', 'a', 'worst low-passed deviation', 'raw peak',
                       '|m̂ - m| RMS / max', 'm̂ final error', 'final position error')]
    for cond in conditions:
        rows = [(name, 'a = 0', flights[('spraying', cond)][name]) for name in SETS]
        if (KNOWN_RATE, cond) in flights:
            rows.insert(1, ('fo_ib', 'commanded flow', flights[(KNOWN_RATE, cond)]['fo_ib']))
        for name, a, flight in rows:
            r = flight.report
            mc = r.get('mass_changes') or {}
            err = _get(r, 'mass_estimate', 'final_relative_error')
            tracking = mass_tracking(flight.run)
            lines.append(_row(cond, name, a if name == 'fo_ib' else '-',
                              mm(mc.get('max_altitude_deviation_lowpass_m'), '.2f'),
                              mm(mc.get('max_altitude_deviation_m'), '.2f'),
                              '- (no estimator)' if tracking is None else
                              f'{tracking[0]:.3f} / {tracking[1]:.3f} kg',
                              _fmt(None if err is None else 100 * err, '.2f', ' %',
                                   '- (no estimator)'),
                              mm(r.get('final_position_error_m'), '.2f')))
    lines += ['', '### Fig. 10: force disturbances', '',
              'Peak |position error| per axis from the first force on, and the longest time '
              f'after a force change until the error stays within {RECOVERY_BAND_M * 100:g} cm.',
              '', *_header('conditions', 'set', 'peak x / y / z', 'back within 1 cm, x / y / z')]
    for cond in conditions:
        for name in SETS:
            rec = force_recovery(flights[(DISTURBANCE, cond)][name].run)
            lines.append(_row(
                cond, name,
                _triple([_mm(rec[a]['peak_m']) for a in metrics.AXES], '.1f', ' mm', '-'),
                _triple([rec[a]['recovery_s'] for a in metrics.AXES], '.2f', ' s')))
    lines += ['', '### Fig. 11: paths', '',
              *_header('conditions', 'path', 'set', 'path RMS',
                       'worst low-passed altitude deviation at the drops',
                       'final position error')]
    for cond in conditions:
        for scenario in ('rectangle', 'spiral'):
            for name in SETS:
                r = flights[(scenario, cond)][name].report
                lines.append(_row(
                    cond, scenario, name, mm(_get(r, 'path', 'rms_error_m')),
                    mm(_get(r, 'mass_changes', 'max_altitude_deviation_lowpass_m'), '.1f',
                       '- (no drop)'),
                    mm(r.get('final_position_error_m'), '.2f')))
    return lines


def _cell(text: str) -> str:
    """A Markdown table cell: a literal | (as in |z - z_ref|) must not end the cell."""
    return text.replace('|', '\\|')


def _mm(value: Optional[float]) -> Optional[float]:
    return None if value is None else 1e3 * value


def paper_markdown(flights: Flights, conditions: Sequence[str] = CONDITIONS,
                   flown: Optional[str] = None) -> str:
    """``paper.md``: the claims table, the numbers behind the figures, the errata.

    ``flown``: one line on how the flights were made (command, wall time).
    """
    lines = ['# The paper, reproduced', '',
             f'"{PAPER_TITLE}": every '
             'figure and quantitative claim, measured from the bags of lockstep ROS runs '
             '(every node its own process, the recorder on). `ideal` is the paper\'s world '
             '(true state, the nominal vehicle); `realistic` adds the state estimate\'s '
             'noise and latency, rotor lag and model mismatch (docs/conditions.md). Both '
             'controller sets fly their shipped gains (config/fo_ib.yaml, config/pid.yaml), '
             'tuned by the same run with the same budget.', '']
    if flown:
        lines += [flown, '']
    lines += ['## Claims', '',
              *_header('the paper\'s claim', 'the paper', 'rule',
                       *(f'`{c}`' for c in conditions), 'verdict')]
    for c in claims(flights, conditions):
        lines.append(_row(c.claim, c.paper, c.rule, *(c.measured[cond] for cond in conditions),
                          f'**{verdict(c, conditions)}**'))
    lines += ['', '## Figures', '',
              f'Under `{conditions[0]}`; the same ten under '
              + ', '.join(f'`{c}` are in [{c}/]({c}/)' for c in conditions[1:]) + '.', '']
    for name, (scenario, _, caption) in FIGURES.items():
        lines += [f'**{caption}** (`{scenario}`)', '', f'![{caption}]({name})', '']
    lines += ['## The numbers behind the figures', '']
    lines += _numbers_tables(flights, conditions)
    lines += ['', '## The paper\'s errata and ambiguities, and how they are resolved', '',
              *_header('the paper', 'this project')]
    lines += [_row(paper, ours) for paper, ours in ERRATA]
    return '\n'.join(lines) + '\n'
