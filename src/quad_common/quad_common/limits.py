"""Plausibility limits at the nodes' input boundary. Pure.

Finiteness is not enough: 1e300 is a finite float, and a position of 1e300 m
fed to the backstepping law overflows two multiplications later. Every node
therefore refuses, at the parser, measured states, setpoints, commands and
estimates that no flight of this vehicle can produce. The limits are of two
kinds:

- *vehicle limits*, derived from ``config/vehicle.yaml``: the collective
  thrust and body torques the rotors can produce (a command beyond them is
  no command the mixer could follow);
- *envelope limits*, constants of this module, far above anything the
  vehicle does (its six scenarios peak at 2.6 m/s and 4.1 rad/s) and far
  below where arithmetic breaks. Each constant says where it comes from.

A message beyond a limit is refused whole (nothing is clamped) with the
field, the value and the limit in the text, like every other refusal
(:class:`quad_common.conversions.InvalidMessage`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

from quad_common.config import VehicleParams
from quad_common.param_spec import ParamSpec

#: |x|, |y|, |z| of a measured position or setpoint, m: twenty times the
#: position controller's default flight box (+-50 m). No setpoint may lie
#: outside the flight box anyway; the envelope bounds what is *measured*.
MAX_ABS_POSITION_M = 1000.0
#: Norm of a measured or feed-forward velocity, m/s: about twice the top
#: speed of current heavy-lift multirotors (23 m/s for a DJI Matrice 350).
MAX_SPEED_M_S = 50.0
#: Each body rate, rad/s: 2000 deg/s, the largest full scale of common MEMS
#: gyroscopes (e.g. Bosch BMI088); a faster rate cannot be measured.
MAX_BODY_RATE_RAD_S = 34.9
#: Norm of a trajectory's acceleration feed-forward, m/s^2: about 10 g, twice
#: the specific force of this vehicle at its lightest (490 N / 9 kg).
MAX_ACCELERATION_M_S2 = 100.0
#: |z7| (m), |z8| (m/s) and |B_z| (m/s^2) of the position controller's
#: altitude terms: an overflow guard for Eq. (34)'s product gamma z8 B_z,
#: not a physical limit. Inside the envelope the terms stay orders of
#: magnitude below it (|z7| <= 2 MAX_ABS_POSITION_M; B_z is a gain-weighted
#: sum of errors of that size).
MAX_ABS_ALTITUDE_TERM = 1e6

#: Defaults of the simulator's ``limits.max_disturbance_force_n`` (N) and
#: ``limits.max_flow_rate_kg_s`` (kg/s): a force of 500 N pushes the 25 kg
#: vehicle at 20 m/s^2, twice g; 5 kg/s empties its 16 kg payload in 3.2 s.
DEFAULT_MAX_DISTURBANCE_FORCE_N = 500.0
DEFAULT_MAX_FLOW_RATE_KG_S = 5.0
#: The parameter of every node that takes ``/quad/payload/flow`` (the simulator, and
#: the estimator told the flows): one limit, so that both accept the same flows.
MAX_FLOW_RATE_SPEC = ParamSpec('limits.max_flow_rate_kg_s', DEFAULT_MAX_FLOW_RATE_KG_S,
                               'largest accepted payload release rate, kg/s', 0.0, 1e3)

#: How far ahead of its receiver's clock a stream message (odometry,
#: setpoints, estimates, commands) may be stamped, s. A producer stamps the
#: tick it computed, which a receiver's clock trails by at most a tick or two
#: (2-4 ms); a message a second ahead is no sample of this run, and in
#: lockstep it would open ticks whose inputs never come.
MAX_STREAM_LEAD_S = 1.0


def norm_beyond(field: str, values, limit: float, unit: str) -> Optional[str]:
    """The refusal text of a vector whose Euclidean norm exceeds ``limit``; None if within."""
    norm = math.sqrt(sum(v * v for v in values))
    if norm <= limit:
        return None
    return f'{field} has norm {norm:g} {unit} (beyond the plausible {limit:g} {unit})'


@dataclass(frozen=True)
class InputLimits:
    """What a node accepts as plausible (SI units; see the module docstring).

    Attributes
    ----------
    max_abs_position_m : float, m
        Per coordinate, world frame.
    max_speed_m_s : float, m/s
        Norm of a velocity (body-frame twist or world-frame feed-forward).
    max_body_rate_rad_s : float, rad/s
        Per body axis.
    max_thrust_n : float, N
        Collective thrust, 4 b Omega_max^2.
    max_roll_pitch_torque_n_m : float, N m
        |U2|, |U3| <= l b Omega_max^2 (one rotor at full speed, its opposite
        stopped; Eq. 9).
    max_yaw_torque_n_m : float, N m
        |U4| <= 2 d Omega_max^2 (two rotors of one sense at full speed).
    max_acceleration_m_s2 : float, m/s^2
        Norm of an acceleration feed-forward.
    max_abs_altitude_term : float
        Bound on |z7|, |z8|, |B_z| (m, m/s, m/s^2).
    """

    max_abs_position_m: float
    max_speed_m_s: float
    max_body_rate_rad_s: float
    max_thrust_n: float
    max_roll_pitch_torque_n_m: float
    max_yaw_torque_n_m: float
    max_acceleration_m_s2: float = MAX_ACCELERATION_M_S2
    max_abs_altitude_term: float = MAX_ABS_ALTITUDE_TERM

    @classmethod
    def for_vehicle(cls, vehicle: VehicleParams) -> 'InputLimits':
        """The limits of ``vehicle`` with this module's envelope constants."""
        omega2 = vehicle.rotor_speed_max_rad_s ** 2
        return cls(
            max_abs_position_m=MAX_ABS_POSITION_M,
            max_speed_m_s=MAX_SPEED_M_S,
            max_body_rate_rad_s=MAX_BODY_RATE_RAD_S,
            max_thrust_n=vehicle.max_thrust_n,
            max_roll_pitch_torque_n_m=vehicle.arm_length_m * vehicle.thrust_coeff_n_s2 * omega2,
            max_yaw_torque_n_m=2.0 * vehicle.drag_torque_coeff_n_m_s2 * omega2,
        )

    @property
    def max_torque_n_m(self) -> tuple[float, float, float]:
        """(|U2|, |U3|, |U4|) limits, N m."""
        return (self.max_roll_pitch_torque_n_m, self.max_roll_pitch_torque_n_m,
                self.max_yaw_torque_n_m)
