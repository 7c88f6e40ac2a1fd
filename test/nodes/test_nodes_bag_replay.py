"""Bag replay through the real nodes under real rclpy: a recorded simulator episode drives inference_node
(with the checkpoint fitted to them) + trajectory_node + dofbot_driver's simulated servos.

The bags (test/data/replay, made by tools/make_replay_fixtures.sh) hold the recorded RGB-D, joint
states, instruction, the expert's keyframes and trajectory_node's statuses. The replay feeds the
recorded joint states and statuses to inference_node under other names, so each recorded "arrived"
triggers one prediction from the frames seen from that moment on, while trajectory_node and the
driver move the simulated arms from the predicted keyframes. The outputs are held against the
recording: one keyframe per trigger, targets inside the workspace, both arms' trajectories of equal
duration, nothing refused with every core kept busy, the demonstration's keyframes reproduced, and
the same keyframes from a second inference_node beside the first.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from trajectory_msgs.msg import JointTrajectory

from pa_bicoop_ros.control.safety import SafetyReason
from pa_bicoop_ros.data.player import open_bag
from pa_bicoop_ros.keyframe import BimanualKeyframe
from pa_bicoop_ros.messages.keyframe import keyframe_from_message
from pa_bicoop_ros.messages.types import message_class
from node_support import Observed

REPLAY = Path(__file__).resolve().parents[1] / "data" / "replay"
CHECKPOINT = REPLAY / "fitted.pt"
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
STATUS = "/pa_bicoop/trajectory_status"
READY_STATES = ("idle", "arrived")
# The fitted checkpoint reproduces its demonstrations' targets to within this (85 % of them at least),
# and half of it in the median: its 64 px views of the 0.6-0.72 m workspace have 1 cm pixels, and
# it was fitted on the dataset's observation frames, not exactly the frames a replay answers with.
# An untrained checkpoint is off by decimetres.
POSITION_TOLERANCE_M = 0.04
SAFETY_REASONS = {reason.value for reason in SafetyReason}


@dataclass(frozen=True)
class Recording:
    """What a test needs from a bag: the triggers and the expert's keyframe after each."""

    bag: Path
    trigger_stamps_ns: list[int]  # the recorded idle/arrived statuses' stamp_ns, in order
    expert_keyframes: list[BimanualKeyframe | None]  # the first keyframe the expert sent after each trigger
    color_topic: str


def read_recording(bag: Path, color_topic: str = "/camera/color/image_raw") -> Recording:
    triggers: list[tuple[int, int]] = []  # (bag time, stamp_ns)
    keyframes: list[tuple[int, BimanualKeyframe]] = []
    frame_stamps: list[int] = []
    with open_bag(bag) as reader:
        for connection, bag_time, raw in reader.messages():
            if connection.topic == STATUS:
                status = deserialize_message(raw, DiagnosticStatus)
                if status.message in READY_STATES:
                    values = {value.key: value.value for value in status.values}
                    triggers.append((bag_time, int(values["stamp_ns"])))
            elif connection.topic == "/pa_bicoop/keyframe":
                keyframes.append((bag_time, keyframe_from_message(deserialize_message(raw, JointTrajectory))))
            elif connection.topic == color_topic:
                header = deserialize_message(raw, message_class(connection.msgtype)).header
                frame_stamps.append(header.stamp.sec * 1_000_000_000 + header.stamp.nanosec)
    # A trigger after the bag's last frame cannot be answered (nothing is seen after it).
    triggers = [trigger for trigger in triggers if frame_stamps and trigger[1] <= max(frame_stamps)]
    expert = [next((keyframe for time_ns, keyframe in keyframes if time_ns > bag_time), None)
              for bag_time, _ in triggers]
    return Recording(bag, [stamp for _, stamp in triggers], expert, color_topic)


