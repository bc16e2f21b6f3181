"""Parameters and the shared output type of the mass estimators.

Pure module (no rclpy). Each estimator has one frozen parameter dataclass
with ``validate()``, built from a plain mapping with strict keys
(:meth:`LyapunovMassParams.from_mapping`, :meth:`HoverThrustKfParams.from_mapping`).
A misspelt key or an invalid value raises :class:`EstimatorParameterError`
(a :class:`ValueError`) naming the key and the value.

The mass bounds are not parameters of the estimators: they are vehicle facts
(``VehicleParams.airframe_mass_kg`` and ``max_takeoff_mass_kg``, DESIGN.md
section 2) and are passed to the estimator constructors, whose
``from_vehicle`` class methods read them from the vehicle.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any, Mapping, NamedTuple

from quad_common.config import ConfigError

__all__ = [
    'EstimatorParameterError',
    'HoverThrustKfParams',
    'LyapunovMassParams',
    'MassBounds',
    'MassEstimate',
    'checked_initial_mass_kg',
    'checked_period_s',
]


class EstimatorParameterError(ConfigError):
    """An estimator parameter is unknown, not a finite number, or out of range."""

    def __init__(self, key: str, value: Any, problem: str, source: str = 'parameters'):
        self.value = value
        super().__init__(source, key, f'{problem} (got {value!r})')


def _from_mapping(cls, mapping: Mapping[str, Any] | None, source: str):
    mapping = {} if mapping is None else mapping
    if not isinstance(mapping, Mapping):
        raise EstimatorParameterError('', mapping, f'{cls.__name__} needs a mapping', source)
    known = {f.name for f in fields(cls)}
    kwargs = {}
    for key, value in mapping.items():
        if key not in known:
            raise EstimatorParameterError(str(key), value,
                                          f'unknown key for {cls.__name__} '
                                          f'(known keys: {", ".join(sorted(known))})', source)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise EstimatorParameterError(key, value, 'must be a real number', source)
        if not math.isfinite(float(value)):
            raise EstimatorParameterError(key, value, 'must be finite', source)
        kwargs[key] = float(value)
    return cls(**kwargs).validate(source)


def _check(obj, source: str, *names: str, allow_zero: bool = False) -> None:
    for name in names:
        value = getattr(obj, name)
        if not math.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
            raise EstimatorParameterError(name, value,
                                          'must be >= 0' if allow_zero else 'must be > 0',
                                          source)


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

    mass_min_kg: float = 9.0
    mass_max_kg: float = 25.0

    def validate(self, source: str = 'MassBounds') -> 'MassBounds':
        """0 < min <= max."""
        _check(self, source, 'mass_min_kg', 'mass_max_kg')
        if self.mass_max_kg < self.mass_min_kg:
            raise EstimatorParameterError('mass_max_kg', self.mass_max_kg,
                                          f'must be >= mass_min_kg ({self.mass_min_kg})', source)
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

    gamma: float = 1.0
    known_mass_rate_kg_s: float = 0.0
    airborne_altitude_m: float = 0.05
    settle_time_s: float = 1.0
    settled_rate_kg_s: float = 0.5
    rate_filter_tau_s: float = 0.5

    def validate(self, source: str = 'LyapunovMassParams') -> 'LyapunovMassParams':
        """gamma > 0 (the sign is fixed by the derivation), finite rate, >= 0 rest."""
        _check(self, source, 'gamma', 'settled_rate_kg_s', 'rate_filter_tau_s')
        _check(self, source, 'airborne_altitude_m', 'settle_time_s', allow_zero=True)
        if not math.isfinite(self.known_mass_rate_kg_s):
            raise EstimatorParameterError('known_mass_rate_kg_s', self.known_mass_rate_kg_s,
                                          'must be finite', source)
        return self

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any] | None = None,
                     source: str = 'lyapunov') -> 'LyapunovMassParams':
        """Build from a plain mapping (strict keys, defaults for missing ones)."""
        return _from_mapping(cls, mapping, source)

    def as_mapping(self) -> dict[str, float]:
        """Plain mapping of every parameter."""
        return asdict(self)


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

    initial_std_inv_kg: float = 0.05
    process_noise_inv_kg_sqrt_s: float = 1e-3
    accel_noise_std_m_s2: float = 0.5
    innovation_gate_sigma: float = 3.0
    offset_ratio_threshold: float = 0.2
    offset_filter_tau_s: float = 0.3
    variance_boost: float = 1000.0
    min_thrust_fraction: float = 0.5
    ground_altitude_m: float = 0.0
    ground_clearance_m: float = 0.05
    valid_rel_std: float = 0.02
    vertical_drag_n_s_m: float = 0.0

    def validate(self, source: str = 'HoverThrustKfParams') -> 'HoverThrustKfParams':
        """Check signs and ranges."""
        _check(self, source, 'initial_std_inv_kg', 'process_noise_inv_kg_sqrt_s',
               'accel_noise_std_m_s2', 'innovation_gate_sigma', 'offset_ratio_threshold',
               'offset_filter_tau_s', 'valid_rel_std')
        _check(self, source, 'variance_boost', 'min_thrust_fraction', 'ground_clearance_m',
               'vertical_drag_n_s_m', allow_zero=True)
        if not math.isfinite(self.ground_altitude_m):
            raise EstimatorParameterError('ground_altitude_m', self.ground_altitude_m,
                                          'must be finite', source)
        if self.offset_ratio_threshold >= 1.0:
            raise EstimatorParameterError('offset_ratio_threshold', self.offset_ratio_threshold,
                                          'must be < 1 (the filtered ratio is clipped to 1)',
                                          source)
        return self

    @classmethod
    def from_mapping(cls, mapping: Mapping[str, Any] | None = None,
                     source: str = 'hover_thrust_kf') -> 'HoverThrustKfParams':
        """Build from a plain mapping (strict keys, defaults for missing ones)."""
        return _from_mapping(cls, mapping, source)

    def as_mapping(self) -> dict[str, float]:
        """Plain mapping of every parameter."""
        return asdict(self)
