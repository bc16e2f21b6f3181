"""The offline closed-loop engine: the lockstep schedule without ROS. Pure.

One vehicle is a batch of one: :class:`OfflineRun` builds what the nodes
run — :class:`~quad_sim.plant.simulator.SimulatorCore` for the plant and each
controller package's *stage* (``AttitudeStage``, ``PositionStage``,
``EstimatorStage``), from the same parameter file sections by the same
``build_*`` functions as the nodes — and :meth:`OfflineRun.run` flies them
on the compiled engine, :class:`quad_sim.engine.batch.BatchRun`, which
steps each object's own compiled kernel on copies of its arrays. The nodes
call the same kernels through the same objects, so for the same scenario
the trajectory equals the lockstep ROS run's (``test/test_determinism.py``),
which is what makes tuning and Monte Carlo on this engine trustworthy.

Within tick k (t_k = k * tick), as the nodes do on their messages:

1. the simulator applies the events due at t_k and "publishes" odometry_k;
2. if due, the estimator computes m-hat_k (Lyapunov: from the position
   controller's altitude terms of its previous due tick; Kalman: from the
   wrench commands of the ticks before k);
3. if due, the position controller computes setpoints from odometry_k and
   m-hat_k;
4. the attitude controller computes the wrench from odometry_k and the
   newest setpoints;
5. the simulator holds the wrench and integrates to t_k+1.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Optional

import numpy as np

from quad_common.config import (ConfigError, Schedule, VehicleParams, config_dir, load_schedule,
                                load_vehicle)
from quad_common.param_spec import load_node_parameters, resolve
from quad_common.rotations import euler_to_quaternion

from quad_sim.conditions import DEFAULT_CONDITIONS, Conditions, load_conditions
from quad_sim.scenario import (DropEvent, FlowEvent, ForceEvent, PoseSetpoint, Scenario,
                               TrajectorySetpoint)
from quad_sim.plant.simulator import DisturbanceForce, PayloadDrop, PayloadFlow, SimulatorCore

if TYPE_CHECKING:       # imported where the stages are built (numba loads with them)
    from fo_attitude_controller.stage import AttitudeStage
    from ib_position_controller.stage import PositionStage
    from mass_estimator.stage import EstimatorStage

#: Parameters the orchestrator sets on every node (not part of a set's file).
COMMON_PARAMETERS = ('mode', 'config_dir', 'use_sim_time', 'deadline_timeout_s')


def params_file(controller_set: str) -> Path:
    """The ROS 2 parameter file of a controller set: ``config/<set>.yaml``."""
    return config_dir() / f'{controller_set}.yaml'


def _ns(t_s: float) -> int:
    return int(round(t_s * 1e9))


@dataclass
class Trajectory:
    """What an offline run recorded, one row per tick (arrays are (N, ...)).

    Attributes
    ----------
    time_s : (N,) s
    position_m, velocity_m_s : (N, 3) world
    quaternion_xyzw : (N, 4) body to world
    euler_rad : (N, 3) ZYX roll, pitch, yaw
    body_rates_rad_s : (N, 3) base_link
    mass_kg : (N,) true mass
    mass_estimate_kg : (N,) newest m-hat (NaN before the first / for pid)
    wrench : (N, 4) command held over the tick (U1 N, U2..U4 N m)
    reference_m : (N, 3) newest position reference (tracking errors + position)
    disturbance_estimate_n : (N, 3) newest D-hat
    attitude_setpoint_rad : (N, 3) newest roll, pitch, yaw setpoint as the attitude
        controller decoded it (NaN before the first)
    thrust_setpoint_n : (N,) newest thrust setpoint U1 (NaN before the first)
    """

    time_s: np.ndarray
    position_m: np.ndarray
    velocity_m_s: np.ndarray
    quaternion_xyzw: np.ndarray
    euler_rad: np.ndarray
    body_rates_rad_s: np.ndarray
    mass_kg: np.ndarray
    mass_estimate_kg: np.ndarray
    wrench: np.ndarray
    reference_m: np.ndarray
    disturbance_estimate_n: np.ndarray
    attitude_setpoint_rad: Optional[np.ndarray] = None
    thrust_setpoint_n: Optional[np.ndarray] = None


#: Why the engine refuses Eq. (33)'s a from the commanded flows (the node's option).
_NO_FLOW_FEED = ('the offline engine does not hand the estimator the commanded flows; fly it '
                 'with run_scenario')


@dataclass
class ControllerSet:
    """The stages of one controller set, built from its parameter file."""

    attitude: 'AttitudeStage'
    position: 'PositionStage'
    estimator: Optional['EstimatorStage'] = None       # the fo_ib set's
    notes: dict = field(default_factory=dict)


def build_controller_set(controller_set: str, vehicle: VehicleParams, schedule: Schedule,
                         params_path: Optional[Path] = None, estimator: str = 'lyapunov',
                         nominal_mass_kg: Optional[float] = None,
                         overrides: Optional[dict] = None) -> ControllerSet:
    """Build the stages exactly as the nodes do from ``config/<set>.yaml``.

    ``overrides`` maps a node name to parameter values that win over the
    file (the tuner's candidate gains); the orchestrator's per-run values
    (``method``, ``nominal_mass_kg``) are applied the same way it applies them.
    """
    from fo_attitude_controller import parameters as attitude_parameters
    from ib_position_controller import stage as position_stage
    from mass_estimator import stage as estimator_stage

    path = Path(params_path) if params_path else params_file(controller_set)
    overrides = overrides or {}

    def values(module, extra):
        node = module.NODE_NAME
        given = load_node_parameters(path, f'/quad/{node}')
        given.update(extra)
        given.update(overrides.get(node, {}))
        return resolve(module.PARAMETERS, given, f'{path} [/quad/{node}]',
                       ignore=COMMON_PARAMETERS)

    def built(module, given, build):
        # A check that did not know the file (source '') is told which file and node.
        where = f'{path} [/quad/{module.NODE_NAME}]'
        try:
            return build(given)
        except ConfigError as exc:
            if exc.source:
                raise
            raise ConfigError(where, exc.key, exc.problem) from exc   # the file and node
        except ValueError as exc:
            raise ConfigError(where, '', f'invalid value: {exc}') from exc

    tick = schedule.tick_period_s
    attitude_extra = {} if nominal_mass_kg is None else {'nominal_mass_kg': nominal_mass_kg}
    attitude_values = values(attitude_parameters, attitude_extra)
    attitude = built(attitude_parameters, attitude_values,
                     lambda v: attitude_parameters.build_attitude_stage(
                         v, tick * schedule.attitude_every_ticks))
    # The node's failsafe thrust: m g of the nominal mass, then of each m_hat.
    attitude.set_hover_thrust(attitude_parameters.failsafe_hover_thrust_n(
        attitude_values, vehicle, f'{path} [/quad/{attitude_parameters.NODE_NAME}]'))
    position_extra = {}
    if controller_set == 'pid' and nominal_mass_kg is not None:
        position_extra['nominal_mass_kg'] = nominal_mass_kg
    position = built(position_stage, values(position_stage, position_extra),
                     lambda v: position_stage.build_position_stage(
                         v, vehicle, tick * schedule.position_every_ticks))
    est = None
    if controller_set == 'fo_ib':
        est = built(estimator_stage, values(estimator_stage, {'method': estimator}),
                    lambda v: estimator_stage.build_estimator_stage(v, vehicle, schedule))
        if est.flow is not None:
            raise ConfigError(f'{path} [/quad/{estimator_stage.NODE_NAME}]',
                              'mass_rate_from_flow', f'is true: {_NO_FLOW_FEED}')
    return ControllerSet(attitude, position, est)


class OfflineRun:
    """One scenario with one controller set on the offline engine.

    Parameters
    ----------
    scenario : Scenario
    controller_set : str
        ``fo_ib`` or ``pid``.
    duration_s : float or None
        Simulated time (default: the scenario's).
    estimator : str
        ``lyapunov`` or ``kalman`` for ``fo_ib``.
    vehicle, schedule : optional
        Default: the shipped ``config/`` files.
    params_path : Path or None
        The controller set's parameter file (default ``config/<set>.yaml``).
    overrides : dict or None
        Per-node parameter overrides, as for :func:`build_controller_set`.
    conditions : str, Path, Conditions or None
        The flight conditions (``quad_sim.conditions``): a shipped name
        (``ideal``, ``realistic``), a file, or loaded ones; default ``ideal``.
        The controllers are built from the nominal ``vehicle`` whatever they are.
    """

    def __init__(self, scenario: Scenario, controller_set: str,
                 duration_s: Optional[float] = None, estimator: str = 'lyapunov',
                 vehicle: Optional[VehicleParams] = None, schedule: Optional[Schedule] = None,
                 params_path: Optional[Path] = None, overrides: Optional[dict] = None,
                 conditions=None):
        if scenario.known_mass_rate == 'flow' and controller_set == 'fo_ib':
            raise ConfigError(scenario.source, 'scenario.known_mass_rate',
                              f'is {scenario.known_mass_rate!r}: {_NO_FLOW_FEED}')
        self.vehicle = vehicle or load_vehicle()
        self.schedule = schedule or load_schedule()
        self.scenario = scenario
        self.duration_s = scenario.duration_s if duration_s is None else duration_s
        self.conditions = conditions if isinstance(conditions, Conditions) else \
            load_conditions(conditions or DEFAULT_CONDITIONS)
        self.core = SimulatorCore(self.vehicle, self.schedule,
                                  payload_kg=scenario.initial_payload_kg,
                                  conditions=self.conditions)
        self.stages = build_controller_set(controller_set, self.vehicle, self.schedule,
                                           params_path, estimator,
                                           nominal_mass_kg=scenario.initial_mass_kg,
                                           overrides=overrides)
        self._queue_program()

    def _queue_program(self) -> None:
        """Every scenario event, queued before tick 0 as the player publishes them.

        ``processed_ns = -1``: no tick has been handled yet, so an event
        stamped 0 takes effect at tick 0, exactly as in the ROS run.
        """
        program = self.scenario.program
        for event in program.drops + program.flows + program.forces:
            if isinstance(event, DropEvent):
                item = PayloadDrop(event.mass_kg)
            elif isinstance(event, FlowEvent):
                item = PayloadFlow(_ns(event.t_s), tuple(event.points_kg_s))
            elif isinstance(event, ForceEvent):
                item = DisturbanceForce(event.force_n)
            self.core.schedule_event(_ns(event.t_s), item)
        position = self.stages.position
        for setpoint in program.setpoints:
            if isinstance(setpoint, PoseSetpoint):
                position.queue_pose(_ns(setpoint.t_s), setpoint.position_m,
                                    euler_to_quaternion(0.0, 0.0, setpoint.yaw_rad), -1)
            elif isinstance(setpoint, TrajectorySetpoint):
                position.queue_trajectory(_ns(setpoint.t_s), [
                    (p.time_from_start_s, p.position_m,
                     euler_to_quaternion(0.0, 0.0, p.yaw_rad), p.velocity_m_s,
                     p.acceleration_m_s2) for p in setpoint.points], -1)

    def run(self) -> Trajectory:
        """Fly the whole duration; return one row per tick (t = 0 .. duration).

        A batch of one on the compiled engine. The objects are copied, not
        stepped, so a second ``run()`` flies the same flight again.
        """
        from quad_sim.engine.batch import BatchRun
        return BatchRun([self]).run().trajectory(0)


def run_many(scenarios, controller_set: str, **options) -> np.ndarray:
    """Fly several independent vehicles on the offline engine; their final positions.

    One :class:`OfflineRun` per scenario, one after the other in this
    process (the Monte Carlo / benchmark case). ``options`` are passed to
    :class:`OfflineRun`.

    Returns
    -------
    (N, 3) ndarray, m
        Each vehicle's position at the end of its run, ``world``.
    """
    finals = [OfflineRun(scenario, controller_set, **options).run().position_m[-1]
              for scenario in scenarios]
    return np.array(finals).reshape(-1, 3)
