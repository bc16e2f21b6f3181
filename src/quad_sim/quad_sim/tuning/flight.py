"""The flight stage's objective: a controller set's position loop and estimator on whole scenarios.

The attitude stage (:mod:`.objective`) tunes the inner cascade on attitude
experiments. This stage keeps each set's attitude gains as its parameter
file has them and tunes what flies the vehicle: the integral backstepping
gains and the Lyapunov gamma of ``fo_ib``, the position PID of ``pid``.
Both sets fly the same flights, conditions, noise seeds and cost
(``tuning.flight`` of ``config/tuning.yaml``, :class:`~.config.FlightConfig`),
so their tuned costs compare structure, not gain size.

Every candidate flies every flight once per noise seed on the batch engine
(:class:`quad_sim.engine.BatchRun`: one compiled batch per flight, the
population times the seeds), judged on the truth the engine records. The
terms (:data:`~.config.FLIGHT_TERMS`), averaged over the seeds:

``takeoff_itae``
    ``int t |p - r| dt`` over the whole flight (m s^2): from rest on the
    ground to the setpoint.
``drop_deviation``
    The scenarios' drop statistic (:func:`quad_sim.analysis.metrics.worst_drop_change`):
    the largest change of the 0.5 s trailing mean of ``z - z_ref`` within
    10 s after each release, worst over the releases (m).
``disturbance_deviation``
    The largest 0.5 s trailing mean of ``|p - r|`` after ``settle_s`` (m).
``path_error``
    RMS of ``|p - r|`` after ``settle_s`` (m).
``heading_itae``
    Per change of the yaw setpoint after ``settle_s``, ``int (t - t_j) |psi - psi_ref| dt``
    up to the next change, summed (rad s^2; :func:`heading_steps`).

Cost = sum of ``weight * term`` + penalties (:class:`~.config.FlightConfig`):
``chatter_per_n`` times the standard deviation of the thrust command's
tick-to-tick change after ``settle_s`` (mean over the flights that last
past it, N); ``torque_chatter_per_n_m`` times the same of the three torque
commands, summed (N m); ``tilt_limit_per_s`` times the time the attitude
setpoint sat at the position controller's tilt limit; ``overshoot_per_pct``
times each take-off axis' and heading step's overshoot beyond
``max_overshoot_pct``;
``mass_error_per_unit`` times the worst relative mass-estimate error over
the last second of a flight beyond ``mass_error_tolerance`` (sets with an
estimator; the error is reported for them in any case); and ``diverged``
per flight that left ``max_error_m`` or stopped being finite (its figure
then counts as an error held at ``max_error_m``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Optional

import numpy as np

from quad_common.config import load_schedule, load_vehicle
from quad_common.kernel_math import wrap_angle_rad
from quad_common.param_spec import load_node_parameters

from quad_sim.analysis.metrics import (LOWPASS_WINDOW_S, detect_drops, step_response,
                                       trailing_mean, worst_drop_change)
from quad_sim.conditions import load_conditions
from quad_sim.engine import BatchRun, OfflineRun
from quad_sim.engine.offline import params_file
from quad_sim.scenario import load_scenario
from quad_sim.analysis.ablation import BY_NAME, overrides_of
from quad_sim.tuning.config import (FLIGHT_NODES, FLIGHT_TERMS, FlightConfig, TuningConfig,
                                    TuningSpace, flight_node_modules)

#: Tilt within this of the limit counts as at the limit, rad.
_TILT_LIMIT_MARGIN_RAD = 1e-3


@dataclass
class FlightEvaluation:
    """Figures of a population: (n,) arrays per term, penalty and the cost."""

    terms: dict[str, np.ndarray]
    chatter_n: np.ndarray
    tilt_limit_s: np.ndarray
    diverged: np.ndarray
    cost: np.ndarray
    #: Worst |m_hat - m| / m over the last second of a flight (NaN: no estimator);
    #: reported, not in the cost (both sets are judged on how they fly).
    mass_error: Optional[np.ndarray] = None
    #: Sum over the axes of the torque commands' tick-to-tick std after
    #: ``settle_s``, mean over the flights, N m.
    torque_chatter_n_m: Optional[np.ndarray] = None
    #: Take-off (summed over axes) and heading step overshoot beyond
    #: ``max_overshoot_pct``, %.
    overshoot_excess_pct: Optional[np.ndarray] = None
    #: The same flights under ideal conditions (``ideal_weight`` > 0): their
    #: cost times ``ideal_weight`` is part of :attr:`cost`; the terms above are
    #: the conditions' own.
    ideal: Optional['FlightEvaluation'] = None

    def row(self, i: int) -> dict:
        """Candidate ``i``'s figures as plain floats."""
        out = {'cost': float(self.cost[i])}
        out.update({term: float(v[i]) for term, v in self.terms.items()})
        out.update(chatter_n=float(self.chatter_n[i]), tilt_limit_s=float(self.tilt_limit_s[i]),
                   diverged=int(self.diverged[i]))
        if self.mass_error is not None and np.isfinite(self.mass_error[i]):
            out['mass_error'] = float(self.mass_error[i])
        if self.torque_chatter_n_m is not None:
            out.update(torque_chatter_n_m=float(self.torque_chatter_n_m[i]),
                       overshoot_excess_pct=float(self.overshoot_excess_pct[i]))
        if self.ideal is not None:
            out['ideal'] = self.ideal.row(i)
        return out


