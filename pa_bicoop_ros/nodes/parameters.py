"""Node parameters, declared one way: each with a ParameterDescriptor (description, type, range, read-only).

`declare` takes the value from the command line (`--ros-args -p name:=value`) or a parameter file
(`--params-file config/params/NODE.yaml`), else the default, and refuses a wrong type or an
out-of-range value with a `ParameterError` naming the parameter. The type is the default's;
like a YAML reader, a float parameter takes an integer (`-p control_rate_hz:=100`) and a string
parameter an integer as its digits (`-p left_bus:=1`, a bus number). Parameters are read once at
start, so they are read-only unless a node changes one itself (sim_node's `seed`).
"""

from __future__ import annotations

import math
from typing import Sequence

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from pa_bicoop_ros.errors import InputError

Value = bool | int | float | str | list[str]

_INT64_MAX = 2**63 - 1
# The parameter type of each default's Python type (bool before int: a bool is an int).
_TYPES = ((bool, Parameter.Type.BOOL), (int, Parameter.Type.INTEGER), (float, Parameter.Type.DOUBLE),
          (str, Parameter.Type.STRING), (list, Parameter.Type.STRING_ARRAY))
_TYPE_WORDS = {
    Parameter.Type.BOOL: "a boolean", Parameter.Type.INTEGER: "an integer", Parameter.Type.DOUBLE: "a number",
    Parameter.Type.STRING: "a string", Parameter.Type.STRING_ARRAY: "a list of strings",
}
# Overrides of another type a parameter takes, and how it reads them.
_WIDENING = {
    (Parameter.Type.DOUBLE, Parameter.Type.INTEGER): float,
    (Parameter.Type.STRING, Parameter.Type.INTEGER): str,
}


class ParameterError(InputError):
    """A node parameter of the wrong type or outside its range; the message names the parameter."""


def declare(
    node: Node,
    name: str,
    default: Value,
    description: str,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    choices: Sequence[str] = (),
    read_only: bool = True,
) -> Value:
    """Declare one parameter of `node` with its descriptor and return its value (override or default)."""
    kind = next(kind for python_type, kind in _TYPES if isinstance(default, python_type))
    descriptor = ParameterDescriptor(name=name, type=kind.value, description=description, read_only=read_only)
    if choices:
        descriptor.additional_constraints = f"one of: {', '.join(choices)}"
    if kind is Parameter.Type.DOUBLE and (minimum is not None or maximum is not None):
        descriptor.floating_point_range = [FloatingPointRange(
            from_value=-math.inf if minimum is None else float(minimum),
            to_value=math.inf if maximum is None else float(maximum))]
    elif kind is Parameter.Type.INTEGER and (minimum is not None or maximum is not None):
        descriptor.integer_range = [IntegerRange(
            from_value=-_INT64_MAX if minimum is None else int(minimum),
            to_value=_INT64_MAX if maximum is None else int(maximum))]

    value = _override(node, name, kind, default)
    if minimum is not None and value < minimum or maximum is not None and value > maximum:
        low = "" if minimum is None else f"{minimum:g} <= "
        high = "" if maximum is None else f" <= {maximum:g}"
        raise ParameterError(f"parameter {name} must be {low}{name}{high}, got {value!r}")
    if choices and value not in choices:
        raise ParameterError(f"parameter {name} must be one of {', '.join(choices)}, got {value!r}")
    # The override is already applied (and its type made the declared one): rclpy must not apply it again.
    if kind is Parameter.Type.STRING_ARRAY and not value:
        # rclpy reads an empty list as a byte array: declared by its type, it stays unset.
        node.declare_parameter(name, kind, descriptor, ignore_override=True)
        return []
    return node.declare_parameter(name, value, descriptor, ignore_override=True).value


def _override(node: Node, name: str, kind: Parameter.Type, default: Value) -> Value:
    """The value given on the command line or in a parameter file, read as `kind`; else the default."""
    # rclpy keeps the overrides of --ros-args and --params-file here, and has no public accessor.
    override = node._parameter_overrides.get(name)
    if override is None or override.type_ is Parameter.Type.NOT_SET:
        return default
    if override.type_ is kind:
        return list(override.value) if kind is Parameter.Type.STRING_ARRAY else override.value
    widen = _WIDENING.get((kind, override.type_))
    if widen is None:
        given = _TYPE_WORDS.get(override.type_, override.type_.name.lower())
        raise ParameterError(f"parameter {name} must be {_TYPE_WORDS[kind]}, got {override.value!r} ({given})")
    return widen(override.value)


def undeclared_overrides(node: Node) -> list[str]:
    """Parameters given to the node that it never declared: most likely misspelt, so never applied."""
    return sorted(name for name in node._parameter_overrides if not node.has_parameter(name))
