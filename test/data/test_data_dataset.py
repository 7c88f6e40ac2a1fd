"""Bags recorded with EpisodeRecorder (a table plane in RGB-D + scripted joints) -> shards -> samples."""

import hashlib
import json
import shutil

import numpy as np
import pytest

from pa_bicoop_ros.cli.main import main
from pa_bicoop_ros.configuration import ConfigError
from pa_bicoop_ros.data.alignment import AlignmentSettings
from pa_bicoop_ros.data.bag_observations import EpisodeError, ObservationTopics, read_timeline
from pa_bicoop_ros.data.dataset import (
    DATASET_FORMAT_VERSION,
    MANIFEST_NAME,
    DatasetError,
    DatasetSettings,
    build_dataset,
    load_dataset,
)
from pa_bicoop_ros.data.episodes import EpisodeMetadata
from pa_bicoop_ros.data.roles import roles_override_path
from pa_bicoop_ros.data.synthetic_episode import segment_trajectory, write_synthetic_episode
from pa_bicoop_ros.geometry.rotations import circular_distance_deg, matrix_to_euler
from pa_bicoop_ros.kinematics.cell_model import CellKinematics

SETTINGS = DatasetSettings(max_points=512, shard_size=3)


def demo_positions(right_first: bool = False) -> np.ndarray:
    """One arm reaches (stop keyframe at 16) and grasps (gripper keyframe at 27), the other reaches
    (stop keyframe at 55), then both rest until the last frame (60)."""
    first, second = (6, 0) if right_first else (0, 6)
    home = np.zeros(12)
    reach = home.copy()
    reach[[first, first + 1]] = 0.5, 0.4
    grasp = reach.copy()
    grasp[first + 5] = 1.2
    other = grasp.copy()
    other[[second, second + 2]] = -0.4, 0.3
    return segment_trajectory(home, [(reach, 15), (reach, 8), (grasp, 10), (grasp, 6), (other, 15), (other, 6)])


@pytest.fixture(scope="module")
def demos(tmp_path_factory, cell):
    """Two episodes: the left arm leads in the first (success), the right in the second (not judged)."""
    folder = tmp_path_factory.mktemp("demos")
    write_synthetic_episode(
        folder, cell, demo_positions(), EpisodeMetadata(task="handover", instruction="fallback", seed=3, success=True)
    )
    write_synthetic_episode(folder, cell, demo_positions(right_first=True),
                            EpisodeMetadata(task="handover", instruction="pass it"))
    return folder


def copy_demos(demos, tmp_path):
    target = tmp_path / "demos"
    shutil.copytree(demos, target)
    return target


