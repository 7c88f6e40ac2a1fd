"""`pa-bicoop bench record`: does the recorder keep up with two cameras and the joint states?

Through real DDS on this host: this process publishes two 640x480 rgb8 image streams at 30 Hz and
joint states at 100 Hz (reliable, as a camera driver configured for recording would), a recorder
runs as its own process (`pa-bicoop record`), and afterwards the bag is counted:
published, recorded, lost = published - recorded.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from pa_bicoop_ros.resources import fastdds_profile_file

IMAGE_TOPICS = ("/bench/camera0/image_raw", "/bench/camera1/image_raw")
JOINT_TOPIC = "/bench/joint_states"
IMAGE_RATE_HZ = 30.0
JOINT_RATE_HZ = 100.0
IMAGE_SHAPE = (480, 640, 3)
_PROFILE_VARIABLE = "FASTRTPS_DEFAULT_PROFILES_FILE"


def record_benchmark(args: argparse.Namespace) -> dict:
    duration_s = args.duration if args.duration is not None else 60.0
    previous = os.environ.get(_PROFILE_VARIABLE)
    os.environ[_PROFILE_VARIABLE] = previous or str(fastdds_profile_file())  # this process and the recorder's
    try:
        with tempfile.TemporaryDirectory(prefix="pa_bicoop_bench_record_") as folder:
            return _measure(Path(folder), duration_s)
    finally:
        if previous is None:
            del os.environ[_PROFILE_VARIABLE]


def _measure(folder: Path, duration_s: float) -> dict:
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosbags.rosbag2 import Reader
    from sensor_msgs.msg import Image, JointState

    from pa_bicoop_ros.messages.image import numpy_to_image
    from pa_bicoop_ros.messages.joint_state import ArmJointNames, arms_to_joint_state

    topics = [f"{t}:sensor_msgs/msg/Image" for t in IMAGE_TOPICS] + [f"{JOINT_TOPIC}:sensor_msgs/msg/JointState"]
    recorder = subprocess.Popen(
        [sys.executable, "-m", "pa_bicoop_ros.cli.main", "record", "--out", str(folder), "--autostart",
         "--status-period", "5", *[arg for topic in topics for arg in ("--topic", topic)]],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )
    rclpy.init()
    node = rclpy.create_node("record_benchmark_publisher")
    # One second of history per stream: a recorder that briefly falls behind catches up instead of
    # losing (30 samples were 0.3 s of joint states, overrun on a loaded machine).
    def one_second_of(rate_hz: float) -> QoSProfile:
        return QoSProfile(depth=int(rate_hz), history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)

    image_publishers = [node.create_publisher(Image, topic, one_second_of(IMAGE_RATE_HZ)) for topic in IMAGE_TOPICS]
    joint_publisher = node.create_publisher(JointState, JOINT_TOPIC, one_second_of(JOINT_RATE_HZ))
    published = {topic: 0 for topic in (*IMAGE_TOPICS, JOINT_TOPIC)}
    try:
        deadline = time.monotonic() + 30.0
        publishers = [*image_publishers, joint_publisher]
        while not all(p.get_subscription_count() for p in publishers):
            if time.monotonic() > deadline or recorder.poll() is not None:
                raise RuntimeError(f"the recorder did not subscribe: {recorder.stderr.read() if recorder.poll() is not None else 'timeout'}")
            time.sleep(0.05)
        rng = np.random.default_rng(0)
        images = [numpy_to_image(rng.integers(0, 256, IMAGE_SHAPE, dtype=np.uint8), "rgb8") for _ in IMAGE_TOPICS]
        names = (ArmJointNames.with_prefix("left_"), ArmJointNames.with_prefix("right_"))
        start = time.monotonic()
        next_image, next_joint = start, start
        while (now := time.monotonic()) < start + duration_s:
            if now >= next_image:
                for topic, publisher, image in zip(IMAGE_TOPICS, image_publishers, images):
                    publisher.publish(image)
                    published[topic] += 1
                next_image += 1.0 / IMAGE_RATE_HZ
            if now >= next_joint:
                q = np.full(6, np.sin(now))
                joint_publisher.publish(arms_to_joint_state(q, q, *names))
                published[JOINT_TOPIC] += 1
                next_joint += 1.0 / JOINT_RATE_HZ
            time.sleep(max(0.0, min(next_image, next_joint) - time.monotonic()))
        time.sleep(1.0)  # let the last messages arrive
    finally:
        node.destroy_node()
        rclpy.shutdown()
        recorder.send_signal(signal.SIGINT)
        recorder.wait(timeout=60)
    with Reader(folder / "episode_0000") as reader:
        recorded = {topic: 0 for topic in published}
        for connection in reader.connections:
            recorded[connection.topic] += connection.msgcount
    figures = {
        "duration_s": duration_s,
        "published": sum(published.values()),
        "recorded": sum(recorded.values()),
        "lost": sum(published.values()) - sum(recorded.values()),
    }
    for topic in published:
        figures[f"lost{topic.replace('/', '_')}"] = published[topic] - recorded[topic]
    figures["image_mb_per_s"] = round(len(IMAGE_TOPICS) * IMAGE_RATE_HZ * np.prod(IMAGE_SHAPE) / 1e6, 1)
    return figures
