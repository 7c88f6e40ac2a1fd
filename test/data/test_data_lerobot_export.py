"""`pa-bicoop dataset export-lerobot`: recorded episodes -> a LeRobot v2.1 dataset, read back with the
format's own readers (pyarrow for the tables, av for the videos) and compared with what the bags hold;
folders that cannot be exported are refused with nothing written."""

import json
import sys

import av
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from rclpy.serialization import deserialize_message
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import Image, JointState

from pa_bicoop_ros.cli.main import main
from pa_bicoop_ros.data.episodes import EpisodeMetadata
from pa_bicoop_ros.data.synthetic_episode import segment_trajectory, write_synthetic_episode

COLOR_TOPIC = "/camera/color/image_raw"


def reach_and_grasp(left_reach: float) -> np.ndarray:
    """The left arm reaches and closes its gripper, then rests: stop, gripper and last keyframes."""
    home = np.zeros(12)
    reach = home.copy()
    reach[[0, 1]] = left_reach, 0.4
    grasp = reach.copy()
    grasp[5] = 1.2
    return segment_trajectory(home, [(reach, 15), (reach, 8), (grasp, 10), (grasp, 6)])


def record(folder, cell, instruction, success=True, left_reach=0.5, image_width=64):
    return write_synthetic_episode(folder, cell, reach_and_grasp(left_reach),
                                   EpisodeMetadata(task="lift_tray", instruction=instruction, success=success),
                                   image_width=image_width, rate_hz=10.0, blue_step=6)


def bag_contents(bag, cell):
    """Straight from the bag: colour stamps and images, and the joint positions (cell order) of the
    joint state nearest each colour stamp."""
    names = [name for side in ("left", "right") for name in cell.arms[side].joint_names]
    images, image_stamps, joint_stamps, joints = [], [], [], []
    with Reader(bag) as reader:
        for connection, _, raw in reader.messages():
            if connection.topic not in (COLOR_TOPIC, "/joint_states"):
                continue
            # rclpy's deserialiser: rosbags' typestore reports a CDR size mismatch for these JointStates
            message = deserialize_message(bytes(raw), Image if connection.topic == COLOR_TOPIC else JointState)
            stamp = message.header.stamp.sec * 10**9 + message.header.stamp.nanosec
            if connection.topic == COLOR_TOPIC:
                image_stamps.append(stamp)
                images.append(np.asarray(message.data, dtype=np.uint8).reshape(message.height, message.width, 3))
            else:
                joint_stamps.append(stamp)
                joints.append([message.position[list(message.name).index(name)] for name in names])
    joint_stamps = np.array(joint_stamps)
    nearest = [int(np.argmin(np.abs(joint_stamps - stamp))) for stamp in image_stamps]
    return np.array(images), np.array(joints)[nearest]


def decoded_frames(path):
    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        return [frame.to_ndarray(format="rgb24") for frame in container.decode(stream)], stream


