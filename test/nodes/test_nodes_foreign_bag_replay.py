"""Replay of a bag another tool wrote: rosbags' own Writer, sqlite3 storage, no QoS metadata,
16UC1 millimetre depth. The latched instruction must reach latched subscribers, and inference_node
on the bag's time (`pa-bicoop replay BAG --clock`, use_sim_time:=true, trigger:=rate) must publish
keyframes from it: the workflow the README documents."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import JointTrajectory

from node_support import Observed

REPLAY = Path(__file__).resolve().parents[1] / "data" / "replay"
TOPICS = ("/camera/color/image_raw", "/camera/depth/image_raw", "/camera/color/camera_info", "/joint_states",
          "/instruction")
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def foreign_bag(source: Path, target: Path) -> Path:
    """The source episode rewritten by rosbags' Writer: sqlite3, no offered QoS, depth as 16UC1 mm."""
    store = get_typestore(Stores.ROS2_JAZZY)
    with AnyReader([source], default_typestore=store) as reader, \
            Writer(target, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        connections = {}
        for connection, timestamp, raw in reader.messages([c for c in reader.connections if c.topic in TOPICS]):
            if connection.topic not in connections:
                connections[connection.topic] = writer.add_connection(connection.topic, connection.msgtype,
                                                                      typestore=store)
            if connection.topic == "/camera/depth/image_raw":
                depth = reader.deserialize(raw, connection.msgtype)
                metres = np.frombuffer(depth.data.tobytes(), np.float32).reshape(depth.height, depth.width)
                millimetres = np.nan_to_num(metres * 1000.0, nan=0.0).round().astype("<u2")
                depth.encoding, depth.step, depth.is_bigendian = "16UC1", depth.width * 2, 0
                depth.data = np.frombuffer(millimetres.tobytes(), np.uint8)
                raw = store.serialize_cdr(depth, connection.msgtype)
            writer.write(connections[connection.topic], timestamp, bytes(raw))
    return target


class Outputs(Observed):
    def __init__(self, node) -> None:
        super().__init__()
        self.keyframes: list[JointTrajectory] = []
        self.instructions: list[str] = []
        self.inference: list[str] = []
        node.create_subscription(JointTrajectory, "/pa_bicoop/keyframe", self._keyframe, RELIABLE)
        node.create_subscription(String, "/instruction", self._instruction, LATCHED)
        node.create_subscription(DiagnosticStatus, "/pa_bicoop/inference_status", self._inference, LATCHED)

    def _keyframe(self, msg):
        with self.lock:
            self.keyframes.append(msg)

    def _instruction(self, msg):
        with self.lock:
            self.instructions.append(msg.data)

    def _inference(self, msg):
        with self.lock:
            self.inference.append(msg.message)

    def describe(self) -> str:
        return f"inference_node said {self.inference[-3:]}"


def test_a_foreign_bag_replays_into_inference_node_on_the_bags_time(tmp_path, ros_node, start_node, start_cli):
    bag = foreign_bag(REPLAY / "lift_tray" / "episode_0000", tmp_path / "foreign")
    assert "offered_qos_profiles: []" in (bag / "metadata.yaml").read_text()
    outputs = Outputs(ros_node)
    start_node("inference_node", checkpoint=str(REPLAY / "fitted.pt"), threads=1, trigger="rate", rate_hz=2.0,
               use_sim_time="true")
    # On simulated time with no /clock yet, the node says what is missing.
    outputs.wait(lambda o: any("no /clock has arrived" in text for text in o.inference), 90, "the missing /clock")
    # Twice the recorded speed: the node's 2 Hz trigger runs on the bag's clock, not the wall's.
    player = start_cli("replay", str(bag), "--clock", "--rate", "2", "--wait-for-subscribers", "30")
    _, errors = player.communicate(timeout=120)
    assert player.returncode == 0, errors
    assert "no subscriber" not in errors and "not playing" not in errors, errors
    outputs.wait(lambda o: len(o.keyframes) >= 2, 30, "keyframes from the replayed bag")
    with outputs.lock:
        assert outputs.instructions == ["raise the tray off the table, keeping it level"]
        stamps = [msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec for msg in outputs.keyframes]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)  # one keyframe per frame, in bag order


def test_replay_holds_back_joint_states_of_a_running_chain_and_names_unheard_topics(tmp_path, ros_node, start_cli):
    bag = foreign_bag(REPLAY / "lift_tray" / "episode_0000", tmp_path / "foreign")
    ros_node.create_publisher(JointState, "/joint_states", RELIABLE)  # a live driver
    # 4 s of playback after the 2 s the player gives discovery: the graph is checked all along.
    player = start_cli("replay", str(bag), "--rate", "2", "--wait-for-subscribers", "0.5")
    _, errors = player.communicate(timeout=60)
    assert player.returncode == 0, errors
    assert "not playing the bag's /joint_states: a live node publishes /joint_states" in errors, errors
    assert "no subscriber on /camera/color/image_raw" in errors, errors
