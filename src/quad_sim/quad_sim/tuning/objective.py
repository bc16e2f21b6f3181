"""The tuning objective: ITAE of attitude experiments, a whole population at once. Pure.

The paper tunes the FOPI/FOPD gains and orders on the ITAE criterion
(section 3.1, Fig. 4). Here every candidate flies the same experiments
(``config/tuning.yaml``), each from hover at rest, level, at the
experiment's payload, on the 500 Hz schedule of docs/design.md section 4:

* a step of ``step_deg`` on one attitude axis (the others held at 0), one
  experiment per axis in ``step_axes``;
* a constant body moment on one axis from t = 0 (setpoint level), one
  experiment per axis with a non-zero ``moment_n_m``: the FOPD rate loop has
  no integrator, so only the angle loop's fractional integral can reject it,
  and tuning for steps alone would throw that integral away. By default a
  moment experiment is a *requirement* (the error back within a band by a
  given time, else a penalty), not a term traded against the steps: both
  controllers must meet the same disturbance rejection, and the ITAE of the
  steps decides;
* optionally (``position_step``) a scenario with the whole controller set on
  the offline engine: the population in one compiled batch
  (:mod:`quad_sim.engine`), the same flights as the Python engine's.

The collective thrust is ``m g / (cos(phi) cos(theta))`` of the measured
attitude, as in ``test_closed_loop_attitude.py``. Every experiment is flown
on each plant of ``rotor_lags_s``: the vehicle of ``config/vehicle.yaml``
(ideal rotors) and the same vehicle with a rotor lag (robustness: with ideal
rotors alone the ITAE optimum lies on the gain bounds, and gains tuned on a
lagged plant alone can need the lag as a filter and chatter without it). Per experiment the ITAE is
``int_0^T t (|e_phi| + |e_theta| + |e_psi|) dt`` (trapezoidal over the
ticks, rad s^2) of the wrapped attitude errors the angle loops see. The
cost of a candidate (:func:`combine_cost`) is the sum over the experiments
of ``weight * ITAE`` plus the penalties of :class:`~.config.PenaltyConfig`
(divergence, rotor saturation, torque-limit saturation) and the optional
position term.

:class:`AttitudeObjective` evaluates an ``(n, d)`` population in compiled
code (:mod:`.compiled`: the attitude stage's and the plant's numba kernels);
:func:`evaluate_scalar` flies the same experiments one candidate at a time
with the scalar controller the node builds (``build_attitude_stage`` ->
``AttitudeStage``) on the full 6-DOF :class:`~quad_sim.plant.model.Plant`. The
trajectories agree bit for bit, the ITAE (summed in another order) to
~1e-15 (``test_tuning_objective.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from dataclasses import replace as dc_replace
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from quad_common.config import ConfigError, load_schedule, load_vehicle
from quad_common.kernel_math import wrap_angle_rad
from quad_common.param_spec import from_mapping, load_node_parameters, resolve
from quad_common.rotations import quaternion_to_euler, unit_quaternion

from fo_attitude_controller.parameters import PARAMETERS, attitude_stage_of, build_attitude_stage

from quad_sim.conditions import load_conditions
from quad_sim.engine.offline import COMMON_PARAMETERS, params_file
from quad_sim.analysis.metrics import itae as itae_trapezoid
from quad_sim.plant.model import Plant
from quad_sim.tuning.compiled import T_DIVERGED, TERMS, first_tick_at, hover_plant, simulate
from quad_sim.tuning.config import (AXES, CONTROLLER_SET, ExperimentConfig, PenaltyConfig,
                                    TuningConfig, TuningSpace)



class TuningModelError(RuntimeError):
    """The scalar reference left the conditions under which the batch model is exact."""


@dataclass(frozen=True)
class Experiment:
    """One experiment of the objective.

    Attributes
    ----------
    label : str
        ``'step roll'``, ``'moment yaw'``, ...
    kind : {'step', 'moment'}
    setpoint_rad : (3,) tuple, rad
        Attitude setpoint (roll, pitch, yaw), held from t = 0.
    moment_n_m : (3,) tuple, N m
        Body moment added to the commanded torque from t = 0.
    weight : float
    motor_time_constant_s : float or None, s
        Rotor lag of the plant flown (None: the vehicle's own).
    """

    label: str
    kind: str
    setpoint_rad: tuple[float, float, float]
    moment_n_m: tuple[float, float, float]
    weight: float
    motor_time_constant_s: Optional[float] = None


def experiments_of(cfg: ExperimentConfig) -> tuple[Experiment, ...]:
    """The experiments of ``cfg``: per plant, steps then moments, each in axis order."""
    out = []
    for lag in cfg.rotor_lags_s:
        plant = '' if lag is None else f', {lag * 1e3:g} ms rotor lag'
        for axis in cfg.step_axes:
            sp = [0.0, 0.0, 0.0]
            sp[axis] = cfg.step_rad
            out.append(Experiment(f'step {AXES[axis]}{plant}', 'step', tuple(sp),
                                  (0.0, 0.0, 0.0), 1.0, lag))
        for axis, m in enumerate(cfg.moment_n_m):
            if m:
                tau = [0.0, 0.0, 0.0]
                tau[axis] = m
                out.append(Experiment(f'moment {AXES[axis]}{plant}', 'moment', (0.0, 0.0, 0.0),
                                      tuple(tau), cfg.moment_weight, lag))
    return tuple(out)


@dataclass(frozen=True)
class Evaluation:
    """Objective terms of n candidates over E experiments.

    Attributes
    ----------
    cost : (n,) ndarray
        The objective (rad s^2 plus penalties).
    itae : (n, E) ndarray, rad s^2
        ITAE per experiment (up to the divergence time, if any).
    diverged : (n, E) bool ndarray
    last_good_s : (n, E) ndarray, s
        Time of the last sample within the limits (T if not diverged).
    rotor_saturation_s, torque_limit_s : (n, E) ndarray, s
        Time any rotor was clipped / any rate loop held its torque limit.
    band_excess : (n, E) ndarray, rad s
        Moment experiments: ``int max(0, |e| - band) dt`` after the
        requirement's time (0 when met, and for the steps).
    torque_variation : (n, E) ndarray, N m
        Total variation of the commanded torque over the second half.
    position_itae : (n,) ndarray, m s^2
        ITAE of the position-error norm of the optional scenario (NaN if off).
    experiments : tuple of Experiment
    """

    cost: np.ndarray
    itae: np.ndarray
    diverged: np.ndarray
    last_good_s: np.ndarray
    rotor_saturation_s: np.ndarray
    torque_limit_s: np.ndarray
    band_excess: np.ndarray
    torque_variation: np.ndarray
    position_itae: np.ndarray
    experiments: tuple[Experiment, ...]

    def _sum(self, kind: str, vehicle_only: bool = False) -> np.ndarray:
        cols = [i for i, e in enumerate(self.experiments) if e.kind == kind
                and not (vehicle_only and e.motor_time_constant_s is not None)]
        out = np.zeros(self.cost.shape)
        for j in cols:                 # in order: independent of the batch
            out = out + self.itae[:, j]
        return out

    @property
    def step_itae(self) -> np.ndarray:
        """(n,) ITAE summed over the step experiments, rad s^2 (no weights, no penalties)."""
        return self._sum('step')

    @property
    def step_itae_vehicle(self) -> np.ndarray:
        """(n,) ITAE of the steps on the vehicle's own rotors (config/vehicle.yaml), rad s^2."""
        return self._sum('step', vehicle_only=True)

    @property
    def moment_itae(self) -> np.ndarray:
        """(n,) ITAE summed over the moment experiments, rad s^2."""
        return self._sum('moment')

    def row(self, i: int) -> dict:
        """Candidate ``i`` as plain numbers (for reports and JSON)."""
        return {
            'cost': float(self.cost[i]),
            'step_itae': float(self.step_itae[i]),
            'step_itae_vehicle_rotors': float(self.step_itae_vehicle[i]),
            'moment_itae': float(self.moment_itae[i]),
            'position_itae': float(self.position_itae[i]),
            'experiments': {e.label: {'itae': float(self.itae[i, j]),
                                      'diverged': bool(self.diverged[i, j]),
                                      'rotor_saturation_s': float(self.rotor_saturation_s[i, j]),
                                      'torque_limit_s': float(self.torque_limit_s[i, j]),
                                      'band_excess_rad_s': float(self.band_excess[i, j]),
                                      'torque_variation_n_m': float(self.torque_variation[i, j])}
                            for j, e in enumerate(self.experiments)},
        }


def combine_cost(itae: np.ndarray, diverged: np.ndarray, last_good_s: np.ndarray,
                 rotor_saturation_s: np.ndarray, torque_limit_s: np.ndarray,
                 band_excess: np.ndarray, torque_variation: np.ndarray,
                 position_itae: np.ndarray, experiments: Sequence[Experiment],
                 experiment: ExperimentConfig, penalties: PenaltyConfig) -> np.ndarray:
    """Cost of each candidate from its terms (see :class:`~.config.PenaltyConfig`).

    ``sum_e (w_e ITAE_e + [diverged_e] (P_div + e_max (T^2 - t_e^2) / 2)
    + p_rotor s_rotor,e + p_torque s_torque,e + p_band x_e + p_chatter TV_e)
    + w_pos ITAE_pos``: the weights ``w_e`` (1 for steps, ``moment_weight``
    for moments) scale the ITAE only, never a penalty.
    """
    t_end = experiment.duration_s
    tail = penalties.max_angle_error_rad * 0.5 * (t_end * t_end - last_good_s * last_good_s)
    pen = (np.where(diverged, penalties.diverged + tail, 0.0)
           + penalties.rotor_saturation_per_s * rotor_saturation_s
           + penalties.torque_limit_per_s * torque_limit_s
           + penalties.moment_band_per_rad_s * band_excess
           + penalties.chatter_per_n_m * torque_variation)
    # Column by column (not a BLAS product): a candidate's cost must not depend
    # on which other candidates share its batch.
    cost = np.zeros(itae.shape[0])
    for j, e in enumerate(experiments):
        cost = cost + (e.weight * itae[:, j] + pen[:, j])
    if experiment.position_step.enabled:
        cost = cost + experiment.position_step.weight * position_itae
    return cost


class AttitudeObjective:
    """Batched tuning objective of one controller: ``(n, d)`` candidates -> ``(n,)`` costs.

    Parameters
    ----------
    controller : {'fopid', 'pid'}
    config : TuningConfig
    vehicle, schedule : optional
        Default: the shipped ``config/vehicle.yaml`` and ``schedule.yaml``;
        each experiment flies :meth:`vehicle_for` (the vehicle, with the
        experiment's rotor lag if it has one).
    params_path : path, optional
        The parameter file whose ``/quad/attitude_controller`` section gives
        every value that is not tuned; default ``config/fo_ib.yaml`` for
        ``fopid``, ``config/pid.yaml`` for ``pid``.

    Notes
    -----
    The untuned values are resolved once as the node resolves its parameter
    file and turned into gains by the node's own code
    (``build_attitude_stage``); a candidate replaces the tuned fields of
    those gains (:meth:`gains_for`, equal to the node's gains for the
    candidate's parameters, :meth:`node_values`), from which the attitude
    package builds the candidate's stage (:meth:`stage_for`). Its Oustaloup
    designs are cached per order: orders are quantised to the space's
    ``order_resolution``, so a converging population reuses them.
    """

    def __init__(self, controller: str, config: TuningConfig, vehicle=None, schedule=None,
                 params_path: Optional[Path] = None):
        if controller not in config.spaces:
            raise ConfigError(config.source, f'tuning.bounds.{controller}',
                              'no bounds for this controller')
        self.controller = controller
        self.space: TuningSpace = config.spaces[controller]
        self.experiment: ExperimentConfig = config.experiment
        self.penalties: PenaltyConfig = config.penalties
        self.vehicle = vehicle if vehicle is not None else load_vehicle()
        self.schedule = schedule if schedule is not None else load_schedule()
        self.params_path = Path(params_path) if params_path is not None else \
            params_file(CONTROLLER_SET[controller])
        self._base = load_node_parameters(self.params_path, '/quad/attitude_controller')
        self._base['controller'] = controller
        self._source = f'{self.params_path} [/quad/attitude_controller]'
        self.experiments = experiments_of(self.experiment)
        #: The flight conditions the experiments fly (``experiment.conditions``).
        self.conditions = load_conditions(self.experiment.conditions)
        #: What the plants get: None under ideal conditions (today's plant exactly).
        self.plant_conditions = None if self.conditions.ideal else self.conditions
        every = self.schedule.attitude_every_ticks
        self.control_dt_s = self.schedule.tick_period_s * every
        self.substeps = self.schedule.physics_substeps * every
        self.physics_dt_s = self.schedule.physics_dt_s
        self.n_ticks = int(round(self.experiment.duration_s / self.control_dt_s))
        for lag in self.experiment.rotor_lags_s:
            if lag is not None and 0.0 < lag < self.physics_dt_s:
                raise ConfigError(config.source, 'tuning.experiment.rotor_lags_s',
                                  f'{lag:g} s is below the physics step '
                                  f'{self.physics_dt_s:g} s (the plant cannot integrate it)')
        probe = Plant(self.vehicle, physics_dt_s=self.physics_dt_s,
                      payload_kg=self.experiment.payload_kg)
        self.mass_kg = probe.mass_kg
        self.gravity_m_s2 = float(self.vehicle.gravity_m_s2)
        self.hover_rotor_speed_rad_s = math.sqrt(
            self.mass_kg * self.gravity_m_s2 / (4.0 * self.vehicle.thrust_coeff_n_s2))
        self._scenario = None
        # The untuned values through the node's own code path, once (fails now,
        # naming the file, if they do not build a controller).
        mid = 0.5 * (self.space.bounds[:, 0] + self.space.bounds[:, 1])
        self._base_gains = self.controller_for(mid).gains
        self.gains_for(mid)                 # a tuned name that is not a gain fails here
        self._setpoint_timeout_s = self.node_values(mid)['setpoint_timeout_s']

    def vehicle_for(self, experiment: Experiment):
        """The vehicle ``experiment`` flies: :attr:`vehicle`, with its rotor lag if set."""
        if experiment.motor_time_constant_s is None:
            return self.vehicle
        return dc_replace(self.vehicle,
                          motor_time_constant_s=experiment.motor_time_constant_s).validate()

    # -- candidates -> controllers ----------------------------------------------
    def base_parameters(self) -> dict:
        """The ``/quad/attitude_controller`` values of :attr:`params_path` (as given)."""
        return dict(self._base)

    def current_vector(self) -> np.ndarray:
        """The tuned parameters' current values (file or defaults), (d,)."""
        values = resolve(PARAMETERS, self._base, self._source, ignore=COMMON_PARAMETERS)
        return self.space.vector(values)

    def node_values(self, x) -> dict:
        """All resolved parameters of ``attitude_controller_node`` for candidate ``x``."""
        given = dict(self._base)
        given.update(self.space.parameters(x))
        return resolve(PARAMETERS, given, self._source, ignore=COMMON_PARAMETERS)

    def controller_for(self, x):
        """The scalar cascade the node would build for candidate ``x`` (node code path)."""
        return build_attitude_stage(self.node_values(x), self.control_dt_s).controller

    def gains_for(self, x):
        """Validated gains of candidate ``x``: the base gains with the tuned fields replaced."""
        prefix = len(self.controller) + 1
        tuned = {name[prefix:]: value for name, value in self.space.parameters(x).items()}
        gains = from_mapping(type(self._base_gains), tuned, self._source, base=self._base_gains)
        return gains.validate(self._source, dt_s=self.control_dt_s)

    def stage_for(self, x):
        """Candidate ``x``'s fresh AttitudeStage: the attitude package's, of :meth:`gains_for`."""
        return attitude_stage_of(self.gains_for(x), self.control_dt_s, self._setpoint_timeout_s)

    # -- evaluation ---------------------------------------------------------------
    def __call__(self, x: np.ndarray) -> np.ndarray:
        return self.evaluate(x).cost

    def evaluate(self, x: np.ndarray) -> Evaluation:
        """All objective terms of the population ``x`` (n, d), vectorised over n."""
        x = np.atleast_2d(np.asarray(x, dtype=float))
        terms = simulate(self, [self.stage_for(xi) for xi in x])
        shaped = [terms[:, :, i] for i in range(TERMS)]
        shaped[T_DIVERGED] = shaped[T_DIVERGED] != 0.0
        if self.experiment.position_step.enabled:
            position = self.position_itaes(x)
        else:
            position = np.full(len(x), math.nan)
        cost = combine_cost(*shaped, position, self.experiments, self.experiment,
                            self.penalties)
        return Evaluation(cost, *shaped, position, self.experiments)

    # -- optional full closed loop ------------------------------------------------
    def _position_run(self, x):
        """The ``position_step`` scenario's OfflineRun with candidate ``x``'s attitude gains."""
        from quad_sim.engine.offline import OfflineRun
        from quad_sim.scenario import load_scenario

        cfg = self.experiment.position_step
        if self._scenario is None:
            self._scenario = load_scenario(cfg.scenario, self.vehicle)
        return OfflineRun(self._scenario, CONTROLLER_SET[self.controller], cfg.duration_s,
                          vehicle=self.vehicle, schedule=self.schedule,
                          overrides={'attitude_controller': self.space.parameters(x)},
                          conditions=self.conditions)

    def position_itae(self, x) -> float:
        """ITAE of the position-error norm, m s^2, of the ``position_step`` scenario.

        The whole controller set (``fo_ib`` for fopid, ``pid`` for pid) on
        the Python offline engine, with the candidate's attitude parameters;
        one candidate (the reference of :meth:`position_itaes`).
        """
        trajectory = self._position_run(x).run()
        return _position_itae(trajectory.time_s, trajectory.reference_m, trajectory.position_m)

    def position_itaes(self, x: np.ndarray) -> np.ndarray:
        """:meth:`position_itae` of every candidate of ``x`` (n, d), one compiled batch.

        :class:`~quad_sim.engine.batch.BatchRun` flies the same OfflineRuns
        float for float; a vehicle it cannot fly (rotor lag) is flown on the
        Python engine instead, with the same result.
        """
        from quad_sim.engine.batch import BatchRun

        runs = [self._position_run(xi) for xi in x]
        try:
            batch = BatchRun(runs)
        except NotImplementedError:
            return np.array([self.position_itae(xi) for xi in x])
        flown = batch.run()
        return np.array([_position_itae(flown.time_s, flown.reference_m[i], flown.position_m[i])
                         for i in range(len(runs))])


def _position_itae(time_s: np.ndarray, reference_m: np.ndarray, position_m: np.ndarray) -> float:
    """ITAE of the position-error norm, m s^2 (NaN if not finite)."""
    error = np.linalg.norm(reference_m - position_m, axis=1)
    value = itae_trapezoid(time_s, error, 0.0)
    return value if math.isfinite(value) else math.nan


def evaluate_scalar(objective: AttitudeObjective, x) -> Evaluation:
    """The same experiments for one candidate with the scalar controller on the full Plant.

    The reference the batched objective must reproduce: per experiment a
    fresh ``AttitudeStage`` from ``build_attitude_stage`` (the node's code
    path) and a 6-DOF :class:`~quad_sim.plant.model.Plant` airborne at hover
    (1000 m up, so that no experiment can reach the ground), stepped on the
    schedule; odometry decoded as the node decodes it; ITAE by
    :func:`quad_sim.analysis.metrics.itae`.

    Raises
    ------
    TuningModelError
        If the vehicle touched the ground (the batch model would not apply).
    """
    values = objective.node_values(x)
    dt = objective.control_dt_s
    step_ns = int(round(dt * 1e9))
    e_max = objective.penalties.max_angle_error_rad
    r_max = objective.penalties.max_rate_rad_s
    mass_kg = objective.mass_kg
    g = objective.gravity_m_s2
    n_exp = len(objective.experiments)
    terms = np.zeros((7, n_exp))
    k_half = objective.n_ticks // 2
    band = objective.experiment.moment_band_rad
    k_within = first_tick_at(objective.experiment.moment_within_s, dt)
    for j, exp in enumerate(objective.experiments):
        stage = build_attitude_stage(values, dt)
        plant = hover_plant(objective, exp)
        sp = exp.setpoint_rad
        times, weighted_errors = [], []
        diverged = False
        last_good = rotor_sat = torque_sat = excess = variation = 0.0
        prev_torque = None
        for k in range(objective.n_ticks + 1):
            t = k * dt
            s = plant.state
            if objective.conditions.sensors.enabled:
                # The state estimate, as the compiled objective's plant_kernel.measure.
                measured = plant.measured_odometry(k)
                if measured is None or not all(math.isfinite(c) for c in measured[3]):
                    diverged = True
                    break
                _, quaternion, _, rates = measured
            else:
                rates = tuple(float(c) for c in s.body_rates_rad_s)
                raw_q = tuple(float(c) for c in s.quaternion_xyzw)
                if not all(math.isfinite(c) for c in raw_q + rates):
                    diverged = True
                    break
                quaternion = unit_quaternion(raw_q, 'pose.pose.orientation')
            rpy = quaternion_to_euler(*quaternion)
            error = [wrap_angle_rad(sp[i] - rpy[i]) for i in range(3)]
            if not (max(abs(e) for e in error) <= e_max and max(abs(r) for r in rates) <= r_max):
                diverged = True
                break
            times.append(t)
            total = abs(error[0]) + abs(error[1]) + abs(error[2])
            weighted_errors.append(total)
            last_good = t
            if exp.kind == 'moment' and k >= k_within and total - band > 0.0:
                excess += (total - band) * dt
            if k == objective.n_ticks:
                break
            thrust_n = mass_kg * g / (math.cos(rpy[0]) * math.cos(rpy[1]))
            stamp = k * step_ns
            odometry = (tuple(float(c) for c in s.position_m), quaternion, (0.0, 0.0, 0.0), rates)
            out = stage.step(stamp, odometry, (stamp, sp), (stamp, thrust_n))
            u = out.wrench
            if k > k_half:
                variation += (abs(u[1] - prev_torque[0]) + abs(u[2] - prev_torque[1])
                              + abs(u[3] - prev_torque[2]))
            prev_torque = u[1:]
            wrench = [u[0], u[1] + exp.moment_n_m[0], u[2] + exp.moment_n_m[1],
                      u[3] + exp.moment_n_m[2]]
            if plant.set_command(wrench).saturated:
                rotor_sat += dt
            if any(loop.saturated for loop in stage.controller.rate_loops):
                torque_sat += dt
            plant.advance_steps(objective.substeps)
            if plant.on_ground:
                raise TuningModelError(f'{exp.label}: the vehicle reached the ground at '
                                       f't = {t:.3f} s')
        terms[:, j] = (itae_trapezoid(np.array(times), np.array(weighted_errors), 0.0),
                       float(diverged), last_good, rotor_sat, torque_sat, excess, variation)
    itae, diverged, last_good, rotor_sat, torque_sat, excess, variation = (
        terms[i][None, :] for i in range(7))
    diverged = diverged.astype(bool)
    position = np.array([objective.position_itae(x)
                         if objective.experiment.position_step.enabled else math.nan])
    cost = combine_cost(itae, diverged, last_good, rotor_sat, torque_sat, excess, variation,
                        position, objective.experiments, objective.experiment,
                        objective.penalties)
    return Evaluation(cost, itae, diverged, last_good, rotor_sat, torque_sat, excess,
                      variation, position, objective.experiments)


__all__ = ['AttitudeObjective', 'Evaluation', 'Experiment', 'TuningModelError',
           'combine_cost', 'evaluate_scalar', 'experiments_of']
