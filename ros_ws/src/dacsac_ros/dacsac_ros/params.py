"""The declared-parameter table every dacsac node keeps.

A node lists its parameters once (a default may be a ``Parameter.Type`` instead of a value, for a
parameter that has none by default, e.g. ``Parameter.Type.STRING_ARRAY`` for an empty string list,
which rclpy could not type from ``[]``)::

    PARAMETERS: ParameterTable = {
        "max_speed": (2.0, "limit on |linear.x| (m/s)", float_range(0.0, 20.0), False),
        ...  # name: (default, description, extra ParameterDescriptor fields, read_only)
    }

``declare_parameters`` declares them all with descriptors (description, read_only, ranges) and returns
their values; ``merge_parameters`` applies a set-parameters request to a copy of the values. A double
parameter given an integer (``max_speed:=3`` on the command line, ``max_speed: 3`` in YAML, or
``ros2 param set ... 3``) is taken as a float both at declaration and on set, instead of being refused
for its type.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

# name: (default, description, extra ParameterDescriptor fields, read_only)
ParameterTable = dict[str, tuple[Any, str, dict[str, Any], bool]]
Validator = Callable[[dict[str, Any]], "str | None"]


def float_range(lo: float, hi: float) -> dict[str, Any]:
    """Descriptor fields of a double parameter limited to [lo, hi]."""
    return {"floating_point_range": [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]}


def int_range(lo: int, hi: int) -> dict[str, Any]:
    """Descriptor fields of an integer parameter limited to [lo, hi]."""
    return {"integer_range": [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]}


def descriptor(name: str, table: ParameterTable) -> ParameterDescriptor:
    _default, text, extra, read_only = table[name]
    return ParameterDescriptor(name=name, description=text, read_only=read_only, **extra)


def _coerce_override(node: Node, name: str, default: Any) -> None:
    """An integer override of a double parameter becomes a double before it is declared."""
    overrides = getattr(node, "_parameter_overrides", None)
    if not isinstance(default, float) or not isinstance(overrides, dict) or name not in overrides:
        return
    override = overrides[name]
    if override.type_ == Parameter.Type.INTEGER:
        overrides[name] = Parameter(name, Parameter.Type.DOUBLE, float(override.value))


def integers_to_doubles(table: ParameterTable) -> Callable[[list[Parameter]], list[Parameter]]:
    """A pre-set-parameters callback: an integer for a double parameter of ``table`` becomes a double
    (rclpy checks the type before the on-set callbacks run, so the conversion has to happen here)."""

    def convert(params: list[Parameter]) -> list[Parameter]:
        out = []
        for param in params:
            if (param.name in table and isinstance(table[param.name][0], float)
                    and param.type_ == Parameter.Type.INTEGER):
                param = Parameter(param.name, Parameter.Type.DOUBLE, float(param.value))
            out.append(param)
        return out

    return convert


def declare_parameters(node: Node, table: ParameterTable,
                       validate: Validator | None = None) -> dict[str, Any]:
    """Declare every parameter of ``table`` on ``node`` and take integers for its doubles, at
    declaration (overrides) and on later set requests; returns {name: value}.

    Raises rclpy's ParameterException subclasses for an override of the wrong type or out of range,
    and ValueError with ``validate``'s text when the cross-checks it makes fail (a node's constructor
    lets it through: dacsac_ros.spin.run_node turns it into a fatal log and exit code 2).
    Call it once per node (rclpy concatenates what several pre-set callbacks return).
    """
    for name, (default, _text, _extra, _read_only) in table.items():
        _coerce_override(node, name, default)
        node.declare_parameter(name, default, descriptor(name, table))
    node.add_pre_set_parameters_callback(integers_to_doubles(table))
    values = {name: _value(node, name, table[name][0]) for name in table}
    error = validate(values) if validate is not None else None
    if error:
        raise ValueError(error)
    return values


def _value(node: Node, name: str, default: Any) -> Any:
    """A parameter's value; a typed parameter without a value (an empty array) reads as []."""
    try:
        value = node.get_parameter(name).value
    except ParameterUninitializedException:
        value = None
    if value is None and isinstance(default, Parameter.Type):
        return [] if default.name.endswith("_ARRAY") else None
    return value


def coerce(table: ParameterTable, name: str, type_: Any, value: Any) -> Any:
    """The value a set request stores: an integer for a double parameter becomes a float."""
    default = table[name][0]
    integer = type_ in (ParameterType.PARAMETER_INTEGER, Parameter.Type.INTEGER)
    if isinstance(default, float) and integer:
        return float(value)
    return value


def merge_parameters(table: ParameterTable, current: dict[str, Any], params: Iterable[Any]) -> dict[str, Any]:
    """A copy of ``current`` with the table's parameters of a set request applied (others ignored)."""
    values = dict(current)
    for param in params:
        if param.name in table:
            values[param.name] = coerce(table, param.name, param.type_, param.value)
    return values


def set_parameters(
    table: ParameterTable, current: dict[str, Any], params: Iterable[Any], validate: Validator | None = None
) -> tuple[SetParametersResult, dict[str, Any]]:
    """Handle a set request: (result, values to keep). On refusal the values are ``current``."""
    values = merge_parameters(table, current, params)
    error = validate(values) if validate is not None else None
    if error:
        return SetParametersResult(successful=False, reason=error), current
    return SetParametersResult(successful=True), values
