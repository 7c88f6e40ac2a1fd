"""The inference node's core: RGB-D of every camera, the instruction and the joints -> keyframe.

An observation is the first frame of every camera taken at or after a moment (the trigger: the
arms' arrival), or the newest frames (at a fixed rate), with the joint state nearest to it in
stamp, as the dataset builder pairs them; chosen by stamps, not by arrival times, so a replayed bag gives the
same keyframes every time. Everything that arrives is validated where it arrives and, if bad,
dropped and counted with the reason; `infer` then either returns the policy's keyframe or says
why it cannot act yet or at all (no instruction, stale joints, no frame since the trigger, images
that do not decode or disagree in size, no depth inside the workspace). A refusal never produces a
keyframe, so bad input never produces motion.
"""

from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass

import numpy as np
from sensor_msgs.msg import CameraInfo, Image, JointState

from pa_bicoop_ros.cell.config import CellConfig
from pa_bicoop_ros.inference.frame_sync import RGBDSynchroniser
from pa_bicoop_ros.keyframe import BimanualKeyframe
from pa_bicoop_ros.messages.camera_frame import camera_frame_from_messages
from pa_bicoop_ros.messages.camera_info import CameraInfoError, intrinsics_from_camera_info
from pa_bicoop_ros.messages.joint_state import JointStateError, cell_joint_names, joint_state_to_arms
from pa_bicoop_ros.policy import (
    KeyframePrediction,
    Observation,
    ObservationError,
    Policy,
    PredictionTimings,
    prediction_to_keyframe,
)

CELL_FRAME_ID = "cell"
_JOINT_HISTORY = 256  # joint states kept for pairing with frames (2.5 s of a 100 Hz driver)
_JOINT_PAIRING_TOLERANCE_NS = 50_000_000  # as the dataset builder's default joint tolerance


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
        self.names = cell_joint_names(cell)
        self.dropped: Counter[str] = Counter()  # reason -> count
        self.last_problem = ""
        self._instruction = ""
        self._joint_history: deque[tuple[int, np.ndarray]] = deque(maxlen=_JOINT_HISTORY)  # (stamp ns, q)
        self._joints_time_s = -np.inf  # when the newest joint state arrived (node clock)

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
        self._joint_history.append((state.stamp_ns, np.concatenate([state.left.position, state.right.position])))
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

    def infer(self, now_s: float, after_ns: int | None) -> InferenceOutcome:
        """The keyframe for the first frames taken at or after `after_ns` (the trigger; None: the
        newest frames), or why not."""
        problem = self._not_ready(now_s)
        if problem:
            return self._refuse(problem)
        synced = {}
        for name, synchroniser in self.synchronisers.items():
            synced[name] = synchroniser.frame(after_ns)
            if synced[name] is None:
                newest = synchroniser.newest_stamp_ns()
                seen = "no image yet" if newest is None else f"the newest colour image is stamped {newest} ns"
                since = "" if after_ns is None else f" stamped at or after the trigger ({after_ns} ns)"
                return self._refuse(f"camera {name}: no synchronised colour + depth + camera info{since} yet; {seen}")
        stamp = min(frame.stamp_ns for frame in synced.values())
        joints, problem = self._joints_at(stamp)
        if joints is None:
            return self._refuse(problem)
        frames = []
        for name, frame in synced.items():
            self.synchronisers[name].consume(frame)
            try:
                intrinsics = intrinsics_from_camera_info(frame.camera_info)
                frames.append(camera_frame_from_messages(frame.color, frame.depth, intrinsics, self.cell.cameras[name]))
            except (CameraInfoError, ValueError) as error:
                return self._refuse(self._drop("camera_frame", f"camera {name}: {error}"))
        observation = Observation(frames, self._instruction, joints, stamp)
        try:
            prediction = self.policy.predict(observation)
        except ObservationError as error:
            return self._refuse(str(error))
        keyframe = prediction_to_keyframe(prediction, stamp, CELL_FRAME_ID)
        self.last_problem = ""
        return InferenceOutcome(keyframe, prediction, "", self.policy.last_timings)

    def _joints_at(self, stamp_ns: int) -> tuple[np.ndarray | None, str]:
        """The joint state nearest in stamp to a frame, once one stamped at or after it has arrived
        (only then is the nearest known); (None, why) before that or if none is close enough."""
        newest = max(entry[0] for entry in self._joint_history)
        if newest < stamp_ns:
            return None, (f"waiting for a joint state stamped at or after the frame ({stamp_ns} ns; the newest is "
                          f"stamped {newest} ns: joint states must carry their header stamps)")
        # Ties go to the earlier state, so the choice never depends on the order of arrival.
        joint_stamp, joints = min(self._joint_history, key=lambda entry: (abs(entry[0] - stamp_ns), entry[0]))
        if abs(joint_stamp - stamp_ns) > _JOINT_PAIRING_TOLERANCE_NS:
            return None, (f"no joint state within {_JOINT_PAIRING_TOLERANCE_NS / 1e6:g} ms of the frame stamped "
                          f"{stamp_ns} ns (nearest {joint_stamp} ns)")
        return joints.copy(), ""

    @property
    def frames_dropped(self) -> int:
        return sum(s.dropped for s in self.synchronisers.values())

    def _not_ready(self, now_s: float) -> str:
        if not self._instruction:
            return "no instruction yet"
        if not self._joint_history:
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
