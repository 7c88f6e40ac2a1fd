"""The reference policies: noise scaled to its median, and the per-index mean of expert keyframes."""

import math

import numpy as np
import pytest

from pa_bicoop_ros.geometry.rotations import quaternion_to_matrix
from pa_bicoop_ros.keyframe import ArmTarget, BimanualKeyframe
from pa_bicoop_ros.sim.baselines import Noise, mean_keyframes


def target(position, gripper_closed=False):
    return ArmTarget(np.asarray(position, dtype=float), np.array([0.0, 1.0, 0.0, 0.0]), gripper_closed, False)


def test_noise_is_scaled_so_that_the_median_error_is_the_one_asked_for():
    noise, rng, clean = Noise(position_cm=2.0, rotation_deg=5.0), np.random.default_rng(3), target([0.1, 0.0, 0.1])
    shifts, turns = [], []
    for _ in range(4000):
        noisy = noise.perturb(clean, rng)
        shifts.append(np.linalg.norm(noisy.position - clean.position) * 100)
        relative = quaternion_to_matrix(noisy.quaternion_xyzw) @ quaternion_to_matrix(clean.quaternion_xyzw).T
        turns.append(math.degrees(math.acos(np.clip((np.trace(relative) - 1) / 2, -1, 1))))
    assert np.median(shifts) == pytest.approx(2.0, rel=0.05)
    assert np.median(turns) == pytest.approx(5.0, rel=0.05)
    assert noise.perturb(clean, rng).gripper_closed == clean.gripper_closed
    with pytest.raises(ValueError, match="position_cm"):
        Noise(position_cm=-1.0)


def keyframe(left, right, primary="left"):
    return BimanualKeyframe(left, right, primary, 1.0, 0, "cell")


def test_mean_keyframes_average_each_index_and_take_the_majority_of_flags():
    episodes = [
        [keyframe(target([0.1, 0.1, 0.1]), target([0.2, 0.0, 0.0], True)),
         keyframe(target([0.0, 0.0, 0.1]), target([0.0, 0.0, 0.0]))],
        [keyframe(target([0.3, 0.1, 0.1]), target([0.2, 0.2, 0.0], True)),
         keyframe(target([0.0, 0.2, 0.1]), target([0.0, 0.0, 0.0]))],
        [keyframe(target([0.2, 0.1, 0.1]), target([0.2, 0.1, 0.0]), "right")],  # shorter: counts for index 0 only
    ]
    mean = mean_keyframes(episodes)
    assert len(mean) == 2  # the most common length
    np.testing.assert_allclose(mean[0].left.position, [0.2, 0.1, 0.1])
    np.testing.assert_allclose(mean[0].right.position, [0.2, 0.1, 0.0])
    assert mean[0].right.gripper_closed and mean[0].primary_arm == "left"
    np.testing.assert_allclose(mean[1].left.position, [0.0, 0.1, 0.1])
    with pytest.raises(ValueError, match="no expert episodes"):
        mean_keyframes([])
