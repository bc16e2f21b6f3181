"""Scenarios: the paper's experiments as data (docs/design.md section 5). Pure.

A scenario file ``config/scenarios/<name>.yaml`` has one top-level key,
``scenario``, holding:

- ``description`` (str), ``controller`` (``fo_ib`` or ``pid``, the default
  set), ``duration_s``, ``seed``, ``initial_payload_kg``;
- ``setpoints``: a list of ``{t_s, position_m: [x, y, z], yaw_rad}`` pose
  setpoints (each jumps the reference at ``t_s``);
- ``path`` (optional): a generated trajectory, ``{type: rectangle, t_s,
  corners_m: [[x, y, z], ...], leg_s, sample_s}`` or ``{type: helix, t_s,
  center_m: [x, y], radius_m, z_start_m, z_end_m, turns, duration_s,
  sample_s}``, published as one MultiDOFJointTrajectory;
- ``airdrops``: ``{first_s, every_s, mass_kg, count}`` (count 0 = while
  payload remains), or an explicit list ``[{t_s, mass_kg}, ...]``;
- ``flow`` (optional): ``{t_s, total_kg, duration_s, shape: sin2, points}``
  (a smooth bell-shaped release rate, scaled so that the piecewise-linear
  profile releases exactly ``total_kg``) or ``{t_s, points_kg_s: [[t, r],
  ...]}``;
- ``disturbances``: ``{random: {axes: [x, y, z], first_s, hold_s, gap_s,
  min_n, max_n}}`` (one force per axis in sequence, applied for ``hold_s``
  then removed, magnitude uniform in [min_n, max_n] with a random sign from
  ``seed``), or an explicit list ``[{t_s, force_n: [fx, fy, fz]}, ...]``;
- ``known_mass_rate`` (optional): where the mass estimator takes Eq. (33)'s
  known rate a from: ``zero`` (the default: its parameter, 0 in every
  shipped set) or ``flow`` (the flows commanded on ``/quad/payload/flow``:
  ``run_scenario`` sets the estimator's ``mass_rate_from_flow``; the offline
  engine refuses it);
- ``pass_criteria``: thresholds the report checks (see ``report.py``).

:func:`load_scenario` validates everything and raises
:class:`~quad_common.config.ConfigError` naming file, key and problem. The
result expands into a :class:`Program`: the time-ordered events that the
scenario player publishes and the offline engine applies, identically.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Optional

import numpy as np

from quad_common.config import ConfigError, VehicleParams, config_dir, load_yaml_file

CONTROLLER_SETS = ('fo_ib', 'pid')
SCENARIO_KEYS = {'description', 'controller', 'duration_s', 'seed', 'initial_payload_kg',
                 'setpoints', 'path', 'airdrops', 'flow', 'disturbances', 'known_mass_rate',
                 'pass_criteria'}
#: Sources of the mass estimator's known rate a (Eq. 33), the ``known_mass_rate`` key.
KNOWN_MASS_RATES = ('zero', 'flow')
PASS_CRITERIA_KEYS = {'final_position_error_m', 'max_altitude_deviation_after_mass_change_m',
                      'mass_estimate_error_ratio', 'path_rms_error_m', 'max_missed_deadlines'}


@dataclass(frozen=True)
class PoseSetpoint:
    """Go to ``position_m`` (world, m) with yaw ``yaw_rad`` from ``t_s`` on."""

    t_s: float
    position_m: tuple[float, float, float]
    yaw_rad: float


@dataclass(frozen=True)
class TrajectoryPoint:
    """One point of a timed trajectory (world frame, SI)."""

    time_from_start_s: float
    position_m: tuple[float, float, float]
    velocity_m_s: tuple[float, float, float]
    acceleration_m_s2: tuple[float, float, float]
    yaw_rad: float


@dataclass(frozen=True)
class TrajectorySetpoint:
    """A trajectory starting at ``t_s`` (points' times are relative to it)."""

    t_s: float
    points: tuple[TrajectoryPoint, ...]


@dataclass(frozen=True)
class DropEvent:
    """Release ``mass_kg`` at ``t_s``."""

    t_s: float
    mass_kg: float


@dataclass(frozen=True)
class FlowEvent:
    """Release rate profile [(time_from_start_s, rate_kg_s)] from ``t_s`` on."""

    t_s: float
    points_kg_s: tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class ForceEvent:
    """World-frame external force ``force_n`` from ``t_s`` on."""

    t_s: float
    force_n: tuple[float, float, float]


@dataclass(frozen=True)
class Program:
    """Every timed event of a scenario, each list sorted by time."""

    setpoints: tuple = ()          # PoseSetpoint | TrajectorySetpoint
    drops: tuple[DropEvent, ...] = ()
    flows: tuple[FlowEvent, ...] = ()
    forces: tuple[ForceEvent, ...] = ()


@dataclass(frozen=True)
class Scenario:
    """A validated scenario and its expanded program."""

    name: str
    source: str
    description: str
    controller: str
    duration_s: float
    seed: int
    initial_payload_kg: float
    program: Program
    pass_criteria: Mapping[str, float] = field(default_factory=dict)
    known_mass_rate: str = 'zero'      # one of KNOWN_MASS_RATES

    @property
    def initial_mass_kg(self) -> float:
        """Set by :func:`load_scenario` from the vehicle: airframe + initial payload."""
        return self._initial_mass_kg  # type: ignore[attr-defined]


class MappingReader:
    """Typed access to a YAML mapping with errors naming file and key path."""

    def __init__(self, source: str, data: Any, path: str):
        if not isinstance(data, Mapping):
            raise ConfigError(source, path, f'must be a mapping, got {data!r}')
        self.source, self.data, self.path = source, data, path

    def key(self, name: str) -> str:
        return f'{self.path}.{name}' if self.path else name

    def check_keys(self, allowed: set[str]) -> None:
        unknown = sorted(set(self.data) - allowed)
        if unknown:
            raise ConfigError(self.source, self.key(unknown[0]),
                              f'unknown key (allowed: {", ".join(sorted(allowed))})')

    def has(self, name: str) -> bool:
        return name in self.data

    def raw(self, name: str, default: Any = ...) -> Any:
        if name not in self.data:
            if default is ...:
                raise ConfigError(self.source, self.key(name), 'missing required key')
            return default
        return self.data[name]

    def number(self, name: str, default: Any = ..., minimum: Optional[float] = None,
               maximum: Optional[float] = None) -> float:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                not math.isfinite(value):
            raise ConfigError(self.source, self.key(name), f'must be a finite number, '
                              f'got {value!r}')
        if minimum is not None and value < minimum:
            raise ConfigError(self.source, self.key(name), f'must be >= {minimum}, got {value}')
        if maximum is not None and value > maximum:
            raise ConfigError(self.source, self.key(name), f'must be <= {maximum}, got {value}')
        return float(value)

    def integer(self, name: str, default: Any = ..., minimum: int = 0) -> int:
        value = self.raw(name, default)
        if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
            raise ConfigError(self.source, self.key(name),
                              f'must be an integer >= {minimum}, got {value!r}')
        return value

    def vector(self, name: str, length: int = 3) -> tuple[float, ...]:
        value = self.raw(name)
        if not isinstance(value, (list, tuple)) or len(value) != length:
            raise ConfigError(self.source, self.key(name),
                              f'must be a list of {length} numbers, got {value!r}')
        out = []
        for i, v in enumerate(value):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(self.source, f'{self.key(name)}[{i}]',
                                  f'must be a finite number, got {v!r}')
            out.append(float(v))
        return tuple(out)

    def elements(self, name: str) -> list[tuple[str, Any]]:
        """(key path, value) of each element of a list (elements need not be mappings)."""
        value = self.raw(name)
        if not isinstance(value, list):
            raise ConfigError(self.source, self.key(name), f'must be a list, got {value!r}')
        return [(f'{self.key(name)}[{i}]', v) for i, v in enumerate(value)]

    def child(self, name: str) -> 'MappingReader':
        return MappingReader(self.source, self.raw(name), self.key(name))

    def items(self, name: str) -> list['MappingReader']:
        value = self.raw(name)
        if not isinstance(value, list):
            raise ConfigError(self.source, self.key(name), f'must be a list, got {value!r}')
        return [MappingReader(self.source, v, f'{self.key(name)}[{i}]')
                for i, v in enumerate(value)]


# -- generators ------------------------------------------------------------
def rectangle_points(corners_m, leg_s: float, sample_s: float) -> tuple[TrajectoryPoint, ...]:
    """Timed points along a closed polygon, each leg a smooth (quintic) move.

    The quintic s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5 starts and stops each
    leg with zero velocity and acceleration, so corners are reached at rest.
    """
    corners = [np.asarray(c, dtype=float) for c in corners_m]
    corners.append(corners[0])
    points = []
    steps = max(1, int(round(leg_s / sample_s)))
    for leg, (a, b) in enumerate(zip(corners[:-1], corners[1:])):
        for i in range(steps + (1 if leg == len(corners) - 2 else 0)):
            tau = i / steps
            s = 10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5
            ds = (30 * tau ** 2 - 60 * tau ** 3 + 30 * tau ** 4) / leg_s
            dds = (60 * tau - 180 * tau ** 2 + 120 * tau ** 3) / leg_s ** 2
            d = b - a
            points.append(TrajectoryPoint(leg * leg_s + tau * leg_s, tuple(a + s * d),
                                          tuple(ds * d), tuple(dds * d), 0.0))
    return tuple(points)


def helix_points(center_m, radius_m: float, z_start_m: float, z_end_m: float, turns: float,
                 duration_s: float, sample_s: float) -> tuple[TrajectoryPoint, ...]:
    """Timed points on a cylindrical spiral starting at angle 0, constant speeds."""
    omega = 2 * math.pi * turns / duration_s
    climb = (z_end_m - z_start_m) / duration_s
    cx, cy = center_m
    n = max(1, int(round(duration_s / sample_s)))
    points = []
    for i in range(n + 1):
        t = duration_s * i / n
        a = omega * t
        points.append(TrajectoryPoint(
            t, (cx + radius_m * math.cos(a), cy + radius_m * math.sin(a), z_start_m + climb * t),
            (-radius_m * omega * math.sin(a), radius_m * omega * math.cos(a), climb),
            (-radius_m * omega ** 2 * math.cos(a), -radius_m * omega ** 2 * math.sin(a), 0.0),
            0.0))
    return tuple(points)


def sin2_flow_points(total_kg: float, duration_s: float,
                     n_points: int) -> tuple[tuple[float, float], ...]:
    """A smooth bell-shaped release rate r(t) ~ sin^2(pi t / T), piecewise linear.

    Scaled so that the piecewise-linear profile (what the simulator
    integrates) releases exactly ``total_kg`` over ``duration_s``; the last
    point is a zero rate, held afterwards.
    """
    times = np.linspace(0.0, duration_s, n_points)
    shape = np.sin(np.pi * times / duration_s) ** 2
    shape[-1] = 0.0
    area = float(np.sum(0.5 * (shape[1:] + shape[:-1]) * np.diff(times)))
    rates = shape * (total_kg / area)
    return tuple((float(t), float(r)) for t, r in zip(times, rates))


# -- loading ---------------------------------------------------------------
def scenario_path(name: str) -> Path:
    """Path of the scenario named ``name`` (or ``name`` itself if it is a file)."""
    as_path = Path(name)
    if as_path.suffix in ('.yaml', '.yml') and as_path.exists():
        return as_path
    return config_dir() / 'scenarios' / f'{name}.yaml'


def available_scenarios() -> list[str]:
    """Names of the shipped scenarios."""
    return sorted(p.stem for p in (config_dir() / 'scenarios').glob('*.yaml'))


def load_scenario(name: str, vehicle: VehicleParams) -> Scenario:
    """Read, validate and expand a scenario by name or path."""
    path = scenario_path(name)
    if not path.exists():
        raise ConfigError(str(path), '', f'no such scenario {name!r} (available: '
                          f'{", ".join(available_scenarios())})')
    data = load_yaml_file(path)
    source = str(path)
    top = MappingReader(source, data, '')
    top.check_keys({'scenario'})
    r = top.child('scenario')
    r.check_keys(SCENARIO_KEYS)

    controller = r.raw('controller', 'fo_ib')
    if controller not in CONTROLLER_SETS:
        raise ConfigError(source, r.key('controller'),
                          f'is {controller!r}; must be one of {", ".join(CONTROLLER_SETS)}')
    duration_s = r.number('duration_s', minimum=0.01, maximum=3600.0)
    seed = r.integer('seed', 0)
    payload = r.number('initial_payload_kg', vehicle.max_payload_kg, 0.0, vehicle.max_payload_kg)

    setpoints: list = []
    for item in r.items('setpoints') if r.has('setpoints') else []:
        item.check_keys({'t_s', 'position_m', 'yaw_rad'})
        setpoints.append(PoseSetpoint(item.number('t_s', minimum=0.0),
                                      item.vector('position_m'), item.number('yaw_rad', 0.0)))
    if r.has('path'):
        setpoints.append(_path(r.child('path')))
    if not setpoints:
        raise ConfigError(source, r.key('setpoints'), 'a scenario needs at least one '
                          'setpoint or a path')

    drops = _drops(r, payload)
    flows = _flows(r)
    forces = _forces(r, seed)
    criteria = {}
    if r.has('pass_criteria'):
        pc = r.child('pass_criteria')
        pc.check_keys(PASS_CRITERIA_KEYS)
        criteria = {k: pc.number(k, minimum=0.0) for k in pc.data}

    known_mass_rate = r.raw('known_mass_rate', 'zero')
    if known_mass_rate not in KNOWN_MASS_RATES:
        raise ConfigError(source, r.key('known_mass_rate'), f'is {known_mass_rate!r}; must '
                          f'be one of {", ".join(KNOWN_MASS_RATES)}')
    _check_payload(source, r, payload, drops)
    scenario = Scenario(path.stem, source, str(r.raw('description', '')), controller,
                        duration_s, seed, payload, Program(
                            tuple(sorted(setpoints, key=lambda s: s.t_s)),
                            tuple(sorted(drops, key=lambda d: d.t_s)),
                            tuple(sorted(flows, key=lambda f: f.t_s)),
                            tuple(sorted(forces, key=lambda f: f.t_s))), criteria,
                        known_mass_rate)
    return _with_takeoff_mass(scenario, vehicle)


def _with_takeoff_mass(scenario: Scenario, vehicle: VehicleParams) -> Scenario:
    """Set what :attr:`Scenario.initial_mass_kg` reads: airframe + initial payload."""
    object.__setattr__(scenario, '_initial_mass_kg',
                       vehicle.airframe_mass_kg + scenario.initial_payload_kg)
    return scenario


def varied(scenario: Scenario, vehicle: VehicleParams, initial_payload_kg: float,
           program: Program) -> Scenario:
    """``scenario`` with another payload and programme (a campaign's world)."""
    return _with_takeoff_mass(replace(scenario, initial_payload_kg=initial_payload_kg,
                                      program=program), vehicle)


def _path(p: MappingReader) -> TrajectorySetpoint:
    kind = p.raw('type')
    if kind == 'rectangle':
        p.check_keys({'type', 't_s', 'corners_m', 'leg_s', 'sample_s'})
        corners = [_numbers(p.source, key, value, 3) for key, value in p.elements('corners_m')]
        if len(corners) < 2:
            raise ConfigError(p.source, p.key('corners_m'), 'needs at least 2 corners')
        points = rectangle_points(corners, p.number('leg_s', minimum=0.1),
                                  p.number('sample_s', 0.1, minimum=0.01))
    elif kind == 'helix':
        p.check_keys({'type', 't_s', 'center_m', 'radius_m', 'z_start_m', 'z_end_m', 'turns',
                      'duration_s', 'sample_s'})
        points = helix_points(p.vector('center_m', 2), p.number('radius_m', minimum=0.0),
                              p.number('z_start_m', minimum=0.0), p.number('z_end_m', minimum=0.0),
                              p.number('turns', minimum=0.0), p.number('duration_s', minimum=0.1),
                              p.number('sample_s', 0.1, minimum=0.01))
    elif kind == 'points':
        p.check_keys({'type', 't_s', 'points'})
        points = tuple(_point(item) for item in p.items('points'))
        if not points:
            raise ConfigError(p.source, p.key('points'), 'needs at least one point')
    else:
        raise ConfigError(p.source, p.key('type'),
                          f'is {kind!r}; must be rectangle, helix or points')
    return TrajectorySetpoint(p.number('t_s', 0.0, minimum=0.0), points)


def _point(item: MappingReader) -> TrajectoryPoint:
    """One explicit trajectory point; velocity and acceleration default to zero."""
    item.check_keys({'t_s', 'position_m', 'yaw_rad', 'velocity_m_s', 'acceleration_m_s2'})
    zero = (0.0, 0.0, 0.0)
    return TrajectoryPoint(item.number('t_s', minimum=0.0), item.vector('position_m'),
                           item.vector('velocity_m_s') if item.has('velocity_m_s') else zero,
                           item.vector('acceleration_m_s2') if item.has('acceleration_m_s2')
                           else zero, item.number('yaw_rad', 0.0))


def load_path(path: Path) -> TrajectorySetpoint:
    """A trajectory from a YAML file holding one ``path:`` mapping, as in a scenario.

    ``type`` is ``rectangle``, ``helix`` or ``points`` (a list of
    ``{t_s, position_m, yaw_rad, velocity_m_s, acceleration_m_s2}``, the last
    three optional); ``t_s`` (default 0) is when it starts, from now.
    Raises :class:`ConfigError` naming file and key.
    """
    source = str(path)
    if not Path(path).is_file():
        raise ConfigError(source, '', 'no such file')
    top = MappingReader(source, load_yaml_file(Path(path)), '')
    top.check_keys({'path'})
    return _path(top.child('path'))


def _numbers(source: str, key: str, value: Any, length: int,
             minimum: Optional[float] = None) -> tuple[float, ...]:
    """A list of ``length`` finite numbers (each >= ``minimum`` if given)."""
    if not isinstance(value, (list, tuple)) or len(value) != length or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            and (minimum is None or v >= minimum) for v in value):
        bound = f' >= {minimum}' if minimum is not None else ''
        raise ConfigError(source, key, f'must be a list of {length} finite numbers{bound}, '
                          f'got {value!r}')
    return tuple(float(v) for v in value)


