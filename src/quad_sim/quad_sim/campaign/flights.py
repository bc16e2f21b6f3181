"""A chunk of campaign flights on the batch engine, and each flight's figures. Pure.

:func:`fly_chunk` is the unit of work a campaign hands a worker: some world
indices, every controller set of the spec flying each world, one
:class:`~quad_sim.engine.BatchRun` per set. The batch flies each vehicle as
if alone, so a row does not depend on which worlds share its chunk.

Figures of one flight, judged on the truth the engine records (``settle_s``
is the spec's; the windows are :mod:`quad_sim.analysis.metrics`'):

``mass_change_deviation_m``
    The worst change of the 0.5 s trailing mean of ``z - z_ref`` within
    10 s after each release (a drop; a flow from its start to 10 s after
    its end): the scenarios' drop statistic. NaN without a release.
``settling_z_s``, ``overshoot_z_pct``, ``settling_xy_s``, ``overshoot_xy_pct``
    The take-off step to the first setpoint, up to the first release or
    force (2 % band; xy: the worse of x and y); inf when it never settles
    in that window.
``final_error_m``
    Mean ``|p - r|`` over the last second.
``path_rms_m``
    RMS of ``|p - r|`` after ``settle_s``.
``mass_settle_s``
    The worst time, over the drops, for m-hat to stay within
    ``mass_tolerance_ratio`` of the true mass (5 %: airdrop's pass
    criterion; a thrust coefficient off by 5 % biases m-hat by as much, so
    the paper's 2 % cannot be met off the nominal model); NaN without an
    estimator or a drop, inf if it never does.
``mass_peak_error_pct``
    The largest ``|m_hat - m| / m`` after ``settle_s``, % (each drop's own jump
    of the true mass included; NaN without an estimator).
``mass_final_error_pct``
    Mean ``|m_hat - m| / m`` over the last second, % (NaN without an estimator).
``saturated_s``
    Time the wrench command asked a rotor of the true vehicle for a speed
    outside its limits.
``failure``
    ``''`` or the first of: ``diverged`` (a non-finite state), ``ground_strike``
    (at or below ``ground_clearance_m`` after ``settle_s`` while the
    reference is above twice that), ``flight_box`` (``|p - r|`` beyond
    ``max_error_m`` after ``settle_s``). A failed flight's other figures
    are NaN.
"""

from __future__ import annotations

import hashlib
import math
import os
import tempfile
from pathlib import Path
from typing import Sequence

import numpy as np

from quad_common.config import VehicleParams, load_schedule, load_vehicle

from quad_sim.analysis.ablation import BY_NAME, overrides_of
from quad_sim.analysis.metrics import (LOWPASS_WINDOW_S, MASS_CHANGE_WINDOW_S,
                                       convergence, detect_drops,
                                       lowpassed_change, step_response, trailing_mean,
                                       worst_drop_change)
from quad_sim.conditions import Conditions
from quad_sim.engine import BatchRun, OfflineRun
from quad_sim.plant.kernel import inverse_mix
from quad_sim.plant.payload import FlowProfile
from quad_sim.scenario import Scenario

from quad_sim.campaign.spec import CampaignSpec
from quad_sim.campaign.worlds import World, sample_world

#: The figures of a flight, in column order (module docstring).
METRICS = ('mass_change_deviation_m', 'settling_z_s', 'overshoot_z_pct', 'settling_xy_s',
           'overshoot_xy_pct', 'final_error_m', 'path_rms_m', 'mass_settle_s',
           'mass_peak_error_pct', 'mass_final_error_pct', 'saturated_s')
FAILURES = ('diverged', 'ground_strike', 'flight_box')


def fly_chunk(spec: CampaignSpec, scenario: Scenario, conditions: Conditions,
              indices: Sequence[int]) -> list[dict]:
    """Fly worlds ``indices`` with every set of ``spec``; one row per world and set.

    ``scenario`` and ``conditions``: the spec's, loaded once by the caller
    (the client ships them, so a worker does not need the same files for
    them). A set's gains are the spec's file for it (its text is in the
    spec), else the worker's ``config/<set>.yaml``
    (:func:`quad_sim.engine.offline.params_file`).
    """
    vehicle, schedule = load_vehicle(), load_schedule()
    worlds = [sample_world(spec, i, scenario, conditions, vehicle) for i in indices]
    rows = []
    for name in spec.controllers:
        combination = BY_NAME[name]
        text = spec.gains_text(name)
        # A set's own gains file: the whole combination, as the ablation flies it.
        params_path = None if text is None else _gains_file(text)
        batch = BatchRun([OfflineRun(
            world.scenario, combination.base_set, duration_s=spec.duration_s,
            estimator=combination.estimator, vehicle=vehicle, schedule=schedule,
            params_path=params_path,
            overrides=overrides_of(combination, world.scenario.initial_mass_kg,
                                   attitude_gains=text is None),
            conditions=world.conditions) for world in worlds]).run()
        has_estimator = combination.base_set == 'fo_ib' and not combination.nominal_mass
        for k, world in enumerate(worlds):
            rows.append({'flight': world.index, 'controller': name,
                         **{f'sample.{q}': v for q, v in world.values.items()},
                         'released_kg': world.released_kg,
                         **flight_figures(spec, world, batch.time_s, batch.rows[k],
                                          world.conditions.true_vehicle(vehicle),
                                          has_estimator)})
    return rows


def _gains_file(text: str) -> Path:
    """A parameter file holding ``text`` in this process's temporary directory (once)."""
    path = Path(tempfile.gettempdir()) / \
        f'quad_campaign_gains_{hashlib.sha256(text.encode()).hexdigest()[:16]}.yaml'
    if not path.exists() or path.read_text(encoding='utf-8') != text:
        partial = path.with_suffix(f'.{os.getpid()}.partial')
        partial.write_text(text, encoding='utf-8')
        os.replace(partial, path)         # whole for any other process reading it
    return path


