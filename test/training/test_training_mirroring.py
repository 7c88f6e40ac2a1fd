"""The left-right mirror: a demonstration of the symmetric cell seen in the mirror is one of the
mirrored cell, arms swapped; an asymmetric cell is refused."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pa_bicoop_ros.data.dataset import KeyframeSample
from pa_bicoop_ros.geometry.frames import auxiliary_pose_in_primary
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.kinematics.ik import ArmIK
from pa_bicoop_ros.training.augmentation import AugmentationSettings, augment_sample, sample_motion
from pa_bicoop_ros.training.mirroring import MIRROR, CellMirror, CellNotSymmetric, mirrored_instruction

HALF_TURN = np.diag([-1.0, -1.0, 1.0, 1.0])


@pytest.fixture(scope="module")
def kinematics(cell):
    return CellKinematics(cell)


@pytest.fixture(scope="module")
def mirror(cell, kinematics):
    return CellMirror.from_kinematics(cell, kinematics)


def reachable_sample(cell, kinematics, seed: int, roll: float | None = None) -> KeyframeSample:
    """Targets and proprioception from random joint configurations (so every target is reachable);
    `roll` sets the right arm's target wrist roll."""
    generator = np.random.default_rng(seed)
    lower, upper = cell.lower_limits * 0.8, cell.upper_limits * 0.8
    q_observed = generator.uniform(lower, upper, (2, 6))
    q_target = generator.uniform(lower, upper, (2, 6))
    if roll is not None:
        q_target[1, 4] = roll
    tool_poses = np.stack([kinematics.tool_pose(side, q) for side, q in zip(("left", "right"), q_target)])
    primary = int(generator.integers(2))
    return KeyframeSample(
        points=generator.uniform(-0.1, 0.3, (64, 3)).astype(np.float32),
        colors=generator.uniform(0, 1, (64, 3)).astype(np.float32),
        proprioception=q_observed.reshape(12).astype(np.float32),
        instruction="the left arm picks the cube up, the right arm holds the Right bin",
        tool_poses=tool_poses,
        gripper_closed=np.array([True, False]),
        ignore_collisions=np.array([False, True]),
        primary=primary,
        role_source="motion",
        auxiliary_euler_pc_deg=np.zeros(3),
        auxiliary_pose_pc=auxiliary_pose_in_primary(tool_poses[primary], tool_poses[1 - primary]),
        episode="lift_tray/episode_0000", keyframe_index=1, observation_frame=3, keyframe_frame=9,
        stamp_ns=0, task="lift_tray", seed=0,
    )


def same_grasp(pose, expected):
    """The same tool pose, or the two-finger grasp turned by pi about its approach axis."""
    return np.allclose(pose, expected) or np.allclose(pose, expected @ HALF_TURN)


def test_the_shipped_cell_mirrors_the_base_yaw_and_the_wrist_roll(mirror):
    assert mirror.joint_signs.tolist() == [-1, 1, 1, 1, -1, 1]


@pytest.mark.parametrize("seed", range(4))
def test_a_mirrored_sample_is_a_demonstration_of_the_mirrored_cell(cell, kinematics, mirror, seed):
    sample = reachable_sample(cell, kinematics, seed)
    mirrored = mirror.mirror(sample)
    assert np.allclose(mirrored.points[:, [0, 2]], sample.points[:, [0, 2]])
    assert np.allclose(mirrored.points[:, 1], -sample.points[:, 1])
    # The mirrored joints put each arm where the other arm's tool was, reflected.
    left, right = mirrored.proprioception[:6].astype(float), mirrored.proprioception[6:].astype(float)
    was_left, was_right = sample.proprioception[:6].astype(float), sample.proprioception[6:].astype(float)
    for side, q, other, q_other in (("left", left, "right", was_right), ("right", right, "left", was_left)):
        reflected = MIRROR @ kinematics.tool_pose(other, q_other) @ MIRROR
        assert np.allclose(kinematics.tool_pose(side, q), reflected, atol=1e-5)
    for new, old in ((0, 1), (1, 0)):
        assert same_grasp(mirrored.tool_poses[new], MIRROR @ sample.tool_poses[old] @ MIRROR)
    assert mirrored.gripper_closed.tolist() == [False, True] and mirrored.ignore_collisions.tolist() == [True, False]
    assert mirrored.primary == 1 - sample.primary
    assert mirrored.instruction == "the right arm picks the cube up, the left arm holds the Left bin"
    primary = mirrored.tool_poses[mirrored.primary]
    assert np.allclose(mirrored.auxiliary_pose_pc, np.linalg.inv(primary) @ mirrored.tool_poses[1 - mirrored.primary])
    # Twice is the identity (the target poses up to the grasp's half turn).
    twice = mirror.mirror(mirrored)
    assert np.allclose(twice.points, sample.points) and np.allclose(twice.proprioception, sample.proprioception)
    assert twice.instruction == sample.instruction and twice.primary == sample.primary
    for arm in range(2):
        assert same_grasp(twice.tool_poses[arm], sample.tool_poses[arm])


