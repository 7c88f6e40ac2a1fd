"""Depth stored as 16UC1 millimetres: the rounding and invalid-depth rule, the bag's messages, the metadata."""

import math

import numpy as np
import yaml
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import Image, JointState

from pa_bicoop_ros.data.depth_storage import CONVERSION, metres_to_millimetres
from pa_bicoop_ros.data.episodes import EpisodeMetadata, metadata_path
from pa_bicoop_ros.data.recorder import EpisodeRecorder
from pa_bicoop_ros.messages.image import image_to_depth_m, numpy_to_image

DEPTH, COLOR, JOINTS = "/camera/depth/image_raw", "/camera/color/image_raw", "/joint_states"
TOPICS = {DEPTH: "sensor_msgs/msg/Image", COLOR: "sensor_msgs/msg/Image", JOINTS: "sensor_msgs/msg/JointState"}


def test_metres_become_rounded_millimetres_and_invalid_depth_becomes_zero():
    metres = np.array([1.0, 0.2346, 1.2344, 0.0004, 0.0, -0.1, math.nan, math.inf, -math.inf, 65.535, 65.6],
                      dtype=np.float32)
    assert metres_to_millimetres(metres).tolist() == [1000, 235, 1234, 0, 0, 0, 0, 0, 0, 65535, 0]
    assert metres_to_millimetres(metres).dtype == np.uint16


def _big_endian_padded_depth(depth_m: np.ndarray) -> Image:
    """A 32FC1 image as another driver may send it: big-endian, rows padded to 8 bytes more."""
    height, width = depth_m.shape
    rows = np.zeros((height, width * 4 + 8), dtype=np.uint8)
    rows[:, :width * 4] = depth_m.astype(">f4").view(np.uint8).reshape(height, width * 4)
    return Image(height=height, width=width, encoding="32FC1", is_bigendian=1, step=width * 4 + 8,
                 data=rows.tobytes())


def _bag_messages(episode):
    with Reader(episode) as reader:
        return [(connection.topic, bytes(data)) for connection, _, data in reader.messages()]


def test_recorded_32fc1_depth_is_stored_as_millimetres_others_unchanged(tmp_path):
    rng = np.random.default_rng(1)
    depth_m = rng.uniform(0.2, 3.0, (6, 8)).astype(np.float32)
    depth_m[0, 0], depth_m[1, 2], depth_m[5, 7], depth_m[3, 3] = math.nan, math.inf, 70.0, -0.5
    color = serialize_message(numpy_to_image(rng.integers(0, 256, (6, 8, 3), dtype=np.uint8), "rgb8"))
    depth16 = serialize_message(numpy_to_image(rng.integers(0, 4000, (6, 8), dtype=np.uint16), "16UC1"))
    joints = serialize_message(JointState(name=["a"], position=[0.5]))
    incoming = [(DEPTH, serialize_message(numpy_to_image(depth_m, "32FC1"))),
                (DEPTH, serialize_message(_big_endian_padded_depth(depth_m))),
                (DEPTH, depth16), (COLOR, color), (JOINTS, joints)]

    recorder = EpisodeRecorder(tmp_path, TOPICS, depth_millimetres=True)
    episode = recorder.start(EpisodeMetadata(task="lift_tray"))
    # Written at the start: an episode recovered after a crash says how its depth was stored too.
    assert EpisodeMetadata.read(metadata_path(episode)).depth_conversion == CONVERSION
    for index, (topic, data) in enumerate(incoming):
        assert recorder.on_message(topic, data, 1000 * (index + 1))
    recorder.stop(success=True)

    stored = _bag_messages(episode)
    assert [topic for topic, _ in stored] == [topic for topic, _ in incoming]
    valid = np.isfinite(depth_m) & (depth_m > 0) & (depth_m <= 65.535)
    for _, data in stored[:2]:
        image = deserialize_message(data, Image)
        assert (image.encoding, image.step, image.is_bigendian) == ("16UC1", 16, 0)
        # What dataset building reads (messages.image.image_to_depth_m): metres again, to the millimetre.
        read_back = image_to_depth_m(image)
        assert np.all(np.abs(read_back[valid] - depth_m[valid]) <= 0.0005 + 1e-6)
        assert np.all(read_back[~valid] == 0)
    assert stored[2:] == incoming[2:]  # already millimetres, colour, joints: the bytes as they came

    metadata = EpisodeMetadata.read(metadata_path(episode))
    assert (metadata.depth_conversion, metadata.converted_depth) == (CONVERSION, {DEPTH: 2})
    custom = yaml.safe_load((episode / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["custom_data"]
    assert custom["depth_conversion"] == CONVERSION


def test_without_the_option_depth_is_stored_as_it_came(tmp_path):
    data = serialize_message(numpy_to_image(np.full((2, 3), 1.5, dtype=np.float32), "32FC1"))
    recorder = EpisodeRecorder(tmp_path, TOPICS)
    episode = recorder.start()
    recorder.on_message(DEPTH, data, 1)
    recorder.stop()
    assert _bag_messages(episode) == [(DEPTH, data)]
    metadata = EpisodeMetadata.read(metadata_path(episode))
    assert (metadata.depth_conversion, metadata.converted_depth) == ("", {})


def test_an_episode_cut_off_mid_recording_recovers_with_its_depth_conversion(tmp_path):
    import shutil
    import time

    from pa_bicoop_ros.data.bag_recovery import recover_bag

    depth_m = np.full((4, 5), 0.75, dtype=np.float32)
    recorder = EpisodeRecorder(tmp_path / "live", TOPICS, depth_millimetres=True)
    episode = recorder.start(EpisodeMetadata(task="lift_tray"))
    for index in range(3):
        recorder.on_message(DEPTH, serialize_message(numpy_to_image(depth_m, "32FC1")), 1000 * (index + 1))
    time.sleep(1.0)  # past the 0.25 s flush: the chunk is in the file
    # What a crash now leaves on disk: the bag folder without metadata.yaml, and the sidecar.
    crashed = tmp_path / "crashed"
    crashed.mkdir()
    shutil.copytree(episode, crashed / episode.name)
    shutil.copy(metadata_path(episode), metadata_path(crashed / episode.name))
    recorder.stop()

    recover_bag(crashed / episode.name)
    stored = _bag_messages(crashed / episode.name)
    assert len(stored) == 3
    assert all(deserialize_message(data, Image).encoding == "16UC1" for _, data in stored)
    assert EpisodeMetadata.read(metadata_path(crashed / episode.name)).depth_conversion == CONVERSION
    bag_metadata = yaml.safe_load((crashed / episode.name / "metadata.yaml").read_text())
    assert bag_metadata["rosbag2_bagfile_information"]["custom_data"]["depth_conversion"] == CONVERSION
