"""The xi rule on constructed demonstrations, and the per-episode override file."""

import numpy as np
import pytest

from pa_bicoop_ros.configuration import ConfigError
from pa_bicoop_ros.data.roles import RoleSettings, label_roles, read_roles_override, roles_override_path

LEFT, RIGHT = 0, 1


class Demo:
    """Per-frame gripper flags (n, 2) and tool positions (n, 2, 3) built segment by segment."""

    def __init__(self):
        self.closed = [np.array([False, False])]
        self.tools = [np.array([[0.0, 0.16, 0.1], [0.0, -0.16, 0.1]])]

    def move(self, frames, left=(0, 0, 0), right=(0, 0, 0), close=(None, None)):
        """Move each tool by its offset over `frames` frames; close/open grippers at the segment's end."""
        start = self.tools[-1]
        offsets = np.array([left, right], dtype=float)
        for step in range(1, frames + 1):
            self.tools.append(start + offsets * step / frames)
            closed = self.closed[-1].copy()
            if step == frames:
                closed = np.array([c if s is None else s for c, s in zip(closed, close)])
            self.closed.append(closed)
        return len(self.tools) - 1

    def label(self, keyframes, settings=RoleSettings(), overrides=None):
        observations = [0] + keyframes[:-1]
        return label_roles(observations, keyframes, np.array(self.closed), np.array(self.tools), settings, overrides)


def test_the_arm_whose_gripper_changes_is_primary_even_when_the_other_moves_more():
    demo = Demo()
    grasp = demo.move(5, left=(0.02, 0, 0), right=(0.2, 0, 0), close=(True, None))
    release = demo.move(5, left=(0.3, 0, 0), right=(0.01, 0, 0), close=(None, True))
    labels = demo.label([grasp, release])
    assert labels.primary.tolist() == [LEFT, RIGHT]
    assert labels.sources == ("gripper", "gripper")


def test_otherwise_the_longer_tool_path_wins_not_the_displacement():
    demo = Demo()
    # The left tool goes 10 cm out and back (path 0.2 m, displacement 0); the right moves 5 cm.
    demo.move(3, left=(0.1, 0, 0), right=(0.025, 0, 0))
    back = demo.move(3, left=(-0.1, 0, 0), right=(0.025, 0, 0))
    # Both grippers close: the gripper step cannot decide, the path can.
    both_close = demo.move(4, left=(0, 0, 0.01), right=(0, 0.2, 0), close=(True, True))
    labels = demo.label([back, both_close])
    assert labels.primary.tolist() == [LEFT, RIGHT]
    assert labels.sources == ("motion", "motion")


def test_ties_before_any_decided_keyframe_stay_the_default():
    demo = Demo()
    tie = demo.move(4, left=(0.05, 0, 0), right=(0, 0.055, 0))
    still = demo.move(4)
    right_moves = demo.move(4, right=(0.1, 0, 0))
    still_again = demo.move(4)
    labels = demo.label([tie, still, right_moves, still_again])
    assert labels.primary.tolist() == [RIGHT, RIGHT, RIGHT, RIGHT]
    assert labels.sources == ("default", "default", "motion", "previous")


def test_a_tie_keeps_the_previous_primary_and_the_first_tie_takes_the_default():
    demo = Demo()
    tie = demo.move(4, left=(0.05, 0, 0), right=(0, 0.055, 0))  # 5 cm vs 5.5 cm: within 1 cm
    left_moves = demo.move(4, left=(0.1, 0, 0))
    still = demo.move(4)
    labels = demo.label([tie, left_moves, still])
    assert labels.primary.tolist() == [RIGHT, LEFT, LEFT]
    assert labels.sources == ("default", "motion", "previous")
    first_left = demo.label([tie, left_moves, still], RoleSettings(first_primary="left"))
    assert first_left.primary.tolist() == [LEFT, LEFT, LEFT]
    strict = demo.label([tie, left_moves, still], RoleSettings(path_tie_m=0.001, path_tie_fraction=0.0))
    assert strict.primary.tolist() == [RIGHT, LEFT, LEFT] and strict.sources[0] == "motion"


def test_long_joint_motions_a_few_percent_apart_are_a_tie():
    # As the symmetric tasks' first motion: both tools 50 cm, 1.5 cm apart (3 %); the mirror then
    # keeps the default instead of flipping a label the demonstration never decided.
    demo = Demo()
    together = demo.move(10, left=(0.3, 0, 0.4), right=(0.3, 0, 0.381))  # 50.0 and 48.5 cm
    left_leads = demo.move(4, left=(0.032, 0, 0))  # 3.2 cm against 0: decided
    labels = demo.label([together, left_leads])
    assert labels.sources == ("default", "motion")
    assert labels.primary.tolist() == [RIGHT, LEFT]
    absolute_only = demo.label([together, left_leads], RoleSettings(path_tie_fraction=0.0))
    assert absolute_only.sources == ("motion", "motion")


def test_the_override_file_wins(tmp_path):
    bag = tmp_path / "episode_0003"
    path = roles_override_path(bag)
    assert path == tmp_path / "episode_0003.roles.yaml"
    path.write_text("primary:\n  0: left\n  2: right\n")
    overrides = read_roles_override(path, keyframe_count=3)
    assert overrides == {0: LEFT, 2: RIGHT}
    demo = Demo()
    keyframes = [demo.move(4, right=(0.2, 0, 0)), demo.move(4, close=(True, None)), demo.move(4, left=(0.2, 0, 0))]
    assert demo.label(keyframes).primary.tolist() == [RIGHT, LEFT, LEFT]
    labels = demo.label(keyframes, overrides=overrides)
    assert labels.primary.tolist() == [LEFT, LEFT, RIGHT]
    assert labels.sources == ("override", "gripper", "override")


@pytest.mark.parametrize(
    "text, key, message",
    [
        ("primary:\n  one: left\n", "primary.one", "expected an integer, got str 'one'"),
        ("primary:\n  1: middle\n", "primary.1", "left, right"),
        ("primary:\n  7: left\n", "primary.7", "keyframes 0..2"),
        ("primary:\n  0: left\nprimry: {}\n", "", "unknown key(s): primry"),
        ("roles:\n  0: left\n", "primary", "required key is missing"),
        ("primary: [left, right]\n", "primary", "expected a mapping"),
    ],
)
def test_a_malformed_override_file_is_refused_naming_file_and_key(tmp_path, text, key, message):
    path = tmp_path / "episode_0000.roles.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as caught:
        read_roles_override(path, keyframe_count=3)
    assert caught.value.source == str(path)
    assert caught.value.key == key
    assert message in str(caught.value)


def test_bad_settings_and_frames_are_refused():
    with pytest.raises(ValueError, match="first_primary"):
        RoleSettings(first_primary="middle")
    with pytest.raises(ValueError, match="path_tie_fraction"):
        RoleSettings(path_tie_fraction=1.0)
    with pytest.raises(ValueError, match="observation frame before it"):
        label_roles([3], [3], np.zeros((4, 2), bool), np.zeros((4, 2, 3)))