def test_a_full_build_writes_a_manifest_and_shards_that_load_back(demos, tmp_path, cell, monkeypatch):
    lines = []
    summary = build_dataset([demos], tmp_path / "dataset", cell, SETTINGS, progress=lines.append)
    assert [episode.samples for episode in summary.episodes] == [4, 4]
    assert len(lines) == 2 and "episode_0001: 61 frames, 4 keyframes, 4 samples" in lines[1]

    manifest = json.loads((tmp_path / "dataset" / MANIFEST_NAME).read_text())
    assert manifest["format_version"] == DATASET_FORMAT_VERSION
    assert manifest["cell"]["name"] == "dofbot_pair"
    assert manifest["cell"]["sha256"] == hashlib.sha256(cell.source.read_bytes()).hexdigest()
    assert manifest["cameras"] == ["front"]
    assert manifest["settings"]["keyframes"] == {
        "gripper_close_rad": 0.4, "gripper_open_rad": 0.25, "stop_speed_rad_s": 0.05, "stop_buffer_s": 0.35,
    }
    assert manifest["shards"] == [
        {"file": "shard_0000.npz", "samples": 3},
        {"file": "shard_0001.npz", "samples": 3},
        {"file": "shard_0002.npz", "samples": 2},
    ]
    assert [(e["episode"].split("/")[1], e["success"]) for e in manifest["episodes"]] == [
        ("episode_0000", True), ("episode_0001", None),
    ]
    assert manifest["skipped"] == []

    dataset = load_dataset(tmp_path / "dataset")
    assert len(dataset) == 8
    samples = [dataset[index] for index in range(len(dataset))]
    assert [s.keyframe_index for s in samples] == [0, 1, 2, 3] * 2
    assert [s.primary for s in samples] == [0, 0, 1, 1, 1, 1, 0, 0]  # xi: the leading arm first
    assert [s.role_source for s in samples[:4]] == ["motion", "gripper", "motion", "previous"]
    # The instruction topic wins over the metadata's; the metadata gives task and seed.
    assert {(s.instruction, s.task, s.seed) for s in samples[:4]} == {("fallback", "handover", 3)}
    assert {(s.instruction, s.seed) for s in samples[4:]} == {("pass it", None)}
    for sample in samples:
        # The fused cloud is the table plane z = 0 inside the workspace, subsampled to max_points.
        assert sample.points.shape == (512, 3) and sample.points.dtype == np.float32
        # float16 storage rounds by up to 0.12 mm below 0.5 m: boundary points may step just outside.
        assert np.all(sample.points >= cell.workspace.minimum - 2.5e-4)
        assert np.all(sample.points <= cell.workspace.maximum + 2.5e-4)
        assert np.abs(sample.points[:, 2]).max() < 1e-3
        assert np.all(sample.colors[:, 2] == np.float32(128 / 255))
    assert dataset[-1].episode == samples[-1].episode

    # Shards drawn in random order are decompressed once each (the cache holds them all), and a
    # cache too small for two shards still serves the same samples.
    reads = []
    original = np.load
    monkeypatch.setattr(np, "load", lambda *args, **kwargs: reads.append(args[0]) or original(*args, **kwargs))
    fresh = load_dataset(tmp_path / "dataset")
    for index in (7, 0, 4, 1, 6, 3, 5, 2):
        np.testing.assert_array_equal(fresh[index].points, samples[index].points)
    assert len(reads) == 3
    small = load_dataset(tmp_path / "dataset")
    small.cache_bytes = 1
    assert [small[index].keyframe_index for index in (7, 0, 4, 1)] == [samples[i].keyframe_index for i in (7, 0, 4, 1)]


def test_labels_are_forward_kinematics_of_the_recorded_joints(demos, tmp_path, cell):
    summary = build_dataset([demos / "episode_0000"], tmp_path / "dataset", cell, SETTINGS, progress=lambda line: None)
    assert summary.episodes[0].dropped == {}  # aligned frames are the recorded frames
    dataset = load_dataset(tmp_path / "dataset")
    positions = demo_positions()
    kinematics = CellKinematics(cell)
    assert [s.keyframe_frame for s in dataset] == [16, 27, 55, 60]
    # Keyframe 27 is the left grip closing past 0.4 rad: the next action is seen from frame 34,
    # the first with the grip finished (as the policy sees the arms after they arrive).
    assert [s.observation_frame for s in dataset] == [0, 16, 34, 55]
    assert 0.4 <= positions[27, 5] < positions[34, 5] == positions[35, 5]
    for sample in dataset:
        q = positions[sample.keyframe_frame]
        poses = kinematics.tool_poses(q[:6], q[6:])
        np.testing.assert_allclose(sample.tool_poses, [poses["left"], poses["right"]], atol=1e-12)
        np.testing.assert_array_equal(sample.proprioception, positions[sample.observation_frame].astype(np.float32))
        assert sample.gripper_closed.tolist() == [q[5] >= 0.4, q[11] >= 0.4]
        assert sample.ignore_collisions.tolist() == [False, False]
        primary, auxiliary = sample.tool_poses[sample.primary], sample.tool_poses[1 - sample.primary]
        relative = np.linalg.inv(primary) @ auxiliary
        np.testing.assert_allclose(sample.auxiliary_pose_pc, relative, atol=1e-12)
        assert circular_distance_deg(sample.auxiliary_euler_pc_deg, matrix_to_euler(relative[:3, :3])).max() < 1e-6
    assert [s.gripper_closed.tolist() for s in dataset] == [[False, False], [True, False], [True, False], [True, False]]


