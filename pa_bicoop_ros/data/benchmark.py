"""`pa-bicoop bench record [--config NAME]`: does the recorder keep up with the cameras and the joints?

Through real DDS on this host: this process publishes the scenario's image streams at 30 Hz and
joint states at 100 Hz (reliable, as a camera driver configured for recording would), a recorder
runs as its own process (`pa-bicoop record`), and afterwards the bag is counted:
published, recorded, lost = published - recorded; with the bytes on disk per second, the
compression ratio (message bytes / file bytes) and the recorder's largest queue.

Scenarios: `stereo` (default): two 640x480 rgb8 cameras. `rgbd`: one RealSense-class camera,
1280x720 rgb8 colour + 32FC1 depth (about 190 MB/s), stored as it comes. `rgbd_mm`: the same,
the recorder storing the depth as 16UC1 millimetres (`--depth-mm`, about 140 MB/s to store);
`rgbd_mm_lz4`, `rgbd_mm_zstd`: with lz4 or zstd chunks too (millimetre depth compresses about 2:1
with lz4 and 3:1 with zstd; the noisy colour barely does). `rgbd16`: 16UC1 millimetre depth published, as a RealSense
driver does (about 140 MB/s). `rgbd_zstd`, `rgbd16_zstd`: with zstd chunks. `rgbd_10hz`: rgbd
with both image topics limited to 10 Hz (`--max-rate`), what the keyframe policy needs; what the
limit leaves out is counted apart from what is lost. The colour image is a smooth gradient with
sensor-like noise and the depth a tilted plane with noise, so compression sees camera-like data
(not the best case of a constant image, nor the worst of pure noise).

Figures: image_mb_per_s (published), stored_mb_per_s (the images as the bag holds them: after a
depth conversion), disk_mb_per_s (the bag file's growth), compression_ratio (stored / disk: the
chunk compression alone).
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pa_bicoop_ros.data.episodes import EpisodeMetadata, metadata_path
from pa_bicoop_ros.errors import InputError
from pa_bicoop_ros.resources import fastdds_profile_file

JOINT_TOPIC = "/bench/joint_states"
IMAGE_RATE_HZ = 30.0
JOINT_RATE_HZ = 100.0
_PROFILE_VARIABLE = "FASTRTPS_DEFAULT_PROFILES_FILE"
_QUEUE = re.compile(r"queue ([0-9.]+) MB")
_TOTALS = re.compile(r"(\S+) (\d+) received (\d+) recorded (\d+) dropped (\d+) rate-limited")


@dataclass(frozen=True)
class Scenario:
    images: dict[str, tuple[int, int, str]]  # topic -> (height, width, encoding)
    compression: str  # the recorder's --compression
    max_rates: tuple[str, ...] = ()  # the recorder's --max-rate entries
    depth_mm: bool = False  # the recorder's --depth-mm


_RGBD = {"/bench/camera/color/image_raw": (720, 1280, "rgb8"), "/bench/camera/depth/image_raw": (720, 1280, "32FC1")}
_RGBD16 = {"/bench/camera/color/image_raw": (720, 1280, "rgb8"), "/bench/camera/depth/image_raw": (720, 1280, "16UC1")}
SCENARIOS = {
    "stereo": Scenario({"/bench/camera0/image_raw": (480, 640, "rgb8"),
                        "/bench/camera1/image_raw": (480, 640, "rgb8")}, "none"),
    "rgbd": Scenario(_RGBD, "none"),
    "rgbd_mm": Scenario(_RGBD, "none", depth_mm=True),
    "rgbd_mm_lz4": Scenario(_RGBD, "lz4", depth_mm=True),
    "rgbd_mm_zstd": Scenario(_RGBD, "zstd", depth_mm=True),
    "rgbd_zstd": Scenario(_RGBD, "zstd"),
    "rgbd16": Scenario(_RGBD16, "none"),
    "rgbd16_zstd": Scenario(_RGBD16, "zstd"),
    "rgbd_10hz": Scenario(_RGBD, "none", tuple(f"{topic}:10" for topic in _RGBD)),
}


def record_benchmark(args: argparse.Namespace) -> dict:
    duration_s = args.duration if args.duration is not None else 60.0
    name = getattr(args, "config", None) or "stereo"
    if name not in SCENARIOS:
        raise InputError(f"bench record: --config must be one of {', '.join(SCENARIOS)}, got {name!r}")
    previous = os.environ.get(_PROFILE_VARIABLE)
    os.environ[_PROFILE_VARIABLE] = previous or str(fastdds_profile_file())  # this process and the recorder's
    try:
        with tempfile.TemporaryDirectory(prefix="pa_bicoop_bench_record_") as folder:
            return {"scenario": name, **_measure(Path(folder), duration_s, SCENARIOS[name])}
    finally:
        if previous is None:
            del os.environ[_PROFILE_VARIABLE]


def _camera_like(height: int, width: int, encoding: str, rng: np.random.Generator) -> np.ndarray:
    """A smooth image with sensor noise: colour a gradient, depth a tilted plane (m or mm)."""
    rows, columns = np.mgrid[0:height, 0:width]
    if encoding == "rgb8":
        base = np.stack([columns * 200 / width, rows * 200 / height, (rows + columns) * 100 / (height + width)], -1)
        return np.clip(base + rng.normal(0, 2, base.shape), 0, 255).astype(np.uint8)
    metres = 0.6 + 0.4 * rows / height + rng.normal(0, 0.002, (height, width))
    return metres.astype(np.float32) if encoding == "32FC1" else (metres * 1000).astype(np.uint16)


def _measure(folder: Path, duration_s: float, scenario: Scenario) -> dict:
    import rclpy
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rosbags.rosbag2 import Reader
    from sensor_msgs.msg import Image, JointState

    from pa_bicoop_ros.messages.image import numpy_to_image
    from pa_bicoop_ros.messages.joint_state import ArmJointNames, arms_to_joint_state

    image_topics = tuple(scenario.images)
    topics = [f"{t}:sensor_msgs/msg/Image" for t in image_topics] + [f"{JOINT_TOPIC}:sensor_msgs/msg/JointState"]
    recorder = subprocess.Popen(
        [sys.executable, "-m", "pa_bicoop_ros.cli.main", "record", "--out", str(folder), "--autostart",
         "--status-period", "1", "--compression", scenario.compression, "--no-recover",
         *(["--depth-mm"] if scenario.depth_mm else []),
         *[arg for entry in scenario.max_rates for arg in ("--max-rate", entry)],
         *[arg for topic in topics for arg in ("--topic", topic)]],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )
    rclpy.init()
    node = rclpy.create_node("record_benchmark_publisher")
    # One second of history per stream: a recorder that briefly falls behind catches up instead of
    # losing (30 samples were 0.3 s of joint states, overrun on a loaded machine).
    def one_second_of(rate_hz: float) -> QoSProfile:
        return QoSProfile(depth=int(rate_hz), history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE)

    image_publishers = [node.create_publisher(Image, topic, one_second_of(IMAGE_RATE_HZ)) for topic in image_topics]
    joint_publisher = node.create_publisher(JointState, JOINT_TOPIC, one_second_of(JOINT_RATE_HZ))
    published = {topic: 0 for topic in (*image_topics, JOINT_TOPIC)}
    try:
        deadline = time.monotonic() + 30.0
        publishers = [*image_publishers, joint_publisher]
        while not all(p.get_subscription_count() for p in publishers):
            if time.monotonic() > deadline or recorder.poll() is not None:
                said = recorder.stderr.read() if recorder.poll() is not None else "timeout"
                raise RuntimeError(f"the recorder did not subscribe: {said}")
            time.sleep(0.05)
        rng = np.random.default_rng(0)
        images = [numpy_to_image(_camera_like(height, width, encoding, rng), encoding)
                  for height, width, encoding in scenario.images.values()]
        image_sizes = {topic: len(image.data) for topic, image in zip(image_topics, images)}
        stored_sizes = {topic: image.height * image.width * 2 if scenario.depth_mm and image.encoding == "32FC1"
                        else len(image.data) for topic, image in zip(image_topics, images)}
        names = (ArmJointNames.with_prefix("left_"), ArmJointNames.with_prefix("right_"))
        start = time.monotonic()
        next_image, next_joint = start, start
        while (now := time.monotonic()) < start + duration_s:
            if now >= next_image:
                for topic, publisher, image in zip(image_topics, image_publishers, images):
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
        _, log = recorder.communicate(timeout=120)
    bag = folder / "episode_0000"
    with Reader(bag) as reader:
        recorded = {topic: 0 for topic in published}
        for connection in reader.connections:
            recorded[connection.topic] += connection.msgcount
    totals = {topic: (int(dropped), int(limited)) for topic, _, _, dropped, limited in _TOTALS.findall(log)}
    rate_limited = {topic: totals.get(topic, (0, 0))[1] for topic in published}
    figures = {
        "duration_s": duration_s,
        "published": sum(published.values()),
        "recorded": sum(recorded.values()),
        "rate_limited": sum(rate_limited.values()),  # left out by choice (--max-rate), not lost
        "lost": sum(published.values()) - sum(recorded.values()) - sum(rate_limited.values()),
        "dropped_by_recorder": sum(dropped for dropped, _ in totals.values()),  # its queue was full
    }
    for topic in published:
        figures[f"lost{topic.replace('/', '_')}"] = published[topic] - recorded[topic] - rate_limited[topic]
    file_bytes = sum(path.stat().st_size for path in bag.glob("*.mcap"))
    stored_bytes = sum(recorded[topic] * size for topic, size in stored_sizes.items())  # the joints are noise
    figures["image_mb_per_s"] = round(sum(published[t] * size for t, size in image_sizes.items()) / duration_s / 1e6, 1)
    figures["stored_mb_per_s"] = round(stored_bytes / duration_s / 1e6, 1)
    figures["disk_mb_per_s"] = round(file_bytes / duration_s / 1e6, 1)
    figures["compression_ratio"] = round(stored_bytes / file_bytes, 2) if file_bytes else 0.0
    figures["depth_converted"] = sum(EpisodeMetadata.read(metadata_path(bag)).converted_depth.values())
    figures["peak_queue_mb"] = max((float(size) for size in _QUEUE.findall(log)), default=0.0)
    return figures
