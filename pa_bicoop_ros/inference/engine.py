"""The inference node's core: RGB-D of every camera, the instruction and the joints -> keyframe.

An observation is the reference camera's (the cell's first camera's) first frame taken at or after
a moment (the trigger: the arms' arrival), or its newest frame (at a fixed rate), with the other
cameras' frames and the joint state nearest to it in stamp: data.alignment's rule and tolerances,
the dataset builder's; chosen by stamps, not by arrival times, so a replayed bag gives the same
keyframes every time. Everything that arrives is validated where it arrives and, if bad,
dropped and counted with the reason; `infer` then either returns the policy's keyframe or says
why it cannot act yet or at all (no instruction, stale joints, no frame since the trigger, images
that do not decode or disagree in size, no depth inside the workspace, a camera gone stale). A
refusal never produces a keyframe, so bad input never produces motion.

Every prediction is checked before it leaves: a target outside the cell's safety workspace or
below the table's margin (control/safety.py's rule for the tools) is not published, counted by
reason. An instruction the checkpoint was not trained on is reported; with
`refuse_unknown_instruction`, no keyframe follows it.
"""

from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass
from typing import Iterable

import numpy as np
from sensor_msgs.msg import CameraInfo, Image, JointState

from pa_bicoop_ros.cell.config import CellConfig, SafetyConfig
from pa_bicoop_ros.control.safety import TABLE_HEIGHT_M
from pa_bicoop_ros.data.alignment import AlignmentSettings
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
CAMERA_TIMEOUT_S = 1.0  # a camera whose newest colour image is older is stale


def normalised_instruction(text: str) -> str:
    """The form instructions are compared in: case and spacing do not make a new instruction."""
    return " ".join(text.split()).casefold()


@dataclass(frozen=True, eq=False)
class InferenceOutcome:
    keyframe: BimanualKeyframe | None  # None: refused, see `problem`
    prediction: KeyframePrediction | None
    problem: str = ""
    timings: PredictionTimings | None = None
    # Waiting for frames taken at or after the trigger while the newest is older than it by this
    # much (s): the trigger and the frames may be on different clocks (a replayed bag).
    frames_behind_trigger_s: float | None = None
    rejected: BimanualKeyframe | None = None  # a prediction refused for its targets (see `problem`)


