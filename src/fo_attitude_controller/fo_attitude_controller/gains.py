"""Gains of the cascade FOPI/FOPD attitude controller and its PID baseline.

Pure module (no ROS). Frozen dataclasses, each with ``validate()`` raising
:class:`GainsError` (a ``quad_common.config.ConfigError``) whose message names the parameter key
and the offending value. :func:`fo_gains_from_mapping` and
:func:`pid_gains_from_mapping` build them from a plain mapping of dotted keys
(``'roll_angle.kp'``, ``'fractional.method'``, ...; nested mappings are
flattened first), which is how the ROS node passes its parameters; unknown
keys are rejected, missing keys keep their defaults. :func:`gains_to_mapping`
and :func:`parameter_descriptions` give the same keys back with defaults and
unit-bearing descriptions, so parameters are declared from one source.

Default gains (Table-1 inertia, 500 Hz) come from bandwidth times inertia:
rate loop ``kp = w_rate I`` with ``w_rate = 72 rad/s`` (0.45 N m s/rad about
x, y; 0.81 about z), angle loop ``kp = w_angle`` (14 1/s roll/pitch, 10 1/s
yaw, i.e. 5-7x below the rate loop), a small fractional integral
(``ki/kp ~ 0.15 s^-lambda``: P alone already tracks a step on this type-1
plant, so a larger ki only buys overshoot and a slow tail) and a small
fractional derivative on the measured rate for phase lead against actuator
lag. On a rigid-body model with the torque held over each 2 ms period, a
10 degree step settles (2 %) in 0.20 s roll/pitch, 0.29 s yaw, with 1.2-1.5 %
overshoot, also with a 20 ms motor lag (``test/test_cascade.py`` asserts it).
Limits: 5 N m roll/pitch and 2 N m yaw torque (about what the rotors can add
around hover at 9 kg), 4 rad/s roll/pitch and 2 rad/s yaw rate setpoints.
The default anti-windup is clamping: back-calculation also pulls the
integrator against a saturated *proportional* term (a 1 rad yaw step then
takes seconds to finish), which clamping does not.

Keys of the FO controller (``FOAttitudeGains``), for ``<axis>`` in roll,
pitch, yaw: ``<axis>_angle.{kp, ki, lambda, rate_limit_rad_s}``,
``<axis>_rate.{kp, kd, mu, d_filter_tc_s, torque_limit_n_m}``,
``anti_windup.{mode, tracking_bandwidth_rad_s}``,
``fractional.{method, oustaloup_low_rad_s, oustaloup_high_rad_s,
oustaloup_n, oustaloup_prewarp_rad_s, gl_memory_s}``.
Keys of the PID baseline (``PIDAttitudeGains``):
``<axis>_angle.{kp, ki, kd, d_filter_tc_s, rate_limit_rad_s}``,
``<axis>_rate.{kp, ki, kd, d_filter_tc_s, torque_limit_n_m}``,
``anti_windup.{mode, tracking_bandwidth_rad_s}``.
"""

from __future__ import annotations

import math
import typing
from dataclasses import dataclass, field, fields, is_dataclass, replace
from typing import Any, Mapping

from quad_common.config import ConfigError

from .fractional import METHODS

ANTI_WINDUP_MODES = ('back_calculation', 'clamping', 'none')
AXES = ('roll', 'pitch', 'yaw')
MAX_GL_MEMORY_S = 600.0


class GainsError(ConfigError):
    """A gain or controller setting is invalid (a :class:`~quad_common.config.ConfigError`).

    Attributes
    ----------
    key : str
        The parameter key within the set's section, e.g. ``'roll_angle.lambda'``.
    value : Any
        The rejected value.
    """

    def __init__(self, key: str, value: Any, problem: str):
        self.value = value
        super().__init__('', key, f'{problem}, got {value!r}')


def _meta(unit: str, doc: str) -> dict[str, str]:
    return {'unit': unit, 'doc': doc}


def _key(prefix: str, name: str) -> str:
    # 'lambda' is a Python keyword: the field is 'lambda_', the key 'lambda'.
    name = name.rstrip('_')
    return f'{prefix}.{name}' if prefix else name


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _need_finite(prefix: str, name: str, value: Any) -> float:
    if not _is_number(value):
        raise GainsError(_key(prefix, name), value, 'must be a number')
    if not math.isfinite(value):
        raise GainsError(_key(prefix, name), value, 'must be finite')
    return float(value)