def flight_term(name: str, t: np.ndarray, error: np.ndarray, drops_s, settle_s: float
                ) -> float:
    """One flight's ``name`` figure from its true position error.

    Parameters
    ----------
    name : str
        One of :data:`~.config.FLIGHT_TERMS` (module docstring).
    t : (T,) s
    error : (T, 3) m
        ``p - r`` per tick.
    drops_s : sequence of float, s
        When the payload was released (:func:`~quad_sim.analysis.metrics.detect_drops`).
    settle_s : float, s

    Returns
    -------
    float
        m s^2 for ``takeoff_itae``, m otherwise.
    """
    norm = np.linalg.norm(error, axis=1)
    after = t >= settle_s
    if name == 'takeoff_itae':
        return float(np.trapezoid(t * norm, t))
    if name == 'drop_deviation':
        worst = worst_drop_change(t, error[:, 2], drops_s)
        return 0.0 if worst is None else worst
    if name == 'disturbance_deviation':
        return float(np.max(trailing_mean(t, norm, LOWPASS_WINDOW_S)[after]))
    if name == 'path_error':
        return float(math.sqrt(np.mean(norm[after] ** 2)))
    raise ValueError(f'unknown flight term {name!r} (known: {", ".join(FLIGHT_TERMS)})')


def heading_steps(t: np.ndarray, yaw: np.ndarray, yaw_ref: np.ndarray, settle_s: float
                  ) -> tuple[float, list[float]]:
    """ITAE and overshoot of each heading step after ``settle_s``.

    Parameters
    ----------
    t : (T,) s
    yaw, yaw_ref : (T,) rad
        The true heading and the newest yaw setpoint (NaN before the first).
    settle_s : float, s
        Only setpoint changes from here on are steps.

    Returns
    -------
    (float, list of float)
        ``sum_j int_{t_j}^{t_j+1} (t - t_j) |wrap(psi - psi_ref)| dt`` (rad s^2)
        and each step's overshoot beyond its new setpoint, % of the step
        (0 when it never passes it).
    """
    change = np.flatnonzero(np.abs(np.diff(yaw_ref)) > 1e-9) + 1
    starts = [int(j) for j in change if t[j] >= settle_s]
    bounds = starts + [len(t)]
    itae, overshoots = 0.0, []
    for j, end in zip(starts, bounds[1:]):
        window = slice(j, end)
        error = wrap_angle_rad(yaw[window] - yaw_ref[window])
        tau = t[window] - t[j]
        itae += float(np.trapezoid(tau * np.abs(error), tau))
        step = float(wrap_angle_rad(yaw_ref[j] - yaw_ref[j - 1]))
        beyond = float(np.max(np.sign(step) * error)) if len(tau) else 0.0
        overshoots.append(max(0.0, beyond) / abs(step) * 100.0)
    return itae, overshoots


