"""`pa-bicoop dataset episodes | edit | show` on recorded episodes: a bad edit changes nothing, a good
one does what it says, the listing counts keyframes, the contact sheet and joint plot are written."""

import hashlib

import cv2
import numpy as np
import yaml
from rosbags.rosbag2 import Reader

from pa_bicoop_ros.cli.main import main
from pa_bicoop_ros.data.episodes import EpisodeMetadata, list_episodes, metadata_path
from pa_bicoop_ros.data.session_profile import CameraProfile, SessionProfile
from pa_bicoop_ros.data.synthetic_episode import segment_trajectory, write_synthetic_episode


def reach_and_grasp() -> np.ndarray:
    """The left arm reaches (a stop keyframe) and closes its gripper (a gripper keyframe), then rests."""
    home = np.zeros(12)
    reach = home.copy()
    reach[[0, 1]] = 0.5, 0.4
    grasp = reach.copy()
    grasp[5] = 1.2
    return segment_trajectory(home, [(reach, 15), (reach, 8), (grasp, 10), (grasp, 6)])


def folder_of(tmp_path, name, cell, episodes):
    folder = tmp_path / name
    for index in range(episodes):
        write_synthetic_episode(folder, cell, reach_and_grasp(),
                                EpisodeMetadata(task="lift_tray", instruction=f"lift it {index}", success=True))
    return folder


def snapshot(folder):
    return {str(path.relative_to(folder)): hashlib.sha256(path.read_bytes()).hexdigest()
            for path in sorted(folder.rglob("*")) if path.is_file()}


def profile(width):
    return SessionProfile(topics=["/joint_states:sensor_msgs/msg/JointState"],
                          cameras={"front": CameraProfile(width, 36, 30.0)}, cell_file="cell.yaml", cell_sha256="ab")


def test_a_bad_edit_is_refused_with_nothing_changed(tmp_path, cell, capsys):
    folder = folder_of(tmp_path, "demos", cell, 3)
    other = folder_of(tmp_path, "other", cell, 1)
    profile(64).write(folder)
    profile(128).write(other)
    before = snapshot(folder)
    for arguments, says in ((["--delete", "1,5"], "has no episode 5"),
                            (["--mark-failure", "7", "--delete", "0"], "has no episode 7"),
                            (["--delete", "2", "--mark-failure", "2"], "both deleted and marked"),
                            (["--delete", "one"], "comma-separated numbers"),
                            (["--delete", "0", "--merge", str(other)], "camera front size: 64x36 before, 128x36 now"),
                            (["--merge", str(tmp_path / "nowhere")], "not a folder of episodes")):
        assert main(["dataset", "edit", str(folder), *arguments]) == 2, arguments
        assert says in capsys.readouterr().err, arguments
        assert snapshot(folder) == before, arguments


def test_delete_mark_failure_and_merge(tmp_path, cell, capsys):
    folder = folder_of(tmp_path, "demos", cell, 3)
    other = folder_of(tmp_path, "other", cell, 2)
    assert main(["dataset", "edit", str(folder), "--delete", "1", "--mark-failure", "2", "--merge", str(other)]) == 0
    assert capsys.readouterr().out.splitlines() == [
        "episode_0002: marked as a failure", "episode_0001: deleted",
        f"episode_0003: merged from {other / 'episode_0000'}", f"episode_0004: merged from {other / 'episode_0001'}"]
    bags = list_episodes(folder)
    assert [bag.name for bag in bags] == ["episode_0000", "episode_0002", "episode_0003", "episode_0004"]
    assert not metadata_path(folder / "episode_0001").exists()
    assert EpisodeMetadata.read(metadata_path(folder / "episode_0002")).success is False
    custom = yaml.safe_load((folder / "episode_0002" / "metadata.yaml").read_text())
    assert custom["rosbag2_bagfile_information"]["custom_data"]["success"] == "false"
    # A merged bag is renamed through and through, and reads back whole.
    assert sorted(path.name for path in (folder / "episode_0004").iterdir()) == ["episode_0004.mcap", "metadata.yaml"]
    with Reader(folder / "episode_0004") as reader, Reader(other / "episode_0001") as original:
        assert [bytes(data) for _, _, data in reader.messages()] == [bytes(data) for _, _, data in original.messages()]
    assert EpisodeMetadata.read(metadata_path(folder / "episode_0004")).instruction == "lift it 1"

    assert main(["dataset", "episodes", str(folder)]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[-1] == f"4 episode(s) in {folder}"
    rows = {line.split()[0]: line for line in lines[1:-1]}
    assert set(rows) == {"0", "2", "3", "4"}
    assert "failure" in rows["2"] and "success" in rows["0"] and "lift it 1" in rows["4"]
    # The reach's stop, the grasp and the last frame: three keyframes, as dataset build finds them.
    assert all(row.split()[4] == "3" for row in rows.values()), lines
    assert f"/joint_states {len(reach_and_grasp())}" in rows["0"]


def test_show_writes_a_contact_sheet_and_a_joint_plot(tmp_path, cell, capsys):
    folder = folder_of(tmp_path, "demos", cell, 1)
    out = tmp_path / "look" / "sheet.png"
    assert main(["dataset", "show", str(folder / "episode_0000"), "--out", str(out)]) == 0
    assert "3 keyframes" in capsys.readouterr().out
    sheet, plot = cv2.imread(str(out)), cv2.imread(str(tmp_path / "look" / "sheet_joints.png"))
    assert sheet.shape[1] == 3 * 408 and sheet.shape[0] > 200  # one row of three keyframe tiles
    assert plot.shape[:2] == (40 + 2 * 340, 1200)
    # Both tool points are drawn in their colours (left blue, right orange) on the tiles.
    assert np.any(np.all(sheet == (220, 120, 30), axis=-1)) and np.any(np.all(sheet == (30, 140, 240), axis=-1))


def test_an_episode_that_is_not_there_is_named(tmp_path, capsys):
    assert main(["dataset", "show", str(tmp_path / "episode_0009"), "--out", str(tmp_path / "x.png")]) == 2
    assert "cannot read bag" in capsys.readouterr().err and not (tmp_path / "x.png").exists()