class Outputs(Observed):
    """Everything the nodes publish that the assertions look at."""

    def __init__(self, node, keyframe_topic: str = "/pa_bicoop/keyframe",
                 inference_status_topic: str = "/pa_bicoop/inference_status") -> None:
        super().__init__()
        self.keyframes: list[BimanualKeyframe] = []
        self.statuses: list[tuple[str, str]] = []
        self.trajectories: dict[str, list[JointTrajectory]] = {"left": [], "right": []}
        self.driver_problems: list[str] = []
        self.inference_ready = False
        node.create_subscription(JointTrajectory, keyframe_topic, self._keyframe, RELIABLE)
        node.create_subscription(DiagnosticStatus, STATUS, self._status, LATCHED)
        node.create_subscription(DiagnosticStatus, inference_status_topic, self._inference, LATCHED)
        node.create_subscription(DiagnosticStatus, "/pa_bicoop/driver_status", self._driver, RELIABLE)
        for side in ("left", "right"):
            node.create_subscription(JointTrajectory, f"/replay_check/{side}_trajectory",
                                     lambda msg, side=side: self._trajectory(side, msg), RELIABLE)

    def _keyframe(self, msg):
        with self.lock:
            self.keyframes.append(keyframe_from_message(msg))

    def _status(self, msg):
        with self.lock:
            self.statuses.append((msg.message, {value.key: value.value for value in msg.values}["reason"]))

    def _inference(self, msg):
        with self.lock:
            self.inference_ready |= msg.message.startswith("ready")

    def _driver(self, msg):
        if msg.message.startswith(("refused", "stopped")):
            with self.lock:
                self.driver_problems.append(msg.message)

    def _trajectory(self, side, msg):
        with self.lock:
            self.trajectories[side].append(msg)

    def describe(self) -> str:
        return f"statuses {self.statuses}"



def start_inference(start_node, **options):
    return start_node("inference_node", checkpoint=str(CHECKPOINT), threads=1,
                      joint_states_topic="/replay/joint_states",
                      trajectory_status_topic="/replay/trajectory_status", **options)


# What `pa-bicoop replay` prints once its first messages are out (cli/replay.py's progress line).
PLAYING = "messages, bag time"


def replay(start_cli, recording: Recording, on_playing: Callable[[], None]) -> None:
    """Play the bag's camera topics, instruction, joint states and statuses (not the expert's
    keyframes), the last two under the names inference_node listens on; call on_playing once the
    first messages are out (after the player's start and its wait for subscribers) and wait until
    it ends."""
    topics = [recording.color_topic, "/camera/depth/image_raw", "/camera/color/camera_info", "/instruction",
              "/joint_states", STATUS]
    arguments = [argument for topic in topics for argument in ("--topic", topic)]
    player = start_cli("replay", str(recording.bag), *arguments, "--remap", "/joint_states:=/replay/joint_states",
                       "--remap", f"{STATUS}:=/replay/trajectory_status", "--wait-for-subscribers", "30")
    watchdog = threading.Timer(120, player.kill)  # a player that hangs ends the read below
    watchdog.start()
    before = ""
    while PLAYING not in before and (character := player.stderr.read(1)):
        before += character
    on_playing()
    _, errors = player.communicate(timeout=120)
    watchdog.cancel()
    assert player.returncode == 0, before + errors


def wait_for_keyframes(count: int, *observed: Outputs, idle_s: float = 20.0) -> None:
    """Until each Outputs has `count` keyframes, each within idle_s of the one before: inference_node
    answers the bag's triggers in order, and on a loaded machine it may still be working through
    them when the replay ends."""
    for outputs in observed:
        while True:
            with outputs.lock:
                seen = len(outputs.keyframes)
            if seen >= count:
                break
            outputs.wait(lambda o: len(o.keyframes) > seen, idle_s,
                         f"keyframe {seen + 1} of {count} (each within {idle_s:g} s of the one before)")
    time.sleep(1.0)  # nothing more may come


@pytest.fixture
def load_the_cores():
    """Starts one process per core that keeps it busy (a loaded robot laptop) until the test ends;
    killed in teardown."""
    hogs = []

    def start() -> None:
        hogs.extend(subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(os.cpu_count() or 2))

    yield start
    for hog in hogs:
        hog.kill()
        hog.wait(timeout=10)


