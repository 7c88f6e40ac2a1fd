"""One episode of a task in the running simulator (sim_node), optionally played by the scripted expert.

This is episode.run_episode turned inside out for a live system: the simulator steps on its own
clock and the keyframes are executed by a separate trajectory_node, so instead of a loop this is
called once per control step with what the node knows: the trajectory node's latest status for
the last keyframe sent and the latest joint command it streamed. A keyframe has arrived when the
trajectory node reports `arrived` (or `aborted`: it ended short of its goal) for it and the
measured arm joints have settled as
sim/controller.py judges it (within SETTLE_TOLERANCE_RAD of the commanded final setpoint, grippers
not waited for, or SETTLE_TIMEOUT_S after the arrival). Then the task's success is checked and the
expert asked for its next keyframe. The episode is done on success, when the expert has no more
keyframes or gives up, at the task's time limit, or when the trajectory node refuses or stops.
Without the expert (a policy drives), success is checked every step, the keyframes the trajectory
node starts are counted and the episode ends when it stops or refuses MAX_REFUSALS_IN_A_ROW
keyframes in a row (the policy is asked again after each refusal, as in sim.episode).
The expert waits `start_delay_s` after the reset (so a recorder started after the reset sees the
first motion) and until the trajectory node is ready (it reported idle, arrived or aborted).
With `detours` (sim.recovery_detours) the expert sometimes goes astray before a keyframe; each
detour's span, from its stamp to the next keyframe's (or the episode's end), is kept in
`detours_ns`, and a refused detour is skipped instead of ending the episode.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from pa_bicoop_ros.keyframe import BimanualKeyframe
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.sim.controller import arms_settled
from pa_bicoop_ros.sim.episode import MAX_REFUSALS_IN_A_ROW, PolicyGaveUp, start_episode
from pa_bicoop_ros.sim.experts import ScriptedExpert, make_expert
from pa_bicoop_ros.sim.recovery_detours import DetourSettings, RecoveryDetours
from pa_bicoop_ros.sim.simulation import CellSimulation
from pa_bicoop_ros.sim.tasks.base import Task

# trajectory_node states in which it takes a new keyframe (aborted: the motion ended short of its goal).
READY_STATES = ("idle", "arrived", "aborted")


@dataclass(frozen=True)
class TrajectoryReport:
    """The trajectory node's status message: its state and the stamp of the keyframe it is about."""

    state: str  # idle | moving | arrived | aborted | refused | stopped
    reason: str
    keyframe_stamp_ns: int


