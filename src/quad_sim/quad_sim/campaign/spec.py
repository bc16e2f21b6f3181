"""A campaign specification: what is flown, by whom, and how each world is sampled. Pure.

A spec file (``config/campaigns/<name>.yaml``) holds one mapping, ``campaign``:

``scenario``
    The scenario every world starts from (a name of ``config/scenarios/``).
``controllers``
    The controller sets that fly every sampled world (the paired design):
    ``fo_ib``, ``pid`` or a combination of the ablation
    (:data:`quad_sim.analysis.ablation.COMBINATIONS`).
``conditions``
    The base flight conditions (``ideal``, ``realistic`` or a file); the
    sampled ``sensors.*``, ``actuators.*`` and ``plant.*`` values replace
    theirs.
``flights``, ``seed``, ``chunk_flights``
    How many worlds, the campaign seed (world i's draws depend on
    (seed, i) only) and how many worlds one task flies.
``gains``
    Optional ``<set>: <parameter file>`` (a path relative to the spec's
    directory): that set flies the file's gains, as the ablation's
    ``--gains`` does, instead of its parts' ``config/`` files (e.g. the
    ablation combinations' own tuned gains). The file's text travels with
    every task, so the workers need not have it.
``worlds_of``
    Optional: another campaign's name; its ``scenario``, ``conditions``,
    ``seed``, ``duration_s``, ``settle_s``, ``limits`` and ``sample`` (which
    this file may then not give), so that world i is the same world in
    both (e.g. other controller sets over the same worlds).
``duration_s``, ``settle_s``, ``limits``
    The flight length (default: the scenario's), when the take-off is
    over for the path, mass and failure figures, and the failure limits.
``sample``
    ``<quantity>: <distribution>`` per sampled quantity
    (:func:`quantities` lists them), each distribution one of
    ``{uniform: [low, high]}``, ``{normal: {mean, std, min, max}}``
    (clipped to [min, max]), ``{lognormal: {median, sigma, min, max}}``
    (clipped), ``{choice: [v1, v2, ...]}`` (equally likely). An integer
    quantity takes ``uniform`` (integers, both ends included) or ``choice``.

:func:`load_campaign` validates everything before anything flies and raises
:class:`~quad_common.config.ConfigError` naming the file and the key.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Mapping, Optional

import numpy as np

from quad_common.config import ConfigError, VehicleParams, config_dir, load_yaml_file
from quad_common.param_spec import field_specs, from_mapping, positive

from quad_sim.analysis.ablation import BY_NAME
from quad_sim.conditions import Conditions, load_conditions
from quad_sim.scenario import MappingReader, available_scenarios, load_scenario

DISTRIBUTIONS = ('uniform', 'normal', 'lognormal', 'choice')


@dataclass(frozen=True)
class Quantity:
    """A sampled quantity: its name, unit, meaning and the values it may take."""

    name: str
    unit: str
    doc: str
    low: float
    high: float
    integer: bool = False


@dataclass(frozen=True)
class Distribution:
    """One quantity's distribution (see the module docstring)."""

    kind: str
    values: tuple[float, ...] = ()      # uniform: (low, high); choice: the values
    centre: float = 0.0                 # normal: mean; lognormal: median
    spread: float = 0.0                 # normal: std; lognormal: sigma (of ln)
    low: float = -math.inf              # normal, lognormal: clipped to [low, high]
    high: float = math.inf
    integer: bool = False               # the quantity is a count

    def draw(self, rng: np.random.Generator) -> float:
        """One value from ``rng``: exactly one call on it, whatever the kind."""
        if self.kind == 'uniform':
            if self.integer:
                return float(rng.integers(int(self.values[0]), int(self.values[1]) + 1))
            return float(rng.uniform(self.values[0], self.values[1]))
        if self.kind == 'choice':
            return float(self.values[int(rng.integers(len(self.values)))])
        if self.kind == 'normal':
            value = rng.normal(self.centre, self.spread)
        else:
            value = self.centre * math.exp(rng.normal(0.0, self.spread))
        return float(min(max(value, self.low), self.high))


