"""The trajectory node's core: keyframes in, one safe joint command of both arms per control cycle out.

On a keyframe: IK for both arms (KeyframeSolver), one synchronised Ruckig trajectory from the
present motion state (so a keyframe arriving mid-motion re-plans without a jump), and a check of
every sample of that trajectory against the safety layer's geometry rules (table, workspace, the
two arms' distance) before anything moves: a keyframe that would collide on the way is refused
whole. Each cycle: the trajectory's setpoint at this instant through the full safety check
(limits, step, velocity, acceleration, jerk, watchdog, e-stop). After arrival the final setpoint
keeps being commanded, as a trajectory controller holds position.

With a `TargetProjection`, a keyframe's near misses (a tool under the table margin, a pose just
out of reach, a motion ending too close to the other arm) are first projected onto what can be
done; the moving status's reason then says what was changed ("projected: left z +0.8 cm").

Status: idle (no keyframe yet), moving (reason: the projection's notes, if any), arrived, refused (with the reason; a refusal also ends
the motion in progress and the safety layer holds the arms where they are), stopped (e-stop
engaged, until released; then idle).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from pa_bicoop_ros.cell.config import ARM_JOINTS, GRIPPER_INDEX
from pa_bicoop_ros.control.keyframe_solver import KeyframeRefused, KeyframeSolver
from pa_bicoop_ros.control.safety import JointCommand, SafetyLayer, SafetyVerdict, VerdictKind
from pa_bicoop_ros.control.target_projection import TargetProjection
from pa_bicoop_ros.control.trajectory import CellTrajectory, CellTrajectoryPlanner, MotionState, TrajectoryError
from pa_bicoop_ros.keyframe import BimanualKeyframe


# How far (rad) the arms may be from where a motion from rest was planned to start (the held
# setpoint, or the measured joints at planning) before it is planned again from where they are.
_REPLAN_TOLERANCE_RAD = 0.01


class ExecutorState(Enum):
    IDLE = "idle"
    MOVING = "moving"
    ARRIVED = "arrived"
    REFUSED = "refused"
    STOPPED = "stopped"


@dataclass(frozen=True)
class ExecutorStatus:
    state: ExecutorState
    reason: str = ""
    keyframe_stamp_ns: int = 0  # the keyframe this status is about (0: none)


@dataclass(frozen=True, eq=False)
class CycleOutput:
    """What one control cycle sends: the verdict's target (None: send nothing) and why."""

    verdict: SafetyVerdict
    status: ExecutorStatus


