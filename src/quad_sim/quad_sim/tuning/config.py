"""Settings of ``tune_gains``: search bounds, the experiment, penalties. Pure (+ YAML read).

``config/tuning.yaml`` is the one place they are defined. Every value is
validated on load; an error is a :class:`quad_common.config.ConfigError`
naming the file and the dotted key (``tuning.bounds.fopid.roll.angle.lambda``).

The search space of a controller is a list of node parameters of
``attitude_controller_node`` (``fopid.roll_angle.kp``, ...,
``pid.yaw_rate.kd``; checked against
:data:`fo_attitude_controller.parameters.PARAMETERS`) with a ``[lower,
upper]`` range each. Tunable per axis (roll, pitch, yaw):

* ``fopid``: angle loop (FOPI) ``kp, ki, lambda``; rate loop (FOPD)
  ``kp, kd, mu``;
* ``pid``: angle loop ``kp, ki, kd``; rate loop ``kp, ki, kd``.

A parameter not listed keeps the value of the controller set's parameter
file (``config/fo_ib.yaml`` / ``config/pid.yaml``) or its default.

The ``flight`` section (:class:`FlightConfig`) is the second stage: the
position loop and the estimator of each controller set (``fo_ib``,
``pid``), scored on whole scenarios on the batch engine
(:mod:`quad_sim.tuning.flight`). Its search space names node parameters as
``NODE/PARAMETER`` (``position_controller/ib.c7``,
``mass_estimator/lyapunov.gamma``), checked against the nodes' parameter
declarations; a bound given as another dimension's name ties the
parameter to it (``ib.c11: ib.c9``: y flies x's gain).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Optional

import numpy as np

from quad_common.config import ConfigError, config_dir, load_yaml_file

from quad_sim.conditions import DEFAULT_CONDITIONS, load_conditions

CONTROLLERS = ('fopid', 'pid')
AXES = ('roll', 'pitch', 'yaw')
#: Tunable leaves per controller and loop.
TUNABLE = {
    'fopid': {'angle': ('kp', 'ki', 'lambda'), 'rate': ('kp', 'kd', 'mu')},
    'pid': {'angle': ('kp', 'ki', 'kd'), 'rate': ('kp', 'ki', 'kd')},
}
#: Controller set (parameter file) whose other values a tuned controller keeps.
CONTROLLER_SET = {'fopid': 'fo_ib', 'pid': 'pid'}
ORDERS = ('lambda', 'mu')


@dataclass(frozen=True)
class TuningSpace:
    """Search space of one controller.

    Attributes
    ----------
    controller : {'fopid', 'pid'}
    names : tuple of str
        Node parameter names, one per search dimension.
    lower, upper : tuple of float
        Bounds per dimension (units of the parameter).
    order_resolution : float
        Fractional orders (``lambda``, ``mu``) are rounded to a multiple of
        this in :meth:`parameters` (0 = not rounded); rounded orders that
        fall outside the bounds are moved back to the nearest multiple inside.
    """

    controller: str
    names: tuple[str, ...]
    lower: tuple[float, ...]
    upper: tuple[float, ...]
    order_resolution: float = 0.0

    @property
    def dimension(self) -> int:
        """Number of tuned parameters d."""
        return len(self.names)

    @property
    def bounds(self) -> np.ndarray:
        """(d, 2) array of [lower, upper]."""
        return np.column_stack((self.lower, self.upper))

    def parameters(self, x) -> dict[str, float]:
        """``{name: value}`` of one candidate ``x`` (d,)."""
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.size != self.dimension:
            raise ValueError(f'candidate has {x.size} values, the {self.controller} space '
                             f'has {self.dimension}')
        out = {}
        res = self.order_resolution
        for name, v, lo, hi in zip(self.names, x.tolist(), self.lower, self.upper):
            if res > 0.0 and name.rsplit('.', 1)[1] in ORDERS:
                # Integer multiples, rounded to 12 digits so that e.g. 0.9 is 0.9.
                k = round(v / res)
                k = min(max(k, math.ceil(lo / res - 1e-9)), math.floor(hi / res + 1e-9))
                v = round(k * res, 12)
            out[name] = float(v)
        return out

    def vector(self, values: Mapping[str, float]) -> np.ndarray:
        """Candidate (d,) from parameter values (the inverse of :meth:`parameters`)."""
        return np.array([float(values[name]) for name in self.names])


@dataclass(frozen=True)
class PositionStepConfig:
    """Optional full closed-loop term: a scenario on the offline engine, every candidate.

    Each candidate flies the scenario with the whole controller set,
    position controller and estimator included; the population flies as one
    compiled batch (:mod:`quad_sim.engine`). Off by default (the shipped gains
    were tuned without it); ``weight`` times the ITAE of the position-error
    norm (m s^2) is added to the cost.
    """

    enabled: bool = False
    scenario: str = 'constant_mass'
    duration_s: float = 6.0
    weight: float = 1.0


@dataclass(frozen=True)
class ExperimentConfig:
    """What every candidate flies, from hover at rest (level, yaw 0).

    Attributes
    ----------
    payload_kg : float, kg
    duration_s : float, s
        Length of each experiment; ITAE ``int t |e| dt`` over [0, T].
    step_rad : float, rad
    step_axes : tuple of int
        Axes (0 roll, 1 pitch, 2 yaw) stepped, one experiment each.
    moment_n_m : tuple of float, N m
        Per axis: a constant body moment from t = 0 (0 = no such experiment),
        emulated by adding it to the commanded torque (realised by the mixer).
    moment_weight : float
        Weight of the moment experiments' ITAE in the cost (0: the moments
        enter through the requirement only).
    moment_band_rad : float, rad
        Requirement: from ``moment_within_s`` on, the attitude error of a
        moment experiment stays within this band (see
        :attr:`PenaltyConfig.moment_band_per_rad_s`).
    moment_within_s : float, s
    rotor_lags_s : tuple of (float or None), s
        Every experiment is flown on one plant per entry: the vehicle with
        this rotor lag (``None``: the vehicle's own, ``config/vehicle.yaml``).
        A lag makes the ITAE optimum an interior one set by the physics (with
        ideal rotors nothing limits the gains but their bounds); flying the
        vehicle's own rotors too keeps gains that need the lag as a filter
        out.
    position_step : PositionStepConfig
    conditions : str
        The flight conditions every plant flies (:mod:`quad_sim.conditions`:
        a name of ``config/conditions/`` or a file; default ``ideal``). Their
        vehicle deviations, their rotor lag (which, when set, replaces every
        entry of ``rotor_lags_s``) and their state estimate (noise, bias,
        latency on the attitude and the rates the candidate gets).
    """

    payload_kg: float
    duration_s: float
    step_rad: float
    step_axes: tuple[int, ...]
    moment_n_m: tuple[float, float, float]
    moment_weight: float
    moment_band_rad: float = math.inf
    moment_within_s: float = 0.0
    rotor_lags_s: tuple[Optional[float], ...] = (None,)
    position_step: PositionStepConfig = field(default_factory=PositionStepConfig)
    conditions: str = DEFAULT_CONDITIONS


@dataclass(frozen=True)
class PenaltyConfig:
    """Penalties added to the ITAE (all in the cost's unit, rad s^2).

    Attributes
    ----------
    max_angle_error_rad : float, rad
        An attitude error beyond this (any axis) ends the experiment as
        diverged.
    max_rate_rad_s : float, rad/s
        So does a body rate beyond this; non-finite states always do.
    diverged : float
        Added once per diverged experiment, plus
        ``max_angle_error_rad (T^2 - t_d^2) / 2`` (the ITAE of an error held
        at the threshold from the divergence time t_d to T).
    rotor_saturation_per_s : float, per s
        Times the time any rotor was clipped to its speed limits.
    torque_limit_per_s : float, per s
        Times the time any rate loop held its torque limit.
    moment_band_per_rad_s : float, per (rad s)
        Times ``int max(0, |e| - band) dt`` from ``moment_within_s`` to T in
        each moment experiment (``|e|`` the summed absolute attitude errors):
        zero when the disturbance-rejection requirement is met.
    chatter_per_n_m : float, per N m
        Times the total variation ``sum_k sum_axes |tau_k - tau_k-1|`` of the
        commanded torque over the second half of each experiment: ~0 once a
        loop has settled, large for a limit cycle (torque reversing every
        tick), which the attitude, filtered by the inertia, hardly shows.
    """

    max_angle_error_rad: float
    max_rate_rad_s: float
    diverged: float
    rotor_saturation_per_s: float
    torque_limit_per_s: float
    moment_band_per_rad_s: float = 0.0
    chatter_per_n_m: float = 0.0


#: Controller sets the flight stage tunes (their parameter files config/<set>.yaml).
SETS = ('fo_ib', 'pid')
#: What a flight of the flight stage scores (quad_sim.tuning.flight).
FLIGHT_TERMS = ('takeoff_itae', 'drop_deviation', 'disturbance_deviation', 'path_error',
                'heading_itae')
#: The nodes whose parameters the flight stage may tune, in this order.
FLIGHT_NODES = ('attitude_controller', 'position_controller', 'mass_estimator')


def flight_node_modules():
    """The parameter modules of :data:`FLIGHT_NODES` (``NODE_NAME``, ``PARAMETERS``)."""
    from fo_attitude_controller import parameters as attitude_parameters
    from ib_position_controller import stage as position_stage
    from mass_estimator import stage as estimator_stage
    return attitude_parameters, position_stage, estimator_stage


@dataclass(frozen=True)
class FlightSpec:
    """One scenario every candidate of the flight stage flies.

    Attributes
    ----------
    scenario : str
        A name of ``config/scenarios/``.
    duration_s : float, s
        Flown from t = 0 (the scenario's own duration is not used).
    term : str
        One of :data:`FLIGHT_TERMS`, the figure this flight contributes.
    weight : float
        Per unit of the term (m s^2 for ``takeoff_itae``, rad s^2 for
        ``heading_itae``, m otherwise).
    label : str
        The key of its figure in the reports: the term, or ``term/scenario``
        when flights share a term (``path_error/rectangle``, ``path_error/spiral``).
    """

    scenario: str
    duration_s: float
    term: str
    weight: float
    label: str = ''


@dataclass(frozen=True)
class FlightConfig:
    """The flight stage: a controller set's gains tuned on whole scenarios.

    The position loop and estimator, and with bounds for the
    ``attitude_controller`` node the attitude cascade with them (one joint
    search).

    Attributes
    ----------
    conditions : str
        Flight conditions of every flight (``tune_gains --conditions`` overrides).
    noise_seeds : tuple of int
        Every flight is flown once per seed (the sensor noise's); the terms
        are averaged over them.
    ideal_weight : float
        With ``conditions`` other than ideal: every flight is also flown once
        under ``ideal``, and that cost (terms and penalties) times this weight
        is added, so that a winner keeps the paper's criteria under the
        paper's assumptions too (0: not flown).
    settle_s : float, s
        The take-off is over: deviation, path and chatter figures start here.
    flights : tuple of FlightSpec
    chatter_per_n : float, per N
        Times the standard deviation of the thrust command's tick-to-tick
        change after ``settle_s``, averaged over the flights (noise that a
        loop's gains amplify into the rotors).
    tilt_limit_per_s : float, per s
        Times the time the attitude setpoint sat at the position
        controller's tilt limit.
    torque_chatter_per_n_m : float, per N m
        Times the sum over roll, pitch and yaw of the standard deviation of
        the torque command's tick-to-tick change after ``settle_s``,
        averaged over the flights (a rate loop limit-cycling at Nyquist
        moves neither the position nor the thrust).
    overshoot_per_pct, max_overshoot_pct : float, per %, %
        On ``takeoff_itae`` flights: times the overshoot beyond
        ``max_overshoot_pct`` of each axis' step to the flight's final
        reference, summed over the axes; on ``heading_itae`` flights, of
        each heading step.
    mass_error_per_unit, mass_error_tolerance : float
        Sets with a mass estimator: times the worst end-of-flight relative
        mass-estimate error beyond ``mass_error_tolerance`` (a backstepping
        loop can fly well on a wrong m-hat).
    diverged : float
        Added per flight whose true position error exceeded
        ``max_error_m`` or whose state stopped being finite.
    max_error_m : float, m
    spaces : dict of str to TuningSpace
        Per controller set; names ``NODE/PARAMETER``.
    ties : dict of str to dict of str to str
        Per set: tied ``NODE/PARAMETER`` -> the dimension it copies.
    """

    conditions: str
    noise_seeds: tuple[int, ...]
    ideal_weight: float
    settle_s: float
    flights: tuple[FlightSpec, ...]
    chatter_per_n: float
    tilt_limit_per_s: float
    diverged: float
    max_error_m: float
    spaces: dict[str, TuningSpace]
    ties: dict[str, dict[str, str]]
    torque_chatter_per_n_m: float = 0.0
    overshoot_per_pct: float = 0.0
    max_overshoot_pct: float = 0.0
    mass_error_per_unit: float = 0.0
    mass_error_tolerance: float = 0.0


@dataclass(frozen=True)
class TuningConfig:
    """Everything ``tune_gains`` reads from ``config/tuning.yaml``."""

    source: str
    experiment: ExperimentConfig
    penalties: PenaltyConfig
    budget: int
    runs: int
    algorithm_params: dict[str, dict[str, Any]]
    spaces: dict[str, TuningSpace]
    flight: Optional[FlightConfig] = None


class _Section:
    """A mapping read with the file and the dotted key at hand."""

    def __init__(self, source: str, key: str, data: Any, allowed: tuple[str, ...]):
        if not isinstance(data, Mapping):
            raise ConfigError(source, key, f'must be a mapping, got {data!r}')
        unknown = sorted(set(map(str, data)) - set(allowed))
        if unknown:
            raise ConfigError(source, f'{key}.{unknown[0]}',
                              f'unknown key (known: {", ".join(allowed)})')
        self.source, self.key, self.data = source, key, data

    def sub(self, name: str) -> str:
        return f'{self.key}.{name}' if self.key else name

    def has(self, name: str) -> bool:
        return name in self.data

    def number(self, name: str, low: float, high: float, default: Any = ...,
               open_low: bool = False) -> float:
        if name not in self.data:
            if default is ...:
                raise ConfigError(self.source, self.sub(name), 'missing required key')
            return default
        value = self.data[name]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                not math.isfinite(value):
            raise ConfigError(self.source, self.sub(name), f'must be a finite number, '
                              f'got {value!r}')
        if (value <= low if open_low else value < low) or value > high:
            lo = '(' if open_low else '['
            raise ConfigError(self.source, self.sub(name),
                              f'is {value!r}; must be in {lo}{low:g}, {high:g}]')
        return float(value)

    def integer(self, name: str, low: int, default: Any = ...) -> int:
        if name not in self.data:
            if default is ...:
                raise ConfigError(self.source, self.sub(name), 'missing required key')
            return default
        value = self.data[name]
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ConfigError(self.source, self.sub(name),
                              f'must be an integer >= {low}, got {value!r}')
        return value

    def child(self, name: str, allowed: tuple[str, ...], default: Any = ...) -> '_Section':
        if name not in self.data:
            if default is ...:
                raise ConfigError(self.source, self.sub(name), 'missing required section')
            return _Section(self.source, self.sub(name), default, allowed)
        return _Section(self.source, self.sub(name), self.data[name], allowed)


def _axes(source: str, key: str, value: Any) -> tuple[int, ...]:
    if not isinstance(value, list) or any(v not in AXES for v in value) or \
            len(set(value)) != len(value):
        raise ConfigError(source, key, f'must be a list of distinct axes from '
                          f'{", ".join(AXES)}, got {value!r}')
    return tuple(sorted(AXES.index(v) for v in value))


def _experiment(s: _Section, vehicle) -> ExperimentConfig:
    step_axes = _axes(s.source, s.sub('step_axes'), s.data.get('step_axes', list(AXES)))
    moments = s.child('moment_n_m', AXES, {})
    moment = tuple(moments.number(a, 0.0, 10.0, 0.0) for a in AXES)
    pos = s.child('position_step', ('enabled', 'scenario', 'duration_s', 'weight'), {})
    enabled = pos.data.get('enabled', False)
    if not isinstance(enabled, bool):
        raise ConfigError(s.source, pos.sub('enabled'), f'must be true or false, got {enabled!r}')
    scenario = pos.data.get('scenario', 'constant_mass')
    if not isinstance(scenario, str) or not scenario:
        raise ConfigError(s.source, pos.sub('scenario'), f'must be a scenario name, '
                          f'got {scenario!r}')
    position = PositionStepConfig(enabled, scenario, pos.number('duration_s', 0.1, 600.0, 6.0),
                                  pos.number('weight', 0.0, 1e6, 1.0))
    capacity = vehicle.max_payload_kg if vehicle is not None else math.inf
    req = s.child('moment_requirement', ('band_deg', 'within_s'), {})
    duration = s.number('duration_s', 0.0, 60.0, open_low=True)
    exp = ExperimentConfig(
        payload_kg=s.number('payload_kg', 0.0, capacity),
        duration_s=duration,
        step_rad=math.radians(s.number('step_deg', 0.0, 60.0, open_low=True)),
        step_axes=step_axes,
        moment_n_m=moment,
        moment_weight=s.number('moment_weight', 0.0, 1e6, 1.0),
        moment_band_rad=math.radians(req.number('band_deg', 0.0, 180.0, math.inf,
                                                open_low=True)),
        moment_within_s=req.number('within_s', 0.0, duration, 0.0),
        rotor_lags_s=_lags(s),
        position_step=position,
        conditions=_conditions(s))
    if not exp.step_axes and not any(exp.moment_n_m):
        raise ConfigError(s.source, s.key, 'no experiment: give step_axes and/or moment_n_m')
    return exp


def _conditions(s: _Section) -> str:
    value = s.data.get('conditions', DEFAULT_CONDITIONS)
    if not isinstance(value, str) or not value:
        raise ConfigError(s.source, s.sub('conditions'), 'must be a conditions name (ideal, '
                          f'realistic) or a conditions file, got {value!r}')
    check_conditions(value, s.source, s.sub('conditions'))
    return value


def with_conditions(config: TuningConfig, conditions: Optional[str]) -> TuningConfig:
    """``config`` with its experiments and flights flown under ``conditions``
    (None: as the file says)."""
    if conditions is None:
        return config
    check_conditions(conditions, '--conditions', '')
    flight = None if config.flight is None else replace(config.flight, conditions=conditions)
    return replace(config, experiment=replace(config.experiment, conditions=conditions),
                   flight=flight)


def check_conditions(value: str, source: str, key: str) -> None:
    """Raise ConfigError naming ``source`` and ``key`` unless ``value`` loads as conditions."""
    try:
        load_conditions(value)
    except ConfigError as exc:
        raise ConfigError(source, key, f'{value!r}: {exc}') from exc


def _lags(s: _Section) -> tuple[Optional[float], ...]:
    value = s.data.get('rotor_lags_s', [None])
    ok = (isinstance(value, list) and value and len(set(value)) == len(value) and
          all(v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)
                            and 0.0 <= v <= 1.0) for v in value))
    if not ok:
        raise ConfigError(s.source, s.sub('rotor_lags_s'), 'must be a list of distinct rotor '
                          f'time constants in [0, 1] s or null (the vehicle\'s), got {value!r}')
    return tuple(None if v is None else float(v) for v in value)


def _penalties(s: _Section) -> PenaltyConfig:
    return PenaltyConfig(
        max_angle_error_rad=math.radians(s.number('max_angle_error_deg', 0.0, 180.0,
                                                  open_low=True)),
        max_rate_rad_s=s.number('max_rate_rad_s', 0.0, 1e4, open_low=True),
        diverged=s.number('diverged', 0.0, 1e9),
        rotor_saturation_per_s=s.number('rotor_saturation_per_s', 0.0, 1e9),
        torque_limit_per_s=s.number('torque_limit_per_s', 0.0, 1e9, 0.0),
        moment_band_per_rad_s=s.number('moment_band_per_rad_s', 0.0, 1e9, 0.0),
        chatter_per_n_m=s.number('chatter_per_n_m', 0.0, 1e9, 0.0))


def _range(source: str, key: str, value: Any, order: bool) -> tuple[float, float]:
    ok = (isinstance(value, list) and len(value) == 2 and
          all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
              for v in value))
    if not ok:
        raise ConfigError(source, key, f'must be [lower, upper] (finite numbers), got {value!r}')
    lo, hi = float(value[0]), float(value[1])
    if lo > hi:
        raise ConfigError(source, key, f'lower {lo:g} > upper {hi:g}')
    if order and not (0.0 < lo and hi < 2.0):
        raise ConfigError(source, key, f'a fractional order must stay in (0, 2), got {value!r}')
    if not order and lo < 0.0:
        raise ConfigError(source, key, f'gains must be >= 0, got {value!r}')
    return lo, hi


def _space(source: str, key: str, controller: str, data: Any,
           known: Optional[set[str]], order_resolution: float) -> TuningSpace:
    top = _Section(source, key, data, AXES)
    names, lower, upper = [], [], []
    for axis in AXES:
        if not top.has(axis):
            continue
        loops = top.child(axis, ('angle', 'rate'))
        for loop in ('angle', 'rate'):
            if not loops.has(loop):
                continue
            leaves = loops.child(loop, TUNABLE[controller][loop])
            for leaf in TUNABLE[controller][loop]:
                if not leaves.has(leaf):
                    continue
                lo, hi = _range(source, leaves.sub(leaf), leaves.data[leaf], leaf in ORDERS)
                name = f'{controller}.{axis}_{loop}.{leaf}'
                if known is not None and name not in known:
                    raise ConfigError(source, leaves.sub(leaf),
                                      f'{name} is not a parameter of attitude_controller_node')
                names.append(name)
                lower.append(lo)
                upper.append(hi)
    if not names:
        raise ConfigError(source, key, 'no parameter to tune')
    for name, lo, hi in zip(names, lower, upper):
        if order_resolution > 0.0 and name.rsplit('.', 1)[1] in ORDERS and \
                math.floor(hi / order_resolution + 1e-9) < math.ceil(lo / order_resolution - 1e-9):
            raise ConfigError(source, key, f'{name}: no multiple of order_resolution '
                              f'{order_resolution:g} in [{lo:g}, {hi:g}]')
    return TuningSpace(controller, tuple(names), tuple(lower), tuple(upper), order_resolution)


def _flight(s: _Section) -> FlightConfig:
    known = {f'{module.NODE_NAME}/{spec.name}' for module in flight_node_modules()
             for spec in module.PARAMETERS}
    seeds = s.data.get('noise_seeds', [1])
    if not (isinstance(seeds, list) and seeds and len(set(seeds)) == len(seeds) and
            all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in seeds)):
        raise ConfigError(s.source, s.sub('noise_seeds'), 'must be a list of distinct '
                          f'integers >= 0, got {seeds!r}')
    flights_data = s.data.get('flights')
    if not isinstance(flights_data, list) or not flights_data:
        raise ConfigError(s.source, s.sub('flights'), 'must be a list of flights '
                          '({scenario, duration_s, term, weight})')
    flights = []
    for k, item in enumerate(flights_data):
        f = _Section(s.source, f'{s.sub("flights")}[{k}]', item,
                     ('scenario', 'duration_s', 'term', 'weight'))
        scenario, term = item.get('scenario'), item.get('term')
        if not isinstance(scenario, str) or not (config_dir() / 'scenarios' /
                                                 f'{scenario}.yaml').is_file():
            raise ConfigError(s.source, f.sub('scenario'), f'no scenario named {scenario!r} '
                              'in config/scenarios/')
        if term not in FLIGHT_TERMS:
            raise ConfigError(s.source, f.sub('term'), f'must be one of '
                              f'{", ".join(FLIGHT_TERMS)}, got {term!r}')
        flights.append(FlightSpec(scenario, f.number('duration_s', 0.0, 600.0, open_low=True),
                                  term, f.number('weight', 0.0, 1e6)))
    shared = {f.term for f in flights if sum(g.term == f.term for g in flights) > 1}
    flights = [replace(f, label=f'{f.term}/{f.scenario}' if f.term in shared else f.term)
               for f in flights]
    if len({f.label for f in flights}) < len(flights):
        raise ConfigError(s.source, s.sub('flights'), 'two flights of one scenario score '
                          'the same term')
    penalties = s.child('penalties', (
        'chatter_per_n', 'tilt_limit_per_s', 'diverged', 'max_error_m',
        'torque_chatter_per_n_m', 'overshoot_per_pct', 'max_overshoot_pct',
        'mass_error_per_unit', 'mass_error_tolerance'))
    bounds = s.child('bounds', SETS)
    spaces, ties = {}, {}
    for name in SETS:
        if not bounds.has(name):
            continue
        nodes = bounds.child(name, FLIGHT_NODES)
        names, lower, upper, tied = [], [], [], {}
        for node in FLIGHT_NODES:
            if not nodes.has(node):
                continue
            leaves = nodes.child(node, tuple(p.split('/', 1)[1] for p in sorted(known)
                                             if p.startswith(node + '/')))
            for leaf, value in leaves.data.items():
                dim = f'{node}/{leaf}'
                if isinstance(value, str):
                    tied[dim] = f'{node}/{value}'
                    continue
                lo, hi = _range(s.source, leaves.sub(leaf), value, False)
                names.append(dim)
                lower.append(lo)
                upper.append(hi)
        for dim, source_dim in tied.items():
            if source_dim not in names:
                raise ConfigError(s.source, f'{nodes.key}.{dim.replace("/", ".", 1)}',
                                  f'ties to {source_dim}, which is not a tuned dimension')
        if not names:
            raise ConfigError(s.source, nodes.key, 'no parameter to tune')
        spaces[name] = TuningSpace(name, tuple(names), tuple(lower), tuple(upper))
        ties[name] = tied
    if not spaces:
        raise ConfigError(s.source, bounds.key, f'give bounds for {" and/or ".join(SETS)}')
    return FlightConfig(
        conditions=_conditions(s), noise_seeds=tuple(seeds),
        ideal_weight=s.number('ideal_weight', 0.0, 1e6, 0.0),
        settle_s=s.number('settle_s', 0.0, 600.0), flights=tuple(flights),
        chatter_per_n=penalties.number('chatter_per_n', 0.0, 1e9, 0.0),
        tilt_limit_per_s=penalties.number('tilt_limit_per_s', 0.0, 1e9, 0.0),
        diverged=penalties.number('diverged', 0.0, 1e9),
        max_error_m=penalties.number('max_error_m', 0.0, 1e3, open_low=True),
        spaces=spaces, ties=ties,
        torque_chatter_per_n_m=penalties.number('torque_chatter_per_n_m', 0.0, 1e9, 0.0),
        overshoot_per_pct=penalties.number('overshoot_per_pct', 0.0, 1e9, 0.0),
        max_overshoot_pct=penalties.number('max_overshoot_pct', 0.0, 1e3, 0.0),
        mass_error_per_unit=penalties.number('mass_error_per_unit', 0.0, 1e9, 0.0),
        mass_error_tolerance=penalties.number('mass_error_tolerance', 0.0, 10.0, 0.0))


def tuning_config_path() -> Path:
    """``config/tuning.yaml`` in :func:`quad_common.config.config_dir`."""
    return config_dir() / 'tuning.yaml'


def load_tuning_config(path: Path | str | None = None, vehicle=None) -> TuningConfig:
    """Read and validate ``tuning.yaml``.

    Parameters
    ----------
    path : path, optional
        Default :func:`tuning_config_path`.
    vehicle : quad_common.config.VehicleParams, optional
        Bounds the payload by the vehicle's capacity.

    Raises
    ------
    quad_common.config.ConfigError
        Naming the file and the key.
    """
    from fo_attitude_controller.parameters import PARAMETERS
    from quad_sim.tuning.optimizers import ALGORITHMS, hyperparameters

    path = Path(path) if path is not None else tuning_config_path()
    source = str(path)
    data = load_yaml_file(path)
    top = _Section(source, '', data if data is not None else {}, ('tuning',))
    t = top.child('tuning', ('experiment', 'penalties', 'search', 'algorithms', 'bounds',
                             'flight'))
    experiment = _experiment(t.child('experiment', (
        'payload_kg', 'duration_s', 'step_deg', 'step_axes', 'moment_n_m', 'moment_weight',
        'moment_requirement', 'rotor_lags_s', 'position_step', 'conditions')), vehicle)
    penalties = _penalties(t.child('penalties', (
        'max_angle_error_deg', 'max_rate_rad_s', 'diverged', 'rotor_saturation_per_s',
        'torque_limit_per_s', 'moment_band_per_rad_s', 'chatter_per_n_m')))
    search = t.child('search', ('budget', 'runs', 'order_resolution'))
    order_resolution = search.number('order_resolution', 0.0, 0.1, 0.0)
    algos = t.child('algorithms', tuple(ALGORITHMS), {})
    algorithm_params = {}
    for name in ALGORITHMS:
        params = algos.data.get(name, {}) or {}
        if not isinstance(params, Mapping) or not all(isinstance(k, str) for k in params):
            raise ConfigError(source, algos.sub(name), f'must map parameter names to values, '
                              f'got {params!r}')
        known_params = hyperparameters(name)
        for key in params:
            if key not in known_params:
                raise ConfigError(source, f'{algos.sub(name)}.{key}',
                                  f'unknown parameter of {name} (known: '
                                  f'{", ".join(known_params)})')
        algorithm_params[name] = dict(params)
    bounds = t.child('bounds', CONTROLLERS)
    known = {spec.name for spec in PARAMETERS}
    spaces = {c: _space(source, bounds.sub(c), c, bounds.data[c], known, order_resolution)
              for c in CONTROLLERS if bounds.has(c)}
    if not spaces:
        raise ConfigError(source, bounds.key, f'give bounds for {" and/or ".join(CONTROLLERS)}')
    flight = _flight(t.child('flight', (
        'conditions', 'noise_seeds', 'ideal_weight', 'settle_s', 'flights', 'penalties',
        'bounds'))) if t.has('flight') else None
    return TuningConfig(source, experiment, penalties, search.integer('budget', 1),
                        search.integer('runs', 1), algorithm_params, spaces, flight)
