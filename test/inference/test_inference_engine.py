"""The inference core on real messages: a good observation gives a keyframe; every bad input gives a
clear reason and no keyframe (so no motion)."""

import numpy as np
import pytest
from builtin_interfaces.msg import Time

from pa_bicoop_ros.geometry.camera import PinholeIntrinsics
from pa_bicoop_ros.inference.engine import InferenceEngine
from pa_bicoop_ros.inference.heatmap_overlay import heatmap_overlay
from pa_bicoop_ros.messages.camera_info import camera_info_from_intrinsics
from pa_bicoop_ros.messages.image import numpy_to_image
from pa_bicoop_ros.messages.joint_state import ArmJointNames, arms_to_joint_state
from pa_bicoop_ros.model.config import load_model_config
from pa_bicoop_ros.perception.synthetic_depth import plane_depth_image
from pa_bicoop_ros.policy import Policy

SCALE = 0.25  # 320x180 frames keep the test fast; the camera info says so


@pytest.fixture(scope="module")
def policy(cell):
    return Policy.untrained(load_model_config("tiny"), cell)


def camera_messages(cell, stamp_s=1.0, depth_m=None, depth_encoding="32FC1", color_size=None):
    camera = cell.cameras["front"]
    k = camera.intrinsics
    small = PinholeIntrinsics(k.fx * SCALE, k.fy * SCALE, k.cx * SCALE, k.cy * SCALE,
                              int(k.width * SCALE), int(k.height * SCALE))
    stamp = Time(sec=int(stamp_s), nanosec=int((stamp_s % 1) * 1e9))
    depth = plane_depth_image(small, camera.pose_in_cell, 0.0) if depth_m is None else depth_m
    if depth_encoding == "16UC1":
        depth = (depth * 1000).astype(np.uint16)
    height, width = color_size or (small.height, small.width)
    rgb = np.full((height, width, 3), 120, np.uint8)
    return (numpy_to_image(rgb, "rgb8", stamp=stamp), numpy_to_image(depth, depth_encoding, stamp=stamp),
            camera_info_from_intrinsics(small, stamp=stamp))


def ready_engine(cell, policy, **camera):
    engine = InferenceEngine(policy, cell)
    assert engine.on_instruction("hand over the cube") == ""
    color, depth, info = camera_messages(cell, **camera)
    engine.on_color("front", color)
    engine.on_depth("front", depth)
    engine.on_camera_info("front", info)
    names = [ArmJointNames(cell.arms[side].joint_names) for side in ("left", "right")]
    assert engine.on_joint_state(arms_to_joint_state(cell.home, cell.home, *names), 10.0) == ""
    return engine


def test_good_observation_gives_a_keyframe(cell, policy):
    engine = ready_engine(cell, policy)
    outcome = engine.infer(10.1)
    assert outcome.keyframe is not None, outcome.problem
    assert outcome.keyframe.frame_id == "cell" and outcome.keyframe.stamp_ns == 1_000_000_000
    overlay = heatmap_overlay(outcome.prediction.heatmaps)
    assert overlay.dtype == np.uint8 and overlay.shape[2] == 3
    # The frame was consumed: no new frame, no second keyframe from the same images.
    assert engine.infer(10.2).keyframe is None


@pytest.mark.parametrize(
    ("camera", "expected"),
    [
        ({"depth_m": np.zeros((180, 320), np.float32)}, "no depth reading inside the workspace"),
        ({"depth_m": np.full((180, 320), np.nan, np.float32)}, "no depth reading inside the workspace"),
        ({"color_size": (90, 160)}, "must have one size"),
    ],
)
def test_bad_images_are_refused_with_a_reason(cell, policy, camera, expected):
    outcome = ready_engine(cell, policy, **camera).infer(10.1)
    assert outcome.keyframe is None
    assert expected in outcome.problem


def test_16bit_millimetre_depth_is_accepted(cell, policy):
    assert ready_engine(cell, policy, depth_encoding="16UC1").infer(10.1).keyframe is not None


def test_unsupported_encoding_is_dropped_and_counted(cell, policy):
    engine = ready_engine(cell, policy)
    color, depth, info = camera_messages(cell, stamp_s=2.0)
    color.encoding = "yuv422"
    engine.on_color("front", color)
    engine.on_depth("front", depth)
    outcome = engine.infer(10.1)
    assert outcome.keyframe is None and "yuv422" in outcome.problem
    assert engine.dropped["camera_frame"] == 1


def test_missing_camera_info_empty_instruction_and_bad_joints(cell, policy):
    engine = InferenceEngine(policy, cell)
    color, depth, _ = camera_messages(cell)
    names = [ArmJointNames(cell.arms[side].joint_names) for side in ("left", "right")]
    engine.on_joint_state(arms_to_joint_state(cell.home, cell.home, *names), 10.0)
    assert "empty" in engine.on_instruction("   ")
    assert engine.infer(10.1).problem == "no instruction yet"
    engine.on_instruction("lift the tray")
    engine.on_color("front", color)
    engine.on_depth("front", depth)
    assert "no synchronised colour + depth + camera info" in engine.infer(10.1).problem
    wrong = arms_to_joint_state(cell.home, cell.home, ArmJointNames.with_prefix("l_"), ArmJointNames.with_prefix("r_"))
    assert "missing" in engine.on_joint_state(wrong, 10.2)
    assert "old" in engine.infer(11.0).problem  # the good joint state of t=10 is stale now


def test_a_new_instruction_drops_the_frames_queued_before_it(cell, policy):
    engine = ready_engine(cell, policy)  # a frame is queued ...
    engine.on_instruction("now lift the tray")  # ... and then the task changes
    outcome = engine.infer(10.1)
    assert outcome.keyframe is None and "no synchronised colour + depth" in outcome.problem
    assert engine.frames_dropped == 2
    color, depth, _ = camera_messages(cell, stamp_s=2.0)
    engine.on_color("front", color)
    engine.on_depth("front", depth)
    assert engine.infer(10.2).keyframe is not None