@dataclass(frozen=True)
class Limits:
    """When a flight counts as failed (checked after ``settle_s``), and the thresholds."""

    max_error_m: float = positive(2.0, 'm', 'flight-box exit: the true position error '
                                  '|p - r| beyond this')
    ground_clearance_m: float = positive(0.05, 'm', 'ground strike: at or below this height '
                                         'while the reference is above twice it')
    deviation_threshold_m: float = positive(0.01, 'm', 'the threshold of P(mass-change '
                                            'deviation > threshold) (the paper\'s airdrop '
                                            'claim: < 0.01 m)')
    mass_tolerance_ratio: float = positive(0.05, '1', 'm-hat has settled after a drop once '
                                           'within this fraction of the true mass',
                                           max_value=1.0)


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign (see the module docstring)."""

    name: str
    source: str
    description: str
    scenario: str
    controllers: tuple[str, ...]
    conditions: str
    flights: int
    seed: int
    chunk_flights: int
    duration_s: float
    settle_s: float
    limits: Limits
    sample: tuple[tuple[str, Distribution], ...]
    #: (set, the file as named in the spec, its text) per set with its own gains.
    gains: tuple[tuple[str, str, str], ...] = ()

    def gains_text(self, controller: str) -> Optional[str]:
        """The text of ``controller``'s own gains file, or None (its config/ files)."""
        return next((text for name, _, text in self.gains if name == controller), None)

    def with_run_options(self, flights: Optional[int] = None, seed: Optional[int] = None,
                         chunk_flights: Optional[int] = None) -> 'CampaignSpec':
        """The spec with ``--flights`` / ``--seed`` / ``--chunk-flights`` (None: the spec's)."""
        from dataclasses import replace
        return replace(self, flights=flights or self.flights,
                       seed=self.seed if seed is None else seed,
                       chunk_flights=chunk_flights or self.chunk_flights)


def quantities(vehicle: VehicleParams) -> dict[str, Quantity]:
    """Every quantity a campaign can sample, by name."""
    payload = vehicle.max_payload_kg
    out = [
        Quantity('takeoff_mass_kg', 'kg', 'take-off mass (the payload is what the airframe '
                 'does not weigh)', vehicle.airframe_mass_kg, vehicle.max_takeoff_mass_kg),
        Quantity('drops.count', '1', 'releases (the programme replaces the scenario\'s; '
                 'releases beyond the payload on board are cut)', 0, 100, integer=True),
        Quantity('drops.mass_kg', 'kg', 'mass of each release', 1e-3, payload),
        Quantity('drops.first_s', 's', 'time of the first release', 0.0, 3600.0),
        Quantity('drops.every_s', 's', 'time between releases', 0.01, 3600.0),
        Quantity('flow.scale', '1', 'factor on the scenario\'s release rate profile',
                 0.0, 10.0),
        Quantity('disturbance.scale', '1', 'factor on the scenario\'s force events',
                 0.0, 10.0),
        Quantity('disturbance.delay_s', 's', 'the scenario\'s force events this much later',
                 0.0, 600.0),
        Quantity('sensors.noise_scale', '1', 'factor on every white-noise and bias-walk '
                 'sigma of the conditions\' sensor model', 0.0, 100.0),
        Quantity('plant.inertia_factor', '1', 'true / nominal Ix, Iy and Iz together',
                 1e-3, 10.0),
    ]
    # Every number of the conditions but the noise seed (derived per flight).
    for spec in field_specs(Conditions()):
        if spec.name == 'sensors.seed' or isinstance(spec.default, (bool, str)):
            continue
        low = -math.inf if spec.min_value is None else spec.min_value
        high = math.inf if spec.max_value is None else spec.max_value
        out.append(Quantity(spec.name, '', spec.description, low, high,
                            integer=isinstance(spec.default, int)))
    return {q.name: q for q in out}


def campaign_path(name: str) -> Path:
    """``config/campaigns/<name>.yaml``, or ``name`` itself if it is a file path."""
    text = str(name)
    if text.endswith(('.yaml', '.yml')) or '/' in text:
        return Path(text)
    return config_dir() / 'campaigns' / f'{text}.yaml'