def read_jsonl(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_export_reads_back_with_pyarrow_and_av(tmp_path, cell, capsys):
    demos = tmp_path / "demos"
    bags = [record(demos, cell, "lift the tray", left_reach=0.5),
            record(demos, cell, "lift the tray", success=False),
            record(demos, cell, "put the cup down", left_reach=-0.3)]
    out = tmp_path / "lerobot"
    assert main(["dataset", "export-lerobot", str(demos), "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "left out   episode_0001: a failure" in printed and "2 episode(s), 80 frames at 10 frames/s" in printed

    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v2.1" and info["fps"] == 10
    assert (info["total_episodes"], info["total_frames"], info["total_tasks"], info["total_videos"]) == (2, 80, 2, 2)
    names = [name for side in ("left", "right") for name in cell.arms[side].joint_names]
    assert info["features"]["observation.state"] == {"dtype": "float32", "shape": [12], "names": names}
    assert info["features"]["observation.images.front"]["shape"] == [36, 64, 3]
    assert read_jsonl(out / "meta" / "tasks.jsonl") == [{"task_index": 0, "task": "lift the tray"},
                                                        {"task_index": 1, "task": "put the cup down"}]
    episodes = read_jsonl(out / "meta" / "episodes.jsonl")
    assert [(e["episode_index"], e["tasks"], e["length"], e["source_episode"]) for e in episodes] == [
        (0, ["lift the tray"], 40, "episode_0000"), (1, ["put the cup down"], 40, "episode_0002")]
    stats = read_jsonl(out / "meta" / "episodes_stats.jsonl")

    first_index = 0
    for episode_index, (bag, task_index) in enumerate([(bags[0], 0), (bags[2], 1)]):
        images, joints = bag_contents(bag, cell)
        frames = len(images)
        table = pq.read_table(out / info["data_path"].format(episode_chunk=0, episode_index=episode_index))
        assert table.num_rows == frames == episodes[episode_index]["length"]
        assert table.schema.field("observation.state").type == pa.list_(pa.float32(), 12)
        assert table.schema.field("action").type == pa.list_(pa.float32(), 12)
        for column in ("frame_index", "episode_index", "index", "task_index"):
            assert table.schema.field(column).type == pa.int64()
        assert set(table.column_names) == {name for name, feature in info["features"].items()
                                           if feature["dtype"] != "video"}
        state = np.array(table.column("observation.state").to_pylist())
        np.testing.assert_array_equal(state, joints.astype(np.float32))
        action = np.array(table.column("action").to_pylist())
        np.testing.assert_array_equal(action[:-1], state[1:])
        np.testing.assert_array_equal(action[-1], state[-1])
        np.testing.assert_allclose(table.column("timestamp").to_numpy(), np.arange(frames) / 10, atol=1e-6)
        assert table.column("index").to_pylist() == list(range(first_index, first_index + frames))
        assert set(table.column("episode_index").to_pylist()) == {episode_index}
        assert set(table.column("task_index").to_pylist()) == {task_index}
        keyframes = np.flatnonzero(table.column("keyframe").to_numpy(zero_copy_only=False))
        assert len(keyframes) == 3 and keyframes[-1] == frames - 1
        assert set(table.column("primary_arm").to_pylist()) == {0}  # only the left arm moves
        episode_stats = stats[episode_index]["stats"]
        np.testing.assert_allclose(episode_stats["observation.state"]["max"], state.max(0), rtol=1e-6)
        assert episode_stats["observation.state"]["count"] == [frames]

        video = out / info["video_path"].format(episode_chunk=0, video_key="observation.images.front",
                                                episode_index=episode_index)
        decoded, stream = decoded_frames(video)
        assert len(decoded) == frames
        assert (stream.codec_context.width, stream.codec_context.height) == (64, 36)
        assert stream.codec_context.name == info["features"]["observation.images.front"]["info"]["video.codec"]
        # Every frame its own blue (6 apart): each decoded frame is the one recorded at its place.
        assert len(np.unique(images[:, 0, 0, 2])) == frames
        blue_error = np.abs(np.array(decoded)[..., 2].mean((1, 2)) - images[..., 2].mean((1, 2)))
        assert blue_error.max() < 2, blue_error
        error = np.abs(np.array(decoded, dtype=np.int16) - images.astype(np.int16))
        assert error.mean() < 3 and np.percentile(error, 99) < 16, (error.mean(), np.percentile(error, 99))
        image_stats = episode_stats["observation.images.front"]
        np.testing.assert_allclose(np.array(image_stats["mean"]).reshape(3), images.reshape(-1, 3).mean(0) / 255,
                                   atol=1e-9)
        first_index += frames

    # With --include-failures the failure is exported too, in its place.
    again = tmp_path / "with_failures"
    assert main(["dataset", "export-lerobot", str(demos), "--out", str(again), "--include-failures"]) == 0
    assert [e["source_episode"] for e in read_jsonl(again / "meta" / "episodes.jsonl")] == [
        "episode_0000", "episode_0001", "episode_0002"]


def written(tmp_path):
    return sorted(str(path.relative_to(tmp_path)) for path in tmp_path.rglob("*") if "demos" not in path.parts)


@pytest.mark.parametrize("case", ["mixed sizes", "unfinished", "empty", "all failures", "out not empty"])
def test_a_folder_that_cannot_be_exported_is_refused_with_nothing_written(tmp_path, cell, capsys, case):
    demos = tmp_path / "demos"
    demos.mkdir()
    expected = {
        "mixed sizes": "episode_0001: camera front is 96x54, episode_0000's 64x36",
        "unfinished": "unfinished episode(s) episode_0001: `pa-bicoop bag recover",
        "empty": "holds no episodes",
        "all failures": "all 1 episode(s) are failures",
        "out not empty": "exists and is not an empty folder",
    }[case]
    out = tmp_path / "lerobot"
    if case in ("mixed sizes", "unfinished", "out not empty"):
        record(demos, cell, "lift the tray")
        record(demos, cell, "lift the tray", image_width=96 if case == "mixed sizes" else 64)
    if case == "unfinished":  # the recorder died: storage but no metadata.yaml
        (demos / "episode_0001" / "metadata.yaml").unlink()
    if case == "all failures":
        record(demos, cell, "lift the tray", success=False)
    if case == "out not empty":
        out.mkdir()
        (out / "keep.txt").write_text("mine")
    before = written(tmp_path)
    assert main(["dataset", "export-lerobot", str(demos), "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert expected in error and "nothing written" in error, error
    assert written(tmp_path) == before


def test_without_av_the_export_says_what_to_install(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "av", None)  # `import av` now fails as on an install without the extra
    (tmp_path / "demos").mkdir()
    assert main(["dataset", "export-lerobot", str(tmp_path / "demos"), "--out", str(tmp_path / "out")]) == 2
    assert "needs pyarrow and av" in capsys.readouterr().err and not (tmp_path / "out").exists()
