"""Classic PID position controller: the paper's comparison baseline.

Its gains (a validated dataclass) and the controller object; the law below
is compiled once, in :mod:`ib_position_controller.kernel` (``_pid_axis``).
The same ``update``/``reset`` interface and
:class:`~ib_position_controller.backstepping.PositionCommand` output as
:class:`~ib_position_controller.backstepping.IntegralBacksteppingController`,
so that the node, the offline engine and the tuner swap one for the other.

Per axis i (world x, y, z)::

    e_i = r_i - p_i                       (position error, m)
    I_i = integral of e_i dt              (clamped, conditional integration)
    a_i = kp e_i + ki I_i + kd (rdot_i - v_i) + rddot_i

The desired thrust acceleration (a_x, a_y, a_z + g) is multiplied by a fixed
*nominal* mass (no estimator: the scenario's initial mass) and converted to
roll, pitch and U1 by the same conversion as the backstepping controller
(tilt limit, thrust limits, Eq. 32 tilt compensation). A mass change is
therefore rejected only by the z integral, which is the baseline's expected
weakness (paper Fig. 8-9).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Mapping

from ib_position_controller import kernel
from ib_position_controller.backstepping import (CompiledController, ConversionParams,
                                                 ParameterError, check_positive,
                                                 params_from_mapping)

__all__ = ['PidPositionController', 'PidPositionGains']

@dataclass(frozen=True)
class PidPositionGains:
    """Gains of the PID position baseline (x and y share gains).

    Attributes
    ----------
    kp_xy, kp_z : float, 1/s^2
        Position-error gains (desired acceleration per metre).
    ki_xy, ki_z : float, 1/s^3
        Integral gains.
    kd_xy, kd_z : float, 1/s
        Velocity-error gains.
    integral_limit_xy_m_s, integral_limit_z_m_s : float, m s
        Anti-windup bound on each axis' error integral.
    """

    kp_xy: float = 8.0
    ki_xy: float = 0.3
    kd_xy: float = 4.0
    kp_z: float = 8.0
    ki_z: float = 0.3
    kd_z: float = 4.0
    integral_limit_xy_m_s: float = 2.0
    integral_limit_z_m_s: float = 2.0

    def validate(self, source: str = 'PidPositionGains') -> 'PidPositionGains':
        """kp, kd, limits > 0; ki >= 0."""
        check_positive(self, source, 'kp_xy', 'kd_xy', 'kp_z', 'kd_z',
                       'integral_limit_xy_m_s', 'integral_limit_z_m_s')
        check_positive(self, source, 'ki_xy', 'ki_z', allow_zero=True)
        return self

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any] | None = None,
                     source: str = 'pid position gains') -> 'PidPositionGains':
        """Build from a plain mapping (strict keys, defaults for missing ones)."""
        return params_from_mapping(cls, mapping, source)

    def as_mapping(self) -> dict[str, float]:
        """Plain mapping of every gain."""
        return asdict(self)


class PidPositionController(CompiledController):
    """PID position control with a fixed nominal mass.

    Parameters
    ----------
    gains : PidPositionGains
    conversion : ConversionParams
        The same limits as the backstepping controller.
    nominal_mass_kg : float, kg
        The mass the thrust is computed with (the scenario's initial mass).
    dt_s : float, s
        Update period (default 0.01 = 100 Hz).

    :meth:`update` takes the backstepping controller's arguments and
    ignores ``mass_estimate_kg``; its ``altitude_terms`` are None and its
    ``disturbance_estimate_n`` zeros.
    """

    def __init__(self, gains: PidPositionGains | None = None,
                 conversion: ConversionParams | None = None,
                 nominal_mass_kg: float = 25.0, dt_s: float = 0.01):
        if not (math.isfinite(nominal_mass_kg) and nominal_mass_kg > 0.0):
            raise ParameterError('nominal_mass_kg', nominal_mass_kg, 'must be > 0 kg')
        super().__init__(conversion, dt_s)
        self.gains = (gains or PidPositionGains()).validate()
        self.nominal_mass_kg = float(nominal_mass_kg)
        g = self.gains
        params = self.record[0].params
        params.controller = kernel.CONTROLLER_PID
        params.nominal_mass_kg = self.nominal_mass_kg
        for axis, values in enumerate(((g.kp_xy, g.ki_xy, g.kd_xy, g.integral_limit_xy_m_s),
                                       (g.kp_xy, g.ki_xy, g.kd_xy, g.integral_limit_xy_m_s),
                                       (g.kp_z, g.ki_z, g.kd_z, g.integral_limit_z_m_s))):
            row = params.pid[axis]
            row.kp, row.ki, row.kd, row.integral_limit_m_s = values
