"""`calibrate camera --live` and `cell check --live`: the same calibration from frames published on
the cell's topics."""

import json

import numpy as np
import pytest
from builtin_interfaces.msg import Time

import pa_bicoop_ros.sim  # noqa: F401  (the MUJOCO_GL default before mujoco is imported)
from calibration_support import render_perturbed
from pa_bicoop_ros.cli.main import main
from pa_bicoop_ros.messages.camera_info import camera_info_from_intrinsics
from pa_bicoop_ros.messages.image import numpy_to_image
from pa_bicoop_ros.messages.joint_state import arms_to_joint_state, cell_joint_names
from pa_bicoop_ros.nodes.ros_io import SENSOR_QOS
from sensor_msgs.msg import CameraInfo, Image, JointState

_NS = 1_000_000_000


@pytest.fixture(scope="module")
def board_view(cell):
    return render_perturbed(cell, 640, 480, frames=2, seed=2)


def _publish_camera(node, cell, view, camera_info=True):
    """A camera driver and a joint-state driver at 10 Hz on the cell's topics, stamps from 100 s on."""
    topics = cell.cameras["front"].topics
    color = node.create_publisher(Image, topics.color, SENSOR_QOS)
    depth = node.create_publisher(Image, topics.depth, SENSOR_QOS)
    info = node.create_publisher(CameraInfo, topics.camera_info, SENSOR_QOS)
    joints = node.create_publisher(JointState, "/joint_states", SENSOR_QOS)
    names = cell_joint_names(cell)
    count = [0]

    def tick():
        stamp_ns = 100 * _NS + count[0] * _NS // 10
        stamp = Time(sec=stamp_ns // _NS, nanosec=stamp_ns % _NS)
        frame = view.frames[count[0] % len(view.frames)]
        count[0] += 1
        color.publish(numpy_to_image(frame.rgb, "rgb8", stamp))
        depth.publish(numpy_to_image(frame.depth_m, "32FC1", stamp))
        if camera_info:
            info.publish(camera_info_from_intrinsics(view.intrinsics, stamp=stamp))
        joints.publish(arms_to_joint_state(np.zeros(6), np.zeros(6), names["left"], names["right"], stamp=stamp))

    return node.create_timer(0.1, tick)


def test_live_topics_calibrate_the_camera_and_feed_cell_check(ros_node, cell, board_view, capsys, tmp_path):
    _publish_camera(ros_node, cell, board_view)
    assert main(["calibrate", "camera", "--live", "--frames", "3", "--timeout", "30", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    estimate = np.array(report["T_cell_camera"])
    assert report["frames_used"] == 3 and report["table_plane"]["agrees"]
    assert np.linalg.norm(estimate[:3, 3] - board_view.T_cell_camera_true[:3, 3]) < 0.005
    out = tmp_path / "check.png"
    assert main(["cell", "check", "--live", "--timeout", "30", "--out", str(out)]) == 0
    assert out.stat().st_size > 0


def test_live_topics_without_camera_info_are_named(ros_node, cell, board_view, capsys):
    _publish_camera(ros_node, cell, board_view, camera_info=False)
    # Long enough for the capture node to discover the publishers on a loaded machine (with 2 s,
    # a run beside two trainings heard nothing at all, and named every topic silent).
    assert main(["calibrate", "camera", "--live", "--frames", "2", "--timeout", "6"]) == 2
    assert "nothing on /camera/color/camera_info" in capsys.readouterr().err
