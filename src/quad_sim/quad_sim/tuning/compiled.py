"""The tuning experiments of a whole population, compiled. Pure.

:func:`simulate` flies every candidate through every experiment of an
:class:`~quad_sim.tuning.objective.AttitudeObjective` exactly as
:func:`~quad_sim.tuning.objective.evaluate_scalar` flies one: the
candidate's ``AttitudeStage`` (its cascade's loops built as the node builds
them, with the objective's cached fractional operators) and a 6-DOF plant
airborne at hover, 1000 m up, stepped on the schedule; the collective
thrust ``m g / (cos(phi) cos(theta))`` of the measured attitude; the
experiment's constant body moment added to the torque command. The
stage runs in :mod:`fo_attitude_controller.kernel` and the plant in
:mod:`quad_sim.plant_kernel`, float for float the Python objects, so
the trajectories are the scalar reference's; only the ITAE sum's order
differs (a running trapezoid here, ``numpy.trapezoid`` there: ~1e-16).
"""

from __future__ import annotations

import math
from typing import NamedTuple, Optional

import numba
import numpy as np

from fo_attitude_controller import kernel as attitude_kernel
from fo_attitude_controller.kernel import wrap_angle
from fo_attitude_controller.cascade import AxisLoop, CascadeAttitudeController
from fo_attitude_controller.fractional import FractionalOperator
from fo_attitude_controller.stage import AttitudeStage
from quad_common.kernel_math import quaternion_to_euler

from quad_sim import plant_kernel
from quad_sim.plant import Plant, batch_records

class LoopSpec(NamedTuple):
    """What an :class:`~fo_attitude_controller.cascade.AxisLoop` is made of.

    Attributes
    ----------
    kp, ki, kd : float
    output_limit : float
    tracking_gain : float
        Back-calculation gain kt.
    integrator, differentiator : FractionalOperator or None
        ``None`` where the loop has no such term (zero gain).
    d_filter_tc_s : float, s
        Derivative low-pass time constant (0 = none).
    """

    kp: float
    ki: float
    kd: float
    output_limit: float
    tracking_gain: float
    integrator: Optional[FractionalOperator]
    differentiator: Optional[FractionalOperator]
    d_filter_tc_s: float


LoopSpecs = tuple[tuple[LoopSpec, ...], tuple[LoopSpec, ...]]


def loop_specs(controller: CascadeAttitudeController) -> LoopSpecs:
    """((3,) angle-loop, (3,) rate-loop) specs of a scalar cascade controller.

    Read from the loops' public attributes; the filter time constants from
    ``controller.gains`` (the FO angle loop has none).
    """
    def specs(loops, gains):
        return tuple(LoopSpec(loop.kp, loop.ki, loop.kd, loop.output_limit, loop.tracking_gain,
                              loop.integrator, loop.differentiator,
                              float(getattr(g, 'd_filter_tc_s', 0.0)))
                     for loop, g in zip(loops, gains))

    return (specs(controller.angle_loops, controller.gains.angle),
            specs(controller.rate_loops, controller.gains.rate))


#: Columns of :func:`simulate`'s result, per candidate and experiment.
(T_ITAE, T_DIVERGED, T_LAST_GOOD_S, T_ROTOR_SATURATION_S, T_TORQUE_LIMIT_S, T_BAND_EXCESS,
 T_TORQUE_VARIATION) = range(7)
TERMS = 7

#: Altitude of every experiment's hover start, m: far from the ground for any T.
START_ALTITUDE_M = 1000.0

_RATE_LOOPS = (attitude_kernel.LOOP_X_RATE, attitude_kernel.LOOP_Y_RATE,
               attitude_kernel.LOOP_Z_RATE)


def first_tick_at(time_s: float, dt_s: float) -> int:
    """First tick index k with k dt >= time_s (round-off tolerant)."""
    return max(0, math.ceil(time_s / dt_s - 1e-9))


def candidate_stage(specs: LoopSpecs, anti_windup: str, dt_s: float, timeout_s: float) -> AttitudeStage:
    """The AttitudeStage of one candidate's (angle, rate) loop specs, fresh.

    Each ``AxisLoop`` gets the arguments its cascade's constructor gives it
    (angle loops measure angles, which they unwrap); the operators are the
    objective's cached ones, which the packing only reads (their state is
    still zero: nothing steps them).
    """
    def loops(loop_specs, angular):
        return [AxisLoop(dt_s=dt_s, kp=s.kp, ki=s.ki, kd=s.kd, integrator=s.integrator,
                         differentiator=s.differentiator, d_filter_tc_s=s.d_filter_tc_s,
                         output_limit=s.output_limit, anti_windup=anti_windup,
                         tracking_gain=s.tracking_gain, angular_measurement=angular)
                for s in loop_specs]

    angle, rate = specs
    return AttitudeStage(CascadeAttitudeController(dt_s, loops(angle, True), loops(rate, False)),
                         timeout_s)


def hover_plant(objective, experiment) -> Plant:
    """The plant ``experiment`` starts from: its vehicle hovering at START_ALTITUDE_M, level.

    At rest in the air, every rotor at the hover speed (ideal or lagged
    rotors alike), the experiment's payload on board.
    """
    vehicle = objective.vehicle_for(experiment)
    payload_kg = objective.experiment.payload_kg
    probe = Plant(vehicle, physics_dt_s=objective.physics_dt_s, payload_kg=payload_kg,
                  position_m=(0.0, 0.0, START_ALTITUDE_M))
    state = probe.state_vector
    state[13:17] = objective.hover_rotor_speed_rad_s
    return Plant(vehicle, physics_dt_s=objective.physics_dt_s, payload_kg=payload_kg,
                 state=state, substeps=objective.substeps)


