"""`pa-bicoop sim record`: one lift_tray expert episode through sim_node, trajectory_node and the recorder,
with a recovery detour (sim.recovery_detours) that the dataset built from the bag leaves out.

The simulator is asked for ten times real time, more than the chain keeps up with on any 2-core machine:
sim_node slows down to real time while the trajectory node lags (sim.pacing), and every node of the chain is on
the simulated clock, so the episode, the messages' stamps, the frame spacing and the keyframes are those of a
real-time run. Without the pacing, a run of this test's episode then and the next (seeds 3 and 4) at this rate
failed both on their 20 s time limit, the second after 3 of the 5 keyframes the expert had then."""

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from pa_bicoop_ros.data.dataset import DatasetSettings, build_dataset
from pa_bicoop_ros.data.episodes import EpisodeMetadata, list_episodes, metadata_path
from pa_bicoop_ros.orchestration.expert_recording import recorded_topics


def test_sim_record_writes_one_bag_per_episode(cell, tmp_path, start_cli):
    out = tmp_path / "demos"
    # Seed 0 with a detour before every keyframe it can make one for: one, before the tray is gripped.
    process = start_cli("sim", "record", "--task", "lift_tray", "--episodes", "1", "--seed", "0", "--out", str(out),
                        "--camera-width", "32", "--camera-height", "24", "--compression", "zstd", "--rate-factor", "10",
                        "--detour-share", "1")
    stdout, stderr = process.communicate(timeout=150)
    logs = "\n".join(f"== {log.name}\n{log.read_text()[-3000:]}" for log in sorted((out / "logs").glob("*.log")))
    assert process.returncode == 0, f"{stdout}\n{stderr}\n{logs}"
    assert "seed 0: success" in stdout and "1/1 successful" in stdout, stdout

    (bag,) = list_episodes(out)
    metadata = EpisodeMetadata.read(metadata_path(bag))
    assert (metadata.task, metadata.seed, metadata.success) == ("lift_tray", 0, True)
    # The chunks are zstd-compressed (each chunk record names its compression), and read back below.
    assert b"zstd" in next(bag.glob("*.mcap")).read_bytes()
    assert metadata.instruction

    typestore = get_typestore(Stores.ROS2_JAZZY)
    topics = [entry.partition(":")[0] for entry in recorded_topics(cell)]
    counts = dict.fromkeys(topics, 0)
    joints, instructions, sizes, image_stamps, keyframe_stamps = [], [], set(), {}, []
    with Reader(bag) as reader:
        for connection, _, raw in reader.messages():
            counts[connection.topic] += 1
            if connection.topic == "/joint_states":
                joints.append(typestore.deserialize_cdr(raw, connection.msgtype).position)
            elif connection.topic == "/pa_bicoop/keyframe":
                stamp = typestore.deserialize_cdr(raw, connection.msgtype).header.stamp
                keyframe_stamps.append(stamp.sec * 10**9 + stamp.nanosec)
            elif connection.topic == "/instruction":
                instructions.append(typestore.deserialize_cdr(raw, connection.msgtype).data)
            elif connection.msgtype == "sensor_msgs/msg/Image":
                image = typestore.deserialize_cdr(raw, connection.msgtype)
                sizes.add((image.width, image.height, image.encoding))
                stamp = image.header.stamp
                image_stamps.setdefault(connection.topic, []).append(stamp.sec * 10**9 + stamp.nanosec)
    assert all(count > 0 for count in counts.values()), counts
    # The lift_tray expert's keyframes (approach, lower, close, lift) and the detour before the lowering,
    # whose span runs from its keyframe's stamp to the next keyframe's.
    assert counts["/pa_bicoop/keyframe"] == 5
    assert metadata.detours_ns == [tuple(keyframe_stamps[1:3])]
    assert instructions == [metadata.instruction]
    assert sizes == {(32, 24, "rgb8"), (32, 24, "32FC1")}
    joints = np.array(joints)
    arm = [index for index, name in enumerate(cell.joint_names) if "grip" not in name]
    assert np.ptp(joints[:, arm], axis=0).max() > 0.3  # the arms moved
    camera = next(iter(cell.cameras.values()))
    # Every frame from the recorder's start on: colour and depth share stamps, 0.1 s of simulated time
    # apart. The recording starts and stops between messages, not frames: on a loaded machine the
    # first or last frame's colour and depth may fall on either side of it (one once came 145 to 146).
    color, depth = (np.array(image_stamps[topic]) for topic in (camera.topics.color, camera.topics.depth))
    paired = np.intersect1d(color, depth)
    for stamps in (color, depth):
        unpaired = np.setdiff1d(stamps, paired)
        assert np.all((unpaired < paired[0]) | (unpaired > paired[-1])) and unpaired.size <= 2, unpaired
    assert abs(counts[camera.topics.camera_info] - paired.size) <= 2
    np.testing.assert_allclose(np.diff(paired) * 1e-9, 0.1, atol=1e-6)

    # The dataset finds the detour's stop among the keyframes and labels it with the keyframe after it.
    (built,) = build_dataset([out], tmp_path / "dataset", cell, DatasetSettings(max_points=256),
                             progress=lambda line: None).built
    detours = [index for index, keyframe in enumerate(built.keyframes) if keyframe["detour"]]
    assert len(detours) == 1 and 0 < detours[0] < len(built.keyframes) - 1
    assert built.samples == len(built.keyframes)