class KeyframeExecutor:
    def __init__(self, solver: KeyframeSolver, planner: CellTrajectoryPlanner, safety: SafetyLayer,
                 projection: TargetProjection | None = None) -> None:
        self.solver = solver
        self.planner = planner
        self.safety = safety
        self.projection = projection  # near-miss targets projected before planning (None: refused)
        self.status = ExecutorStatus(ExecutorState.IDLE)
        self._trajectory: CellTrajectory | None = None
        # When the first command of the trajectory went out: None until then. The arms are held
        # still between planning and that first command, so the trajectory starts from there (a
        # late first cycle must not skip ahead into the motion).
        self._trajectory_start_s: float | None = None
        self._setpoint: np.ndarray | None = None  # what is commanded once a trajectory has ended
        self._measured: np.ndarray | None = None
        self._goal: np.ndarray | None = None  # the joint targets of the current keyframe
        self._from_rest = False  # the current motion was planned with the arms at rest
        self._held_mid_motion = False  # the watchdog held the arms during the current motion

    @property
    def trajectory(self) -> CellTrajectory | None:
        """The trajectory being executed (None when idle, refused or stopped)."""
        return self._trajectory

    @property
    def has_joint_state(self) -> bool:
        """Whether a (finite) joint state has arrived: before it, no keyframe can be planned."""
        return self._measured is not None

    def observe_joint_state(self, positions: np.ndarray, stamp_s: float) -> None:
        if self.safety.observe_joint_state(positions, stamp_s):
            self._measured = np.asarray(positions, dtype=np.float64).copy()

    def on_keyframe(self, keyframe: BimanualKeyframe, now_s: float) -> ExecutorStatus:
        """Plan the keyframe from the present state; refuse it whole if any part cannot be done."""
        stamp = keyframe.stamp_ns
        if self.safety.estopped:
            return self._set(ExecutorState.STOPPED, "e-stop engaged: keyframe ignored", stamp)
        if self._trajectory is None and self._setpoint is not None:
            self._restart_where_the_arms_are()
        start = self._motion_state(now_s)
        if start is None:
            return self._refuse("no joint state received yet", stamp)
        try:
            # --- target projection (issue #14): near misses moved onto what can be done, noted in the status
            projected = self.projection.project(keyframe, start.position) if self.projection else None
            keyframe, notes = (projected.keyframe, projected.status) if projected else (keyframe, "")
            # --- end of target projection
            solution = self.solver.solve(keyframe, start.position)
            trajectory = self.planner.plan(start, solution.target)
        except (KeyframeRefused, TrajectoryError) as error:
            return self._refuse(str(error), stamp)
        problem = self._first_unsafe_sample(trajectory)
        if problem is not None:
            return self._refuse(problem, stamp)
        moving = self._trajectory is not None
        self._from_rest = not moving and self._setpoint is None
        if self._from_rest:
            self.safety.release_hold()  # the motion starts from the measured joints, not a stale hold
        # Mid-motion the new trajectory starts from the state at this instant and runs on from it;
        # from rest it starts at its first command (a late first cycle must not skip into it).
        start_s = now_s if moving else None
        self._trajectory, self._trajectory_start_s, self._goal = trajectory, start_s, solution.target
        self._setpoint = None
        return self._set(ExecutorState.MOVING, notes, stamp)

    def _resume_after_a_hold(self) -> str | None:
        """The watchdog held the arms mid-motion (the joint states stalled): the motion's time ran
        on while they stood, so the rest of it is planned again, from where they are to the same
        goal, instead of jumping ahead to where the old plan had got to."""
        if not self._held_mid_motion:
            return None
        self._held_mid_motion = False
        trajectory, problem = self._plan_from_where_the_arms_are()
        if trajectory is not None:
            self._trajectory, self._trajectory_start_s, self._from_rest = trajectory, None, True
            self.safety.release_hold()
        return problem

    def _replan_if_the_arms_moved(self) -> str | None:
        """Before the first command of a motion from rest: if the arms are no longer where it was
        planned from (still settling, or moved by hand), plan again from where they are."""
        if self._trajectory is None or self._trajectory_start_s is not None or not self._from_rest:
            return None
        start = self._trajectory.state_at(0.0).position
        if np.max(np.abs(self._measured - start)) <= _REPLAN_TOLERANCE_RAD:
            return None
        trajectory, problem = self._plan_from_where_the_arms_are()
        if trajectory is not None:
            self._trajectory = trajectory
        return problem

    def _plan_from_where_the_arms_are(self) -> tuple[CellTrajectory | None, str | None]:
        """The current goal planned from the measured joints at rest, every sample checked:
        (trajectory, None), or (None, why not)."""
        try:
            trajectory = self.planner.plan(MotionState.at_rest(self._measured), self._goal)
        except TrajectoryError as error:
            return None, str(error)
        problem = self._first_unsafe_sample(trajectory)
        return (None, problem) if problem is not None else (trajectory, None)

    def step(self, now_s: float) -> CycleOutput:
        """The command of this control cycle, judged by the safety layer."""
        problem = self._resume_after_a_hold() or self._replan_if_the_arms_moved()
        if problem is not None:
            self._refuse(problem, self.status.keyframe_stamp_ns)
        command = self._command(now_s)
        verdict = self.safety.check(command, now_s)
        if verdict.kind is VerdictKind.STOPPED:
            self._trajectory, self._setpoint = None, None
            self._set(ExecutorState.STOPPED, verdict.message, self.status.keyframe_stamp_ns)
        elif verdict.kind is VerdictKind.REFUSED:
            self._refuse(f"{verdict.reason.value}: {verdict.message}", self.status.keyframe_stamp_ns)
        elif verdict.kind is VerdictKind.HOLD and self._trajectory is not None:
            self._held_mid_motion = True  # e.g. joint states stopped coming for a moment
        elif self._trajectory is not None and self._elapsed(now_s) >= self._trajectory.duration:
            self._setpoint = self._trajectory.state_at(self._trajectory.duration).position
            self._trajectory = None
            self._set(ExecutorState.ARRIVED, "", self.status.keyframe_stamp_ns)
        return CycleOutput(verdict, self.status)

    def engage_estop(self, reason: str = "e-stop") -> None:
        self.safety.engage_estop(reason)
        self._trajectory, self._setpoint = None, None
        self._set(ExecutorState.STOPPED, reason, self.status.keyframe_stamp_ns)

    def release_estop(self) -> None:
        self.safety.release_estop()
        self._set(ExecutorState.IDLE, "e-stop released", 0)

    def _command(self, now_s: float) -> JointCommand | None:
        if self._trajectory is not None:
            if self._trajectory_start_s is None:
                self._trajectory_start_s = now_s
            state = self._trajectory.state_at(self._elapsed(now_s))
            return JointCommand(state.position, now_s, state.velocity)
        if self._setpoint is not None:
            return JointCommand(self._setpoint, now_s, np.zeros_like(self._setpoint))
        return None  # idle, refused or stopped: the safety layer holds the arms where they are

    def _motion_state(self, now_s: float) -> MotionState | None:
        if self._trajectory is not None:
            return self._trajectory.state_at(self._elapsed(now_s))
        if self._setpoint is not None:
            return MotionState.at_rest(self._setpoint)
        return None if self._measured is None else MotionState.at_rest(self._measured)

    def _restart_where_the_arms_are(self) -> None:
        """At rest on a setpoint whose arm joints the arms have left by more than a cycle's step (a
        simulator reset, a hand in teach mode, an arm pushed back by what it touches): start the next
        motion from the measured arm joints, so that its first command is no jump. The grippers keep their setpoint: one
        closed on an object never reaches it, and opening it to where it stopped would let go."""
        arm_joints = np.ones(len(self._setpoint), dtype=bool)
        arm_joints[GRIPPER_INDEX::len(ARM_JOINTS)] = False
        # Within one cycle's step the arms are still settling onto the setpoint (servos lag their
        # commands): the motion goes on from the setpoint, as the command stream did.
        step = np.tile(np.asarray(self.safety.parameters.max_step_rad), 2)
        if np.all((np.abs(self._measured - self._setpoint) <= step)[arm_joints]):
            return
        self._setpoint = np.where(arm_joints, self._measured, self._setpoint)
        self.safety.restart_from(self._setpoint, _REPLAN_TOLERANCE_RAD)

    def _elapsed(self, now_s: float) -> float:
        """Time into the current trajectory (0 before its first command), at most its duration."""
        if self._trajectory_start_s is None:
            return 0.0
        return min(max(now_s - self._trajectory_start_s, 0.0), self._trajectory.duration)

    def _first_unsafe_sample(self, trajectory: CellTrajectory) -> str | None:
        samples = trajectory.sample(self.safety.parameters.control_period_s)
        for time_s, positions in zip(samples.times, samples.positions):
            refusal = self.safety.check_configuration(positions)
            if refusal is not None:
                return f"{refusal.reason.value} at t = {time_s:.2f} s of the planned motion: {refusal.message}"
        return None

    def _refuse(self, reason: str, stamp_ns: int) -> ExecutorStatus:
        self._trajectory, self._setpoint = None, None
        return self._set(ExecutorState.REFUSED, reason, stamp_ns)

    def _set(self, state: ExecutorState, reason: str, stamp_ns: int) -> ExecutorStatus:
        self.status = ExecutorStatus(state, reason, stamp_ns)
        return self.status