def _nonneg(prefix: str, name: str, value: Any) -> None:
    if _need_finite(prefix, name, value) < 0.0:
        raise GainsError(_key(prefix, name), value, 'must be >= 0')


def _positive_limit(prefix: str, name: str, value: Any) -> None:
    if not _is_number(value) or math.isnan(value):
        raise GainsError(_key(prefix, name), value, 'must be a number (inf = no limit)')
    if not value > 0.0:
        raise GainsError(_key(prefix, name), value, 'must be > 0 (inf = no limit)')


def _order(prefix: str, name: str, value: Any) -> None:
    if not 0.0 < _need_finite(prefix, name, value) < 2.0:
        raise GainsError(_key(prefix, name), value, 'fractional order must be in (0, 2)')


# --------------------------------------------------------------------------
# Per-axis loops
# --------------------------------------------------------------------------

@dataclass(frozen=True)
class FOPIGains:
    """Angle loop of one axis: FOPI, angle error -> Euler-rate setpoint (Eq. 12).

    ``eta_dot_sp = sat(kp e + ki D^-lambda e)``.
    """

    kp: float = field(default=14.0, metadata=_meta(
        '(rad/s)/rad', 'proportional gain: Euler-rate setpoint per rad of angle error'))
    ki: float = field(default=2.0, metadata=_meta(
        '(rad/s)/(rad s^lambda)', 'fractional integral gain on the angle error'))
    lambda_: float = field(default=0.9, metadata=_meta(
        '1', 'integral order lambda in (0, 2); 1 = classic integrator'))
    rate_limit_rad_s: float = field(default=4.0, metadata=_meta(
        'rad/s', 'symmetric limit on the Euler-rate setpoint (inf = none)'))

    def validate(self, prefix: str = '') -> 'FOPIGains':
        """Raise :class:`GainsError` naming ``prefix.field`` if a value is bad."""
        _nonneg(prefix, 'kp', self.kp)
        _nonneg(prefix, 'ki', self.ki)
        _order(prefix, 'lambda_', self.lambda_)
        _positive_limit(prefix, 'rate_limit_rad_s', self.rate_limit_rad_s)
        return self


@dataclass(frozen=True)
class FOPDGains:
    """Rate loop of one axis: FOPD, body-rate error -> torque (Eq. 12).

    ``tau = sat(kp e - kd F(s) D^mu w)`` with the derivative on the measured
    rate ``w`` (no kick on a setpoint step) and ``F = 1/(tc s + 1)``.
    """

    kp: float = field(default=0.45, metadata=_meta(
        'N m/(rad/s)', 'proportional gain: torque per rad/s of body-rate error'))
    kd: float = field(default=0.004, metadata=_meta(
        'N m s^mu/(rad/s)', 'fractional derivative gain on the measured body rate'))
    mu: float = field(default=0.6, metadata=_meta(
        '1', 'derivative order mu in (0, 2); 1 = classic derivative'))
    d_filter_tc_s: float = field(default=0.004, metadata=_meta(
        's', 'time constant of the first-order low-pass on the derivative term (0 = none)'))
    torque_limit_n_m: float = field(default=5.0, metadata=_meta(
        'N m', 'symmetric limit on the torque command (inf = none)'))

    def validate(self, prefix: str = '') -> 'FOPDGains':
        """Raise :class:`GainsError` naming ``prefix.field`` if a value is bad."""
        _nonneg(prefix, 'kp', self.kp)
        _nonneg(prefix, 'kd', self.kd)
        _order(prefix, 'mu', self.mu)
        _nonneg(prefix, 'd_filter_tc_s', self.d_filter_tc_s)
        _positive_limit(prefix, 'torque_limit_n_m', self.torque_limit_n_m)
        return self


