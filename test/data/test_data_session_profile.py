"""What a session folder was recorded with: every difference named, camera rates within tolerance,
a folder with episodes refused unless it matches, an empty one taken over."""

from dataclasses import replace

import pytest

from pa_bicoop_ros.configuration import ConfigError
from pa_bicoop_ros.data.episodes import EpisodeMetadata
from pa_bicoop_ros.data.session_profile import PROFILE_FILE, CameraProfile, SessionProfile, check_folder
from pa_bicoop_ros.errors import InputError

BEFORE = SessionProfile(topics=["/camera/color/image_raw:sensor_msgs/msg/Image",
                                "/joint_states:sensor_msgs/msg/JointState"],
                        cameras={"front": CameraProfile(640, 360, 30.0)}, cell_file="a/cell.yaml", cell_sha256="11")


def test_each_difference_is_named_and_small_rate_jitter_is_not_one():
    assert replace(BEFORE, cameras={"front": CameraProfile(640, 360, 27.5)}).differences(BEFORE) == []
    now = replace(BEFORE, topics=BEFORE.topics[:1] + ["/extra:std_msgs/msg/String"],
                  cameras={"front": CameraProfile(1280, 720, 15.0), "side": CameraProfile(64, 36, 10.0)},
                  cell_file="b/cell.yaml", cell_sha256="22", max_rates=["/camera/color/image_raw:10"],
                  depth_millimetres=True)
    assert now.differences(BEFORE) == [
        "topics: /extra:std_msgs/msg/String added, /joint_states:sensor_msgs/msg/JointState missing",
        "camera front size: 640x360 before, 1280x720 now",
        "camera front rate: 30.0 Hz before, 15.0 Hz now",
        "camera side: not in the folder",
        "maximum rates: none before, ['/camera/color/image_raw:10'] now",
        "depth stored as millimetres: False before, True now",
        "cell file: a/cell.yaml before, b/cell.yaml now (contents differ)"]


def test_a_folder_is_checked_against_its_profile(tmp_path):
    folder = tmp_path / "demos"
    check_folder(folder, BEFORE, has_episodes=False)
    assert SessionProfile.read(folder) == BEFORE
    check_folder(folder, BEFORE, has_episodes=True)  # the same: resumed
    changed = replace(BEFORE, cameras={"front": CameraProfile(320, 180, 30.0)})
    with pytest.raises(InputError, match="camera front size: 640x360 before, 320x180 now"):
        check_folder(folder, changed, has_episodes=True)
    assert SessionProfile.read(folder) == BEFORE  # unchanged by the refusal
    check_folder(folder, changed, has_episodes=False)  # no episode there yet: nothing to mix with
    assert SessionProfile.read(folder) == changed
    (folder / PROFILE_FILE).unlink()
    with pytest.raises(InputError, match="recorded outside a session"):
        check_folder(folder, BEFORE, has_episodes=True)


def test_a_damaged_profile_or_episode_file_is_refused_naming_file_and_key(tmp_path):
    folder = tmp_path / "demos"
    folder.mkdir()
    BEFORE.write(folder)
    path = folder / PROFILE_FILE
    text = path.read_text()
    path.write_text(text + "colour: true\n")
    with pytest.raises(ConfigError, match=f"{path}: unknown key\\(s\\): colour"):
        SessionProfile.read(folder)
    path.write_text(text.replace("width: 640", "width: wide"))
    with pytest.raises(ConfigError) as caught:
        SessionProfile.read(folder)
    assert caught.value.key == "cameras.front.width"
    episode = tmp_path / "episode_0000.yaml"
    EpisodeMetadata(task="lift", seed=3).write(episode)
    assert EpisodeMetadata.read(episode).seed == 3
    episode.write_text(episode.read_text() + "sucess: true\n")
    with pytest.raises(ConfigError, match=f"{episode}: unknown key\\(s\\): sucess"):
        EpisodeMetadata.read(episode)
