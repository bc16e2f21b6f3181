"""Sampled worlds: one campaign flight's scenario and conditions from (seed, index). Pure.

World ``i`` of a campaign draws from ``numpy.random.default_rng([seed, i])``:
first the sensor-noise seed, then one value per sampled quantity in the
order of their names. Nothing else feeds it, so a world is the same whatever
chunk, worker or order flies it, and every controller set of the spec flies
the same world (the paired design).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Mapping

import numpy as np

from quad_common.config import VehicleParams
from quad_common.param_spec import from_mapping

from quad_sim.conditions import Conditions, SensorConditions
from quad_sim.plant.payload import FlowProfile
from quad_sim.scenario import DropEvent, FlowEvent, ForceEvent, Program, Scenario, varied

from quad_sim.campaign.spec import CampaignSpec

#: The noise seed's range (``sensors.seed``).
_SEED_LIMIT = 2 ** 31 - 1
#: A release smaller than this is not made (what is left of the payload), kg.
_MIN_RELEASE_KG = 1e-3
#: Defaults of a drop programme for quantities a spec samples some of but not all,
#: when the scenario has fewer than two drops to take them from.
_DEFAULT_DROP = {'first_s': 10.0, 'every_s': 10.0, 'mass_kg': 2.5, 'count': 6}


@dataclass(frozen=True)
class World:
    """One sampled flight: what was drawn, and the scenario and conditions it makes."""

    index: int
    values: Mapping[str, float]      # quantity -> value, with 'noise_seed'
    scenario: Scenario
    conditions: Conditions
    released_kg: float               # what the programme releases (within the payload), kg


def sample_values(spec: CampaignSpec, index: int) -> dict[str, float]:
    """World ``index``'s draws: ``noise_seed`` then each quantity, by name."""
    rng = np.random.default_rng([spec.seed, index])
    values = {'noise_seed': float(rng.integers(_SEED_LIMIT))}
    for name, distribution in spec.sample:
        values[name] = distribution.draw(rng)
    return values


def sample_world(spec: CampaignSpec, index: int, scenario: Scenario, conditions: Conditions,
                 vehicle: VehicleParams) -> World:
    """World ``index`` of ``spec``, built on the spec's loaded scenario and conditions."""
    values = sample_values(spec, index)
    flown, released = _scenario(scenario, values, vehicle)
    return World(index, values, flown, _conditions(conditions, values, spec), released)


#: Quantities of :func:`~.spec.quantities` that stand for several conditions fields.
_DERIVED = ('sensors.noise_scale', 'plant.inertia_factor')


def _conditions(base: Conditions, values: Mapping[str, float], spec: CampaignSpec
                ) -> Conditions:
    """``base`` with the world's noise seed and sampled conditions values."""
    integer = {name for name, distribution in spec.sample if distribution.integer}
    given: dict[str, float] = {'sensors.seed': int(values['noise_seed'])}
    for name, value in values.items():
        if name.split('.', 1)[0] in ('sensors', 'actuators', 'plant') and name not in _DERIVED:
            given[name] = int(value) if name in integer else value
    if 'plant.inertia_factor' in values:
        for axis in 'xyz':
            given.setdefault(f'plant.inertia_{axis}_factor', values['plant.inertia_factor'])
    if 'sensors.noise_scale' in values:
        scale = values['sensors.noise_scale']
        for f in fields(SensorConditions):
            if '_noise_' in f.name or '_walk_' in f.name:
                given.setdefault(f'sensors.{f.name}', getattr(base.sensors, f.name) * scale)
    return from_mapping(Conditions, given, f'{spec.source} (sampled)', base=base)


def _scenario(base: Scenario, values: Mapping[str, float], vehicle: VehicleParams
              ) -> tuple[Scenario, float]:
    payload = base.initial_payload_kg
    if 'takeoff_mass_kg' in values:
        payload = min(max(values['takeoff_mass_kg'] - vehicle.airframe_mass_kg, 0.0),
                      vehicle.max_payload_kg)
    program = base.program
    drops = program.drops
    if any(name.startswith('drops.') for name in values):
        drops = _drop_programme(base.program.drops, values)
    drops, released = _within_payload(drops, payload)
    flows = program.flows
    if 'flow.scale' in values:
        scale = values['flow.scale']
        flows = tuple(FlowEvent(f.t_s, tuple((t, rate * scale) for t, rate in f.points_kg_s))
                      for f in flows)
    if flows:
        released = min(payload, sum(_flow_release_kg(f) for f in flows))
    forces = program.forces
    if 'disturbance.scale' in values or 'disturbance.delay_s' in values:
        scale, delay = values.get('disturbance.scale', 1.0), values.get('disturbance.delay_s',
                                                                          0.0)
        forces = tuple(ForceEvent(f.t_s + delay, tuple(scale * c for c in f.force_n))
                       for f in forces)
    return varied(base, vehicle, payload, Program(program.setpoints, drops, flows, forces)), \
        released


def _drop_programme(drops, values: Mapping[str, float]) -> tuple[DropEvent, ...]:
    """Evenly spaced equal releases; what is not sampled comes from the scenario's."""
    known = dict(_DEFAULT_DROP)
    if drops:
        known.update(first_s=drops[0].t_s, mass_kg=drops[0].mass_kg, count=len(drops))
    if len(drops) > 1:
        known['every_s'] = drops[1].t_s - drops[0].t_s
    given = {**known, **{name.split('.', 1)[1]: v for name, v in values.items()
                         if name.startswith('drops.')}}
    return tuple(DropEvent(given['first_s'] + k * given['every_s'], given['mass_kg'])
                 for k in range(int(given['count'])))


def _within_payload(drops, payload_kg: float) -> tuple[tuple[DropEvent, ...], float]:
    """The releases the payload allows: the last one cut to what is left, kg."""
    out, left = [], payload_kg
    for drop in drops:
        mass = min(drop.mass_kg, left)
        if mass < _MIN_RELEASE_KG:
            break
        out.append(DropEvent(drop.t_s, mass))
        left -= mass
    return tuple(out), payload_kg - left


def _flow_release_kg(flow: FlowEvent) -> float:
    """What a profile releases in all, kg (exact; inf if its rate is held above 0)."""
    profile = FlowProfile(flow.t_s, flow.points_kg_s)
    span = profile.active_span()
    if span is None:
        return 0.0
    return math.inf if math.isinf(span[1]) else profile.released_kg(0.0, span[1])