@dataclass(frozen=True)
class PIDAngleGains:
    """Angle loop of one axis of the PID baseline: PI(D) -> Euler-rate setpoint."""

    kp: float = field(default=14.0, metadata=_meta(
        '(rad/s)/rad', 'proportional gain: Euler-rate setpoint per rad of angle error'))
    ki: float = field(default=2.0, metadata=_meta(
        '(rad/s)/(rad s)', 'integral gain on the angle error'))
    kd: float = field(default=0.0, metadata=_meta(
        '(rad/s)/(rad/s)', 'derivative gain on the measured angle'))
    d_filter_tc_s: float = field(default=0.0, metadata=_meta(
        's', 'time constant of the low-pass on the derivative term (0 = none)'))
    rate_limit_rad_s: float = field(default=4.0, metadata=_meta(
        'rad/s', 'symmetric limit on the Euler-rate setpoint (inf = none)'))

    def validate(self, prefix: str = '') -> 'PIDAngleGains':
        """Raise :class:`GainsError` naming ``prefix.field`` if a value is bad."""
        for name in ('kp', 'ki', 'kd', 'd_filter_tc_s'):
            _nonneg(prefix, name, getattr(self, name))
        _positive_limit(prefix, 'rate_limit_rad_s', self.rate_limit_rad_s)
        return self


@dataclass(frozen=True)
class PIDRateGains:
    """Rate loop of one axis of the PID baseline: PID -> torque."""

    kp: float = field(default=0.45, metadata=_meta(
        'N m/(rad/s)', 'proportional gain: torque per rad/s of body-rate error'))
    ki: float = field(default=0.5, metadata=_meta(
        'N m/rad', 'integral gain on the body-rate error'))
    kd: float = field(default=0.0015, metadata=_meta(
        'N m s/(rad/s)', 'derivative gain on the measured body rate'))
    d_filter_tc_s: float = field(default=0.004, metadata=_meta(
        's', 'time constant of the low-pass on the derivative term (0 = none)'))
    torque_limit_n_m: float = field(default=5.0, metadata=_meta(
        'N m', 'symmetric limit on the torque command (inf = none)'))

    def validate(self, prefix: str = '') -> 'PIDRateGains':
        """Raise :class:`GainsError` naming ``prefix.field`` if a value is bad."""
        for name in ('kp', 'ki', 'kd', 'd_filter_tc_s'):
            _nonneg(prefix, name, getattr(self, name))
        _positive_limit(prefix, 'torque_limit_n_m', self.torque_limit_n_m)
        return self


@dataclass(frozen=True)
class AntiWindupConfig:
    """Anti-windup of every loop that integrates.

    ``'clamping'`` (conditional integration, default): while the previous
    output was saturated, an integrator input that pushes further into
    saturation is replaced by 0. ``'back_calculation'``: the integrator
    input gets ``kt (u_sat - u)`` of the previous step, ``kt = w_t^lambda``
    so that the tracking loop ``kt s^-lambda`` crosses over at ``w_t``
    whatever the order (``tracking_bandwidth_rad_s`` is used by this mode
    only). ``'none'``: for comparisons only.
    """

    mode: str = field(default='clamping', metadata=_meta(
        '', "'back_calculation' | 'clamping' | 'none'"))
    tracking_bandwidth_rad_s: float = field(default=20.0, metadata=_meta(
        'rad/s', 'crossover w_t of the back-calculation loop; w_t dt must be <= 0.5'))

    def validate(self, prefix: str = '', dt_s: float | None = None) -> 'AntiWindupConfig':
        """Raise :class:`GainsError`; with ``dt_s`` also check the sampled loop."""
        if not isinstance(self.mode, str) or self.mode not in ANTI_WINDUP_MODES:
            raise GainsError(_key(prefix, 'mode'), self.mode,
                             f'must be one of {", ".join(ANTI_WINDUP_MODES)}')
        if _need_finite(prefix, 'tracking_bandwidth_rad_s', self.tracking_bandwidth_rad_s) <= 0:
            raise GainsError(_key(prefix, 'tracking_bandwidth_rad_s'),
                             self.tracking_bandwidth_rad_s, 'must be > 0')
        if dt_s is not None and self.tracking_bandwidth_rad_s * dt_s > 0.5:
            # One step of delay in the tracking loop: keep it well below Nyquist.
            raise GainsError(_key(prefix, 'tracking_bandwidth_rad_s'),
                             self.tracking_bandwidth_rad_s,
                             f'must be <= 0.5 / dt_s = {0.5 / dt_s:g} rad/s')
        return self


