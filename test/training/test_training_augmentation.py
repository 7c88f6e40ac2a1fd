"""SE(3) augmentation moves the cloud and every label together, and keeps targets in the workspace."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from pa_bicoop_ros.geometry.frames import auxiliary_euler_to_primary
from pa_bicoop_ros.geometry.rotations import circular_distance_deg, matrix_to_euler
from pa_bicoop_ros.geometry.se3 import apply, invert, relative
from pa_bicoop_ros.training.augmentation import AugmentationSettings, augment_sample, sample_motion

SETTINGS = AugmentationSettings(enabled=True, translation_m=(0.03, 0.03, 0.03), yaw_deg=15.0, tries=10,
                                mirror_probability=0.0)


def with_target_points(sample):
    """The sample with its two target positions appended to the cloud as points."""
    targets = sample.tool_poses[:, :3, 3].astype(np.float32)
    return dataclasses.replace(
        sample,
        points=np.concatenate([sample.points, targets]),
        colors=np.concatenate([sample.colors, np.ones((2, 3), np.float32)]),
    )


@pytest.mark.parametrize("seed", range(5))
def test_points_at_the_targets_stay_at_the_moved_targets(samples, cell, seed):
    sample = with_target_points(samples[seed])
    moved = augment_sample(sample, SETTINGS, cell.workspace, np.random.default_rng(seed))
    np.testing.assert_allclose(moved.points[-2:], moved.tool_poses[:, :3, 3], atol=1e-6)
    assert not np.allclose(moved.points, sample.points, atol=1e-4)  # it did move
    assert cell.workspace.contains(moved.tool_poses[:, :3, 3]).all()
    np.testing.assert_array_equal(moved.proprioception, sample.proprioception)


@pytest.mark.parametrize("seed", range(5))
def test_one_rigid_yaw_motion_moves_cloud_and_both_orientations(samples, cell, seed):
    sample = samples[seed]
    moved = augment_sample(sample, SETTINGS, cell.workspace, np.random.default_rng(seed))
    motions = [moved.tool_poses[arm] @ invert(sample.tool_poses[arm]) for arm in range(2)]
    np.testing.assert_allclose(motions[0], motions[1], atol=1e-9)  # the same motion for both arms
    motion = motions[0]
    # A rotation about z only, within the configured range; the cloud moved by the same motion.
    np.testing.assert_allclose(motion[2, :3], [0, 0, 1], atol=1e-9)
    yaw = np.degrees(np.arctan2(motion[1, 0], motion[0, 0]))
    assert abs(yaw) <= SETTINGS.yaw_deg
    centre = (cell.workspace.minimum + cell.workspace.maximum) / 2
    shift = apply(motion, centre[None])[0] - centre
    assert np.all(np.abs(shift) <= np.array(SETTINGS.translation_m) + 1e-12)
    np.testing.assert_allclose(moved.points, apply(motion, sample.points.astype(np.float64)), atol=1e-5)
    # Orientations compose with the motion: R_new = Rz(yaw) R_old.
    for arm in range(2):
        np.testing.assert_allclose(moved.tool_poses[arm, :3, :3], motion[:3, :3] @ sample.tool_poses[arm, :3, :3],
                                   atol=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_the_auxiliary_labels_in_the_primary_frame_are_invariant(samples, cell, seed):
    sample = samples[seed]
    moved = augment_sample(sample, SETTINGS, cell.workspace, np.random.default_rng(seed))
    primary, auxiliary = sample.primary, 1 - sample.primary
    np.testing.assert_allclose(
        relative(moved.tool_poses[primary], moved.tool_poses[auxiliary]), sample.auxiliary_pose_pc, atol=1e-9
    )
    euler = matrix_to_euler(moved.tool_poses[:, :3, :3])
    relative_euler = auxiliary_euler_to_primary(euler[primary], euler[auxiliary])
    assert np.all(circular_distance_deg(relative_euler, sample.auxiliary_euler_pc_deg) < 1e-6)


def test_a_motion_that_would_push_a_target_out_is_redrawn_or_dropped(cell, samples):
    edge = cell.workspace.maximum - 1e-3
    targets = np.stack([edge, edge])
    generator = np.random.default_rng(0)
    # Every draw of a 10 m translation leaves the box: no augmentation at all.
    far = SETTINGS.changed(translation_m=(10.0, 10.0, 10.0), yaw_deg=0.0, tries=5)
    np.testing.assert_array_equal(sample_motion(far, cell.workspace, targets, generator), np.eye(4))
    # Near the edge, the accepted draws keep the targets inside.
    for _ in range(20):
        motion = sample_motion(SETTINGS, cell.workspace, targets, generator)
        assert cell.workspace.contains(apply(motion, targets)).all()
    off = SETTINGS.changed(enabled=False)
    unchanged = augment_sample(samples[0], off, cell.workspace, generator)
    np.testing.assert_array_equal(unchanged.tool_poses, samples[0].tool_poses)
