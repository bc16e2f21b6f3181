"""Project configuration files: vehicle parameters and the discrete schedule.

Pure module (no rclpy). ``config/vehicle.yaml`` and ``config/schedule.yaml``
are the single source of these facts (docs/design.md sections 1, 2 and 4); every
node, the offline engine and the tests read them through this module.

Errors raise :class:`ConfigError`, whose message names the file, the key and
the problem, so that a typo fails at start-up before anything flies.
"""

from __future__ import annotations

import copy
import functools
import math
import os
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping

import yaml

CONFIG_DIR_ENV = 'QUAD_CONFIG_DIR'


class ConfigError(ValueError):
    """A configuration file is missing, malformed or holds an invalid value.

    The one error type of every parameter check: ``source`` (the file, node
    or section; '' where the caller adds it), ``key`` (the parameter, dotted)
    and ``problem`` (what is wrong, with the value).
    """

    def __init__(self, source: str, key: str, problem: str):
        self.source = str(source)
        self.key = key
        self.problem = problem
        where = ': '.join(part for part in (self.source, key) if part)
        super().__init__(f'{where}: {problem}' if where else problem)


def config_dir() -> Path:
    """Directory holding the project's configuration files.

    ``$QUAD_CONFIG_DIR`` when set (``scripts/env.sh`` points it at the
    checkout's ``config/``), else the copy installed with ``quad_common``
    (``share/quad_common/config``), which is what ``ros2 run`` on a full ROS
    install finds.
    """
    env = os.environ.get(CONFIG_DIR_ENV)
    if env:
        return Path(env)
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory('quad_common')) / 'config'


def load_yaml_file(path: Path | str) -> Any:
    """Parse a YAML file, turning I/O and syntax errors into ConfigError."""
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as exc:
        raise ConfigError(path, '', f'cannot read file ({exc.strerror})') from exc
    try:
        return copy.deepcopy(_parsed_yaml(text))
    except _DuplicateKey as exc:
        raise ConfigError(path, '', str(exc)) from exc
    except yaml.YAMLError as exc:
        raise ConfigError(path, '', f'not valid YAML: {exc}') from exc


class _UniqueKeyLoader(yaml.SafeLoader):
    """PyYAML's safe loader, refusing a key given twice in one mapping.

    PyYAML keeps the last of two equal keys silently: a gain added to a
    parameter file that already lists it would fly one of the two values
    without a word.
    """


class _DuplicateKey(yaml.YAMLError):
    """A mapping names a key twice; the message says which and on which lines."""


def _unique_key_mapping(loader: _UniqueKeyLoader, node: yaml.MappingNode, deep: bool = False):
    first_line: dict = {}
    for key_node, _ in node.value:
        key = loader.construct_object(key_node, deep=deep)
        try:
            earlier = first_line.setdefault(key, key_node.start_mark.line + 1)
        except TypeError:          # an unhashable key: construct_mapping refuses it
            continue
        if earlier != key_node.start_mark.line + 1:
            raise _DuplicateKey(f'found the key {key!r} twice (lines {earlier} and '
                                f'{key_node.start_mark.line + 1})')
    return loader.construct_mapping(node, deep=deep)


_UniqueKeyLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG,
                                 _unique_key_mapping)


@functools.lru_cache(maxsize=64)
def _parsed_yaml(text: str) -> Any:
    # Keyed by the text, so an edited file is parsed again. Why: building an
    # offline run reads the same parameter file once per node, and a tuner
    # or Monte Carlo batch builds hundreds of runs; parsing was 2/3 of that.
    return yaml.load(text, Loader=_UniqueKeyLoader)


def _section(path: Path, data: Any, name: str) -> Mapping[str, Any]:
    if not isinstance(data, Mapping) or name not in data:
        raise ConfigError(path, name, 'missing top-level section')
    section = data[name]
    if not isinstance(section, Mapping):
        raise ConfigError(path, name, 'must be a mapping of keys to values')
    return section