def test_a_ties_default_role_stays_the_default_in_the_mirror(cell, kinematics, mirror):
    sample = dataclasses.replace(reachable_sample(cell, kinematics, seed=3), role_source="default")
    mirrored = mirror.mirror(sample)
    assert mirrored.primary == sample.primary  # the rule's default arm in the mirrored demonstration too
    primary = mirrored.tool_poses[mirrored.primary]
    assert np.allclose(mirrored.auxiliary_pose_pc, np.linalg.inv(primary) @ mirrored.tool_poses[1 - mirrored.primary])


def test_a_wrist_roll_out_of_the_mirrored_range_becomes_the_same_grasp_turned_by_pi(cell, kinematics, mirror):
    sample = reachable_sample(cell, kinematics, 7, roll=2.6)  # the demonstrations reach 2.6 rad; -2.6 is out of range
    reflected = MIRROR @ sample.tool_poses[1] @ MIRROR
    assert not ArmIK(kinematics, "left").solve(reflected, cell.home).success
    mirrored = mirror.mirror(sample)
    assert np.allclose(mirrored.tool_poses[0], reflected @ HALF_TURN)
    assert ArmIK(kinematics, "left").solve(mirrored.tool_poses[0], cell.home).success


def test_a_mirrored_grasp_keeps_the_demonstrations_roll_convention(cell, kinematics, mirror):
    """A symmetric scene whose two grasps share one roll convention that the reflection does not keep
    (the tool x axis along +y for both arms, as the lift_tray expert grasps) mirrors onto itself,
    not onto the same grasps turned half a turn, although the arms could take those too."""
    q_left = np.array([0.3, 0.4, 0.5, 0.3, 2.0, 0.0])
    q_right = mirror.joint_signs * q_left
    q_right[4] += np.pi  # the reflected grasp turned by pi: wrist roll pi - 2.0
    tool_poses = np.stack([kinematics.tool_pose("left", q_left), kinematics.tool_pose("right", q_right)])
    sample = dataclasses.replace(reachable_sample(cell, kinematics, 5), tool_poses=tool_poses, primary=0,
                                 auxiliary_pose_pc=auxiliary_pose_in_primary(tool_poses[0], tool_poses[1]))
    reflected_onto_left = MIRROR @ tool_poses[1] @ MIRROR
    assert ArmIK(kinematics, "left").solve(reflected_onto_left, cell.home).success  # reachable as reflected
    mirrored = mirror.mirror(sample)
    np.testing.assert_allclose(mirrored.tool_poses, sample.tool_poses, atol=1e-9)


def test_an_asymmetric_cell_is_refused_naming_why(cell):
    camera_name, camera = next(iter(cell.cameras.items()))
    pose = camera.pose_in_cell.copy()
    pose[1, 3] = 0.05
    moved_camera = dataclasses.replace(cell, cameras={camera_name: dataclasses.replace(camera, pose_in_cell=pose)})
    with pytest.raises(CellNotSymmetric, match=f"camera '{camera_name}' is at y = 0.050 m"):
        CellMirror.from_kinematics(moved_camera, CellKinematics(cell))


def test_the_instruction_swaps_whole_words_only():
    swapped = mirrored_instruction("Left arm lifts; the right one waits upright")
    assert swapped == "Right arm lifts; the left one waits upright"
    assert mirrored_instruction("lift the tray with both arms") == "lift the tray with both arms"


def test_augmentation_mirrors_with_its_probability_and_draws_nothing_at_zero(cell, kinematics, mirror):
    sample = reachable_sample(cell, kinematics, 3)
    settings = AugmentationSettings(enabled=True, translation_m=(0.0, 0.0, 0.0), yaw_deg=0.0, tries=1,
                                    mirror_probability=1.0)
    always = augment_sample(sample, settings, cell.workspace, np.random.default_rng(0), mirror)
    assert always.primary == 1 - sample.primary
    # At probability 0 nothing is drawn for the mirror: the generator moves exactly as the motion's
    # draws move it, so runs of recipes without the mirror augment as they did before it.
    never = settings.changed(mirror_probability=0.0)
    generator, reference = np.random.default_rng(0), np.random.default_rng(0)
    unchanged = augment_sample(sample, never, cell.workspace, generator, None)
    sample_motion(never, cell.workspace, sample.tool_poses[:, :3, 3], reference)
    assert unchanged.primary == sample.primary
    assert generator.uniform() == reference.uniform()
    with pytest.raises(ValueError, match="needs the cell's CellMirror"):
        augment_sample(sample, settings, cell.workspace, np.random.default_rng(0), None)