class LiveEpisode:
    def __init__(
        self,
        task: Task,
        sim: CellSimulation,
        kinematics: CellKinematics,
        seed: int,
        expert: bool,
        start_delay_s: float = 0.5,
        detours: DetourSettings = DetourSettings(),
    ) -> None:
        self.task = task
        self.sim = sim
        self.seed = seed
        self.instruction = start_episode(task, sim, seed)
        self.expert: ScriptedExpert | RecoveryDetours | None = make_expert(task, sim, kinematics) if expert else None
        if self.expert is not None and detours.share > 0:
            # Seeded by the episode: the same seed records the same detours.
            self.expert = RecoveryDetours(self.expert, kinematics, detours, np.random.default_rng([seed, 0xDE7]))
        self.detours_ns: list[tuple[int, int]] = []  # [start, end) of each detour, on the keyframes' clock
        self._detour_start_ns: int | None = None
        self._stamp_ns = 0  # the clock at the latest step
        self.start_delay_s = start_delay_s
        self.keyframes = 0
        self.done = False
        self.success = False
        self.reason = ""
        self.duration_s = 0.0  # simulated time at the end
        self._sent_stamp_ns: int | None = None  # the keyframe in motion, None when none is
        self._arrived_at: float | None = None
        self._started_ns: int | None = None  # the clock at the episode's first step
        self._policy_stamps: set[int] = set()  # keyframes of a policy seen moving
        self._refused_stamps: list[int] = []  # the policy's keyframes refused since the last that moved

    def step(
        self, report: TrajectoryReport | None, command: np.ndarray | None, stamp_ns: int
    ) -> BimanualKeyframe | None:
        """Advance the episode's bookkeeping after a physics step; returns a keyframe to send, if any.

        `command`: the trajectory node's latest streamed joint command (12,); `stamp_ns`: the
        clock the keyframe is stamped with (it must differ from every earlier keyframe's)."""
        if self.done:
            return None
        self._stamp_ns = stamp_ns
        now = self.sim.time
        if self.expert is None and self.task.success(self.sim):
            return self._finish(True, "success")
        if now >= self.task.time_limit_s:
            return self._finish(self.task.success(self.sim), f"time limit {self.task.time_limit_s:g} s reached")
        if self._started_ns is None:
            self._started_ns = stamp_ns
        if self.expert is None:
            return self._follow_policy(report)
        if now < self.start_delay_s or report is None:
            return None
        if self._sent_stamp_ns is not None:
            if self._keyframe_unreported(report):
                return None
            if report.state == "refused" and self._detour_start_ns is not None:
                self.expert.on_refused(None, report.reason)  # the keyframe it went before comes next
            elif report.state in ("refused", "stopped"):
                return self._finish(False, f"keyframe {self.keyframes - 1} {report.state}: {report.reason}")
            elif report.state not in ("arrived", "aborted") or not self._settled(now, command):
                return None
            self._sent_stamp_ns = None
        elif report.state not in READY_STATES:
            return None
        if self.task.success(self.sim):
            return self._finish(True, "success")
        try:
            keyframe = self.expert.next_keyframe(self.sim)
        except PolicyGaveUp as error:
            return self._finish(False, f"expert gave up: {error}")
        if keyframe is None:
            return self._finish(self.task.success(self.sim), "the expert has no more keyframes")
        keyframe = dataclasses.replace(keyframe, stamp_ns=stamp_ns)
        self._sent_stamp_ns, self._arrived_at = stamp_ns, None
        self.keyframes += 1
        self._end_detour()
        if isinstance(self.expert, RecoveryDetours) and self.expert.on_detour:
            self._detour_start_ns = stamp_ns
        return keyframe

    def _end_detour(self) -> None:
        if self._detour_start_ns is not None:
            self.detours_ns.append((self._detour_start_ns, self._stamp_ns))
            self._detour_start_ns = None

    def waiting_for_report(self, report: TrajectoryReport | None) -> bool:
        """The expert waits on the trajectory node: no report on the new scene yet, or none on the
        keyframe it sent (what sim.pacing slows the simulator for)."""
        if self.expert is None or self.done:
            return False
        return report is None or self._keyframe_unreported(report)

    def _keyframe_unreported(self, report: TrajectoryReport) -> bool:
        """A keyframe was sent and the trajectory node's report is not about it yet."""
        return self._sent_stamp_ns is not None and report.keyframe_stamp_ns != self._sent_stamp_ns

    def _follow_policy(self, report: TrajectoryReport | None) -> None:
        """A policy drives (another node sends the keyframes): count them, end on a refusal or stop."""
        if report is None or report.keyframe_stamp_ns < self._started_ns:
            return None  # nothing yet, or a report about an earlier episode's keyframe
        if report.state == "moving":
            self._policy_stamps.add(report.keyframe_stamp_ns)
            self.keyframes = len(self._policy_stamps)
            self._refused_stamps.clear()
        elif report.state == "stopped":
            return self._finish(False, f"keyframe stopped: {report.reason}")
        elif report.state == "refused" and report.keyframe_stamp_ns not in self._refused_stamps:
            # The policy is asked again (inference_node re-triggers); as in sim.episode, the
            # episode fails only after MAX_REFUSALS_IN_A_ROW refusals in a row.
            self._refused_stamps.append(report.keyframe_stamp_ns)
            if len(self._refused_stamps) >= MAX_REFUSALS_IN_A_ROW:
                return self._finish(False,
                                    f"{len(self._refused_stamps)} keyframes refused in a row, "
                                    f"the last: {report.reason}")
        return None

    def _settled(self, now: float, command: np.ndarray | None) -> bool:
        if self._arrived_at is None:
            self._arrived_at = now
        return arms_settled(self.sim.joint_positions(), command, now - self._arrived_at)

    def _finish(self, success: bool, reason: str) -> None:
        """End the episode (returns no keyframe)."""
        self._end_detour()
        self.done, self.success, self.reason, self.duration_s = True, success, reason, self.sim.time
        return None