def truncate(data: bytes) -> bytes:
    return data[: len(data) // 2]


def zero_the_middle(data: bytes) -> bytes:
    """Zeros over a third of the file: the storage reader stops early without an error of its own."""
    third = len(data) // 3
    return data[:third] + bytes(third) + data[2 * third :]


@pytest.mark.parametrize("damage", [truncate, zero_the_middle])
def test_a_damaged_bag_is_reported_and_skipped_while_the_other_is_built(demos, tmp_path, cell, damage):
    folder = copy_demos(demos, tmp_path)
    (storage,) = (folder / "episode_0000").glob("*.mcap")
    storage.write_bytes(damage(storage.read_bytes()))
    lines = []
    summary = build_dataset([folder], tmp_path / "dataset", cell, SETTINGS, progress=lines.append)
    (skipped,) = summary.skipped
    assert skipped.episode.endswith("episode_0000") and "episode_0000" in skipped.skipped
    assert "truncated or corrupt" in skipped.skipped or "cannot read bag" in skipped.skipped
    assert "skipped" in lines[0]
    assert [episode.samples for episode in summary.built] == [4]
    manifest = json.loads((tmp_path / "dataset" / MANIFEST_NAME).read_text())
    assert [entry["reason"] for entry in manifest["skipped"]] == [skipped.skipped]
    assert {sample.episode.split("/")[1] for sample in load_dataset(tmp_path / "dataset")} == {"episode_0001"}


def test_each_frame_takes_the_nearest_joint_state_within_the_tolerance(tmp_path, cell):
    positions = demo_positions()
    # Joint states 20 ms after each 30 Hz frame: the previous one, 13.3 ms before, is nearer.
    bag = write_synthetic_episode(tmp_path, cell, positions, EpisodeMetadata(), joint_offset_ns=20_000_000)
    topics = ObservationTopics.from_cell(cell)
    timeline = read_timeline(bag, cell, topics)
    np.testing.assert_array_equal(timeline.joint_positions, np.concatenate([positions[:1], positions[:-1]]))
    assert timeline.joint_velocities is None and timeline.dropped == {}
    with pytest.raises(EpisodeError, match="0 of 61 frames could be aligned"):
        read_timeline(bag, cell, topics, AlignmentSettings(joint_tolerance_s=0.01))


def test_a_bag_without_the_configured_topics_is_skipped(demos, tmp_path, cell):
    topics = ObservationTopics.from_cell(cell, joint_states="/arm/joint_states")
    summary = build_dataset([demos], tmp_path / "dataset", cell, SETTINGS, topics, progress=lambda line: None)
    lacking = [episode.skipped.split(" lacks ")[1].split(";")[0] for episode in summary.skipped]
    assert lacking == ["topic(s) /arm/joint_states"] * 2


def test_failed_episodes_are_skipped_unless_included_and_dropped_frames_are_counted(tmp_path, cell):
    folder = tmp_path / "demos"
    write_synthetic_episode(folder, cell, demo_positions(), EpisodeMetadata(success=False), drop_depth_frames={5, 6})
    summary = build_dataset([folder], tmp_path / "without", cell, SETTINGS, progress=lambda line: None)
    assert "success: false" in summary.episodes[0].skipped and summary.samples == 0
    included = build_dataset([folder], tmp_path / "with", cell, SETTINGS, include_failed=True,
                             progress=lambda line: None)
    (episode,) = included.built
    assert episode.success is False
    assert episode.dropped == {"front: no depth within 0.015 s": 2}
    assert episode.frames == 59


def test_a_keyframe_inside_a_recovery_detour_is_labelled_with_the_keyframe_after_it(tmp_path, cell):
    # The reach's stop keyframe (frame 16 at 30 Hz) inside a detour span: the expert's detour, not a
    # keyframe to learn. Its observation (the start) and the one where it ended (frame 16) both lead
    # to the keyframe the detour went before (the grasp, frame 27). A detour the episode ends in
    # (the last keyframe, frame 60) gives no sample.
    start_ns, frame_ns = 1_000 * 10**9, 10**9 / 30
    spans = [(start_ns + round(10 * frame_ns), start_ns + round(20 * frame_ns)),
             (start_ns + round(58 * frame_ns), start_ns + round(61 * frame_ns))]
    folder = tmp_path / "demos"
    write_synthetic_episode(folder, cell, demo_positions(), EpisodeMetadata(success=True, detours_ns=spans))
    summary = build_dataset([folder], tmp_path / "dataset", cell, SETTINGS, progress=lambda line: None)
    (episode,) = summary.built
    assert [keyframe["detour"] for keyframe in episode.keyframes] == [True, False, False, True]
    assert episode.samples == 3
    dataset = load_dataset(tmp_path / "dataset")
    assert [(s.keyframe_index, s.observation_frame, s.keyframe_frame) for s in dataset] == [
        (0, 0, 27), (1, 16, 27), (2, 34, 55)]  # 34: once the gripper has settled
    np.testing.assert_array_equal(dataset[0].tool_poses, dataset[1].tool_poses)
    assert dataset[0].gripper_closed.tolist() == dataset[1].gripper_closed.tolist()
    assert (dataset[0].primary, dataset[0].role_source) == (0, "gripper")  # the left arm grasps on the way


def test_the_override_file_beside_the_bag_wins(demos, tmp_path, cell):
    folder = copy_demos(demos, tmp_path)
    roles_override_path(folder / "episode_0000").write_text("primary:\n  3: left\n")
    build_dataset([folder / "episode_0000"], tmp_path / "dataset", cell, SETTINGS, progress=lambda line: None)
    dataset = load_dataset(tmp_path / "dataset")
    assert [(s.primary, s.role_source) for s in dataset] == [(0, "motion"), (0, "gripper"), (1, "motion"),
                                                             (0, "override")]
    roles_override_path(folder / "episode_0000").write_text("primary:\n  4: left\n")
    with pytest.raises(ConfigError, match="primary.4: no such keyframe"):
        build_dataset([folder / "episode_0000"], tmp_path / "again", cell, SETTINGS, progress=lambda line: None)


def test_the_reader_refuses_another_version_and_missing_shards(demos, tmp_path, cell):
    out = tmp_path / "dataset"
    build_dataset([demos / "episode_0001"], out, cell, SETTINGS, progress=lambda line: None)
    with pytest.raises(DatasetError, match="never written over"):
        build_dataset([demos / "episode_0001"], out, cell, SETTINGS, progress=lambda line: None)
    manifest = json.loads((out / MANIFEST_NAME).read_text())
    (out / MANIFEST_NAME).write_text(json.dumps({**manifest, "format_version": 99}))
    with pytest.raises(DatasetError, match=f"format version 99, this code reads version {DATASET_FORMAT_VERSION}"):
        load_dataset(out)
    (out / MANIFEST_NAME).write_text(json.dumps(manifest))
    (out / "shard_0001.npz").unlink()
    with pytest.raises(DatasetError, match="missing: shard_0001.npz"):
        load_dataset(out)
    with pytest.raises(DatasetError, match="not a dataset"):
        load_dataset(tmp_path)


def test_the_command_line_builds_and_summarises(demos, tmp_path, capsys):
    missing = tmp_path / "episode_0042"
    code = main(["dataset", "build", str(demos / "episode_0000"), str(missing), "--out", str(tmp_path / "dataset"),
                 "--max-points", "256"])
    assert code == 0
    out = capsys.readouterr().out
    assert "episodes   1 built, 1 skipped" in out
    assert "samples    4" in out
    assert f"skipped    {missing}: cannot read bag" in out
    assert load_dataset(tmp_path / "dataset")[0].points.shape == (256, 3)
    assert main(["dataset", "build", str(missing), "--out", str(tmp_path / "empty")]) == 1
