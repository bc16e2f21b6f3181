"""Which part earns the improvement: attitude x position x mass combinations, offline.

``python -m quad_sim.analysis.ablation [--scenarios ...] [--conditions ...]``
flies every combination of :data:`COMBINATIONS` on the offline engine and
prints one markdown table per scenario and conditions, judged on the truth:

* attitude: the FOPI/FOPD cascade (``config/fo_ib.yaml``'s gains) or the
  cascade PID (``config/pid.yaml``'s);
* position and mass: integral backstepping with the Lyapunov estimate
  (Eq. 34), with the Kalman filter, or with the nominal mass (m-hat held
  at the scenario's take-off mass: the Lyapunov law with a gamma of
  :data:`NO_ADAPTATION_GAMMA`; D-hat still adapts), or the PID position loop
  (``config/pid.yaml``'s tuned gains, the take-off mass fixed).

Gains: with ``--gains DIR``, each combination flies its own
``DIR/flight_gains_<name>.yaml``, which
``tune_gains --stage flight --controller ablation`` writes: every
combination searched with the same algorithm, budget, seeds, flights and
cost, each node within the ranges of the shipped set it comes from, so a
row says what its structure does tuned, not with gains borrowed from
another structure. Without it (or for a combination without a file), a
combination flies its parts' files: ``config/fo_ib.yaml`` for the FOPI/FOPD
cascade, the backstepping loop and the estimator, ``config/pid.yaml`` for
the PID cascade and position loop.

Columns: the take-off step to the setpoint up to ``STEP_END_S`` (2 %
settling time, overshoot, steady-state error over its last 2 s and ITAE,
per axis, :func:`quad_sim.analysis.metrics.step_response`), the drop
statistic of the scenarios (largest change of the 0.5 s trailing mean of
z - z_ref after a release), the largest true position error after the
step window (the drops', forces' or path's effect), and the mass-estimate
error over the last second (m-hat held at the take-off mass for the
nominal-mass rows).
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from quad_common.config import config_dir, load_vehicle
from quad_common.param_spec import load_node_parameters

from quad_sim.analysis.metrics import detect_drops, step_response, worst_drop_change
from quad_sim.conditions import load_conditions
from quad_sim.engine import OfflineRun
from quad_sim.scenario import load_scenario

SCENARIOS = ('airdrop', 'constant_mass', 'disturbance')
#: End of the take-off step's window: the first drop or force of the scenarios, s.
STEP_END_S = 10.0
#: Eq. 34's gain for "no mass estimate": m-hat moves by ~1e-9 kg over a flight.
NO_ADAPTATION_GAMMA = 1e-12


@dataclass(frozen=True)
class Combination:
    """One ablation row: a base set, its estimator and per-node overrides."""

    name: str
    attitude: str          # 'FOPI/FOPD' or 'PID'
    position: str          # 'IB + Lyapunov', ..., 'PID'
    base_set: str
    estimator: str = 'lyapunov'
    fo_attitude: Optional[bool] = None    # None: the base set's own attitude cascade
    nominal_mass: bool = False

    @property
    def attitude_set(self) -> str:
        """The shipped set whose attitude cascade this flies (``fo_ib``: FOPI/FOPD)."""
        if self.fo_attitude is None:
            return self.base_set
        return 'fo_ib' if self.fo_attitude else 'pid'


COMBINATIONS = (
    Combination('fo_ib', 'FOPI/FOPD', 'IB + Lyapunov (Eq. 34)', 'fo_ib'),
    Combination('fo_ib_kalman', 'FOPI/FOPD', 'IB + Kalman filter', 'fo_ib', 'kalman'),
    Combination('fo_ib_nominal', 'FOPI/FOPD', 'IB + nominal mass', 'fo_ib', nominal_mass=True),
    Combination('fo_pid', 'FOPI/FOPD', 'PID', 'pid', fo_attitude=True),
    Combination('pid_ib', 'PID', 'IB + Lyapunov (Eq. 34)', 'fo_ib', fo_attitude=False),
    Combination('pid_ib_kalman', 'PID', 'IB + Kalman filter', 'fo_ib', 'kalman',
                fo_attitude=False),
    Combination('pid_ib_nominal', 'PID', 'IB + nominal mass', 'fo_ib', fo_attitude=False,
                nominal_mass=True),
    Combination('pid', 'PID', 'PID', 'pid'),
)


#: Combination by name.
BY_NAME = {c.name: c for c in COMBINATIONS}


def overrides_of(combination: Combination, initial_mass_kg: Optional[float],
                 attitude_gains: bool = True) -> dict:
    """The per-node parameter overrides that turn the base set into ``combination``.

    ``initial_mass_kg``: the scenario's, where m-hat is held (None: left out).
    ``attitude_gains``: False for a file that already holds the combination's
    attitude gains (a tuned one): only the cascade's choice is overridden.
    """
    out: dict[str, dict] = {}
    if combination.fo_attitude is True:
        # The fo_ib set's attitude section (its gains), over the pid set's.
        out['attitude_controller'] = load_node_parameters(
            config_dir() / 'fo_ib.yaml', '/quad/attitude_controller') if attitude_gains \
            else {'controller': 'fopid'}
    elif combination.fo_attitude is False:
        out['attitude_controller'] = {'controller': 'pid'}
    if combination.nominal_mass:
        out['mass_estimator'] = {'lyapunov.gamma': NO_ADAPTATION_GAMMA}
        if initial_mass_kg is not None:
            out['mass_estimator']['initial_mass_kg'] = initial_mass_kg
    return out


def gains_file(combination: Combination, gains_dir: Optional[Path]) -> Optional[Path]:
    """``gains_dir/flight_gains_<name>.yaml`` (tune_gains --stage flight) if it exists."""
    if gains_dir is None:
        return None
    path = Path(gains_dir) / f'flight_gains_{combination.name}.yaml'
    return path if path.is_file() else None


def fly(combination: Combination, scenario_name: str, conditions,
        gains_dir: Optional[Path] = None):
    """The offline trajectory of one combination: its tuned file in ``gains_dir`` if
    there is one (the whole combination, every node's gains), else its parts' files."""
    scenario = load_scenario(scenario_name, load_vehicle())
    tuned = gains_file(combination, gains_dir)
    return OfflineRun(scenario, combination.base_set, estimator=combination.estimator,
                      conditions=conditions, params_path=tuned,
                      overrides=overrides_of(combination, scenario.initial_mass_kg,
                                             attitude_gains=tuned is None)).run()


def figures(trajectory) -> dict:
    """One row's figures (module docstring)."""
    t = trajectory.time_s
    reference = trajectory.reference_m[np.searchsorted(t, STEP_END_S)]   # the setpoint
    steps = [step_response(t, trajectory.position_m[:, axis], float(reference[axis]), 0.0,
                           STEP_END_S) for axis in range(3)]
    drops = [t0 for t0, _, _ in detect_drops(t, trajectory.mass_kg)]
    moved = worst_drop_change(t, trajectory.position_m[:, 2] - trajectory.reference_m[:, 2],
                              drops)
    estimate = trajectory.mass_estimate_kg[t >= t[-1] - 1.0]
    mass = trajectory.mass_kg[t >= t[-1] - 1.0]
    mass_error = float(np.mean(np.abs(estimate - mass) / mass)) \
        if np.all(np.isfinite(estimate)) else None
    later = t > STEP_END_S
    worst = float(np.max(np.linalg.norm(trajectory.position_m[later] - trajectory.reference_m[
        later], axis=1))) if np.any(later) else None
    return {'steps': steps, 'drop_moved_m': moved, 'worst_after_m': worst,
            'mass_error': mass_error}


def _triple(values, spec: str, scale: float = 1.0) -> str:
    return ' / '.join('-' if v is None or not math.isfinite(v) else format(scale * v, spec)
                      for v in values)


def table(scenario_name: str, conditions_name: str, gains_dir: Optional[Path] = None) -> str:
    """The markdown table of every combination for one scenario and conditions."""
    conditions = load_conditions(conditions_name)
    tuned = [c.name for c in COMBINATIONS if gains_file(c, gains_dir)]
    gains = (f'gains tuned ({", ".join(tuned)}: {gains_dir})' if tuned else "the files' gains")
    lines = [f'`{scenario_name}`, `{conditions_name}` conditions, {gains}:', '',
             '| attitude | position, mass | set | settling x/y/z (s) | overshoot x/y/z (%) | '
             'steady-state error x/y/z (mm) | ITAE x/y/z (m s^2) | drop moved (mm) | '
             f'worst \\|p - r\\| after {STEP_END_S:g} s (mm) | m-hat error final (%) |',
             '|' + '---|' * 10]
    for combination in COMBINATIONS:
        row = figures(fly(combination, scenario_name, conditions, gains_dir))
        steps = row['steps']
        drop = row['drop_moved_m']
        lines.append(
            f'| {combination.attitude} | {combination.position} | `{combination.name}` | '
            f'{_triple([s.settling_time_s for s in steps], ".2f")} | '
            f'{_triple([s.overshoot_pct for s in steps], ".1f")} | '
            f'{_triple([s.steady_state_error_m for s in steps], ".1f", 1e3)} | '
            f'{_triple([s.itae_m_s2 for s in steps], ".3f")} | '
            f'{"-" if drop is None else format(1e3 * drop, ".1f")} | '
            f'{_triple([row["worst_after_m"]], ".1f", 1e3)} | '
            f'{"-" if row["mass_error"] is None else format(100 * row["mass_error"], ".2f")} |')
    return '\n'.join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='ablation', description=__doc__.split('\n')[0])
    parser.add_argument('--scenarios', nargs='+', default=list(SCENARIOS))
    parser.add_argument('--conditions', nargs='+', default=['ideal', 'realistic'])
    parser.add_argument('--gains', type=Path, default=None, metavar='DIR',
                        help='fly each combination with DIR/flight_gains_<name>.yaml where '
                        'there is one (tune_gains --stage flight --controller ablation)')
    args = parser.parse_args(argv)
    for name in args.scenarios:
        for conditions_name in args.conditions:
            print(table(name, conditions_name, args.gains) + '\n')
    return 0


if __name__ == '__main__':
    sys.exit(main())
