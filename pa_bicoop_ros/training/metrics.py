"""Open-loop metrics of decoded keyframes against the labels, per physical arm and per arm role.

translation_error_cm: |predicted - true position| of each arm, from the decoded heatmaps, in cm;
rotation_error_deg: geodesic angle between predicted (from the rotation bins / continuous angles)
and true orientation, 2 acos |<q_pred, q_true>|; gripper_accuracy: both arms' open/closed;
xi_accuracy: the predicted primary arm. Arms are compared as the decoding assigns them (through the
predicted xi), so a wrong role shows in the pose errors too, as it would on the robot.

Per role (the labelled one: primary_*, auxiliary_*): the median translation (cm) and rotation
(deg) errors and the gripper accuracy, the figures the targets are stated in (#15: median <= 1 cm,
<= 5 deg, gripper >= 98 % for each role). The means of the first block stay for older logs.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from pa_bicoop_ros.geometry.rotations import geodesic_deg
from pa_bicoop_ros.model.decoding import KeyframePrediction
from pa_bicoop_ros.model.outputs import ARM_SIDES
from pa_bicoop_ros.model.targets import KeyframeLabels


class ArmsBySide(Protocol):
    """A decoded prediction or a keyframe: one arm target per side."""

    def arm(self, side: str): ...


class ValidationMetrics:
    """Accumulates decoded keyframes over batches; `summary()` gives the means."""

    def __init__(self) -> None:
        self._translation_cm: list[np.ndarray] = []  # (2,) per sample
        self._rotation_deg: list[np.ndarray] = []
        self._gripper_correct: list[np.ndarray] = []
        self._xi_correct: list[bool] = []
        self._primary_index: list[int] = []  # the labelled primary arm of each sample

    def add(self, keyframes: list[KeyframePrediction], labels: KeyframeLabels) -> None:
        positions = labels.positions.detach().cpu().double().numpy()
        quaternions = labels.quaternions.detach().cpu().double().numpy()
        grippers = labels.gripper_closed.detach().cpu().numpy().astype(bool)
        primary = labels.primary_arm.detach().cpu().numpy()
        for row, keyframe in enumerate(keyframes):
            self.add_sample(keyframe, keyframe.primary_arm, positions[row], quaternions[row], grippers[row],
                            int(primary[row]))

    def add_sample(
        self,
        predicted: ArmsBySide,
        predicted_primary: str,
        positions: np.ndarray,
        quaternions: np.ndarray,
        grippers: np.ndarray,
        primary_index: int,
    ) -> None:
        """One sample: the predicted arms (anything with .arm(side) giving position,
        quaternion_xyzw, gripper_closed) against the true (2, 3) positions, (2, 4) quaternions,
        (2,) grippers of the left and right arm and the labelled primary arm's index."""
        arms = [predicted.arm(side) for side in ARM_SIDES]
        self._translation_cm.append(
            np.array([np.linalg.norm(arm.position - positions[i]) * 100 for i, arm in enumerate(arms)])
        )
        self._rotation_deg.append(
            np.array([geodesic_deg(arm.quaternion_xyzw, quaternions[i]) for i, arm in enumerate(arms)])
        )
        self._gripper_correct.append(np.array([arm.gripper_closed for arm in arms]) == np.asarray(grippers, dtype=bool))
        self._xi_correct.append(predicted_primary == ARM_SIDES[primary_index])
        self._primary_index.append(primary_index)

    def summary(self) -> dict[str, float]:
        if not self._xi_correct:
            raise ValueError("no validation samples were added")
        translation = np.stack(self._translation_cm)
        rotation = np.stack(self._rotation_deg)
        gripper = np.stack(self._gripper_correct)
        rows = np.arange(len(translation))
        primary = np.array(self._primary_index)
        figures = {
            "translation_error_cm": float(translation.mean()),
            "translation_error_cm_left": float(translation[:, 0].mean()),
            "translation_error_cm_right": float(translation[:, 1].mean()),
            "rotation_error_deg": float(rotation.mean()),
            "gripper_accuracy": float(gripper.mean()),
            "xi_accuracy": float(np.mean(self._xi_correct)),
            "samples": len(self._xi_correct),
        }
        for role, arm in (("primary", primary), ("auxiliary", 1 - primary)):
            figures[f"{role}_translation_cm"] = float(np.median(translation[rows, arm]))
            figures[f"{role}_rotation_deg"] = float(np.median(rotation[rows, arm]))
            figures[f"{role}_gripper_accuracy"] = float(gripper[rows, arm].mean())
        return figures
