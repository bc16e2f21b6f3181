"""ROS parameter declaration shared by the nodes.

Each package lists its node's parameters once as
:class:`~quad_common.param_spec.ParamSpec` entries; :func:`declare_specs`
declares them with a descriptor (description with unit, range where one
exists) and checks the values exactly as the offline engine does. After
declaring, a node calls :func:`reject_unknown_overrides` so that a misspelt
key in a parameter file fails at start-up instead of being silently ignored.
"""

from __future__ import annotations

import math
from typing import Any, Callable

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node

from quad_common.config import ConfigError


def _ros_value(value: Any) -> Any:
    if isinstance(value, tuple):
        return list(value)
    return value


def descriptor(default: Any, description: str, min_value: float | int | None = None,
               max_value: float | int | None = None,
               choices: tuple[str, ...] | None = None) -> ParameterDescriptor:
    """The ROS descriptor of a parameter: description, range, allowed values.

    A one-sided bound gets an infinite (float) or int64 (integer) other end,
    so that ``ros2 param describe`` and ``--help`` show every range and
    ``ros2 param set`` refuses what the node would. Float parameters are
    dynamically typed: a file that writes ``kp: 14`` for a float gain is
    accepted and converted by the caller instead of crashing the node.
    """
    result = ParameterDescriptor(description=description,
                                 dynamic_typing=isinstance(default, float))
    if choices:
        result.additional_constraints = f'one of: {", ".join(choices)}'
    if min_value is None and max_value is None:
        return result
    if isinstance(default, float):
        result.floating_point_range = [FloatingPointRange(
            from_value=-math.inf if min_value is None else float(min_value),
            to_value=math.inf if max_value is None else float(max_value), step=0.0)]
    elif isinstance(default, int) and not isinstance(default, bool):
        result.integer_range = [IntegerRange(
            from_value=_INT64_MIN if min_value is None else int(min_value),
            to_value=_INT64_MAX if max_value is None else int(max_value), step=0)]
    return result


_INT64_MIN, _INT64_MAX = -2 ** 63, 2 ** 63 - 1


def _declare(node: Node, name: str, default: Any, ros_descriptor: ParameterDescriptor,
             explain: Callable[[Any], None]) -> Any:
    """Declare; a value rclpy refuses is explained by ``explain(value)`` (which raises)."""
    try:
        return node.declare_parameter(name, _ros_value(default), ros_descriptor).value
    except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
        # rclpy's range message is terse: say it the way the rest of the checks do.
        override = getattr(node, '_parameter_overrides', {}).get(name)
        if override is not None:
            explain(override.value)
        raise ConfigError(f'node {node.get_name()}', name, str(exc)) from exc


def declare(node: Node, name: str, default: Any, description: str,
            min_value: float | int | None = None, max_value: float | int | None = None,
            choices: tuple[str, ...] | None = None) -> Any:
    """Declare one parameter with a descriptor (:func:`descriptor`); return its checked value.

    The same as one :class:`~quad_common.param_spec.ParamSpec` given to
    :func:`declare_specs`: one check, one error type, for every parameter.
    """
    from quad_common.param_spec import ParamSpec
    spec = ParamSpec(name, default, description, min_value, max_value, choices)
    return declare_specs(node, (spec,))[name]


def reject_unknown_overrides(node: Node) -> None:
    """Raise ConfigError if a parameter file set a parameter the node does not have.

    rclpy silently ignores overrides for undeclared parameters, which turns a
    typo such as ``roll.angle.kpp`` into a flight with default gains.
    """
    # rclpy keeps the overrides from --params-file / -p in this attribute.
    overrides = getattr(node, '_parameter_overrides', {})
    unknown = sorted(name for name in overrides
                     if not node.has_parameter(name) and name != 'use_sim_time')
    if unknown:
        raise ConfigError(f'parameters of node {node.get_name()}', unknown[0],
                          'unknown parameter (misspelt, or for another node?)')


def declare_specs(node: Node, specs) -> dict[str, Any]:
    """Declare every :class:`~quad_common.param_spec.ParamSpec`; return checked values.

    Values go through the same :func:`~quad_common.param_spec.check_value` as
    the offline engine's, so both accept and refuse the same files; the
    descriptors carry the specs' ranges (:func:`descriptor`).
    """
    from quad_common.param_spec import check_value
    source = f'parameters of node {node.get_name()}'
    values = {}
    for spec in specs:
        def check(value, spec=spec):
            return check_value(spec, value, source)
        value = _declare(node, spec.name, spec.default,
                         descriptor(spec.default, spec.description, spec.min_value,
                                    spec.max_value, spec.choices), check)
        values[spec.name] = check(value)
    return values