def flight_figures(spec: CampaignSpec, world: World, t: np.ndarray, rows: np.ndarray,
                   true_vehicle: VehicleParams, has_estimator: bool) -> dict:
    """One flight's figures (module docstring) from its (T, ROW_WIDTH) batch rows."""
    from quad_sim.engine.batch import (ROW_MASS, ROW_MASS_ESTIMATE, ROW_POSITION,
                                       ROW_REFERENCE, ROW_WRENCH)
    position, reference = rows[:, ROW_POSITION], rows[:, ROW_REFERENCE]
    error = np.linalg.norm(position - reference, axis=1)
    after = t >= spec.settle_s
    limits = spec.limits
    out = dict.fromkeys(METRICS, math.nan)
    failure = ''
    if not np.all(np.isfinite(rows[:, :ROW_MASS + 1])):
        failure = 'diverged'
    elif np.any(after & (position[:, 2] <= limits.ground_clearance_m)
                & (reference[:, 2] > 2.0 * limits.ground_clearance_m)):
        failure = 'ground_strike'
    elif np.any(error[after] > limits.max_error_m):
        failure = 'flight_box'
    out.update(failed=bool(failure), failure=failure)
    if failure:
        return out
    mass = rows[:, ROW_MASS]
    drops_s = [t0 for t0, _, _ in detect_drops(t, mass)]
    releases = sorted(drops_s + [f.t_s for f in world.scenario.program.flows])
    deviation = _mass_change_deviation(t, position[:, 2] - reference[:, 2], drops_s,
                                       world.scenario)
    out['mass_change_deviation_m'] = math.nan if deviation is None else deviation
    step_end = min([*releases, *(f.t_s for f in world.scenario.program.forces if f.t_s > 0),
                    t[-1]])
    # The setpoint of the take-off: the reference just before the step window ends.
    target = reference[max(int(np.searchsorted(t, step_end, side='left')) - 1, 0)]
    steps = [step_response(t, position[:, axis], float(target[axis]), 0.0, step_end)
             for axis in range(3)]
    out['settling_z_s'] = _settling(steps[2])
    out['overshoot_z_pct'] = _or_nan(steps[2].overshoot_pct)
    out['settling_xy_s'] = max(_settling(steps[0]), _settling(steps[1]))
    out['overshoot_xy_pct'] = max(_or_nan(steps[0].overshoot_pct),
                                  _or_nan(steps[1].overshoot_pct))
    out['final_error_m'] = float(np.mean(error[t >= t[-1] - 1.0]))
    out['path_rms_m'] = float(math.sqrt(np.mean(error[after] ** 2)))
    if has_estimator:
        estimate = rows[:, ROW_MASS_ESTIMATE]
        relative = np.abs(estimate - mass) / mass
        out['mass_peak_error_pct'] = float(100.0 * np.nanmax(relative[after]))
        out['mass_final_error_pct'] = float(100.0 * np.nanmean(relative[t >= t[-1] - 1.0]))
        if drops_s:
            bounds = [*drops_s, t[-1]]
            windows = [convergence(t, relative, a, b, limits.mass_tolerance_ratio,
                                   include_end=b == t[-1])
                       for a, b in zip(bounds[:-1], bounds[1:])]
            # Never within the band in a window: inf (a failure to settle, not a gap).
            out['mass_settle_s'] = max(math.inf if w.convergence_time_s is None
                                       else w.convergence_time_s for w in windows)
    out['saturated_s'] = _saturated_s(rows[:, ROW_WRENCH], true_vehicle,
                                      float(t[1] - t[0]) if len(t) > 1 else 0.0)
    return out


def _mass_change_deviation(t, z_error, drops_s, scenario: Scenario):
    """The scenarios' drop statistic, with each flow's window from the start of its release
    to 10 s after it stops (:meth:`FlowProfile.active_span`, as the reports take it)."""
    worst = worst_drop_change(t, z_error, drops_s)
    for flow in scenario.program.flows:
        span = FlowProfile(flow.t_s, flow.points_kg_s).active_span()
        if span is None:
            continue
        change = lowpassed_change(t, trailing_mean(t, z_error, LOWPASS_WINDOW_S), span[0],
                                  min(span[1] + MASS_CHANGE_WINDOW_S, float(t[-1])))
        if change is not None:
            worst = change if worst is None else max(worst, change)
    return worst


def _saturated_s(wrench: np.ndarray, vehicle: VehicleParams, tick_s: float) -> float:
    """Time the commanded wrench needs a rotor speed outside the true vehicle's limits, s."""
    b, d = vehicle.thrust_coeff_n_s2, vehicle.drag_torque_coeff_n_m_s2
    # The plant's closed-form inverse of Eq. (9), on the whole column at once.
    speed_sq = np.stack(inverse_mix.py_func(b, vehicle.arm_length_m * b, d, *wrench.T), axis=1)
    outside = np.any((speed_sq < vehicle.rotor_speed_min_rad_s ** 2)
                     | (speed_sq > vehicle.rotor_speed_max_rad_s ** 2), axis=1)
    return tick_s * int(np.count_nonzero(outside))


def _settling(step) -> float:
    """A step's settling time; inf if it never settled in its window, NaN if no step."""
    if step.settled is None:
        return math.nan
    return step.settling_time_s if step.settled else math.inf


def _or_nan(value) -> float:
    return math.nan if value is None or not math.isfinite(value) else float(value)
