"""The Policy wrapper: raw RGB-D + instruction + joints -> a well-formed keyframe for both arms."""

import numpy as np
import pytest

from pa_bicoop_ros.model.config import load_model_config
from pa_bicoop_ros.policy import Policy, prediction_to_keyframe, synthetic_observation


def test_untrained_policy_predicts_a_keyframe_inside_the_workspace(cell):
    config = load_model_config("tiny")
    policy = Policy.untrained(config, cell)
    observation = synthetic_observation(cell)
    prediction = policy.predict(observation)
    # The primary's translation is a voxel of the views, so inside the workspace even untrained;
    # the auxiliary's offsets are unbounded until trained (the trajectory node refuses such a target).
    assert cell.workspace.contains(prediction.arm(prediction.primary_arm).position)
    for arm in (prediction.left, prediction.right):
        assert np.all(np.isfinite(arm.position))
        assert np.linalg.norm(arm.quaternion_xyzw) == pytest.approx(1.0)
    assert prediction.primary_arm in ("left", "right")
    assert 0.0 <= prediction.primary_probability <= 1.0
    assert prediction.heatmaps.shape == (len(config.views), config.image_size, config.image_size)
    assert policy.last_timings.total_ms > 0
    # No state between calls: the same observation gives the same keyframe.
    again = policy.predict(observation)
    np.testing.assert_array_equal(again.left.position, prediction.left.position)
    keyframe = prediction_to_keyframe(prediction, stamp_ns=5, frame_id="cell")
    assert keyframe.primary_arm == prediction.primary_arm
    np.testing.assert_allclose(keyframe.right.position, prediction.right.position)


def test_checkpoint_round_trip_gives_the_same_keyframe_and_other_cells_are_refused(cell, tmp_path):
    import dataclasses

    from pa_bicoop_ros.model.checkpoint import CheckpointError, SceneSpec, load_checkpoint, save_checkpoint
    from pa_bicoop_ros.cell import WorkspaceBounds

    policy = Policy.untrained(load_model_config("tiny"), cell, seed=3)
    path = tmp_path / "policy.pt"
    provenance = {"data": "somewhere", "episode_seeds": {"lift_tray": [0, 1, 2]}}
    save_checkpoint(path, policy.network, SceneSpec.from_cell(cell, tuple(cell.cameras)), provenance=provenance)
    loaded = Policy.from_checkpoint(path, cell)
    observation = synthetic_observation(cell)
    before, after = policy.predict(observation), loaded.predict(observation)
    np.testing.assert_array_equal(before.left.position, after.left.position)
    np.testing.assert_array_equal(before.heatmaps, after.heatmaps)
    assert load_checkpoint(path).provenance == provenance
    moved = dataclasses.replace(cell, workspace=WorkspaceBounds(cell.workspace.minimum + 0.1, cell.workspace.maximum))
    with pytest.raises(CheckpointError, match="workspace"):
        Policy.from_checkpoint(path, moved)
