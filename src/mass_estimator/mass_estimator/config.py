"""Parameters and the shared output type of the mass estimators.

Pure module (no rclpy). Each estimator has one frozen parameter dataclass
whose fields are declared with ``quad_common.param_spec.param`` (default,
unit, description, range); ``param_spec.from_mapping`` builds it from a plain
mapping with strict keys, and a misspelt key or an invalid value raises
``quad_common.config.ConfigError`` naming the key and the value.

The mass bounds are not parameters of the estimators: they are vehicle facts
(``VehicleParams.airframe_mass_kg`` and ``max_takeoff_mass_kg``, docs/design.md
section 2) and are passed to the estimator constructors, whose
``from_vehicle`` class methods read them from the vehicle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from quad_common.config import ConfigError
from quad_common.param_spec import check_fields, nonnegative, param, positive

__all__ = [
    'HoverThrustKfParams',
    'LyapunovMassParams',
    'MassBounds',
    'MassEstimate',
    'checked_initial_mass_kg',
    'checked_period_s',
]


class MassEstimate(NamedTuple):
    """One estimator output.

    Attributes
    ----------
    mass_kg : float, kg
        m_hat, within the mass bounds.
    valid : bool
        The estimate is trustworthy (see each estimator for the rule).
    std_kg : float, kg
        One-sigma uncertainty (the Kalman filter's; NaN for the Lyapunov law,
        which has none).
    rate_kg_s : float, kg/s
        Rate of change of m_hat over the last step.
    """

    mass_kg: float
    valid: bool
    std_kg: float
    rate_kg_s: float


@dataclass(frozen=True)
class MassBounds:
    """Projection interval of every estimate (the vehicle's mass range).

    Attributes
    ----------
    mass_min_kg : float, kg
        Airframe mass (payload never negative).
    mass_max_kg : float, kg
        Maximum take-off mass.
    """

    mass_min_kg: float = positive(9.0, 'kg', 'airframe mass')
    mass_max_kg: float = positive(25.0, 'kg', 'maximum take-off mass')

    def validate(self, source: str = 'MassBounds') -> 'MassBounds':
        """0 < min <= max."""
        check_fields(self, source)
        if self.mass_max_kg < self.mass_min_kg:
            raise ConfigError(source, 'mass_max_kg', f'is {self.mass_max_kg!r}; must be >= '
                              f'mass_min_kg ({self.mass_min_kg})')
        return self

    @classmethod
    def from_vehicle(cls, vehicle) -> 'MassBounds':
        """[airframe, max take-off] of a ``quad_common.config.VehicleParams``."""
        return cls(vehicle.airframe_mass_kg, vehicle.max_takeoff_mass_kg).validate()

    def clip(self, mass_kg: float) -> float:
        """Project a mass onto [mass_min_kg, mass_max_kg]."""
        return min(max(mass_kg, self.mass_min_kg), self.mass_max_kg)


def checked_period_s(dt_s: float) -> float:
    """An estimator period, s: in (0, 1]."""
    if not (math.isfinite(dt_s) and 0.0 < dt_s <= 1.0):
        raise ValueError(f'dt_s must be in (0, 1] s, got {dt_s!r}')
    return float(dt_s)


def checked_initial_mass_kg(initial_mass_kg: float | None, bounds: MassBounds) -> float:
    """The initial m_hat, kg: finite, projected onto the bounds (default: the lower one)."""
    if initial_mass_kg is None:
        initial_mass_kg = bounds.mass_min_kg
    if not math.isfinite(initial_mass_kg):
        raise ValueError(f'initial_mass_kg must be finite, got {initial_mass_kg!r}')
    return bounds.clip(float(initial_mass_kg))


@dataclass(frozen=True)
class LyapunovMassParams:
    """Parameters of the adaptive mass law (paper Eq. 34).

    Attributes
    ----------
    gamma : float, kg s / m^2
        Adaptation gain: m_hat_dot = a + gamma z8 B_z. The paper's Eq. (34)
        is gamma = 1 (its Lyapunov term m_tilde^2 / (2 m)).
    known_mass_rate_kg_s : float, kg/s
        a of Eq. (33): the known rate of mass change (0 for a constant mass
        or for drops spaced longer than the rise time); negative while
        spraying. Overridable per update.
    airborne_altitude_m : float, m
        Altitude above which the vehicle counts as airborne (for validity).
    settle_time_s : float, s
        Airborne time before the estimate may be called valid.
    settled_rate_kg_s : float, kg/s
        The estimate is valid while the low-passed |m_hat_dot| is below this.
    rate_filter_tau_s : float, s
        Time constant of that low-pass filter.
    """

    gamma: float = positive(1.0, 'kg s/m^2', 'adaptation gain of Eq. (34), m_hat_dot = a + '
                             'gamma z8 B_z (the paper: 1; the derivation fixes its sign)')
    known_mass_rate_kg_s: float = param(0.0, 'kg/s', 'a of Eq. (33): the known rate of mass '
                                        'change (0 for constant mass or spaced drops, < 0 '
                                        'while spraying)')
    airborne_altitude_m: float = nonnegative(0.05, 'm', 'airborne above this altitude (validity '
                                         'flag only)')
    settle_time_s: float = nonnegative(1.0, 's', 'airborne time before the estimate may be valid')
    settled_rate_kg_s: float = positive(0.5, 'kg/s', 'valid while the low-passed |m_hat_dot| '
                                         'is below this')
    rate_filter_tau_s: float = positive(0.5, 's', 'time constant of that low-pass filter')

    def validate(self, source: str = 'LyapunovMassParams') -> 'LyapunovMassParams':
        """gamma > 0, finite rate, >= 0 rest (raises ConfigError naming the key)."""
        return check_fields(self, source)


@dataclass(frozen=True)
class HoverThrustKfParams:
    """Parameters of the hover-thrust (inverse-mass) Kalman filter.

    State x = 1/m (1/kg); measurement y = a_z + g = H x with
    H = mean vertical thrust over the period (N), see
    :mod:`mass_estimator.hover_thrust_kf`.

    Attributes
    ----------
    initial_std_inv_kg : float, 1/kg
        Prior one-sigma of 1/m (default 0.05, covering 1/25 .. 1/9 from
        either end); also the cap of the variance (it never grows beyond).
    process_noise_inv_kg_sqrt_s : float, 1/(kg sqrt(s))
        Random-walk intensity of 1/m: the variance grows by its square times
        dt per step. Sets the tracking bandwidth for slow changes (spraying).
    accel_noise_std_m_s2 : float, m/s^2
        One-sigma of the measured a_z + g (velocity differencing noise plus
        unmodelled forces).
    innovation_gate_sigma : float
        Innovations beyond this many sigmas are rejected (test ratio > 1).
    offset_ratio_threshold : float
        |low-passed signed test ratio| above which a sustained offset (a
        sudden mass change) is declared and the variance is inflated.
    offset_filter_tau_s : float, s
        Time constant of that low-pass filter.
    variance_boost : float
        While an offset is declared, the variance grows by
        ``variance_boost`` times the normal process noise per step.
    min_thrust_fraction : float
        No learning while the vertical thrust is below this fraction of the
        airframe weight (mass_min_kg g): on the ground or in free fall.
    ground_altitude_m : float, m
        Height of the ground (z of the resting vehicle).
    ground_clearance_m : float, m
        No learning unless the altitude exceeds ground + clearance at both
        ends of the period (ground contact forces break the model).
    valid_rel_std : float
        The estimate is valid once std(m) / m is below this.
    vertical_drag_n_s_m : float, N s/m
        K_dz of Eq. (3), if known: H = T_z - K_dz v_z (0 ignores drag).
    """

    initial_std_inv_kg: float = positive(0.05, '1/kg', 'prior one-sigma of 1/m (and the '
                                          'variance cap)')
    process_noise_inv_kg_sqrt_s: float = positive(1e-3, '1/(kg sqrt(s))', 'random-walk '
                                                   'intensity of 1/m')
    accel_noise_std_m_s2: float = positive(0.5, 'm/s^2', 'one-sigma of the measured a_z + g')
    innovation_gate_sigma: float = positive(3.0, '1', 'innovations beyond this many sigmas '
                                             'are rejected')
    offset_ratio_threshold: float = param(0.2, '1', 'low-passed signed test ratio above which '
                                          'a sustained offset (mass change) inflates the '
                                          'variance; < 1, the filtered ratio is clipped to 1',
                                          min_value=0.0, max_value=1.0, min_exclusive=True,
                                          max_exclusive=True)
    offset_filter_tau_s: float = positive(0.3, 's', 'time constant of that low-pass filter')
    variance_boost: float = nonnegative(1000.0, '1', 'variance growth during an offset, in units '
                                    'of the process noise')
    min_thrust_fraction: float = nonnegative(0.5, '1', 'no learning below this fraction of the '
                                         'airframe weight')
    ground_altitude_m: float = param(0.0, 'm', 'altitude of the ground, world')
    ground_clearance_m: float = nonnegative(0.05, 'm', 'no learning unless above ground + this at '
                                        'both ends of the period')
    valid_rel_std: float = positive(0.02, '1', 'valid once std(m) / m is below this')
    vertical_drag_n_s_m: float = nonnegative(0.0, 'N s/m', 'K_dz of Eq. (3) if known (0 ignores '
                                         'drag)')

    def validate(self, source: str = 'HoverThrustKfParams') -> 'HoverThrustKfParams':
        """Check signs and ranges (raises ConfigError naming the key)."""
        return check_fields(self, source)
