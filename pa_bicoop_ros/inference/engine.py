"""The inference node's core: the latest RGB-D of every camera, the instruction and the joints -> keyframe.

Everything that arrives is validated where it arrives and, if bad, dropped and counted with the
reason; `infer` then either returns the policy's keyframe or says why it cannot act (no
instruction, stale joints, a camera without a synchronised frame, images that do not decode or
disagree in size, no depth inside the workspace). A refusal never produces a keyframe, so bad
input never produces motion.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np
from sensor_msgs.msg import CameraInfo, Image, JointState

from pa_bicoop_ros.cell.config import ARM_SIDES, CellConfig
from pa_bicoop_ros.inference.frame_sync import RGBDSynchroniser
from pa_bicoop_ros.keyframe import BimanualKeyframe
from pa_bicoop_ros.messages.camera_frame import camera_frame_from_messages
from pa_bicoop_ros.messages.camera_info import CameraInfoError, intrinsics_from_camera_info
from pa_bicoop_ros.messages.joint_state import ArmJointNames, JointStateError, joint_state_to_arms
from pa_bicoop_ros.policy import (
    KeyframePrediction,
    Observation,
    ObservationError,
    Policy,
    PredictionTimings,
    prediction_to_keyframe,
)

CELL_FRAME_ID = "cell"


@dataclass(frozen=True, eq=False)
class InferenceOutcome:
    keyframe: BimanualKeyframe | None  # None: refused, see `problem`
    prediction: KeyframePrediction | None
    problem: str = ""
    timings: PredictionTimings | None = None


class InferenceEngine:
    def __init__(self, policy: Policy, cell: CellConfig, joint_state_timeout_s: float = 0.5) -> None:
        self.policy = policy
        self.cell = cell
        self.joint_state_timeout_s = joint_state_timeout_s
        self.synchronisers = {name: RGBDSynchroniser() for name in cell.cameras}
        self.names = {side: ArmJointNames(cell.arms[side].joint_names) for side in ARM_SIDES}
        self.dropped: Counter[str] = Counter()  # reason -> count
        self.last_problem = ""
        self._instruction = ""
        self._joints: np.ndarray | None = None
        self._joints_time_s = -np.inf

    def on_color(self, camera: str, msg: Image) -> None:
        self.synchronisers[camera].add_color(msg)

    def on_depth(self, camera: str, msg: Image) -> None:
        self.synchronisers[camera].add_depth(msg)

    def on_camera_info(self, camera: str, msg: CameraInfo) -> None:
        self.synchronisers[camera].add_camera_info(msg)

    def on_joint_state(self, msg: JointState, now_s: float) -> str:
        """Take a joint state; returns the reason it was dropped ("" when taken)."""
        try:
            state = joint_state_to_arms(msg, self.names["left"], self.names["right"])
        except JointStateError as error:
            return self._drop("joint_state", str(error))
        self._joints = np.concatenate([state.left.position, state.right.position])
        self._joints_time_s = now_s
        return ""

    def on_instruction(self, text: str) -> str:
        """Take the task instruction; an empty one is refused (the previous one is forgotten).

        A new instruction starts a new task: images queued before it show the scene before it
        (e.g. before a reset) and are dropped, so the first keyframe sees the present scene.
        """
        for synchroniser in self.synchronisers.values():
            synchroniser.discard_all()
        self._instruction = text.strip()
        return "" if self._instruction else self._drop("instruction", "the instruction is empty")

    def infer(self, now_s: float) -> InferenceOutcome:
        problem = self._not_ready(now_s)
        if problem:
            return self._refuse(problem)
        frames, stamps = [], []
        for name, synchroniser in self.synchronisers.items():
            synced = synchroniser.take_latest()
            if synced is None:
                return self._refuse(f"camera {name}: no synchronised colour + depth + camera info yet")
            try:
                intrinsics = intrinsics_from_camera_info(synced.camera_info)
                frames.append(camera_frame_from_messages(synced.color, synced.depth, intrinsics, self.cell.cameras[name]))
            except (CameraInfoError, ValueError) as error:
                return self._refuse(self._drop("camera_frame", f"camera {name}: {error}"))
            stamps.append(synced.stamp_ns)
        stamp = min(stamps)
        observation = Observation(frames, self._instruction, self._joints.copy(), stamp)
        try:
            prediction = self.policy.predict(observation)
        except ObservationError as error:
            return self._refuse(str(error))
        keyframe = prediction_to_keyframe(prediction, stamp, CELL_FRAME_ID)
        self.last_problem = ""
        return InferenceOutcome(keyframe, prediction, "", self.policy.last_timings)

    @property
    def frames_dropped(self) -> int:
        return sum(s.dropped for s in self.synchronisers.values())

    def _not_ready(self, now_s: float) -> str:
        if not self._instruction:
            return "no instruction yet"
        if self._joints is None:
            return "no joint state yet"
        age = now_s - self._joints_time_s
        if age > self.joint_state_timeout_s:
            return f"the last joint state is {age:.2f} s old (timeout {self.joint_state_timeout_s:g} s)"
        return ""

    def _drop(self, kind: str, reason: str) -> str:
        self.dropped[kind] += 1
        return f"{kind} dropped: {reason}"

    def _refuse(self, problem: str) -> InferenceOutcome:
        self.last_problem = problem
        return InferenceOutcome(None, None, problem)
