"""recorder_node under real rclpy: a recorder that falls behind loses nothing of a reliable stream."""

import time
from pathlib import Path

import numpy as np
import pytest

from pa_bicoop_ros.data.recorder import RecorderStatus, TopicCounts
from pa_bicoop_ros.messages.joint_state import ArmJointNames, arms_to_joint_state
from pa_bicoop_ros.nodes.recorder_node import format_status

TOPIC = "/recorder_test/joint_states"
BURST = 300  # three times the subscription's depth


@pytest.fixture
def rclpy_context():
    import rclpy

    rclpy.init()
    yield rclpy
    rclpy.shutdown()


def test_a_recorder_that_falls_behind_keeps_every_reliable_message(tmp_path, rclpy_context):
    """The recorder's executor does not run while 300 joint states arrive (a loaded machine, a slow
    disk): when it runs again, every one of them reaches the bag. With a bounded subscription
    history the newest 100 would have overwritten the rest, already acknowledged to the publisher."""
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    from pa_bicoop_ros.nodes.recorder_node import RecorderNode, RecorderSettings

    rclpy = rclpy_context
    publisher_node = rclpy.create_node("recorder_test_publisher")
    qos = QoSProfile(depth=BURST, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)
    publisher = publisher_node.create_publisher(JointState, TOPIC, qos)
    recorder = RecorderNode(RecorderSettings(output_dir=str(tmp_path), topics=[f"{TOPIC}:sensor_msgs/msg/JointState"],
                                             autostart=True))
    executor = SingleThreadedExecutor()
    executor.add_node(recorder)
    try:
        deadline = time.monotonic() + 20.0
        while publisher.get_subscription_count() == 0:  # the recorder subscribes once it sees the publisher
            assert time.monotonic() < deadline, "the recorder did not subscribe"
            executor.spin_once(timeout_sec=0.05)
        names = (ArmJointNames.with_prefix("left_"), ArmJointNames.with_prefix("right_"))
        for index in range(BURST):
            q = np.full(6, index / BURST)
            publisher.publish(arms_to_joint_state(q, q, *names))
        time.sleep(1.0)  # the burst is delivered to the subscription while nothing takes from it
        while recorder.recorder.status().topics[TOPIC].received < BURST and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        counts = recorder.recorder.status().topics[TOPIC]
        recorder.recorder.stop(success=True)
    finally:
        executor.shutdown()
        recorder.destroy_node()
        publisher_node.destroy_node()
    assert (counts.received, counts.recorded, counts.dropped) == (BURST, BURST, 0)


def test_a_stop_signal_keeps_every_message_published_before_it(tmp_path, rclpy_context, start_cli):
    """SIGINT to `pa-bicoop record`: what a 100 Hz stream published before the signal is all in
    the bag (rclpy's own handler ended the spin at once and lost the last ~170 ms)."""
    import signal

    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from rosbags.highlevel import AnyReader
    from sensor_msgs.msg import JointState

    rclpy = rclpy_context
    node = rclpy.create_node("recorder_signal_test")
    publisher = node.create_publisher(JointState, TOPIC, QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    recorder = start_cli("record", "--out", str(tmp_path), "--autostart", "--no-recover",
                         "--topic", f"{TOPIC}:sensor_msgs/msg/JointState")
    try:
        deadline = time.monotonic() + 30.0
        while publisher.get_subscription_count() == 0:
            assert time.monotonic() < deadline and recorder.poll() is None, "the recorder did not subscribe"
            time.sleep(0.05)
        index, signalled_at = 0, None
        start = time.monotonic()
        while time.monotonic() < start + 2.5:
            if signalled_at is None and time.monotonic() > start + 1.5:
                for _ in range(BURST):  # a burst just before the signal: still on its way when it comes
                    publisher.publish(JointState(name=["a"], position=[float(index)]))
                    index += 1
                recorder.send_signal(signal.SIGINT)
                signalled_at = index  # every message before this one was published before the signal
            publisher.publish(JointState(name=["a"], position=[float(index)]))
            index += 1
            time.sleep(0.01)
        _, errors = recorder.communicate(timeout=30)
    finally:
        node.destroy_node()
    assert recorder.returncode == 0 and "Traceback" not in errors, errors
    with AnyReader([tmp_path / "episode_0000"]) as reader:
        recorded = {int(reader.deserialize(raw, connection.msgtype).position[0])
                    for connection, _, raw in reader.messages()}
    first = min(recorded)  # the recorder subscribes a moment after the publisher appears
    missing = set(range(first, signalled_at)) - recorded
    assert not missing, f"{len(missing)} messages published before SIGINT are not in the bag: {sorted(missing)[:10]}"


def test_the_status_line_rate_starts_again_with_each_episode():
    def status(episode, received):
        return RecorderStatus(True, Path(episode), 0, {"/joint_states": TopicCounts(received, received)})

    # 2 s apart: 200 more messages in the same episode is 100 Hz; 30 in a new one, counted from 0.
    same_episode = format_status(status("episode_0000", 400), status("episode_0000", 200), 2.0)
    assert "/joint_states 100.0 Hz 400 rec" in same_episode
    next_episode = format_status(status("episode_0001", 30), status("episode_0000", 400), 2.0)
    assert "/joint_states 15.0 Hz 30 rec" in next_episode