@dataclass(frozen=True)
class FractionalMethodConfig:
    """How the FO operators are realised (see :mod:`.fractional`)."""

    method: str = field(default='oustaloup', metadata=_meta(
        '', "'oustaloup' (recursive IIR) | 'grunwald_letnikov' (short memory)"))
    oustaloup_low_rad_s: float = field(default=1e-3, metadata=_meta(
        'rad/s', 'lower band edge wb (integrator DC gain is wb^-lambda)'))
    oustaloup_high_rad_s: float = field(default=5e3, metadata=_meta(
        'rad/s', 'upper band edge wh (continuous, before Tustin)'))
    oustaloup_n: int = field(default=5, metadata=_meta(
        '1', 'Oustaloup order N: 2N+1 pole/zero pairs, N+1 second-order sections'))
    oustaloup_prewarp_rad_s: float = field(default=0.0, metadata=_meta(
        'rad/s', 'Tustin prewarp frequency (0 = plain Tustin)'))
    gl_memory_s: float = field(default=2.5, metadata=_meta(
        's', 'Grunwald-Letnikov memory length (round(memory / dt) samples)'))

    def validate(self, prefix: str = '', dt_s: float | None = None) -> 'FractionalMethodConfig':
        """Raise :class:`GainsError`; with ``dt_s`` also check rate-dependent limits."""
        if not isinstance(self.method, str) or self.method not in METHODS:
            raise GainsError(_key(prefix, 'method'), self.method,
                             f'must be one of {", ".join(METHODS)}')
        low = _need_finite(prefix, 'oustaloup_low_rad_s', self.oustaloup_low_rad_s)
        if low <= 0:
            raise GainsError(_key(prefix, 'oustaloup_low_rad_s'), self.oustaloup_low_rad_s,
                             'must be > 0')
        if _need_finite(prefix, 'oustaloup_high_rad_s', self.oustaloup_high_rad_s) <= low:
            raise GainsError(_key(prefix, 'oustaloup_high_rad_s'), self.oustaloup_high_rad_s,
                             f'must be > oustaloup_low_rad_s ({low:g})')
        n = self.oustaloup_n
        if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 20:
            raise GainsError(_key(prefix, 'oustaloup_n'), n, 'must be an integer in [1, 20]')
        _nonneg(prefix, 'oustaloup_prewarp_rad_s', self.oustaloup_prewarp_rad_s)
        mem = _need_finite(prefix, 'gl_memory_s', self.gl_memory_s)
        if not 0.0 < mem <= MAX_GL_MEMORY_S:
            raise GainsError(_key(prefix, 'gl_memory_s'), self.gl_memory_s,
                             f'must be in (0, {MAX_GL_MEMORY_S:g}] s')
        if dt_s is not None:
            if self.oustaloup_prewarp_rad_s >= math.pi / dt_s:
                raise GainsError(_key(prefix, 'oustaloup_prewarp_rad_s'),
                                 self.oustaloup_prewarp_rad_s,
                                 f'must be below the Nyquist frequency {math.pi / dt_s:.1f} rad/s')
            if mem < dt_s:
                raise GainsError(_key(prefix, 'gl_memory_s'), self.gl_memory_s,
                                 f'must be at least one sample (dt_s = {dt_s:g} s)')
        return self

    def gl_memory_samples(self, dt_s: float) -> int:
        """GL memory ``L`` in samples at sample time ``dt_s``."""
        return max(1, round(self.gl_memory_s / dt_s))


# --------------------------------------------------------------------------
# Three-axis controller gains
# --------------------------------------------------------------------------

def _check_dt(dt_s: Any) -> None:
    if not _is_number(dt_s) or not math.isfinite(dt_s) or dt_s <= 0:
        raise GainsError('dt_s', dt_s, 'sample time must be finite and > 0')


def _yaw_fopi() -> FOPIGains:
    return FOPIGains(kp=10.0, ki=1.5, lambda_=0.9, rate_limit_rad_s=2.0)


