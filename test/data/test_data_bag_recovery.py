"""Crash-safe recording: a recorder killed at any moment leaves a bag `recover_bag` makes whole."""

import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from pa_bicoop_ros.data.bag_recovery import RecoveryError, recover_bag, unfinished_bags
from pa_bicoop_ros.data.episodes import EpisodeMetadata, metadata_path
from pa_bicoop_ros.data.mcap_storage import DurableWriter

KILLS = 10
DRIVER = Path(__file__).with_name("recording_to_kill.py")
STORE = get_typestore(Stores.ROS2_JAZZY)
TOPICS = {"/camera/color/image_raw", "/joint_states"}  # what recording_to_kill.py records


def read_all(bag):
    with AnyReader([Path(bag)], default_typestore=STORE) as reader:
        return [(connection.topic, timestamp) for connection, timestamp, _ in reader.messages()]


def test_a_recording_killed_at_a_random_moment_loses_at_most_its_last_second(tmp_path):
    """KILLS recordings side by side (one process each), each killed at a random moment of its own."""
    rng = random.Random(os.getpid())
    drivers = [subprocess.Popen([sys.executable, str(DRIVER), str(tmp_path / f"run{attempt}")], stdout=subprocess.PIPE,
                                text=True) for attempt in range(KILLS)]
    try:
        episodes, kill_at, early_lines = [], [], []
        for driver in drivers:
            first = driver.stdout.readline()
            assert first.startswith("started"), first
            episodes.append(Path(first.split()[1]))
            # The kill falls 1.1-2 s after the recorder has acknowledged both topics: on a loaded
            # machine its first messages may come well after "started".
            early_lines.append(lines_until_each_topic_acknowledged(driver))
            kill_at.append(time.monotonic() + rng.uniform(1.1, 2.0))
        killed_ns = [0] * KILLS
        for attempt in sorted(range(KILLS), key=kill_at.__getitem__):
            time.sleep(max(0.0, kill_at[attempt] - time.monotonic()))
            killed_ns[attempt] = time.time_ns()
            drivers[attempt].send_signal(signal.SIGKILL)
    finally:
        for driver in drivers:
            driver.kill()
    for attempt, (driver, episode) in enumerate(zip(drivers, episodes)):
        out = tmp_path / f"run{attempt}"
        # What follows the last newline is a line the kill cut off: not acknowledged.
        acknowledged = [line.split() for line in early_lines[attempt] + driver.communicate()[0].split("\n")[:-1]]
        assert unfinished_bags(out) == [episode]
        report = recover_bag(episode)
        recorded = set(read_all(episode))
        must_have = {(topic, int(stamp)) for topic, stamp in acknowledged
                     if int(stamp) < killed_ns[attempt] - 1_000_000_000}
        assert {topic for topic, _ in must_have} == TOPICS
        missing = must_have - recorded
        assert not missing, f"kill {attempt}: {len(missing)} messages older than 1 s lost ({report.summary()})"
        # Nothing is made up: the kill may fall between a message's write and the driver's line
        # for it, so the driver's last message may be in the bag unacknowledged; no other may.
        unacknowledged = recorded - {(topic, int(stamp)) for topic, stamp in acknowledged}
        last_acknowledged = max(int(stamp) for _, stamp in acknowledged)
        assert len(unacknowledged) <= 1 and all(stamp > last_acknowledged for _, stamp in unacknowledged), (
            f"kill {attempt}: {sorted(unacknowledged)} in the bag, never acknowledged")
        episode_metadata = EpisodeMetadata.read(metadata_path(episode))
        assert (episode_metadata.task, episode_metadata.seed, episode_metadata.recovered) == ("lift_tray", 7, True)
        assert sum(episode_metadata.message_counts.values()) == len(recorded)
        custom = yaml.safe_load((episode / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["custom_data"]
        assert (custom["task"], custom["seed"], custom["recovered"]) == ("lift_tray", "7", "true")
        assert unfinished_bags(out) == []


def lines_until_each_topic_acknowledged(driver) -> list[str]:
    """The driver's `TOPIC STAMP_NS` lines up to its first acknowledgement of every topic."""
    lines, seen = [], set()
    while seen != TOPICS:
        line = driver.stdout.readline()
        assert line.endswith("\n"), f"the recording ended before acknowledging {sorted(TOPICS - seen)}"
        lines.append(line[:-1])
        seen.add(line.split()[0])
    return lines


def write_bag(path, count, chunk_bytes):
    """A complete bag of `count` strings, closed normally, in chunks of about chunk_bytes."""
    msgtype = "std_msgs/msg/String"
    with DurableWriter(path, chunk_bytes=chunk_bytes) as writer:
        connection = writer.add_connection("/instruction", msgtype, typestore=STORE)
        for index in range(count):
            msg = STORE.types[msgtype](data=f"message {index}")
            writer.write(connection, 1_000 + index, bytes(STORE.serialize_cdr(msg, msgtype)))
    return path / f"{path.name}.mcap"


def test_a_file_cut_anywhere_recovers_every_complete_chunk(tmp_path):
    reference = write_bag(tmp_path / "reference", 200, chunk_bytes=1500)
    data = reference.read_bytes()
    # Every cut point of one region: mid-chunk, mid-index, at a record boundary, inside the summary.
    for cut in list(range(len(data) // 3, len(data) // 3 + 400, 7)) + [len(data) - 10, len(data)]:
        bag = tmp_path / f"cut_{cut}"
        bag.mkdir()
        (bag / f"{bag.name}.mcap").write_bytes(data[:cut])
        recover_bag(bag)
        timestamps = [timestamp for _, timestamp in read_all(bag)]
        assert timestamps == list(range(1_000, 1_000 + len(timestamps))), cut  # a prefix, in order
        assert len(timestamps) >= (200 * cut / len(data)) - 40, cut  # all but the chunk that was cut
    assert len(read_all(tmp_path / f"cut_{len(data)}")) == 200


def test_recovery_refuses_what_it_cannot_do(tmp_path):
    complete = tmp_path / "complete"
    write_bag(complete, 3, chunk_bytes=1 << 20)
    with pytest.raises(RecoveryError, match="already has its metadata.yaml"):
        recover_bag(complete)
    garbage = tmp_path / "garbage"
    garbage.mkdir()
    (garbage / "garbage.mcap").write_bytes(os.urandom(100))
    with pytest.raises(RecoveryError, match="not an MCAP file"):
        recover_bag(garbage)
    with pytest.raises(RecoveryError, match="no .mcap file"):
        recover_bag(tmp_path / "nothing")


def test_bag_recover_command_and_the_recorders_offer(tmp_path, capsys):
    from pa_bicoop_ros.cli.bag import offer_recovery
    from pa_bicoop_ros.cli.main import main

    data = write_bag(tmp_path / "reference", 50, chunk_bytes=500).read_bytes()
    for name in ("episode_0000", "episode_0001"):
        (tmp_path / "demos" / name).mkdir(parents=True)
        (tmp_path / "demos" / name / f"{name}.mcap").write_bytes(data[: len(data) // 2])
    from pa_bicoop_ros.data.player import BagError, BagPlayer

    with pytest.raises(BagError, match="pa-bicoop bag recover"):  # replay and dataset build say what to do
        BagPlayer(tmp_path / "demos" / "episode_0000")
    offer_recovery(tmp_path / "demos", recover=False)
    assert "pa-bicoop bag recover" in capsys.readouterr().err
    assert main(["bag", "recover", str(tmp_path / "demos" / "episode_0000")]) == 0
    assert "recovered" in capsys.readouterr().err
    offer_recovery(tmp_path / "demos", recover=True)  # the one left
    assert unfinished_bags(tmp_path / "demos") == []
    assert EpisodeMetadata.read(metadata_path(tmp_path / "demos" / "episode_0001")).recovered
    assert main(["bag", "recover", str(tmp_path / "demos")]) == 2  # nothing left to do: a clear error
    assert "no unfinished bag" in capsys.readouterr().err
