"""Recorder and player as users run them: real processes, real DDS on localhost, real bags."""

import signal
import time

from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from pa_bicoop_ros.data.episodes import EpisodeMetadata, metadata_path

TOPICS = ["/demo/instruction:std_msgs/msg/String", "/demo/joint_states:sensor_msgs/msg/JointState"]
RELIABLE = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def read_streams(bag):
    streams = {}
    with Reader(bag) as reader:
        for connection, _, data in reader.messages():
            streams.setdefault(connection.topic, []).append(bytes(data))
    return streams


def wait_for(condition, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def wait_for_subscribers(publishers, timeout_s=20.0):
    wait_for(lambda: all(p.get_subscription_count() > 0 for p in publishers), timeout_s, "the recorder to subscribe")


def publish_demo(node, count):
    instruction = node.create_publisher(String, "/demo/instruction", RELIABLE)
    joints = node.create_publisher(JointState, "/demo/joint_states", RELIABLE)
    wait_for_subscribers([instruction, joints])
    for index in range(count):
        if index % 5 == 0:
            instruction.publish(String(data=f"hand over the cube {index}"))
        joints.publish(JointState(name=["left_arm_joint1"], position=[0.01 * index]))
        time.sleep(0.01)


def stop_recorder(process):
    process.send_signal(signal.SIGINT)
    process.wait(timeout=20)
    return process.stderr.read()


def test_record_replay_record_gives_identical_streams(tmp_path, ros_node, start_cli):
    first = start_cli("record", "--out", str(tmp_path / "first"), "--autostart", "--task", "handover",
                      *[arg for topic in TOPICS for arg in ("--topic", topic)])
    publish_demo(ros_node, 60)
    time.sleep(0.5)
    log = stop_recorder(first)
    original = read_streams(tmp_path / "first" / "episode_0000")
    assert {topic: len(messages) for topic, messages in original.items()} == {
        "/demo/instruction": 12, "/demo/joint_states": 60}, log
    assert EpisodeMetadata.read(metadata_path(tmp_path / "first" / "episode_0000")).task == "handover"

    second = start_cli("record", "--out", str(tmp_path / "second"), "--autostart",
                       *[arg for topic in TOPICS for arg in ("--topic", topic)])
    time.sleep(1.0)  # let the second recorder come up before the player looks for subscribers
    replay = start_cli("replay", str(tmp_path / "first" / "episode_0000"), "--rate", "2", "--wait-for-subscribers",
                       "20")
    assert replay.wait(timeout=60) == 0, replay.stderr.read()
    replay_log = replay.stderr.read()
    time.sleep(0.5)
    log = stop_recorder(second)
    replayed = read_streams(tmp_path / "second" / "episode_0000")
    counts = lambda streams: {topic: len(messages) for topic, messages in streams.items()}  # noqa: E731
    assert counts(replayed) == counts(original), f"player:\n{replay_log}\nrecorder:\n{log}"
    assert replayed == original


def test_sigint_mid_recording_leaves_a_readable_complete_bag(tmp_path, ros_node, start_cli):
    recorder = start_cli("record", "--out", str(tmp_path), "--autostart", "--topic", TOPICS[1])
    joints = ros_node.create_publisher(JointState, "/demo/joint_states", RELIABLE)
    wait_for_subscribers([joints])
    payload = JointState(name=[f"j{i}" for i in range(12)], position=[0.5] * 12)
    for _ in range(200):  # still publishing when the signal arrives
        joints.publish(payload)
        time.sleep(0.002)
    log = stop_recorder(recorder)
    bag = tmp_path / "episode_0000"
    streams = read_streams(bag)
    metadata = EpisodeMetadata.read(metadata_path(bag))
    # Everything the recorder acknowledged is in the bag, and the bag reads to its end.
    assert len(streams["/demo/joint_states"]) == metadata.message_counts["/demo/joint_states"] > 0, log
    for data in streams["/demo/joint_states"]:
        message = deserialize_message(data, JointState)
        assert (list(message.name), list(message.position)) == (list(payload.name), list(payload.position))