def _distribution(r: MappingReader, name: str, quantity: Quantity) -> Distribution:
    """Parse and check one ``sample`` entry against the quantity's range."""
    d = r.child(name)
    kinds = [k for k in d.data if k in DISTRIBUTIONS]
    if len(d.data) != 1 or len(kinds) != 1:
        raise ConfigError(d.source, d.path, f'must be one of {{{", ".join(DISTRIBUTIONS)}: ...}},'
                          f' got {d.data!r}')
    kind = kinds[0]
    key = d.key(kind)

    def within(value: float, what: str) -> float:
        if not quantity.low <= value <= quantity.high:
            raise ConfigError(d.source, key, f'{what} {value:g} is outside {name}\'s range '
                              f'[{quantity.low:g}, {quantity.high:g}]')
        if quantity.integer and value != int(value):
            raise ConfigError(d.source, key, f'{what} {value:g}: {name} is an integer')
        return float(value)

    if kind in ('uniform', 'choice'):
        values = [within(_finite(d, k, v), 'value') for k, v in d.elements(kind)]
        if kind == 'uniform' and (len(values) != 2 or values[1] < values[0]):
            raise ConfigError(d.source, key, f'must be [low, high] with low <= high, got '
                              f'{d.raw(kind)!r}')
        if kind == 'choice' and not values:
            raise ConfigError(d.source, key, 'needs at least one value')
        return Distribution(kind, tuple(values), integer=quantity.integer)
    if quantity.integer:
        raise ConfigError(d.source, key, f'{name} is an integer: use uniform or choice')
    p = d.child(kind)
    centre_key = 'mean' if kind == 'normal' else 'median'
    spread_key = 'std' if kind == 'normal' else 'sigma'
    p.check_keys({centre_key, spread_key, 'min', 'max'})
    centre = p.number(centre_key, minimum=None if kind == 'normal' else 1e-300)
    spread = p.number(spread_key, minimum=0.0)
    # The quantity's range is the default clip; an unbounded side must be given (...).
    low = within(p.number('min', quantity.low if math.isfinite(quantity.low) else ...),
                 'min')
    high = within(p.number('max', quantity.high if math.isfinite(quantity.high) else ...),
                  'max')
    if high < low:
        raise ConfigError(p.source, p.key('max'), f'must be >= min ({low:g}), got {high:g}')
    return Distribution(kind, (), centre, spread, low, high)


def _finite(d: MappingReader, key: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value):
        raise ConfigError(d.source, key, f'must be a finite number, got {value!r}')
    return float(value)


SPEC_KEYS = {'description', 'scenario', 'controllers', 'conditions', 'flights', 'seed',
             'chunk_flights', 'duration_s', 'settle_s', 'limits', 'sample', 'gains'}


def _gains(r: MappingReader, path: Path, controllers, vehicle: VehicleParams
           ) -> tuple[tuple[str, str, str], ...]:
    """``gains``: each file read and built as the ablation builds it (a bad one is refused)."""
    if not r.has('gains'):
        return ()
    from quad_common.config import load_schedule
    from quad_sim.analysis.ablation import overrides_of
    from quad_sim.engine.offline import build_controller_set
    g = r.child('gains')
    out = []
    for name, given in g.data.items():
        key = g.key(str(name))
        if name not in controllers:
            raise ConfigError(r.source, key, f'{name!r} is not one of the controllers '
                              f'({", ".join(controllers)})')
        file = (path.parent / str(given)).resolve()
        if not file.is_file():
            raise ConfigError(r.source, key, f'no such parameter file {file}')
        combination = BY_NAME[name]
        try:
            build_controller_set(combination.base_set, vehicle, load_schedule(), file,
                                 combination.estimator,
                                 overrides=overrides_of(combination, None, attitude_gains=False))
        except ConfigError as exc:
            raise ConfigError(r.source, key, str(exc)) from exc
        out.append((str(name), str(given), file.read_text(encoding='utf-8')))
    return tuple(out)


#: What a world is made of: the keys ``worlds_of`` takes from the other campaign.
WORLD_KEYS = ('scenario', 'conditions', 'seed', 'duration_s', 'settle_s', 'limits', 'sample')


def _with_worlds_of(r: MappingReader, vehicle: VehicleParams) -> MappingReader:
    """``worlds_of: NAME``: the world keys of campaign NAME (validated), the rest this
    file's: the same seed and sampling give world i the same draws in both."""
    other = str(r.raw('worlds_of'))
    given = [key for key in WORLD_KEYS if r.has(key)]
    if given:
        raise ConfigError(r.source, r.key(given[0]), f'comes from worlds_of {other!r}; '
                          'give it there or drop worlds_of')
    try:
        load_campaign(other, vehicle)
    except ConfigError as exc:
        raise ConfigError(r.source, r.key('worlds_of'), str(exc)) from exc
    theirs = load_yaml_file(campaign_path(other))['campaign']
    if 'worlds_of' in theirs:
        raise ConfigError(r.source, r.key('worlds_of'), f'{other!r} takes its worlds from '
                          f'{theirs["worlds_of"]!r}: name that one')
    merged = {**{key: theirs[key] for key in WORLD_KEYS if key in theirs},
              **{key: value for key, value in r.data.items() if key != 'worlds_of'}}
    return MappingReader(r.source, merged, r.path)


