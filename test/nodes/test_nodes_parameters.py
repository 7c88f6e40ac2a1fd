"""Node parameters (nodes/parameters.py): descriptors, integers for floats, refusals naming the parameter.

Overrides come through rcl's own argument and parameter-file parsing (`--ros-args -p`,
`--params-file`), as on a real command line. Every node's start with its shipped parameter file
and `-p` overrides of each type is test/packaging/test_packaging_install.py's, from an install.
"""

import subprocess
import sys

import pytest
import rclpy
from rcl_interfaces.msg import ParameterType
from rclpy.node import Node
from rclpy.parameter import Parameter

from pa_bicoop_ros.nodes.parameters import ParameterError, declare, undeclared_overrides


@pytest.fixture
def node_with():
    """node_with(*ros_args): a node of its own context, given those --ros-args."""
    contexts, nodes = [], []

    def make(*ros_args: str) -> Node:
        context = rclpy.Context()
        rclpy.init(args=["test", "--ros-args", *ros_args], context=context)
        contexts.append(context)
        nodes.append(Node("parameter_test", context=context))
        return nodes[-1]

    yield make
    for node in nodes:
        node.destroy_node()
    for context in contexts:
        rclpy.shutdown(context=context)


def test_a_float_parameter_takes_an_integer_and_keeps_its_descriptor(node_with):
    node = node_with("-p", "control_rate_hz:=100")
    value = declare(node, "control_rate_hz", 50.0, "control cycles per second", minimum=1.0, maximum=500.0)
    assert value == 100.0 and isinstance(value, float)
    descriptor = node.describe_parameter("control_rate_hz")
    assert descriptor.type == ParameterType.PARAMETER_DOUBLE
    assert descriptor.description == "control cycles per second"
    assert descriptor.read_only
    assert (descriptor.floating_point_range[0].from_value, descriptor.floating_point_range[0].to_value) == (1.0, 500.0)
    refused = node.set_parameters([Parameter("control_rate_hz", value=60.0)])[0]
    assert not refused.successful and "read-only" in refused.reason


def test_a_string_parameter_takes_an_integer_as_its_digits(node_with):
    node = node_with("-p", "left_bus:=1")
    assert declare(node, "left_bus", "/dev/ttyUSB0", "the bus") == "1"
    assert node.get_parameter("left_bus").type_ is Parameter.Type.STRING


def test_defaults_apply_without_an_override(node_with):
    node = node_with()
    assert declare(node, "expert", False, "expert on") is False
    assert declare(node, "camera_width", 640, "pixels", minimum=1, maximum=4096) == 640
    assert declare(node, "topics", [], "topics") == []
    assert node.describe_parameter("topics").type == ParameterType.PARAMETER_STRING_ARRAY
    assert node.describe_parameter("camera_width").integer_range[0].to_value == 4096


@pytest.mark.parametrize("argument, default, constraints, message", [
    ("control_rate_hz:=fast", 50.0, {}, "parameter control_rate_hz must be a number, got 'fast'"),
    ("control_rate_hz:=true", 50.0, {}, "parameter control_rate_hz must be a number, got True"),
    ("control_rate_hz:=0", 50.0, {"minimum": 1.0, "maximum": 500.0}, "must be 1 <= control_rate_hz <= 500, got 0.0"),
    ("control_rate_hz:=2000.5", 50.0, {"minimum": 1.0, "maximum": 500.0}, "got 2000.5"),
    ("control_rate_hz:=12", 50, {}, None),  # an integer parameter takes an integer
    ("control_rate_hz:=1.5", 50, {}, "parameter control_rate_hz must be an integer, got 1.5"),
    ("control_rate_hz:=3", True, {}, "parameter control_rate_hz must be a boolean, got 3"),
    ("control_rate_hz:=can", "simulated", {"choices": ("simulated", "i2c")},
     "must be one of simulated, i2c, got 'can'"),
])
def test_a_wrong_type_or_value_is_refused_naming_the_parameter(node_with, argument, default, constraints, message):
    node = node_with("-p", argument)
    if message is None:
        assert declare(node, "control_rate_hz", default, "rate", **constraints) == 12
        return
    with pytest.raises(ParameterError, match="parameter control_rate_hz") as refused:
        declare(node, "control_rate_hz", default, "rate", **constraints)
    assert message in str(refused.value)
    assert not node.has_parameter("control_rate_hz")


def test_a_parameter_file_applies_with_integers_for_floats(node_with, tmp_path):
    parameter_file = tmp_path / "params.yaml"
    parameter_file.write_text("parameter_test:\n  ros__parameters:\n    control_rate_hz: 100\n    backend: serial\n"
                              "    topics: [/a, /b]\n    contrl_rate_hz: 20.0\n")
    node = node_with("--params-file", str(parameter_file))
    assert declare(node, "control_rate_hz", 50.0, "rate") == 100.0
    assert declare(node, "backend", "simulated", "bus", choices=("simulated", "serial")) == "serial"
    assert declare(node, "topics", [], "topics") == ["/a", "/b"]
    assert undeclared_overrides(node) == ["contrl_rate_hz"]


def test_a_writable_parameter_can_be_set_later(node_with):
    node = node_with("-p", "seed:=7")
    assert declare(node, "seed", 0, "next seed", minimum=0, read_only=False) == 7
    assert node.set_parameters([Parameter("seed", value=8)])[0].successful
    assert not node.set_parameters([Parameter("seed", value=-1)])[0].successful  # the range still holds


def test_a_node_refuses_a_bad_parameter_in_one_line(tmp_path):
    result = subprocess.run(
        [sys.executable, "-m", "pa_bicoop_ros.nodes.dofbot_driver", "--ros-args", "-p", "backend:=can"],
        capture_output=True, text=True, timeout=60)
    assert result.returncode != 0
    assert result.stderr.strip().splitlines()[-1] == (
        "error: parameter backend must be one of simulated, i2c, serial, got 'can'")
    assert "Traceback" not in result.stderr
