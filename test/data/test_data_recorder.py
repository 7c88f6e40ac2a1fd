"""The recorder core: bytes in, the same bytes in the bag; numbering, metadata, discard, drops."""

import pytest
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from pa_bicoop_ros.data.episodes import EpisodeMetadata, list_episodes, metadata_path
from pa_bicoop_ros.data.recorder import EpisodeRecorder, RecorderError

TOPICS = {"/instruction": "std_msgs/msg/String", "/joint_states": "sensor_msgs/msg/JointState"}


def read_bag(path):
    with Reader(path) as reader:
        return [(connection.topic, timestamp, bytes(data)) for connection, timestamp, data in reader.messages()]


def sample_messages(count):
    messages = []
    for index in range(count):
        if index % 3 == 0:
            messages.append(("/instruction", serialize_message(String(data=f"lift the tray {index}"))))
        else:
            state = JointState(name=["a", "b"], position=[0.1 * index, -0.2 * index])
            messages.append(("/joint_states", serialize_message(state)))
    return messages


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_recorded_bag_holds_exactly_the_acknowledged_bytes(tmp_path, storage):
    recorder = EpisodeRecorder(tmp_path, TOPICS, storage=storage)
    episode = recorder.start(EpisodeMetadata(task="lift_tray", instruction="lift the tray", seed=3))
    messages = sample_messages(30)
    for index, (topic, data) in enumerate(messages):
        assert recorder.on_message(topic, data, 1_000_000 * (index + 1))
    assert recorder.stop(success=True, notes="clean") == episode
    assert read_bag(episode) == [(topic, 1_000_000 * (i + 1), data) for i, (topic, data) in enumerate(messages)]
    metadata = EpisodeMetadata.read(metadata_path(episode))
    assert (metadata.task, metadata.seed, metadata.success, metadata.notes) == ("lift_tray", 3, True, "clean")
    assert metadata.message_counts == {"/instruction": 10, "/joint_states": 20}


def test_numbering_resumes_and_never_overwrites(tmp_path):
    recorder = EpisodeRecorder(tmp_path, TOPICS)
    first = recorder.start()
    recorder.stop()
    second = recorder.start()
    recorder.on_message("/instruction", serialize_message(String(data="x")), 5)
    recorder.discard()
    assert not second.exists()
    third = recorder.start()
    recorder.stop()
    assert (first.name, second.name, third.name) == ("episode_0000", "episode_0001", "episode_0001")
    # A new recorder on the same folder continues after the highest episode.
    again = EpisodeRecorder(tmp_path, TOPICS)
    assert again.start().name == "episode_0002"
    again.stop()
    assert [bag.name for bag in list_episodes(tmp_path)] == ["episode_0000", "episode_0001", "episode_0002"]


def test_messages_outside_an_episode_are_counted_not_recorded(tmp_path):
    recorder = EpisodeRecorder(tmp_path, TOPICS)
    assert not recorder.on_message("/instruction", b"\x00\x01", 1)
    status = recorder.status()
    assert (status.topics["/instruction"].received, status.topics["/instruction"].ignored) == (1, 1)
    with pytest.raises(RecorderError, match="not recording"):
        recorder.stop()
    recorder.start()
    with pytest.raises(RecorderError, match="already recording"):
        recorder.start()
    recorder.stop()


def test_a_full_queue_refuses_and_counts_instead_of_losing_silently(tmp_path):
    recorder = EpisodeRecorder(tmp_path, TOPICS, queue_limit_bytes=0)
    episode = recorder.start()
    assert not recorder.on_message("/joint_states", serialize_message(JointState()), 1)
    assert recorder.status().topics["/joint_states"].dropped == 1
    recorder.stop()
    assert read_bag(episode) == []


def test_bad_settings_are_refused(tmp_path):
    with pytest.raises(ValueError, match="storage must be one of"):
        EpisodeRecorder(tmp_path, TOPICS, storage="rosbag1")
    with pytest.raises(ValueError, match="no topics"):
        EpisodeRecorder(tmp_path, {})


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_latched_topics_are_marked_in_the_bag_and_replayed_latched(tmp_path, storage):
    from pa_bicoop_ros.data.player import BagPlayer, PlaybackOptions

    recorder = EpisodeRecorder(tmp_path, TOPICS, storage=storage)
    recorder.latched_topics.add("/instruction")
    episode = recorder.start()
    recorder.on_message("/instruction", serialize_message(String(data="lift the tray")), 1)
    recorder.stop(success=True)
    assert BagPlayer(episode).latched_topics == {"/instruction"}
    remapped = BagPlayer(episode, PlaybackOptions(remap={"/instruction": "/replay/instruction"}))
    assert remapped.latched_topics == {"/replay/instruction"}


@pytest.mark.parametrize("compression", ["lz4", "zstd"])
def test_compressed_chunks_read_back_unchanged(tmp_path, compression):
    recorder = EpisodeRecorder(tmp_path, TOPICS, compression=compression)
    episode = recorder.start()
    messages = sample_messages(30)
    for index, (topic, data) in enumerate(messages):
        recorder.on_message(topic, data, 1_000_000 * (index + 1))
    recorder.stop()
    assert read_bag(episode) == [(topic, 1_000_000 * (i + 1), data) for i, (topic, data) in enumerate(messages)]
    with pytest.raises(ValueError, match="mcap storage only"):
        EpisodeRecorder(tmp_path, TOPICS, storage="sqlite3", compression="lz4")


def test_a_maximum_rate_keeps_one_message_a_period_and_counts_the_rest(tmp_path):
    from pa_bicoop_ros.nodes.parameters import ParameterError
    from pa_bicoop_ros.nodes.recorder_node import parse_max_rates

    rates = parse_max_rates(["/joint_states:10"])
    recorder = EpisodeRecorder(tmp_path, TOPICS, max_rates=rates)
    episode = recorder.start()
    data = serialize_message(JointState())
    # 30 Hz with 2 ms of jitter for one second: every third message is kept.
    kept = [recorder.on_message("/joint_states", data, index * 33_333_333 + (index % 2) * 2_000_000)
            for index in range(30)]
    assert sum(kept) == 10 and kept[::3] == [True] * 10
    assert recorder.on_message("/instruction", serialize_message(String(data="x")), 5)  # not limited
    counts = recorder.status().topics["/joint_states"]
    assert (counts.recorded, counts.rate_limited, counts.dropped) == (10, 20, 0)
    recorder.stop()
    assert len([topic for topic, _, _ in read_bag(episode) if topic == "/joint_states"]) == 10
    with pytest.raises(ParameterError, match="expected TOPIC:HZ"):
        parse_max_rates(["/joint_states"])
    with pytest.raises(ValueError, match="not recorded"):
        EpisodeRecorder(tmp_path, TOPICS, max_rates={"/camera": 10.0})


def test_the_episode_metadata_is_on_disk_from_the_start_and_in_the_bag(tmp_path):
    import yaml

    recorder = EpisodeRecorder(tmp_path, TOPICS)
    episode = recorder.start(EpisodeMetadata(task="push_box", instruction="push the box", seed=4))
    assert EpisodeMetadata.read(metadata_path(episode)).task == "push_box"  # a crash keeps it
    recorder.stop(success=False)
    custom = yaml.safe_load((episode / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["custom_data"]
    assert custom == {"task": "push_box", "instruction": "push the box", "seed": "4", "success": "false",
                      "notes": "", "recovered": "false"}