def load_campaign(name: str | Path, vehicle: VehicleParams) -> CampaignSpec:
    """Read and validate a campaign spec (a name of ``config/campaigns/`` or a path).

    Raises
    ------
    ConfigError
        Naming the file and the key: an unknown key, scenario, controller
        set, conditions or quantity, a distribution outside the quantity's
        range, a bad number.
    """
    path = campaign_path(str(name))
    if not path.exists():
        shipped = sorted(p.stem for p in (config_dir() / 'campaigns').glob('*.yaml'))
        raise ConfigError(str(path), '', f'no such campaign (shipped: {", ".join(shipped)})')
    source = str(path)
    top = MappingReader(source, load_yaml_file(path), '')
    top.check_keys({'campaign'})
    r = top.child('campaign')
    r.check_keys(SPEC_KEYS | {'worlds_of'})
    if r.has('worlds_of'):
        r = _with_worlds_of(r, vehicle)
    scenario = str(r.raw('scenario'))
    if scenario not in available_scenarios():
        raise ConfigError(source, r.key('scenario'), f'no such scenario {scenario!r} '
                          f'(available: {", ".join(available_scenarios())})')
    loaded = load_scenario(scenario, vehicle)
    controllers = r.raw('controllers')
    if not isinstance(controllers, list) or not controllers or \
            len(set(map(str, controllers))) != len(controllers):
        raise ConfigError(source, r.key('controllers'), f'must be a list of distinct '
                          f'controller sets, got {controllers!r}')
    for k, c in enumerate(controllers):
        if c not in BY_NAME:
            raise ConfigError(source, f'{r.key("controllers")}[{k}]', f'unknown set {c!r} '
                              f'(known: {", ".join(BY_NAME)})')
    conditions = str(r.raw('conditions', 'ideal'))
    try:
        load_conditions(conditions)
    except ConfigError as exc:
        raise ConfigError(source, r.key('conditions'), str(exc)) from exc
    settle_s = r.number('settle_s', 5.0, minimum=0.0)
    duration_s = r.number('duration_s', loaded.duration_s, minimum=0.01, maximum=3600.0)
    if settle_s >= duration_s:
        raise ConfigError(source, r.key('settle_s'), f'must be below the duration '
                          f'({duration_s:g} s), got {settle_s:g}')
    limits = Limits()
    if r.has('limits'):
        try:
            limits = from_mapping(Limits, r.raw('limits'), source)
        except ConfigError as exc:       # named from the file's top
            raise ConfigError(source, f'{r.key("limits")}.{exc.key}'.rstrip('.'),
                              exc.problem) from exc
    catalogue = quantities(vehicle)
    sample = []
    if r.has('sample'):
        sr = r.child('sample')
        for key in sr.data:
            if key not in catalogue:
                raise ConfigError(source, sr.key(key), f'unknown quantity (known: '
                                  f'{", ".join(catalogue)})')
            sample.append((key, _distribution(sr, key, catalogue[key])))
    return CampaignSpec(
        name=path.stem, source=source, description=str(r.raw('description', '')),
        scenario=scenario, controllers=tuple(controllers), conditions=conditions,
        flights=r.integer('flights', 100, minimum=1), seed=r.integer('seed', 1),
        chunk_flights=r.integer('chunk_flights', 8, minimum=1),
        duration_s=duration_s, settle_s=settle_s, limits=limits,
        sample=tuple(sorted(sample)), gains=_gains(r, path, controllers, vehicle))


def spec_summary(spec: CampaignSpec) -> Mapping[str, Any]:
    """The spec as plain data (written beside the results)."""
    source = Path(spec.source).resolve()
    if source.is_relative_to(config_dir().resolve()):       # as a clone names it
        source = Path('config') / source.relative_to(config_dir().resolve())
    return {
        'name': spec.name, 'source': str(source), 'description': spec.description,
        'scenario': spec.scenario, 'controllers': list(spec.controllers),
        'conditions': spec.conditions, 'flights': spec.flights, 'seed': spec.seed,
        'chunk_flights': spec.chunk_flights, 'duration_s': spec.duration_s,
        'settle_s': spec.settle_s,
        'limits': {f.name: getattr(spec.limits, f.name) for f in fields(Limits)},
        'sample': {name: {d.kind: list(d.values) if d.kind in ('uniform', 'choice') else
                          {'centre': d.centre, 'spread': d.spread, 'min': d.low,
                           'max': d.high}} for name, d in spec.sample},
        'gains': {name: {'file': given, 'sha256': hashlib.sha256(text.encode()).hexdigest()}
                  for name, given, text in spec.gains}}