def _drops(r: MappingReader, payload_kg: float) -> list[DropEvent]:
    if not r.has('airdrops'):
        return []
    value = r.raw('airdrops')
    if isinstance(value, list):
        drops = []
        for item in r.items('airdrops'):
            item.check_keys({'t_s', 'mass_kg'})
            drops.append(DropEvent(item.number('t_s', minimum=0.0),
                                   item.number('mass_kg', minimum=1e-6)))
        return drops
    a = r.child('airdrops')
    a.check_keys({'first_s', 'every_s', 'mass_kg', 'count'})
    first, every = a.number('first_s', minimum=0.0), a.number('every_s', minimum=0.01)
    mass, count = a.number('mass_kg', minimum=1e-6), a.integer('count', 0)
    if count == 0:
        count = int(math.floor(payload_kg / mass + 1e-9))
    return [DropEvent(first + i * every, mass) for i in range(count)]


def _flows(r: MappingReader) -> list[FlowEvent]:
    if not r.has('flow'):
        return []
    f = r.child('flow')
    if f.has('points_kg_s'):
        f.check_keys({'t_s', 'points_kg_s'})
        points = tuple(_numbers(f.source, key, value, 2, minimum=0.0)
                       for key, value in f.elements('points_kg_s'))
    else:
        f.check_keys({'t_s', 'total_kg', 'duration_s', 'shape', 'points'})
        if f.raw('shape', 'sin2') != 'sin2':
            raise ConfigError(f.source, f.key('shape'), 'only sin2 is defined')
        points = sin2_flow_points(f.number('total_kg', minimum=0.0),
                                  f.number('duration_s', minimum=0.1),
                                  f.integer('points', 31, minimum=3))
    return [FlowEvent(f.number('t_s', minimum=0.0), points)]