def _yaw_fopd() -> FOPDGains:
    # 72 rad/s * Iz = 0.81; yaw authority 4 d Omega_hover^2 is 2.1 N m at 9 kg.
    return FOPDGains(kp=0.81, kd=0.007, mu=0.6, d_filter_tc_s=0.004, torque_limit_n_m=2.0)


def _yaw_pid_angle() -> PIDAngleGains:
    return PIDAngleGains(kp=10.0, ki=1.5, kd=0.0, d_filter_tc_s=0.0, rate_limit_rad_s=2.0)


def _yaw_pid_rate() -> PIDRateGains:
    return PIDRateGains(kp=0.81, ki=0.9, kd=0.0027, d_filter_tc_s=0.004, torque_limit_n_m=2.0)


@dataclass(frozen=True)
class FOAttitudeGains:
    """Gains of :class:`~fo_attitude_controller.cascade.FOCascadeAttitudeController`."""

    roll_angle: FOPIGains = field(default_factory=FOPIGains)
    pitch_angle: FOPIGains = field(default_factory=FOPIGains)
    yaw_angle: FOPIGains = field(default_factory=_yaw_fopi)
    roll_rate: FOPDGains = field(default_factory=FOPDGains)
    pitch_rate: FOPDGains = field(default_factory=FOPDGains)
    yaw_rate: FOPDGains = field(default_factory=_yaw_fopd)
    anti_windup: AntiWindupConfig = field(default_factory=AntiWindupConfig)
    fractional: FractionalMethodConfig = field(default_factory=FractionalMethodConfig)

    @property
    def angle(self) -> tuple[FOPIGains, FOPIGains, FOPIGains]:
        """Angle-loop gains (roll, pitch, yaw)."""
        return (self.roll_angle, self.pitch_angle, self.yaw_angle)

    @property
    def rate(self) -> tuple[FOPDGains, FOPDGains, FOPDGains]:
        """Rate-loop gains (roll, pitch, yaw)."""
        return (self.roll_rate, self.pitch_rate, self.yaw_rate)

    def validate(self, dt_s: float | None = None) -> 'FOAttitudeGains':
        """Validate every field; with ``dt_s`` also the rate-dependent limits."""
        if dt_s is not None:
            _check_dt(dt_s)
        _validate_children(self, dt_s)
        return self


@dataclass(frozen=True)
class PIDAttitudeGains:
    """Gains of :class:`~fo_attitude_controller.cascade.PIDCascadeAttitudeController`."""

    roll_angle: PIDAngleGains = field(default_factory=PIDAngleGains)
    pitch_angle: PIDAngleGains = field(default_factory=PIDAngleGains)
    yaw_angle: PIDAngleGains = field(default_factory=_yaw_pid_angle)
    roll_rate: PIDRateGains = field(default_factory=PIDRateGains)
    pitch_rate: PIDRateGains = field(default_factory=PIDRateGains)
    yaw_rate: PIDRateGains = field(default_factory=_yaw_pid_rate)
    anti_windup: AntiWindupConfig = field(default_factory=AntiWindupConfig)

    @property
    def angle(self) -> tuple[PIDAngleGains, PIDAngleGains, PIDAngleGains]:
        """Angle-loop gains (roll, pitch, yaw)."""
        return (self.roll_angle, self.pitch_angle, self.yaw_angle)

    @property
    def rate(self) -> tuple[PIDRateGains, PIDRateGains, PIDRateGains]:
        """Rate-loop gains (roll, pitch, yaw)."""
        return (self.roll_rate, self.pitch_rate, self.yaw_rate)

    def validate(self, dt_s: float | None = None) -> 'PIDAttitudeGains':
        """Validate every field; with ``dt_s`` also the rate-dependent limits."""
        if dt_s is not None:
            _check_dt(dt_s)
        _validate_children(self, dt_s)
        return self


def _validate_children(gains, dt_s: float | None) -> None:
    for f in fields(gains):
        child = getattr(gains, f.name)
        if not is_dataclass(child):
            raise GainsError(f.name, child, 'must be a gains dataclass')
        if isinstance(child, (AntiWindupConfig, FractionalMethodConfig)):
            child.validate(f.name, dt_s)
        else:
            child.validate(f.name)


# --------------------------------------------------------------------------
# Plain mapping <-> dataclasses (ROS parameters)
# --------------------------------------------------------------------------

