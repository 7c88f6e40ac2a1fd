"""ROS message type names ("sensor_msgs/msg/Image") <-> the Python message classes.

rosidl_runtime_py (which has get_message) is not among the wheels, so the class is imported
from its package's `msg` module directly.
"""

from __future__ import annotations

import importlib
import re

_TYPE_NAME = re.compile(r"^(?P<package>[a-z][a-z0-9_]*)/msg/(?P<name>[A-Z][A-Za-z0-9]*)$")


def message_class(type_name: str) -> type:
    """The class of a message type given as `package/msg/Name`."""
    match = _TYPE_NAME.match(type_name)
    if match is None:
        raise ValueError(f"not a ROS message type name (package/msg/Name): {type_name!r}")
    try:
        module = importlib.import_module(f"{match['package']}.msg")
        return getattr(module, match["name"])
    except (ImportError, AttributeError):
        raise ValueError(f"unknown message type {type_name!r}: is its package installed?") from None


def message_type_name(message_class_: type) -> str:
    """`package/msg/Name` of a message class, e.g. sensor_msgs/msg/Image."""
    package = message_class_.__module__.split(".")[0]
    return f"{package}/msg/{message_class_.__name__}"