def _forces(r: MappingReader, seed: int) -> list[ForceEvent]:
    if not r.has('disturbances'):
        return []
    value = r.raw('disturbances')
    if isinstance(value, list):
        events = []
        for item in r.items('disturbances'):
            item.check_keys({'t_s', 'force_n'})
            events.append(ForceEvent(item.number('t_s', minimum=0.0), item.vector('force_n')))
        return events
    d = r.child('disturbances').child('random')
    d.check_keys({'axes', 'first_s', 'hold_s', 'gap_s', 'min_n', 'max_n'})
    axes = d.raw('axes')
    if not isinstance(axes, list) or not all(a in ('x', 'y', 'z') for a in axes):
        raise ConfigError(d.source, d.key('axes'), f'must be a list of x, y, z; got {axes!r}')
    first, hold, gap = d.number('first_s', minimum=0.0), d.number('hold_s', minimum=0.01), \
        d.number('gap_s', minimum=0.0)
    low, high = d.number('min_n', minimum=0.0), d.number('max_n', minimum=0.0)
    if high < low:
        raise ConfigError(d.source, d.key('max_n'), f'must be >= min_n ({low}), got {high}')
    rng = np.random.default_rng(seed)
    events = []
    t = first
    for axis in axes:
        magnitude = float(rng.uniform(low, high)) * (1.0 if rng.random() < 0.5 else -1.0)
        force = [0.0, 0.0, 0.0]
        force['xyz'.index(axis)] = magnitude
        events.append(ForceEvent(t, tuple(force)))
        events.append(ForceEvent(t + hold, (0.0, 0.0, 0.0)))
        t += hold + gap
    return events


def _check_payload(source: str, r: MappingReader, payload_kg: float, drops) -> None:
    total = sum(d.mass_kg for d in drops)
    if total > payload_kg + 1e-9:
        raise ConfigError(source, r.key('airdrops'),
                          f'drops release {total:g} kg but only {payload_kg:g} kg is on board')