class InferenceEngine:
    def __init__(self, policy: Policy, cell: CellConfig, joint_state_timeout_s: float = 0.5,
                 trained_instructions: Iterable[str] | None = None, refuse_unknown_instruction: bool = False,
                 camera_timeout_s: float = CAMERA_TIMEOUT_S,
                 alignment: AlignmentSettings = AlignmentSettings()) -> None:
        self.policy = policy
        self.alignment = alignment
        self.cell = cell
        self.joint_state_timeout_s = joint_state_timeout_s
        self.camera_timeout_s = camera_timeout_s
        # None: the checkpoint does not list them, an instruction cannot be checked
        self.trained_instructions = (None if trained_instructions is None
                                     else {normalised_instruction(text): text for text in trained_instructions})
        self.refuse_unknown_instruction = refuse_unknown_instruction
        self._instruction_known = True
        self.synchronisers = {name: RGBDSynchroniser(alignment) for name in cell.cameras}
        self.names = cell_joint_names(cell)
        self.dropped: Counter[str] = Counter()  # reason -> count
        self.last_problem = ""
        self._instruction = ""
        self._joint_history: deque[tuple[int, np.ndarray]] = deque(maxlen=_JOINT_HISTORY)  # (stamp ns, q)
        self._joints_time_s = -np.inf  # when the newest joint state arrived (node clock)

    def on_color(self, camera: str, msg: Image, now_s: float | None = None) -> None:
        """Take a colour image; `now_s` (the node's clock) dates its arrival, to tell a stale camera."""
        self.synchronisers[camera].add_color(msg, now_s)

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
        if not self._instruction:
            return self._drop("instruction", "the instruction is empty")
        known = self.trained_instructions
        self._instruction_known = known is None or normalised_instruction(self._instruction) in known
        if self._instruction_known:
            return ""
        consequence = ("no keyframe will be published (unknown_instruction: refuse)" if self.refuse_unknown_instruction
                       else "its keyframes are a guess")
        examples = "; ".join(repr(text) for text in sorted(known.values())[:3])
        return (f"instruction {self._instruction!r} is not one of the {len(known)} the checkpoint was trained on "
                f"(e.g. {examples}): {consequence}")

    def infer(self, now_s: float, after_ns: int | None) -> InferenceOutcome:
        """The keyframe for the first frames taken at or after `after_ns` (the trigger; None: the
        newest frames), or why not."""
        problem = self._not_ready(now_s)
        if problem:
            return self._refuse(problem)
        reference, *others = self.synchronisers
        reference_frame = self.synchronisers[reference].frame(after_ns)
        if reference_frame is None:
            return self._no_frame(reference, now_s, after_ns)
        synced = {reference: reference_frame}
        stamp = reference_frame.stamp_ns
        for name in others:
            synced[name] = self.synchronisers[name].frame_near(stamp)
            if synced[name] is None:
                stale = self._stale(name, now_s)
                tolerance_ms = self.alignment.camera_tolerance_s * 1e3
                return self._refuse(stale or f"camera {name}: no synchronised colour + depth + camera info within "
                                    f"{tolerance_ms:g} ms of camera {reference}'s frame stamped {stamp} ns yet")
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
        problem = self._unsafe_target(keyframe)
        self.last_problem = problem
        if problem:
            return InferenceOutcome(None, prediction, problem, self.policy.last_timings, rejected=keyframe)
        return InferenceOutcome(keyframe, prediction, "", self.policy.last_timings)

    def _no_frame(self, name: str, now_s: float, after_ns: int | None) -> InferenceOutcome:
        """The refusal when a camera has no matched frame (at or after the trigger) queued."""
        # A queued frame is used however late it is handled (a replay gives the same keyframes on
        # a loaded machine); only with none left does silence mean a stopped camera.
        stale = self._stale(name, now_s)
        if stale:
            return self._refuse(stale)
        newest = self.synchronisers[name].newest_stamp_ns()
        seen = "no image yet" if newest is None else f"the newest colour image is stamped {newest} ns"
        since = "" if after_ns is None else f" stamped at or after the trigger ({after_ns} ns)"
        late = after_ns is not None and newest is not None and newest < after_ns
        behind = (after_ns - newest) / 1e9 if late else None
        return self._refuse(f"camera {name}: no synchronised colour + depth + camera info{since} yet; {seen}",
                            frames_behind_trigger_s=behind)

    def _unsafe_target(self, keyframe: BimanualKeyframe) -> str:
        """Why a predicted keyframe must not be published (counted by reason), "" if it may."""
        problem = target_problem(keyframe, self.cell.safety)
        return self._drop(*problem) if problem else ""

    def _stale(self, camera: str, now_s: float) -> str:
        """Why a camera counts as stopped: its newest colour image arrived too long ago ("" if not)."""
        arrival = self.synchronisers[camera].color_arrival_s
        if arrival is None or now_s - arrival <= self.camera_timeout_s:
            return ""
        return (f"camera {camera}: stale, the newest colour image arrived {now_s - arrival:.1f} s ago "
                f"(timeout {self.camera_timeout_s:g} s): is the camera driver running?")

    def _joints_at(self, stamp_ns: int) -> tuple[np.ndarray | None, str]:
        """The joint state nearest in stamp to a frame, once one stamped at or after it has arrived
        (only then is the nearest known); (None, why) before that or if none is close enough."""
        newest = max(entry[0] for entry in self._joint_history)
        if newest < stamp_ns:
            return None, (f"waiting for a joint state stamped at or after the frame ({stamp_ns} ns; the newest is "
                          f"stamped {newest} ns: joint states must carry their header stamps)")
        # Ties go to the earlier state, so the choice never depends on the order of arrival.
        joint_stamp, joints = min(self._joint_history, key=lambda entry: (abs(entry[0] - stamp_ns), entry[0]))
        if abs(joint_stamp - stamp_ns) > self.alignment.joint_tolerance_ns:
            return None, (f"no joint state within {self.alignment.joint_tolerance_s * 1e3:g} ms of the frame stamped "
                          f"{stamp_ns} ns (nearest {joint_stamp} ns)")
        return joints.copy(), ""

    @property
    def frames_dropped(self) -> int:
        return sum(s.dropped for s in self.synchronisers.values())

    def _not_ready(self, now_s: float) -> str:
        if not self._instruction:
            return "no instruction yet"
        if not self._instruction_known and self.refuse_unknown_instruction:
            return (f"instruction {self._instruction!r} is not one the checkpoint was trained on "
                    "(unknown_instruction: refuse): no keyframe")
        if not self._joint_history:
            return "no joint state yet"
        age = now_s - self._joints_time_s
        if age > self.joint_state_timeout_s:
            return f"the last joint state is {age:.2f} s old (timeout {self.joint_state_timeout_s:g} s)"
        return ""

    def _drop(self, kind: str, reason: str) -> str:
        self.dropped[kind] += 1
        return f"{kind} dropped: {reason}"

    def _refuse(self, problem: str, frames_behind_trigger_s: float | None = None) -> InferenceOutcome:
        self.last_problem = problem
        return InferenceOutcome(None, None, problem, frames_behind_trigger_s=frames_behind_trigger_s)


def target_problem(keyframe: BimanualKeyframe, safety: SafetyConfig) -> tuple[str, str] | None:
    """(reason, message) when a target lies below the table margin or outside the safety workspace,
    as the cell file's safety section sets them for both safety layers."""
    floor_m, workspace = TABLE_HEIGHT_M + safety.tool_floor_margin_m, safety.workspace
    for side in ("left", "right"):
        position = getattr(keyframe, side).position
        where = f"{side} target at {np.round(position, 4).tolist()} m"
        if position[2] < floor_m:
            return "keyframe_below_table", f"{where} is below the table margin (z >= {floor_m:g} m)"
        if not workspace.contains(position):
            return "keyframe_outside_workspace", (f"{where} is outside the workspace {workspace.minimum.tolist()} .. "
                                                  f"{workspace.maximum.tolist()} m")
    return None


def replay_clock_hint(use_sim_time: bool, clock_received: bool, frames_behind_trigger_s: float | None) -> str:
    """What to do when the node waits on a clock that cannot come (a recorded bag, replayed), "" if
    nothing points at that: frames older than the trigger, or simulated time without a /clock."""
    if use_sim_time and not clock_received:
        return "use_sim_time is true but no /clock has arrived: replay the bag with `pa-bicoop replay BAG --clock`"
    if frames_behind_trigger_s is not None and frames_behind_trigger_s > 1.0:
        if use_sim_time:
            return (f"the frames are stamped {frames_behind_trigger_s:.1f} s before the trigger, on another clock: "
                    "run on a bag with trigger:=rate, or replay its recorded trajectory status as the trigger")
        return (f"the frames are stamped {frames_behind_trigger_s:.1f} s before the trigger: a replayed bag? "
                "set use_sim_time:=true on the nodes and replay with `pa-bicoop replay BAG --clock`")
    return ""
