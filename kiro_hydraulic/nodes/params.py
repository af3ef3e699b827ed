"""ROS parameters of every node, declared from the one schema (:mod:`kiro_hydraulic.config`).

Order: ``scenario.name`` first (its value picks the scenario file), then every other schema entry
with its default from ``config/kiro.yaml`` + that scenario file, so ``--params-file`` and
``-p name:=value`` override as usual. Descriptors carry the schema's description and range text;
a ``FloatingPointRange``/``IntegerRange`` is attached only where both bounds are finite. The final
values go through :func:`kiro_hydraulic.config.validate`, which raises :class:`ConfigError` naming
the parameter and the allowed range; unknown ``-p`` names are refused the same way.
"""

from __future__ import annotations

import math

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException, ParameterException
from rclpy.parameter import Parameter

from kiro_hydraulic.config import (
    BY_NAME,
    SCHEMA,
    Config,
    ConfigError,
    check_value,
    live_names,
    load_config,
    read_only_reason,
    validate,
)

# parameters rclpy itself declares or reads; not part of the schema
ROS_OWN = ("use_sim_time", "start_type_description_service", "start_parameter_event_publisher")
_TYPES = {float: ParameterType.PARAMETER_DOUBLE, int: ParameterType.PARAMETER_INTEGER,
          bool: ParameterType.PARAMETER_BOOL, str: ParameterType.PARAMETER_STRING}
_ARRAY_TYPES = {float: ParameterType.PARAMETER_DOUBLE_ARRAY, int: ParameterType.PARAMETER_INTEGER_ARRAY,
                bool: ParameterType.PARAMETER_BOOL_ARRAY, str: ParameterType.PARAMETER_STRING_ARRAY}


def descriptor(p, node: str = "") -> ParameterDescriptor:
    """ParameterDescriptor of one schema entry on ``node``: live (``ros2 param set`` applies it at the next
    period boundary) or read-only, and then the description says why (config.read_only_reason)."""
    length = "" if p.length is None else f", array of {p.length}"
    live = p.name in live_names(node)
    how = ("live: ros2 param set applies it at the next period boundary" if live
           else f"read-only: {read_only_reason(p.name, node)}")
    d = ParameterDescriptor(name=p.name, type=(_TYPES if p.length is None else _ARRAY_TYPES)[p.kind],
                            description=f"{p.description} (allowed {p.range_text()}{length}; {how})",
                            additional_constraints=f"allowed {p.range_text()}", read_only=not live)
    if p.kind in (int, float) and math.isfinite(p.lo) and math.isfinite(p.hi):
        if p.kind is float:
            d.floating_point_range = [FloatingPointRange(from_value=float(p.lo), to_value=float(p.hi), step=0.0)]
        else:
            d.integer_range = [IntegerRange(from_value=int(p.lo), to_value=int(p.hi), step=0)]
    return d


def _coerce_overrides(node) -> None:
    """``-p x:=2`` for a float parameter arrives as an integer: make it a double (same for arrays)."""
    ov = node._parameter_overrides
    for name, param in list(ov.items()):
        p = BY_NAME.get(name)
        if p is None or p.kind is not float:
            continue
        v = param.value
        if isinstance(v, int) and not isinstance(v, bool):
            ov[name] = Parameter(name, value=float(v))
        elif isinstance(v, list | tuple) and v and all(isinstance(x, int) and not isinstance(x, bool) for x in v):
            ov[name] = Parameter(name, value=[float(x) for x in v])


def _declare(node, p, default) -> None:
    value = list(default) if isinstance(default, tuple) else default
    try:
        node.declare_parameter(p.name, value, descriptor(p, node.get_name()))
    except (InvalidParameterValueException, InvalidParameterTypeException, ParameterException) as err:
        raw = node._parameter_overrides.get(p.name)
        if raw is not None:
            check_value(p, raw.value)  # raises the schema's message when the value is the problem
        raise ConfigError(f"parameter '{p.name}': {err}") from None


def declare_config(node) -> Config:
    """Declare every schema parameter on ``node``; return the validated :class:`Config`."""
    _coerce_overrides(node)
    unknown = [n for n in node._parameter_overrides
               if n not in BY_NAME and n not in ROS_OWN and not n.startswith("qos_overrides.")]
    scen = BY_NAME["scenario.name"]
    _declare(node, scen, "step_wall")
    name = node.get_parameter(scen.name).value
    check_value(scen, name)
    defaults = load_config(name)
    for p in SCHEMA:
        if p.name != scen.name:
            _declare(node, p, defaults[p.name])
    values = {p.name: _value(node.get_parameter(p.name).value) for p in SCHEMA}
    for n in unknown:
        values[n] = node._parameter_overrides[n].value
    return validate(values, [f"ROS parameters of {node.get_name()}"])


def _value(v):
    return list(v) if hasattr(v, "tolist") or isinstance(v, tuple) else v
