"""Both safety layers, trajectory_node's and the driver's, hold the arms to the cell file's one `safety:`
section; narrowing its workspace keeps the policy's scene box, so the shipped checkpoint still loads."""

import copy

import numpy as np
import pytest
import rclpy
import yaml

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.control.safety import SafetyReason
from pa_bicoop_ros.model.checkpoint import load_checkpoint
from pa_bicoop_ros.nodes.dofbot_driver import DofbotDriverNode
from pa_bicoop_ros.nodes.trajectory_node import TrajectoryNode
from pa_bicoop_ros.resources import default_cell_file, default_checkpoint_file

HOME_TOOL_HEIGHT_M = 0.4151  # both tools at the home pose (pa-bicoop cell show)


@pytest.fixture
def tightened_cell(tmp_path):
    """The shipped cell with its safety section changed: a lower ceiling, wider arm distance, longer timeout."""
    data = copy.deepcopy(yaml.safe_load(default_cell_file().read_text()))
    safety = data["safety"]
    safety["workspace"]["max"][2] = 0.40  # below the tools at home
    safety["min_arm_distance_m"] = 0.03
    safety["joint_state_timeout_s"] = 0.4
    safety["max_step_rad"] = [0.04] * 5 + [0.08]
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture
def both_layers(tightened_cell):
    """trajectory_node's and dofbot_driver's safety layers, the nodes built on the tightened cell."""
    rclpy.init(args=["test", "--ros-args", "-p", f"cell:={tightened_cell}", "-p", "control_rate_hz:=25"])
    nodes = [TrajectoryNode(), DofbotDriverNode()]
    yield nodes[0].motion.safety, nodes[1].driver.safety
    for node in nodes:
        node.destroy_node()
    rclpy.shutdown()


def test_trajectory_node_and_the_driver_read_one_safety_section(both_layers, tightened_cell):
    planning, driving = both_layers
    assert planning.parameters == driving.parameters
    parameters = planning.parameters
    assert (parameters.min_arm_distance_m, parameters.joint_state_timeout_s) == (0.03, 0.4)
    assert parameters.max_step_rad == (0.04,) * 5 + (0.08,)
    assert parameters.control_period_s == pytest.approx(1 / 25)
    # The narrowed box is the one both apply: the home pose, fine in the shipped cell, is refused by both.
    home = np.tile(load_cell(tightened_cell).home, 2)
    for layer in both_layers:
        refusal = layer.check_configuration(home)
        assert refusal is not None and refusal.reason is SafetyReason.WORKSPACE
        assert refusal.message.endswith("outside the workspace [-0.12, -0.36, 0.0] .. [0.48, 0.36, 0.4] m")
    assert load_cell().safety.workspace.maximum[2] > HOME_TOOL_HEIGHT_M


def test_a_tightened_safety_box_leaves_the_shipped_checkpoint_loadable(tightened_cell):
    cell = load_cell(tightened_cell)
    assert not np.allclose(cell.safety.workspace.maximum, cell.workspace.maximum)
    checkpoint = load_checkpoint(default_checkpoint_file(), expected_cell=cell)
    np.testing.assert_allclose(checkpoint.scene.workspace_max, cell.workspace.maximum)
