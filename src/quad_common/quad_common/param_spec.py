"""Node parameters as data, shared by the ROS nodes and the offline engine. Pure.

A package lists its node's parameters once as :class:`ParamSpec` entries
(name, default, description with unit, range or choices). The node declares
exactly those (``quad_common.params.declare_specs``); the offline engine
resolves the same entries against the same ROS 2 parameter file
(:func:`load_node_parameters` + :func:`resolve`). Both go through
:func:`check_value`, so a value the node would refuse is refused offline
too, with the same message.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Mapping, Optional

from quad_common.config import ConfigError, load_yaml_file


@dataclass(frozen=True)
class ParamSpec:
    """One node parameter.

    Attributes
    ----------
    name : str
        Dotted parameter name (``fopid.roll_angle.kp``).
    default : bool, int, float, str or list
        Default value; its type is the parameter's type (an int given for a
        float parameter is accepted and converted).
    description : str
        What it is, with its unit.
    min_value, max_value : float or None
        Inclusive range for numbers.
    choices : tuple of str or None
        Allowed values for strings.
    """

    name: str
    default: Any
    description: str
    min_value: Optional[float] = None
    max_value: Optional[float] = None
    choices: Optional[tuple[str, ...]] = None


def check_value(spec: ParamSpec, value: Any, source: str) -> Any:
    """Return ``value`` converted to the spec's type, or raise ConfigError."""
    default = spec.default
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ConfigError(source, spec.name, f'is {value!r}; must be true or false')
        return value
    if isinstance(default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(source, spec.name, f'is {value!r}; must be a number')
        value = float(value)
        if math.isnan(value):
            raise ConfigError(source, spec.name, 'is NaN; must be a number')
    elif isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(source, spec.name, f'is {value!r}; must be an integer')
    elif isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(source, spec.name, f'is {value!r}; must be a string')
    elif isinstance(default, (list, tuple)):
        if not isinstance(value, (list, tuple)):
            raise ConfigError(source, spec.name, f'is {value!r}; must be a list')
        value = list(value)
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        if spec.min_value is not None and value < spec.min_value or \
                spec.max_value is not None and value > spec.max_value:
            raise ConfigError(source, spec.name,
                              f'is {value!r}; must be in [{spec.min_value}, {spec.max_value}]')
    if spec.choices and value not in spec.choices:
        raise ConfigError(source, spec.name,
                          f'is {value!r}; must be one of {", ".join(spec.choices)}')
    return value


def resolve(specs: Iterable[ParamSpec], overrides: Mapping[str, Any],
            source: str, ignore: Iterable[str] = ()) -> dict[str, Any]:
    """Defaults of ``specs`` updated with ``overrides``, each checked.

    Unknown override names raise ConfigError (a misspelt key must not fly
    with a default); names in ``ignore`` (parameters the engine does not
    model, e.g. ``use_sim_time``) are skipped.
    """
    specs = {spec.name: spec for spec in specs}
    ignore = set(ignore)
    for name in overrides:
        if name not in specs and name not in ignore:
            raise ConfigError(source, name, 'unknown parameter (misspelt, or for another node?)')
    return {name: check_value(spec, overrides.get(name, spec.default), source)
            for name, spec in specs.items()}


def flatten(mapping: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """{'a': {'b': 1}} -> {'a.b': 1}: nested parameter keys as rcl names them."""
    flat = {}
    for key, value in mapping.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def section(values: Mapping[str, Any], prefix: str) -> dict[str, Any]:
    """The ``prefix.*`` entries of flat values, unprefixed: ``fopid.roll.kp`` -> ``roll.kp``."""
    return {name[len(prefix) + 1:]: value for name, value in values.items()
            if name.startswith(prefix + '.')}


def load_node_parameters(path: Path | str, node_fqn: str) -> dict[str, Any]:
    """The ``ros__parameters`` of one node in a ROS 2 parameter file, flattened.

    Nested keys become dotted names, as rcl does. A section for ``node_fqn``
    (e.g. ``/quad/attitude_controller``) is merged over a ``/**`` section.
    """
    data = load_yaml_file(path)
    if not isinstance(data, Mapping):
        raise ConfigError(str(path), '', 'a parameter file must map node names to sections')
    merged: dict[str, Any] = {}
    for key in ('/**', node_fqn, node_fqn.lstrip('/')):
        if key in data:
            section = data[key]
            if not isinstance(section, Mapping) or 'ros__parameters' not in section or \
                    not isinstance(section['ros__parameters'], Mapping):
                raise ConfigError(str(path), key, 'must hold a ros__parameters mapping')
            merged.update(flatten(section['ros__parameters']))
    return merged