def _number(path: Path, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(path, key, f'must be a number, got {value!r}')
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(path, key, f'must be finite, got {value!r}')
    return value


def _vector3(path: Path, key: str, value: Any) -> tuple[float, float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 3:
        raise ConfigError(path, key, f'must be a list of 3 numbers, got {value!r}')
    return tuple(_number(path, f'{key}[{i}]', v) for i, v in enumerate(value))


def _typed_fields(cls, path: Path, section_name: str,
                  section: Mapping[str, Any]) -> dict[str, Any]:
    """Convert a YAML mapping into dataclass keyword arguments, strictly."""
    known = {f.name: f for f in fields(cls)}
    unknown = sorted(set(section) - set(known))
    if unknown:
        raise ConfigError(path, f'{section_name}.{unknown[0]}',
                          f'unknown key (known keys: {", ".join(sorted(known))})')
    kwargs = {}
    for name, field in known.items():
        key = f'{section_name}.{name}'
        if name not in section:
            raise ConfigError(path, key, 'missing required key')
        value = section[name]
        if field.type in ('tuple[float, float, float]',):
            kwargs[name] = _vector3(path, key, value)
        elif field.type == 'str':
            if not isinstance(value, str) or not value:
                raise ConfigError(path, key, f'must be a non-empty string, got {value!r}')
            kwargs[name] = value
        elif field.type == 'int':
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigError(path, key, f'must be an integer, got {value!r}')
            kwargs[name] = value
        else:
            kwargs[name] = _number(path, key, value)
    return kwargs


@dataclass(frozen=True)
class VehicleParams:
    """Physical parameters of the quadrotor (paper Table 1 plus open ones).

    Attributes
    ----------
    name : str
        Identifier recorded with runs.
    inertia_kg_m2 : (3,) tuple, kg m^2
        Principal moments Ix, Iy, Iz about the ``base_link`` axes.
    airframe_mass_kg : float, kg
        Mass with no payload: the floor the payload model never goes below.
    max_takeoff_mass_kg : float, kg
        Airframe plus full payload.
    arm_length_m : float, m
        l, distance from the body centre to each rotor (Eq. 7, 9).
    thrust_coeff_n_s2 : float, N s^2
        b in F_i = b Omega_i^2 (Eq. 6).
    drag_torque_coeff_n_m_s2 : float, N m s^2
        d in the reaction torque d Omega_i^2 (Eq. 6, 9).
    rotor_speed_min_rad_s, rotor_speed_max_rad_s : float, rad/s
        Rotor speed limits; commands outside are clipped (saturation).
    motor_time_constant_s : float, s
        First-order lag of each rotor speed; 0 means ideal motors.
    rotor_inertia_kg_m2 : float, kg m^2
        I_r of each rotor, for the gyroscopic moment of Eq. (8).
    linear_drag_n_s_m : (3,) tuple, N s/m
        K_dx, K_dy, K_dz of Eq. (3), applied to the world-frame velocity.
    gravity_m_s2 : float, m/s^2
        g, acting along world -z.
    """

    name: str
    inertia_kg_m2: tuple[float, float, float]
    airframe_mass_kg: float
    max_takeoff_mass_kg: float
    arm_length_m: float
    thrust_coeff_n_s2: float
    drag_torque_coeff_n_m_s2: float
    rotor_speed_min_rad_s: float
    rotor_speed_max_rad_s: float
    motor_time_constant_s: float
    rotor_inertia_kg_m2: float
    linear_drag_n_s_m: tuple[float, float, float]
    gravity_m_s2: float

    def validate(self, source: str = '<VehicleParams>') -> 'VehicleParams':
        """Check physical sanity; raise ConfigError naming the bad key."""
        def need(ok: bool, key: str, problem: str):
            if not ok:
                raise ConfigError(source, f'vehicle.{key}', problem)

        need(all(i > 0 for i in self.inertia_kg_m2), 'inertia_kg_m2',
             f'moments of inertia must be > 0, got {self.inertia_kg_m2}')
        need(self.airframe_mass_kg > 0, 'airframe_mass_kg',
             f'must be > 0, got {self.airframe_mass_kg}')
        need(self.max_takeoff_mass_kg >= self.airframe_mass_kg, 'max_takeoff_mass_kg',
             f'must be >= airframe_mass_kg ({self.airframe_mass_kg}), '
             f'got {self.max_takeoff_mass_kg}')
        for key in ('arm_length_m', 'thrust_coeff_n_s2', 'drag_torque_coeff_n_m_s2',
                    'gravity_m_s2'):
            need(getattr(self, key) > 0, key, f'must be > 0, got {getattr(self, key)}')
        need(self.rotor_speed_min_rad_s >= 0, 'rotor_speed_min_rad_s',
             f'must be >= 0, got {self.rotor_speed_min_rad_s}')
        need(self.rotor_speed_max_rad_s > self.rotor_speed_min_rad_s,
             'rotor_speed_max_rad_s',
             f'must exceed rotor_speed_min_rad_s ({self.rotor_speed_min_rad_s}), '
             f'got {self.rotor_speed_max_rad_s}')
        need(self.motor_time_constant_s >= 0, 'motor_time_constant_s',
             f'must be >= 0, got {self.motor_time_constant_s}')
        need(self.rotor_inertia_kg_m2 >= 0, 'rotor_inertia_kg_m2',
             f'must be >= 0, got {self.rotor_inertia_kg_m2}')
        need(all(k >= 0 for k in self.linear_drag_n_s_m), 'linear_drag_n_s_m',
             f'drag coefficients must be >= 0, got {self.linear_drag_n_s_m}')
        need(self.max_thrust_n > self.max_takeoff_mass_kg * self.gravity_m_s2,
             'rotor_speed_max_rad_s',
             f'full-load vehicle cannot climb: max thrust {self.max_thrust_n:.1f} N '
             f'<= weight {self.max_takeoff_mass_kg * self.gravity_m_s2:.1f} N')
        return self

    @property
    def max_thrust_n(self) -> float:
        """Collective thrust with every rotor at its maximum speed, N."""
        return 4.0 * self.thrust_coeff_n_s2 * self.rotor_speed_max_rad_s ** 2

    @property
    def max_payload_kg(self) -> float:
        """Payload capacity, kg."""
        return self.max_takeoff_mass_kg - self.airframe_mass_kg


@dataclass(frozen=True)
class Schedule:
    """The lockstep schedule of docs/design.md section 4, in integer ticks.

    Time is counted in ticks of ``tick_period_s``; tick k starts at
    ``k * tick_ns`` nanoseconds of simulation time. Integer nanoseconds keep
    stamps exact, so that "stamped t_k" is an equality test, not a tolerance.
    """

    tick_period_s: float
    physics_substeps: int
    attitude_every_ticks: int
    position_every_ticks: int
    estimator_every_ticks: int
    truth_every_ticks: int
    deadline_timeout_s: float

    def validate(self, source: str = '<Schedule>') -> 'Schedule':
        """Check the schedule; raise ConfigError naming the bad key."""
        def need(ok: bool, key: str, problem: str):
            if not ok:
                raise ConfigError(source, f'schedule.{key}', problem)

        need(0 < self.tick_period_s <= 0.1, 'tick_period_s',
             f'must be in (0, 0.1] s, got {self.tick_period_s}')
        need(abs(self.tick_period_s * 1e9 - round(self.tick_period_s * 1e9)) < 1e-3,
             'tick_period_s', 'must be a whole number of nanoseconds')
        for key in ('physics_substeps', 'attitude_every_ticks', 'position_every_ticks',
                    'estimator_every_ticks', 'truth_every_ticks'):
            need(getattr(self, key) >= 1, key, f'must be >= 1, got {getattr(self, key)}')
        need(self.deadline_timeout_s > 0, 'deadline_timeout_s',
             f'must be > 0, got {self.deadline_timeout_s}')
        return self

    @property
    def tick_ns(self) -> int:
        """Base tick in integer nanoseconds."""
        return int(round(self.tick_period_s * 1e9))

    @property
    def physics_dt_s(self) -> float:
        """RK4 substep, s."""
        return self.tick_period_s / self.physics_substeps

    def tick_time_ns(self, tick: int) -> int:
        """Simulation time of tick ``tick``, ns."""
        return tick * self.tick_ns

    def tick_at_or_after(self, time_ns: int) -> int:
        """First tick whose time is at or after ``time_ns`` (ticks >= 0)."""
        if time_ns <= 0:
            return 0
        return -(-time_ns // self.tick_ns)

    def rate_hz(self, every_ticks: int) -> float:
        """Rate of a node that runs every ``every_ticks`` ticks, Hz."""
        return 1.0 / (self.tick_period_s * every_ticks)


def _load(cls, path: Path | str | None, filename: str, section_name: str):
    path = Path(path) if path is not None else config_dir() / filename
    data = load_yaml_file(path)
    section = _section(path, data, section_name)
    return cls(**_typed_fields(cls, path, section_name, section)).validate(str(path))


def load_vehicle(path: Path | str | None = None) -> VehicleParams:
    """Read and validate ``vehicle.yaml`` (default: in :func:`config_dir`)."""
    return _load(VehicleParams, path, 'vehicle.yaml', 'vehicle')


def load_schedule(path: Path | str | None = None) -> Schedule:
    """Read and validate ``schedule.yaml`` (default: in :func:`config_dir`)."""
    return _load(Schedule, path, 'schedule.yaml', 'schedule')
