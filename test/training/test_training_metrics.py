"""Open-loop metrics per arm role: medians of the labelled primary and auxiliary arms' errors."""

import numpy as np
import pytest
import torch

from pa_bicoop_ros.model.decoding import ArmPrediction, KeyframePrediction
from pa_bicoop_ros.model.targets import KeyframeLabels
from pa_bicoop_ros.training.metrics import ValidationMetrics


def _arm(x, closed):
    return ArmPrediction(np.array([x, 0.0, 0.1]), np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3), closed, 0.0, False)


def test_role_figures_are_medians_of_the_labelled_roles():
    # Three samples; the truth is x = 0 for both arms. The left arm is primary in the first two.
    offsets_cm = [(1.0, 5.0), (2.0, 7.0), (9.0, 3.0)]  # (left, right)
    labels = KeyframeLabels(
        positions=torch.tensor([[[0.0, 0.0, 0.1], [0.0, 0.0, 0.1]]] * 3),
        quaternions=torch.tensor([[[0.0, 0.0, 0.0, 1.0]] * 2] * 3),
        gripper_closed=torch.tensor([[0, 0], [0, 1], [0, 0]]),
        ignore_collisions=torch.zeros(3, 2, dtype=torch.long),
        primary_arm=torch.tensor([0, 0, 1]),
    )
    keyframes = []
    for (left, right), primary in zip(offsets_cm, ("left", "left", "right")):
        keyframes.append(KeyframePrediction(_arm(left / 100, False), _arm(right / 100, False), primary, 0.9,
                                            np.zeros(0)))
    metrics = ValidationMetrics()
    metrics.add(keyframes, labels)
    figures = metrics.summary()
    assert figures["primary_translation_cm"] == pytest.approx(2.0)  # median of 1, 2, 3
    assert figures["auxiliary_translation_cm"] == pytest.approx(7.0)  # median of 5, 7, 9
    assert figures["primary_rotation_deg"] == pytest.approx(0.0, abs=1e-6)
    assert figures["primary_gripper_accuracy"] == 1.0
    assert figures["auxiliary_gripper_accuracy"] == pytest.approx(2 / 3)  # the second sample's right arm
    assert figures["xi_accuracy"] == 1.0 and figures["samples"] == 3