def simulate(objective, specs: list[LoopSpecs]) -> np.ndarray:
    """(n_candidates, n_experiments, TERMS) terms of every candidate in every experiment."""
    timeout_s = objective.node_values(objective.current_vector())['setpoint_timeout_s']
    aw_mode = objective.anti_windup_mode
    stages = [attitude_kernel.pack_attitude(candidate_stage(s, aw_mode, objective.control_dt_s,
                                                            timeout_s)) for s in specs]
    attitude_params = attitude_kernel.stack_rows([p for p, _ in stages])
    attitude_state = attitude_kernel.stack_rows([s for _, s in stages])
    plants = batch_records([hover_plant(objective, e) for e in objective.experiments])
    experiments = objective.experiments
    setpoints = np.array([e.setpoint_rad for e in experiments], dtype=float)
    moments = np.array([e.moment_n_m for e in experiments], dtype=float)
    is_moment = np.array([e.kind == 'moment' for e in experiments])
    dt = objective.control_dt_s
    k_within = first_tick_at(objective.experiment.moment_within_s, dt)
    terms = np.zeros((len(specs), len(experiments), TERMS))
    _fly(attitude_params, attitude_state, plants, setpoints,
         moments, is_moment, objective.n_ticks, dt, int(round(dt * 1e9)),
         objective.mass_kg * objective.gravity_m_s2, objective.penalties.max_angle_error_rad,
         objective.penalties.max_rate_rad_s, objective.experiment.moment_band_rad, k_within,
         terms)
    return terms


@numba.njit(cache=True)
def _fly(attitude_params, attitude_state, plants, setpoints,
         moments, is_moment, n_ticks, dt, step_ns, weight_n, e_max, r_max, band, k_within,
         terms):
    """Every (candidate, experiment) flight of :func:`simulate`; ``terms`` is filled."""
    odom = np.zeros(13)
    wrench = np.empty(4)
    k_half = n_ticks // 2
    half_dt = 0.5 * dt
    for c in range(attitude_params.shape[0]):
        ap = attitude_params[c]
        for j in range(setpoints.shape[0]):
            ast = attitude_state[c].copy()
            plant = plants[j:j + 1].copy()
            sp_roll, sp_pitch, sp_yaw = setpoints[j, 0], setpoints[j, 1], setpoints[j, 2]
            out = terms[c, j]
            itae = w_prev = last_good = rotor_sat = torque_sat = excess = variation = 0.0
            prev_u2 = prev_u3 = prev_u4 = 0.0
            diverged = False
            for k in range(n_ticks + 1):
                t = k * dt
                # A non-finite quaternion; non-finite rates fail the limits below.
                if plant_kernel.odometry(plant, 0, odom) != plant_kernel.STATUS_OK:
                    diverged = True
                    break
                roll, pitch, yaw = quaternion_to_euler(odom[3], odom[4], odom[5], odom[6])
                e1 = wrap_angle(sp_roll - roll)
                e2 = wrap_angle(sp_pitch - pitch)
                e3 = wrap_angle(sp_yaw - yaw)
                a1, a2, a3 = abs(e1), abs(e2), abs(e3)
                # Written so that NaN counts as out of the limits.
                if not (max(a1, a2, a3) <= e_max and max(abs(odom[10]), abs(odom[11]),
                                                          abs(odom[12])) <= r_max):
                    diverged = True
                    break
                total = a1 + a2 + a3
                w = t * total
                if k > 0:
                    itae += half_dt * (w_prev + w)
                w_prev = w
                last_good = t
                if is_moment[j] and k >= k_within and total - band > 0.0:
                    excess += (total - band) * dt
                if k == n_ticks:
                    break
                thrust_n = weight_n / (math.cos(roll) * math.cos(pitch))
                stamp = k * step_ns
                attitude_kernel.attitude_step(ap, ast, stamp, odom, True, stamp, sp_roll,
                                              sp_pitch, sp_yaw, True, stamp, thrust_n, wrench)
                if k > k_half:
                    variation += (abs(wrench[1] - prev_u2) + abs(wrench[2] - prev_u3)
                                  + abs(wrench[3] - prev_u4))
                prev_u2, prev_u3, prev_u4 = wrench[1], wrench[2], wrench[3]
                for loop in _RATE_LOOPS:
                    if ast[attitude_kernel.S_LOOPS + loop * attitude_kernel.LOOP_STATE
                           + attitude_kernel.LS_EXCESS] != 0.0:
                        torque_sat += dt
                        break
                status = plant_kernel.end_tick(plant, 0, wrench[0], wrench[1] + moments[j, 0],
                                               wrench[2] + moments[j, 1],
                                               wrench[3] + moments[j, 2])
                if status == plant_kernel.STATUS_SATURATED:
                    rotor_sat += dt
                elif status < 0:            # a non-finite wrench or state
                    diverged = True
                    break
            out[T_ITAE] = itae
            out[T_DIVERGED] = 1.0 if diverged else 0.0
            out[T_LAST_GOOD_S] = last_good
            out[T_ROTOR_SATURATION_S] = rotor_sat
            out[T_TORQUE_LIMIT_S] = torque_sat
            out[T_BAND_EXCESS] = excess
            out[T_TORQUE_VARIATION] = variation
