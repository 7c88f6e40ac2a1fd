"""The inference core on real messages: a good observation gives a keyframe; every bad input gives a
clear reason and no keyframe (so no motion)."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from builtin_interfaces.msg import Time

from pa_bicoop_ros.cell.config import WorkspaceBounds

from pa_bicoop_ros.geometry.camera import PinholeIntrinsics
from pa_bicoop_ros.inference.engine import InferenceEngine, replay_clock_hint, target_problem
from pa_bicoop_ros.keyframe import ArmTarget, BimanualKeyframe
from pa_bicoop_ros.inference.heatmap_overlay import heatmap_overlay
from pa_bicoop_ros.messages.camera_info import camera_info_from_intrinsics
from pa_bicoop_ros.messages.image import numpy_to_image
from pa_bicoop_ros.messages.joint_state import ArmJointNames, arms_to_joint_state
from pa_bicoop_ros.perception.synthetic_depth import plane_depth_image
from pa_bicoop_ros.policy import Policy

SCALE = 0.25  # 320x180 frames keep the test fast; the camera info says so


REPLAY = Path(__file__).resolve().parents[1] / "data" / "replay"


@pytest.fixture(scope="module")
def policy(cell):
    # The checkpoint fitted to the replay fixtures: its targets lie in the workspace, so they pass the check.
    return Policy.from_checkpoint(REPLAY / "fitted.pt", cell)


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


def ready_engine(cell, policy, engine=None, **camera):
    engine = engine or InferenceEngine(policy, cell)
    engine.on_instruction("hand over the cube")
    color, depth, info = camera_messages(cell, **camera)
    engine.on_color("front", color, 10.0)
    engine.on_depth("front", depth)
    engine.on_camera_info("front", info)
    names = [ArmJointNames(cell.arms[side].joint_names) for side in ("left", "right")]
    assert engine.on_joint_state(arms_to_joint_state(cell.home, cell.home, *names, stamp=Time(sec=1)), 10.0) == ""
    return engine


def test_good_observation_gives_a_keyframe(cell, policy):
    engine = ready_engine(cell, policy)
    outcome = engine.infer(10.1, None)
    assert outcome.keyframe is not None, outcome.problem
    assert outcome.keyframe.frame_id == "cell" and outcome.keyframe.stamp_ns == 1_000_000_000
    overlay = heatmap_overlay(outcome.prediction.heatmaps)
    assert overlay.dtype == np.uint8 and overlay.shape[2] == 3
    # The frame was consumed: no new frame, no second keyframe from the same images.
    assert engine.infer(10.2, None).keyframe is None


@pytest.mark.parametrize(
    ("camera", "expected"),
    [
        ({"depth_m": np.zeros((180, 320), np.float32)}, "no depth reading inside the workspace"),
        ({"depth_m": np.full((180, 320), np.nan, np.float32)}, "no depth reading inside the workspace"),
        ({"color_size": (90, 160)}, "must have one size"),
    ],
)
def test_bad_images_are_refused_with_a_reason(cell, policy, camera, expected):
    outcome = ready_engine(cell, policy, **camera).infer(10.1, None)
    assert outcome.keyframe is None
    assert expected in outcome.problem


def test_16bit_millimetre_depth_is_accepted(cell, policy):
    assert ready_engine(cell, policy, depth_encoding="16UC1").infer(10.1, None).keyframe is not None


def test_unsupported_encoding_is_dropped_and_counted(cell, policy):
    engine = ready_engine(cell, policy)
    color, depth, info = camera_messages(cell, stamp_s=2.0)
    color.encoding = "yuv422"
    engine.on_color("front", color)
    engine.on_depth("front", depth)
    engine.on_camera_info("front", info)
    engine.on_joint_state(arms_to_joint_state(cell.home, cell.home, *joint_names(cell), stamp=Time(sec=2)), 10.1)
    outcome = engine.infer(10.1, 1_500_000_000)  # the frame after a trigger at 1.5 s is the bad one
    assert outcome.keyframe is None and "yuv422" in outcome.problem
    assert engine.dropped["camera_frame"] == 1


def test_missing_camera_info_empty_instruction_and_bad_joints(cell, policy):
    engine = InferenceEngine(policy, cell)
    color, depth, _ = camera_messages(cell)
    names = [ArmJointNames(cell.arms[side].joint_names) for side in ("left", "right")]
    engine.on_joint_state(arms_to_joint_state(cell.home, cell.home, *names, stamp=Time(sec=1)), 10.0)
    assert "empty" in engine.on_instruction("   ")
    assert engine.infer(10.1, None).problem == "no instruction yet"
    engine.on_instruction("lift the tray")
    engine.on_color("front", color)
    engine.on_depth("front", depth)
    assert "no synchronised colour + depth + camera info" in engine.infer(10.1, None).problem
    wrong = arms_to_joint_state(cell.home, cell.home, ArmJointNames.with_prefix("l_"), ArmJointNames.with_prefix("r_"))
    assert "missing" in engine.on_joint_state(wrong, 10.2)
    assert "old" in engine.infer(11.0, None).problem  # the good joint state of t=10 is stale now


def test_a_new_instruction_drops_the_frames_queued_before_it(cell, policy):
    engine = ready_engine(cell, policy)  # a frame is queued ...
    engine.on_instruction("now lift the tray")  # ... and then the task changes
    outcome = engine.infer(10.1, None)
    assert outcome.keyframe is None and "no synchronised colour + depth" in outcome.problem
    assert engine.frames_dropped == 2
    color, depth, _ = camera_messages(cell)
    engine.on_color("front", color)
    engine.on_depth("front", depth)
    assert engine.infer(10.2, None).keyframe is not None


def joint_names(cell):
    return [ArmJointNames(cell.arms[side].joint_names) for side in ("left", "right")]


def fed_engine(cell, policy, joint_stamps_s):
    """Frames of 1.0, 1.1 and 1.2 s; joint states (the left arm a little off home) in the given order."""
    engine = InferenceEngine(policy, cell)
    engine.on_instruction("lift the tray")
    for stamp_s in (1.0, 1.1, 1.2):
        color, depth, info = camera_messages(cell, stamp_s=stamp_s)
        engine.on_color("front", color)
        engine.on_depth("front", depth)
        engine.on_camera_info("front", info)
    for stamp_s in joint_stamps_s:
        message = arms_to_joint_state(cell.home + (stamp_s - 1.0), cell.home, *joint_names(cell),
                                      stamp=Time(sec=1, nanosec=int(round((stamp_s - 1) * 1e9))))
        engine.on_joint_state(message, 10.0)
    return engine


def test_the_observation_is_the_first_frame_after_the_trigger_with_the_nearest_joint_state(cell, policy):
    engine = fed_engine(cell, policy, (1.08, 1.09, 1.11, 1.12))
    outcome = engine.infer(10.0, 1_050_000_000)  # the arms arrived at 1.05 s: the frame of 1.1 s
    assert outcome.keyframe is not None, outcome.problem
    assert outcome.keyframe.stamp_ns == 1_100_000_000
    assert engine.frames_dropped == 2  # the colour and depth of 1.0 s, never used
    # Chosen by stamp, not by arrival: the same messages in another order give the same keyframe,
    # and a joint state far from the frame changes nothing.
    reordered = fed_engine(cell, policy, (1.12, 1.09, 1.30, 1.11, 1.08)).infer(10.0, 1_050_000_000)
    np.testing.assert_array_equal(reordered.prediction.heatmaps, outcome.prediction.heatmaps)
    for side in ("left", "right"):
        a, b = getattr(reordered.keyframe, side), getattr(outcome.keyframe, side)
        np.testing.assert_array_equal(a.position, b.position)
        np.testing.assert_array_equal(a.quaternion_xyzw, b.quaternion_xyzw)
    assert reordered.keyframe.primary_probability == outcome.keyframe.primary_probability
    # The frame of 1.2 s has no joint state after it yet: the engine waits for one.
    assert engine.infer(10.0, 1_150_000_000).problem.startswith("waiting for a joint state stamped at or after")


def test_no_frame_since_the_trigger_and_unstamped_joint_states_are_reported(cell, policy):
    engine = ready_engine(cell, policy)  # a frame of 1.0 s and a joint state of 1.0 s
    problem = engine.infer(10.1, 2_000_000_000).problem
    assert "stamped at or after the trigger (2000000000 ns)" in problem and "1000000000" in problem
    engine = InferenceEngine(policy, cell)
    engine.on_instruction("lift the tray")
    color, depth, info = camera_messages(cell)
    engine.on_color("front", color)
    engine.on_depth("front", depth)
    engine.on_camera_info("front", info)
    engine.on_joint_state(arms_to_joint_state(cell.home, cell.home, *joint_names(cell)), 10.0)  # stamp 0
    outcome = engine.infer(10.1, None)
    assert outcome.keyframe is None and "must carry their header stamps" in outcome.problem
    engine.on_joint_state(arms_to_joint_state(cell.home, cell.home, *joint_names(cell), stamp=Time(sec=3)), 10.1)
    assert "no joint state within 50 ms of the frame" in engine.infer(10.1, None).problem


def keyframe_at(left, right):
    targets = [ArmTarget(np.array(p, float), np.array([0.0, 0.0, 0.0, 1.0]), False, False) for p in (left, right)]
    return BimanualKeyframe(*targets, "left", 0.9, 0, "cell")


def test_targets_below_the_table_or_outside_the_workspace_are_named(cell):
    assert target_problem(keyframe_at([0.1, 0.1, 0.1], [0.1, -0.1, 0.1]), cell.safety) is None
    reason, message = target_problem(keyframe_at([0.1, 0.1, 0.1], [0.1, -0.1, -0.089]), cell.safety)
    assert reason == "keyframe_below_table" and "right target at [0.1, -0.1, -0.089] m" in message
    reason, message = target_problem(keyframe_at([0.1, 0.9, 0.1], [0.1, -0.1, 0.1]), cell.safety)
    assert reason == "keyframe_outside_workspace" and "left target" in message
    # Above the table but under the cell file's margin: the executor would refuse it too.
    reason, _ = target_problem(keyframe_at([0.1, 0.1, cell.safety.tool_floor_margin_m / 2], [0.1, -0.1, 0.1]),
                               cell.safety)
    assert reason == "keyframe_below_table"


def test_a_prediction_outside_the_safety_workspace_is_not_published(cell, policy):
    # A cell whose safety box ends before x = 0.3 m: the fitted policy's targets (x < 0.1 m) fall outside it.
    narrow_box = WorkspaceBounds(np.array([0.3, -0.36, 0.0]), cell.safety.workspace.maximum)
    narrow = dataclasses.replace(cell, safety=cell.safety.model_copy(update={"workspace": narrow_box}))
    engine = ready_engine(cell, policy, InferenceEngine(policy, narrow))
    outcome = engine.infer(10.1, None)
    assert outcome.keyframe is None and outcome.rejected is not None
    assert "outside the workspace" in outcome.problem and outcome.timings is not None
    assert engine.dropped["keyframe_outside_workspace"] == 1
    assert ready_engine(cell, policy).infer(10.1, None).keyframe is not None  # the cell's own box: published


@pytest.mark.parametrize("refuse", [False, True])
def test_an_instruction_outside_the_trained_ones_is_warned_about_and_refused_on_request(cell, policy, refuse):
    engine = ready_engine(cell, policy, InferenceEngine(policy, cell, trained_instructions=["Hand over the cube"],
                                                         refuse_unknown_instruction=refuse))
    assert engine.on_instruction("hand  over the CUBE") == ""  # case and spacing do not matter
    warning = engine.on_instruction("xyzzy plugh florp")
    assert "'xyzzy plugh florp' is not one of the 1 the checkpoint was trained on" in warning
    assert ("no keyframe" in warning) == refuse
    ready_engine(cell, policy, engine)  # new frames
    engine.on_instruction("xyzzy plugh florp")
    color, depth, _ = camera_messages(cell)
    engine.on_color("front", color, 10.0)
    engine.on_depth("front", depth)
    outcome = engine.infer(10.1, None)
    assert (outcome.keyframe is None) == refuse
    if refuse:
        assert "unknown_instruction: refuse" in outcome.problem


def test_a_stopped_camera_is_reported_stale_with_its_age(cell, policy):
    engine = ready_engine(cell, policy)  # its colour image arrived at 10.0 s
    engine.on_joint_state(arms_to_joint_state(cell.home, cell.home, *joint_names(cell), stamp=Time(sec=1)), 12.5)
    assert engine.infer(12.5, None).keyframe is not None  # a queued frame is used however late
    problem = engine.infer(12.5, None).problem
    assert problem.startswith("camera front: stale, the newest colour image arrived 2.5 s ago"), problem


def test_the_waiting_hint_says_which_clock_setting_is_missing():
    assert "--clock" in replay_clock_hint(use_sim_time=True, clock_received=False, frames_behind_trigger_s=None)
    assert "use_sim_time:=true" in replay_clock_hint(False, True, 3600.0)
    assert "trigger:=rate" in replay_clock_hint(True, True, 3600.0)
    assert replay_clock_hint(False, True, 0.2) == "" and replay_clock_hint(False, True, None) == ""