class FlightObjective:
    """Cost of gain candidates of one controller set or ablation combination.

    Parameters
    ----------
    controller_set : str
        ``fo_ib``, ``pid`` or another combination of
        :data:`quad_sim.analysis.ablation.COMBINATIONS` (``fo_pid``,
        ``pid_ib_kalman``...): its base set's file with its overrides. A
        combination tunes each node with the bounds of the shipped set that
        node comes from (the attitude cascade's set for the attitude gains,
        the position loop's for the position gains and its estimator's), so
        every combination searches its parts' ranges.
    config : TuningConfig
        With a ``flight`` section.
    vehicle, schedule : optional
        Default: the shipped ``config/`` files.

    Calling it with an ``(n, d)`` array returns the ``(n,)`` costs; the
    dimensions are :attr:`space`'s ``NODE/PARAMETER`` names.
    """

    def __init__(self, controller_set: str, config: TuningConfig, vehicle=None, schedule=None):
        if config.flight is None:
            raise ValueError(f'{config.source} has no tuning.flight section')
        self.controller = controller_set
        self.combination = BY_NAME[controller_set]
        self.flight: FlightConfig = config.flight
        self.space, self.ties = self._space_of(self.combination)
        self.vehicle = vehicle or load_vehicle()
        self.schedule = schedule or load_schedule()
        self.params_path: Path = params_file(self.combination.base_set)
        base = load_conditions(self.flight.conditions)
        self._conditions = [replace(base, sensors=replace(base.sensors, seed=seed))
                            for seed in self.flight.noise_seeds]
        # ideal has no noise: one flight of each, whatever the seeds. By the loaded
        # name, so that ideal.yaml given as a path is not flown twice either.
        self._ideal = ([load_conditions('ideal')] if self.flight.ideal_weight > 0
                       and base.name != 'ideal' else None)
        self._scenarios = {f.scenario: load_scenario(f.scenario, self.vehicle)
                           for f in self.flight.flights}
        self._tilt_max_rad = self._tilt_limit_rad()

    def _space_of(self, combination):
        """The search space and ties: each node's dimensions from the set it comes from."""
        source = {'attitude_controller': combination.attitude_set,
                  'position_controller': combination.base_set,
                  'mass_estimator': None if combination.nominal_mass else combination.base_set}
        names, lower, upper, ties = [], [], [], {}
        for node, set_name in source.items():
            space = self.flight.spaces.get(set_name)
            if space is None:
                continue
            for k, dim in enumerate(space.names):
                # The estimator's own parameters (lyapunov.*, kalman.*) only.
                if dim.startswith(node + '/') and (node != 'mass_estimator' or dim.split(
                        '/', 1)[1].startswith(combination.estimator + '.')):
                    names.append(dim)
                    lower.append(space.lower[k])
                    upper.append(space.upper[k])
            ties.update({dim: src for dim, src in self.flight.ties[set_name].items()
                         if dim.startswith(node + '/') and src in names})
        return TuningSpace(combination.name, tuple(names), tuple(lower), tuple(upper)), ties

    def _tilt_limit_rad(self) -> float:
        from ib_position_controller import stage as position_stage
        values = load_node_parameters(self.params_path, f'/quad/{position_stage.NODE_NAME}')
        spec = next(p for p in position_stage.PARAMETERS if p.name == 'tilt_max_rad')
        return float(values.get(spec.name, spec.default))

    # -- candidates <-> node parameters --------------------------------------

    def node_values(self, x) -> dict[str, dict[str, float]]:
        """``{node: {parameter: value}}`` of candidate ``x`` (ties applied)."""
        flat = self.space.parameters(x)
        flat.update({dim: flat[source] for dim, source in self.ties.items()})
        out: dict[str, dict[str, float]] = {}
        for dim, value in flat.items():
            node, name = dim.split('/', 1)
            out.setdefault(node, {})[name] = value
        return out

    def base_parameters(self) -> dict[str, dict]:
        """The base set's file values of the tuned nodes with the combination's overrides
        (what a candidate does not change; m-hat's per-scenario start is left out)."""
        overrides = overrides_of(self.combination, None)
        return {node: {**load_node_parameters(self.params_path, f'/quad/{node}'),
                       **overrides.get(node, {})} for node in FLIGHT_NODES}

    def current_vector(self) -> np.ndarray:
        """The candidate of the shipped file (a parameter it leaves out: its default)."""
        defaults = {f'{m.NODE_NAME}/{p.name}': p.default
                    for m in flight_node_modules() for p in m.PARAMETERS}
        base = self.base_parameters()
        values = {dim: base[dim.split('/', 1)[0]].get(dim.split('/', 1)[1], defaults[dim])
                  for dim in self.space.names}
        return self.space.vector(values)

    # -- evaluation -----------------------------------------------------------

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.evaluate(x).cost

    def evaluate(self, x: np.ndarray) -> FlightEvaluation:
        """Fly every candidate of ``x`` (n, d) on every flight and seed.

        A candidate's figures do not depend on the others in ``x``: the
        batch flies each vehicle on its own, every figure is reduced over
        one vehicle's 1-D arrays, and sums over flights and seeds are
        correctly rounded (``math.fsum``).
        """
        x = np.atleast_2d(np.asarray(x, dtype=float))
        evaluation = self._fly(x, self._conditions)
        if self._ideal is not None:
            ideal = self._fly(x, self._ideal)
            evaluation.cost = evaluation.cost + self.flight.ideal_weight * ideal.cost
            evaluation.ideal = ideal
        return evaluation

    def _fly(self, x: np.ndarray, conditions_list: list) -> FlightEvaluation:
        """The figures of ``x`` (n, d) flown under each of ``conditions_list``, averaged."""
        n, seeds = x.shape[0], len(conditions_list)
        cfg = self.flight
        candidates = [self.node_values(row) for row in x]
        per = {key: [[] for _ in range(n)]
               for key in ('cost', 'chatter', 'torque', 'tilt', 'overshoot')}
        terms = {f.label: [[] for _ in range(n)] for f in cfg.flights}
        diverged = np.zeros(n, dtype=int)
        mass_error = np.full(n, np.nan)
        for spec in cfg.flights:
            scenario = self._scenarios[spec.scenario]
            combination = overrides_of(self.combination, scenario.initial_mass_kg)
            overrides = [{node: {**combination.get(node, {}), **candidate.get(node, {})}
                          for node in FLIGHT_NODES} for candidate in candidates]
            # Vehicle k is candidate k // seeds under noise seed k % seeds.
            batch = BatchRun([OfflineRun(scenario, self.combination.base_set,
                                         duration_s=spec.duration_s, vehicle=self.vehicle,
                                         schedule=self.schedule,
                                         estimator=self.combination.estimator,
                                         overrides=overrides[i], conditions=conditions)
                              for i in range(n) for conditions in conditions_list]).run()
            t = batch.time_s
            # Every vehicle's heading at once (the property converts the whole batch).
            yaw = batch.yaw_rad if spec.term == 'heading_itae' else None
            after = t >= cfg.settle_s
            last_second = t >= t[-1] - 1.0
            outlasts_takeoff = np.count_nonzero(after) > 2
            drops_s = None
            for k in range(n * seeds):
                i = k // seeds
                error = batch.position_m[k] - batch.reference_m[k]
                norm = np.linalg.norm(error, axis=1)
                if not np.all(np.isfinite(norm)) or np.max(norm) > cfg.max_error_m:
                    diverged[i] += 1          # its figure: an error held at max_error_m
                    held = math.pi if spec.term == 'heading_itae' else cfg.max_error_m
                    value = held * (t[-1] ** 2 / 2.0 if spec.term in
                                    ('takeoff_itae', 'heading_itae') else 1.0)
                    per['cost'][i].append(cfg.diverged)
                else:
                    if drops_s is None:       # the same releases for every vehicle
                        drops_s = [t0 for t0, _, _ in detect_drops(t, batch.mass_kg[k])]
                    if spec.term == 'heading_itae':
                        value, heading_overshoots = heading_steps(
                            t, yaw[k], batch.attitude_setpoint_rad[k, :, 2],
                            cfg.settle_s)
                        per['overshoot'][i].append(math.fsum(
                            max(0.0, pct - cfg.max_overshoot_pct)
                            for pct in heading_overshoots) / seeds)
                    else:
                        value = flight_term(spec.term, t, error, drops_s, cfg.settle_s)
                    if outlasts_takeoff:
                        change = np.diff(batch.wrench[k, after], axis=0)
                        per['chatter'][i].append(float(np.std(change[:, 0])))
                        per['torque'][i].append(math.fsum(np.std(change[:, 1:4], axis=0)))
                    if spec.term == 'takeoff_itae':
                        per['overshoot'][i].append(self._overshoot_excess_pct(
                            t, batch.position_m[k], batch.reference_m[k, -1]) / seeds)
                    estimate = batch.mass_estimate_kg[k, last_second]
                    if np.all(np.isfinite(estimate)):
                        mass = batch.mass_kg[k, last_second]
                        mass_error[i] = np.fmax(mass_error[i],
                                                np.mean(np.abs(estimate - mass) / mass))
                setpoint = batch.attitude_setpoint_rad[k]
                cos_tilt = np.cos(setpoint[:, 0]) * np.cos(setpoint[:, 1])
                at_limit = np.arccos(np.clip(cos_tilt, -1.0, 1.0)) >= \
                    self._tilt_max_rad - _TILT_LIMIT_MARGIN_RAD
                per['tilt'][i].append(self.schedule.tick_period_s * int(at_limit.sum()) / seeds)
                terms[spec.label][i].append(value / seeds)
                per['cost'][i].append(spec.weight * value / seeds)
        chatter, torque = (np.array([math.fsum(c) / len(c) if c else 0.0 for c in per[key]])
                           for key in ('chatter', 'torque'))
        tilt, overshoot = (np.array([math.fsum(v) for v in per[key]])
                           for key in ('tilt', 'overshoot'))
        # An estimate held at the take-off mass (nominal) is not scored as one.
        mass_excess = np.zeros(n) if self.combination.nominal_mass else np.nan_to_num(
            np.fmax(mass_error - cfg.mass_error_tolerance, 0.0))
        cost = np.array([math.fsum(c) for c in per['cost']]) + cfg.chatter_per_n * chatter + \
            cfg.tilt_limit_per_s * tilt + cfg.torque_chatter_per_n_m * torque + \
            cfg.overshoot_per_pct * overshoot + cfg.mass_error_per_unit * mass_excess
        cost[~np.isfinite(cost)] = np.inf
        return FlightEvaluation({term: np.array([math.fsum(v) for v in values])
                                 for term, values in terms.items()},
                                chatter, tilt, diverged, cost, mass_error,
                                torque_chatter_n_m=torque, overshoot_excess_pct=overshoot)

    def _overshoot_excess_pct(self, t: np.ndarray, position: np.ndarray,
                              target: np.ndarray) -> float:
        """Sum over the axes of the step overshoot beyond ``max_overshoot_pct``, %."""
        excess = 0.0
        for axis in range(3):
            step = step_response(t, position[:, axis], float(target[axis]), 0.0)
            if math.isfinite(step.overshoot_pct):
                excess += max(0.0, step.overshoot_pct - self.flight.max_overshoot_pct)
        return excess