def _flatten(params: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in params.items():
        if not isinstance(key, str) or not key:
            raise GainsError(str(key), value, 'parameter keys must be non-empty strings')
        full = f'{prefix}.{key}' if prefix else key
        if isinstance(value, Mapping):
            flat.update(_flatten(value, full))
        else:
            flat[full] = value
    return flat


def _leaf_fields(cls) -> dict[str, tuple[str, type]]:
    """Key -> (field name, annotated type) of one leaf dataclass."""
    hints = typing.get_type_hints(cls)
    return {f.name.rstrip('_'): (f.name, hints[f.name]) for f in fields(cls)}


def _convert(key: str, value: Any, kind: type) -> Any:
    if kind is float:
        if not _is_number(value):
            raise GainsError(key, value, 'must be a number')
        return float(value)
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise GainsError(key, value, 'must be an integer')
        return value
    if kind is str:
        if not isinstance(value, str):
            raise GainsError(key, value, 'must be a string')
        return value
    raise TypeError(f'unsupported gains field type {kind!r} for {key}')


def _from_mapping(cls, params: Mapping[str, Any], base):
    if base is None:
        base = cls()
    if not isinstance(params, Mapping):
        raise GainsError('<parameters>', params, 'must be a mapping of keys to values')
    flat = _flatten(params)
    groups = {f.name: f for f in fields(cls)}
    updates: dict[str, dict[str, Any]] = {}
    for key in sorted(flat):
        group, _, leaf = key.partition('.')
        if group not in groups or not leaf:
            raise GainsError(key, flat[key],
                             f'unknown parameter (groups: {", ".join(groups)})')
        leaf_fields = _leaf_fields(type(getattr(base, group)))
        if leaf not in leaf_fields:
            raise GainsError(key, flat[key],
                             f'unknown parameter (known in {group}: {", ".join(leaf_fields)})')
        name, kind = leaf_fields[leaf]
        updates.setdefault(group, {})[name] = _convert(key, flat[key], kind)
    children = {g: replace(getattr(base, g), **u) for g, u in updates.items()}
    return replace(base, **children).validate()


def fo_gains_from_mapping(params: Mapping[str, Any],
                          base: FOAttitudeGains | None = None) -> FOAttitudeGains:
    """Build validated :class:`FOAttitudeGains` from dotted parameter keys.

    Parameters
    ----------
    params : mapping
        ``{'roll_angle.kp': 8.0, 'fractional.method': 'grunwald_letnikov', ...}``
        (nested mappings are flattened with ``'.'``). Missing keys keep the
        value of ``base``.
    base : FOAttitudeGains, optional
        Defaults to ``FOAttitudeGains()``.

    Raises
    ------
    GainsError
        Unknown key, wrong type or invalid value; the message names the key.
    """
    return _from_mapping(FOAttitudeGains, params, base)


def pid_gains_from_mapping(params: Mapping[str, Any],
                           base: PIDAttitudeGains | None = None) -> PIDAttitudeGains:
    """Build validated :class:`PIDAttitudeGains` from dotted parameter keys.

    Same rules as :func:`fo_gains_from_mapping`.
    """
    return _from_mapping(PIDAttitudeGains, params, base)


def gains_to_mapping(gains: FOAttitudeGains | PIDAttitudeGains) -> dict[str, Any]:
    """Flat ``{dotted key: value}`` of ``gains`` (inverse of ``*_from_mapping``)."""
    out: dict[str, Any] = {}
    for group in fields(gains):
        child = getattr(gains, group.name)
        for f in fields(child):
            out[_key(group.name, f.name)] = getattr(child, f.name)
    return out


def parameter_descriptions(gains: FOAttitudeGains | PIDAttitudeGains) -> dict[str, str]:
    """``{dotted key: 'description [unit]'}`` for declaring ROS parameters."""
    out: dict[str, str] = {}
    for group in fields(gains):
        child = getattr(gains, group.name)
        for f in fields(child):
            unit = f.metadata.get('unit', '')
            doc = f.metadata.get('doc', '')
            out[_key(group.name, f.name)] = f'{doc} [{unit}]' if unit else doc
    return out