# The lift_tray bag plays with every core kept busy by other processes (the load that once made the
# control stack refuse its own motions), and a second inference_node, started afresh beside the
# first on a keyframe topic of its own (which nothing executes), answers the same triggers: the same
# keyframes from both, under that load, show they are a function of the bag alone. The busy loops
# cost the run's other tests their CPU for as long as the bag plays, so it is the shorter bag (8 s,
# the handover's is 18 s); below inference_node the chain knows no roles, and the fitted checkpoint
# reproducing the role-switching handover is held open loop, without the nodes, in
# test/tools/test_tools_fit_report.py.
def test_replayed_demonstration_through_inference_trajectory_and_driver(
    cell, ros_node, start_node, start_cli, load_the_cores
):
    """Nothing is refused with every core kept busy by other processes while the bag plays, and a
    second inference_node answers with the same keyframes."""
    recording = read_recording(REPLAY / "lift_tray" / "episode_0000")
    assert len(recording.trigger_stamps_ns) >= 5  # the bag is a whole episode
    outputs = Outputs(ros_node)
    twin_topics = {"keyframe_topic": "/replay_twin/keyframe", "diagnostics_topic": "/replay_twin/status"}
    twin = Outputs(ros_node, twin_topics["keyframe_topic"], twin_topics["diagnostics_topic"])
    start_node("dofbot_driver", backend="simulated")
    start_node("trajectory_node", publish_controller_trajectories="true",
               left_controller_topic="/replay_check/left_trajectory",
               right_controller_topic="/replay_check/right_trajectory")
    start_inference(start_node)
    start_inference(start_node, node_name="inference_node_twin", **twin_topics)
    outputs.wait(lambda o: o.inference_ready and ("idle", "") in o.statuses, 60, "inference_node and trajectory_node")
    twin.wait(lambda o: o.inference_ready, 60, "the second inference_node")
    # The load starts with the playback: loading the nodes' or the player's start would prove nothing.
    replay(start_cli, recording, on_playing=load_the_cores)
    wait_for_keyframes(len(recording.trigger_stamps_ns), outputs, twin)
    assert_same_keyframes(outputs.keyframes, twin.keyframes)

    with outputs.lock:
        keyframes, statuses = list(outputs.keyframes), list(outputs.statuses)
        trajectories = {side: list(items) for side, items in outputs.trajectories.items()}
        driver_problems = list(outputs.driver_problems)
    assert len(keyframes) == len(recording.trigger_stamps_ns), "one keyframe per recorded trigger"
    # Each keyframe answers its trigger with the first frame seen from that moment on.
    assert all(keyframe.stamp_ns >= trigger for keyframe, trigger in zip(keyframes, recording.trigger_stamps_ns))
    for keyframe in keyframes:
        positions = np.stack([keyframe.left.position, keyframe.right.position])
        assert cell.workspace.contains(positions).all(), f"a target outside the workspace: {positions}"
    # Nothing is refused by safety (limits, steps, velocity to jerk, table, workspace, the arms'
    # distance), neither in trajectory_node nor in the driver. A keyframe the arm cannot reach is
    # refused by IK before safety sees it: the fitted model's centimetre errors make that happen
    # to an arm parked at home, at the edge of its reach; it may happen, but rarely.
    refusals = [reason for state, reason in statuses if state == "refused"]
    safety_refusals = [reason for reason in refusals if reason.split(" ")[0].rstrip(":") in SAFETY_REASONS]
    assert not safety_refusals, safety_refusals
    assert not driver_problems, driver_problems
    assert len(refusals) <= len(keyframes) // 5, refusals
    # Every accepted keyframe was planned as one motion of both arms that ends together.
    assert len(trajectories["left"]) == len(trajectories["right"]) == len(keyframes) - len(refusals)
    for left, right in zip(trajectories["left"], trajectories["right"]):
        assert left.points[-1].time_from_start == right.points[-1].time_from_start

    # The fitted checkpoint reproduces the demonstration: the expert's next keyframe, each time.
    errors, grippers = [], []
    for predicted, expert in zip(keyframes, recording.expert_keyframes):
        if expert is None:
            continue  # the expert's episode had ended
        for side in ("left", "right"):
            ours, theirs = getattr(predicted, side), getattr(expert, side)
            errors.append(np.linalg.norm(ours.position - theirs.position))
            grippers.append(ours.gripper_closed == theirs.gripper_closed)
    errors = np.array(errors)
    summary = f"position errors {np.round(100 * errors, 1).tolist()} cm, grippers {grippers}"
    assert np.median(errors) < POSITION_TOLERANCE_M / 2, summary
    assert np.mean(errors < POSITION_TOLERANCE_M) >= 0.85, summary
    assert np.mean(grippers) >= 0.8, summary


def assert_same_keyframes(first: list[BimanualKeyframe], second: list[BimanualKeyframe]) -> None:
    assert len(first) == len(second)
    for a, b in zip(first, second):
        assert a.stamp_ns == b.stamp_ns and a.primary_arm == b.primary_arm
        assert a.primary_probability == b.primary_probability
        for side in ("left", "right"):
            np.testing.assert_array_equal(getattr(a, side).position, getattr(b, side).position)
            np.testing.assert_array_equal(getattr(a, side).quaternion_xyzw, getattr(b, side).quaternion_xyzw)
            assert getattr(a, side).gripper_closed == getattr(b, side).gripper_closed