def ib_equivalent_pid(values: dict[str, float]) -> dict[str, float]:
    """The PID position gains a backstepping axis equals with exact compensation.

    ``values``: ``ib.c7, ib.c8, ib.sigma_z, ib.c9, ib.c10, ib.sigma_x``
    (x stands for x and y, which the PID shares). One axis' error dynamics
    have the characteristic polynomial
    ``s^3 + (c + c') s^2 + (c c' + 1 + sigma) s + sigma c'``
    (:class:`ib_position_controller.backstepping.BacksteppingGains`), i.e.
    ``Kp = sigma + 1 + c c'``, ``Ki = sigma c'``, ``Kd = c + c'``.
    """
    def axis(c, c_rate, sigma):
        return sigma + 1.0 + c * c_rate, sigma * c_rate, c + c_rate

    kp_z, ki_z, kd_z = axis(values['ib.c7'], values['ib.c8'], values['ib.sigma_z'])
    kp_xy, ki_xy, kd_xy = axis(values['ib.c9'], values['ib.c10'], values['ib.sigma_x'])
    return {'pid.kp_z': kp_z, 'pid.ki_z': ki_z, 'pid.kd_z': kd_z,
            'pid.kp_xy': kp_xy, 'pid.ki_xy': ki_xy, 'pid.kd_xy': kd_xy}


def hand_set_candidate(objective: FlightObjective, gains: dict[str, float]) -> np.ndarray:
    """The shipped file's candidate with ``gains`` (``pid.kp_z``...) where named."""
    x = objective.current_vector()
    for k, dim in enumerate(objective.space.names):
        name = dim.split('/', 1)[1]
        if name in gains:
            x[k] = gains[name]
    return x
