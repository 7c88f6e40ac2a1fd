"""The trajectory node's core: keyframes in, one safe joint command of both arms per control cycle out.

A keyframe is planned (IK for both arms with KeyframeSolver, one synchronised Ruckig trajectory,
every sample checked against the safety layer's geometry rules at once) from the state the arms
are *commanded* to be in, never from where they are measured while moving (a servo lags its
command by about 0.1 s x velocity, so that would be a jump back):

- mid-motion: the state of the current trajectory at a splice time a little in the future; the
  new plan takes over at the first cycle at or after it, continuous in position, velocity and
  acceleration. Planning may run on another thread (`begin_plan`, `plan`, `finish_plan`) while
  the cycles go on; a plan that finishes after its splice time has passed is planned again.
- at rest: the final setpoint of the last motion, or the last accepted command;
- from where the arms are measured only at the first start, after the e-stop is released, after
  teach mode and after a fault the driver reported (`restart_from_measured`).

Each cycle samples the trajectory at the real time and judges the command with the full safety
check. Time as a trajectory controller treats it: when no command went out for longer than the
command gap G (the safety parameters' command_timeout_s: a stalled machine, a watchdog hold),
the rest of the motion is planned again from the last command, at rest, to the same goal, so
that neither this node's safety layer nor the driver's (which judge the same stream the same
way) sees a discontinuity.

Status (ros2_control's JointTrajectoryController semantics): idle (no keyframe yet), moving,
arrived (the measured joints are within the goal tolerance of the goal, at most goal_time_s after
the motion's planned end; a gripper closing, which may stop on an object, is exempt), aborted
(the goal was not reached in time, the arms fell further behind their commands than the path
tolerance, or the safety layer held the motion's commands for longer than the goal time because
joint states were stale or missing: the joint and the error, or the hold), refused (a keyframe
that cannot be planned safely, a command the safety layer refused, or a fault the driver reported;
the reason), stopped (e-stop engaged, until released; then idle). After arrived or aborted the final
setpoint keeps being commanded; after refused and stopped nothing is, and the next motion starts
only after G, from rest.

With a `TargetProjection`, a keyframe's near misses (a tool under the table margin, a pose just
out of reach, a motion ending too close to the other arm) are first projected onto what can be
done; the moving status's reason then says what was changed ("projected: left z +0.8 cm").
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from enum import Enum

import numpy as np

from pa_bicoop_ros.control.gripper import ARM_JOINT_DOFS, GRIPPER_DOFS
from pa_bicoop_ros.control.keyframe_solver import KeyframeRefused, KeyframeSolver
from pa_bicoop_ros.control.safety import JointCommand, SafetyLayer, SafetyVerdict, VerdictKind
from pa_bicoop_ros.control.target_projection import TargetProjection
from pa_bicoop_ros.control.trajectory import CellTrajectory, CellTrajectoryPlanner, MotionState, TrajectoryError
from pa_bicoop_ros.keyframe import BimanualKeyframe


# How far (rad) the arms may be from where a motion from the measured joints was planned to start
# before its first command; beyond, it is planned again from where they are.
_REPLAN_TOLERANCE_RAD = 0.01


class ExecutorState(Enum):
    IDLE = "idle"
    MOVING = "moving"
    ARRIVED = "arrived"
    ABORTED = "aborted"
    REFUSED = "refused"
    STOPPED = "stopped"


# The states after which a new keyframe is wanted (inference_node asks the policy again).
READY_STATES = (ExecutorState.IDLE, ExecutorState.ARRIVED, ExecutorState.ABORTED, ExecutorState.REFUSED)


@dataclass(frozen=True)
class ExecutionTolerances:
    """When a motion has arrived, and when it is aborted (per joint, radians and seconds)."""

    goal_rad: float = 0.05  # measured within this of the goal: arrived (servo deadband ~1 deg)
    goal_time_s: float = 1.0  # after the planned end; then aborted
    # Measured behind the command (at the measured stamp) by more than this mid-motion: aborted.
    # None: not checked (as a JointTrajectoryController's default): a servo lags by about
    # 0.11 s x velocity, and after a driver pause the servos follow the stream at their own speed
    # (so up to a second of motion behind) and still arrive.
    path_rad: float | None = None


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


@dataclass(frozen=True, eq=False)
class PlanRequest:
    """A keyframe to plan from `start`, taking over at `splice_s` (None: at its first command)."""

    keyframe: BimanualKeyframe
    start: MotionState
    splice_s: float | None
    generation: int  # the executor's motion generation it was made for (stale once that changes)


@dataclass(frozen=True, eq=False)
class Plan:
    request: PlanRequest
    trajectory: CellTrajectory | None  # None: refused, see `problem`
    goal: np.ndarray | None
    problem: str | None = None
    notes: str = ""  # what a projection changed (the moving status's reason)


@dataclass(eq=False)
class _Motion:
    trajectory: CellTrajectory
    goal: np.ndarray
    start_s: float | None  # when its time 0 is (None: at its first command)
    gripper_closing: np.ndarray  # (2,) bool per gripper: exempt from the goal and path tolerances

    def elapsed(self, now_s: float) -> float:
        if self.start_s is None:
            return 0.0
        return min(max(now_s - self.start_s, 0.0), self.trajectory.duration)

    def state(self, now_s: float) -> MotionState:
        return self.trajectory.state_at(self.elapsed(now_s))

    def end_s(self) -> float | None:
        return None if self.start_s is None else self.start_s + self.trajectory.duration


class KeyframeExecutor:
    """Thread-safe: `plan` may run on a planning thread while `step` runs on the control thread."""

    def __init__(
        self,
        solver: KeyframeSolver,
        planner: CellTrajectoryPlanner,
        safety: SafetyLayer,
        *,
        tolerances: ExecutionTolerances = ExecutionTolerances(),
        projection: TargetProjection | None = None,
    ) -> None:
        self.solver = solver
        self.planner = planner
        self.safety = safety
        self.tolerances = tolerances
        self.projection = projection  # near-miss targets projected before planning (None: refused)
        self.gap_s = safety.parameters.command_timeout_s
        self.status = ExecutorStatus(ExecutorState.IDLE)
        self._lock = threading.RLock()
        self._motion: _Motion | None = None
        self._next: tuple[_Motion, float] | None = None  # a plan waiting for its splice time
        self._setpoint: np.ndarray | None = None  # commanded at rest after arrived or aborted
        self._last_command: JointCommand | None = None  # the newest accepted command
        self._from_measured = True  # the next motion from rest starts where the arms are measured
        self._quiet_until_s = -np.inf  # after a refusal no command goes out until then
        self._held_since_s: float | None = None  # since when the safety layer holds the motion's commands
        self._measured: np.ndarray | None = None
        self._measured_stamp = -np.inf
        self._generation = 0

    @property
    def trajectory(self) -> CellTrajectory | None:
        """The trajectory being executed (None when not moving)."""
        with self._lock:
            return None if self._motion is None else self._motion.trajectory

    @property
    def has_joint_state(self) -> bool:
        """Whether a (finite) joint state has arrived: before it, no keyframe can be planned."""
        return self._measured is not None

    def observe_joint_state(self, positions: np.ndarray, stamp_s: float) -> None:
        """A measured joint state of both arms, stamped when it was measured."""
        with self._lock:
            if self.safety.observe_joint_state(positions, stamp_s):
                self._measured = np.asarray(positions, dtype=np.float64).copy()
                self._measured_stamp = float(stamp_s)

    # --- keyframes -------------------------------------------------------------------------

    def on_keyframe(self, keyframe: BimanualKeyframe, now_s: float) -> ExecutorStatus:
        """Plan and take on a keyframe in one go (the caller's thread is the control thread)."""
        request = self.begin_plan(keyframe, now_s)
        if isinstance(request, ExecutorStatus):
            return request
        status = self.finish_plan(self.plan(request))
        assert status is not None, "a plan made within one instant cannot be stale"
        return status

    def begin_plan(self, keyframe: BimanualKeyframe, now_s: float, lead_s: float = 0.0) -> PlanRequest | ExecutorStatus:
        """The state to plan a keyframe from, taking over `lead_s` after now (or the last command),
        or the status if it cannot be planned at all."""
        with self._lock:
            stamp = keyframe.stamp_ns
            if self.safety.estopped:
                return self._set(ExecutorState.STOPPED, "e-stop engaged: keyframe ignored", stamp)
            if self._motion is not None:
                last = self._last_command.stamp_s if self._last_command is not None else now_s
                splice = max(now_s, last) + lead_s
                motion = self._motion
                if self._next is not None:  # a plan waiting to take over: the new one follows it
                    motion, splice = self._next[0], max(splice, self._next[1])
                return PlanRequest(keyframe, motion.state(splice), splice if motion.start_s is not None else None,
                                   self._generation)
            start = self._rest_position()
            if start is None:
                return self._refuse("no joint state received yet", stamp)
            return PlanRequest(keyframe, MotionState.at_rest(start), None, self._generation)

    def plan(self, request: PlanRequest) -> Plan:
        """IK, the trajectory and the check of every sample; touches no state (any thread)."""
        try:
            keyframe, notes = request.keyframe, ""
            if self.projection is not None:  # near misses moved onto what can be done, noted in the status
                projected = self.projection.project(keyframe, request.start.position)
                keyframe, notes = projected.keyframe, projected.status
            solution = self.solver.solve(keyframe, request.start.position)
            trajectory = self.planner.plan(request.start, solution.target)
        except (KeyframeRefused, TrajectoryError) as error:
            return Plan(request, None, None, str(error))
        problem = self._first_unsafe_sample(trajectory)
        if problem is not None:
            return Plan(request, None, None, problem)
        return Plan(request, trajectory, solution.target, notes=notes)

    def finish_plan(self, plan: Plan) -> ExecutorStatus | None:
        """Take on a finished plan; None if it is stale (its splice time passed, or the motion was
        planned again meanwhile): begin again, with a longer lead."""
        with self._lock:
            request = plan.request
            stamp = request.keyframe.stamp_ns
            if request.generation != self._generation:
                return None
            if request.splice_s is not None and self._last_command is not None \
                    and self._last_command.stamp_s > request.splice_s:
                return None
            if plan.trajectory is None:
                return self._refuse(plan.problem, stamp)
            closing = np.array([request.keyframe.arm(side).gripper_closed for side in ("left", "right")])
            motion = _Motion(plan.trajectory, plan.goal, request.splice_s, closing)
            self._generation += 1
            if self._motion is not None and request.splice_s is not None:
                self._next = (motion, request.splice_s)
            else:
                self._motion, self._next, self._setpoint = motion, None, None
            return self._set(ExecutorState.MOVING, plan.notes, stamp)

    def refuse(self, reason: str, stamp_ns: int) -> ExecutorStatus:
        """Refuse a keyframe for a reason found outside (its planning never kept up): the motion ends."""
        with self._lock:
            return self._refuse(reason, stamp_ns)

    # --- the control cycle -----------------------------------------------------------------

    def step(self, now_s: float) -> CycleOutput:
        """The command of this control cycle, judged by the safety layer."""
        with self._lock:
            self._take_over_spliced_plan(now_s)
            self._replan_after_a_gap(now_s)
            self._replan_if_the_arms_moved()
            command = self._command(now_s)
            verdict = self.safety.check(command, now_s)
            if verdict.accepted:
                self._last_command = JointCommand(verdict.target, command.stamp_s, command.velocities)
                self._held_since_s = None
                if self._motion is not None and self._motion.start_s is None:
                    # A motion starts with its first command that went out, not with one held back.
                    self._motion.start_s = now_s
                    self._from_measured = False
            if verdict.kind is VerdictKind.STOPPED:
                self._stop_motion()
                self._from_measured = True
                self._set(ExecutorState.STOPPED, verdict.message, self.status.keyframe_stamp_ns)
            elif verdict.kind is VerdictKind.REFUSED:
                self._refuse(f"{verdict.reason.value}: {verdict.message}", self.status.keyframe_stamp_ns)
            elif verdict.accepted and self._motion is not None:
                self._judge_progress(now_s)
            elif command is not None and self._motion is not None:
                self._judge_hold(verdict, now_s)
            return CycleOutput(verdict, self.status)

    def engage_estop(self, reason: str = "e-stop") -> None:
        with self._lock:
            self.safety.engage_estop(reason)
            self._stop_motion()
            self._from_measured = True
            self._set(ExecutorState.STOPPED, reason, self.status.keyframe_stamp_ns)

    def release_estop(self) -> None:
        with self._lock:
            self.safety.release_estop()
            self._set(ExecutorState.IDLE, "e-stop released", 0)

    def restart_from_measured(self, reason: str) -> None:
        """A fault (the driver refused a command, teach mode): end the motion as refused; the
        next one starts from rest where the arms are measured."""
        with self._lock:
            self._stop_motion()
            self._from_measured = True
            self.safety.forget_commands()
            self._set(ExecutorState.REFUSED, reason, self.status.keyframe_stamp_ns)

    # --- inside ----------------------------------------------------------------------------

    def _take_over_spliced_plan(self, now_s: float) -> None:
        if self._next is not None and now_s >= self._next[1]:
            self._motion, self._next = self._next[0], None

    def _replan_after_a_gap(self, now_s: float) -> None:
        """No command went out for longer than G mid-motion: the arms were held at the last one,
        so the rest of the motion starts there, at rest, now."""
        last = self._last_command
        if self._motion is None or last is None or now_s - last.stamp_s <= self.gap_s:
            return
        motion = self._next[0] if self._next is not None else self._motion
        if motion.start_s is not None:
            self._replan_from_rest(motion, last.positions, f"re-planning after a {now_s - last.stamp_s:.3f} s gap")

    def _replan_if_the_arms_moved(self) -> None:
        """Before the first command of a motion planned from the measured joints (first start,
        e-stop, fault): if the arms are no longer there (still settling, moved by hand), plan again
        from where they are."""
        motion = self._motion
        if motion is None or motion.start_s is not None or not self._from_measured or self._measured is None:
            return
        if np.max(np.abs(self._measured - motion.trajectory.state_at(0.0).position)) > _REPLAN_TOLERANCE_RAD:
            self._replan_from_rest(motion, self._measured, "re-planning from where the arms are")

    def _replan_from_rest(self, motion: _Motion, position: np.ndarray, why: str) -> None:
        """The motion's goal from rest at `position`, starting at its first command; refused if unsafe."""
        try:
            trajectory = self.planner.plan(MotionState.at_rest(np.asarray(position, dtype=np.float64)), motion.goal)
            problem = self._first_unsafe_sample(trajectory)
        except TrajectoryError as error:
            problem = str(error)
        if problem is not None:
            self._refuse(f"{why}: {problem}", self.status.keyframe_stamp_ns)
            return
        self._generation += 1
        self._motion, self._next = _Motion(trajectory, motion.goal, None, motion.gripper_closing), None

    def _command(self, now_s: float) -> JointCommand | None:
        if self._motion is not None:
            if self._motion.start_s is None and now_s <= self._quiet_until_s:
                return None  # after a refusal: silent for G, so both layers see a motion from rest
            state = self._motion.state(now_s)  # a motion not yet started: its first sample
            return JointCommand(state.position, now_s, state.velocity)
        if self._setpoint is not None:
            return JointCommand(self._setpoint, now_s, np.zeros_like(self._setpoint))
        return None  # idle, refused or stopped: the safety layer holds the arms

    def _judge_progress(self, now_s: float) -> None:
        """Arrived, aborted, or still moving, by the measured joints (JTC semantics)."""
        motion, tolerances = self._motion, self.tolerances
        if self._next is not None:
            return  # a new plan takes over from this motion: it is the one to arrive
        exempt = np.zeros(len(motion.goal), dtype=bool)
        exempt[GRIPPER_DOFS[motion.gripper_closing]] = True
        if self._measured is None:
            return
        end_s = motion.end_s()
        if end_s is not None and self._measured_stamp >= end_s:
            error = np.where(exempt, 0.0, np.abs(self._measured - motion.goal))
            if error.max() <= tolerances.goal_rad:
                self._end_motion(ExecutorState.ARRIVED, "")
            elif now_s - end_s > tolerances.goal_time_s:
                self._end_motion(ExecutorState.ABORTED, self._joint_error(
                    error, "from its goal", tolerances.goal_rad,
                    f" {tolerances.goal_time_s:g} s after the motion's end"))
            return
        if tolerances.path_rad is not None and motion.start_s is not None and self._measured_stamp >= motion.start_s:
            # The command at the measured instant: the servos' lag, not the message delays, is compared.
            commanded = motion.state(self._measured_stamp).position
            error = np.where(exempt | ~ARM_JOINT_DOFS, 0.0, np.abs(self._measured - commanded))
            if error.max() > tolerances.path_rad:
                # Stopped mid-motion: silent for G, then the next motion from rest at the last command.
                self._stop_motion()
                self._set(ExecutorState.ABORTED, self._joint_error(
                    error, "behind its command", tolerances.path_rad, " mid-motion"), self.status.keyframe_stamp_ns)

    def _judge_hold(self, verdict: SafetyVerdict, now_s: float) -> None:
        """The safety layer held a motion's command (joint states stale or missing): the motion
        goes on once they are back (planned again from the last command after a gap G); held
        for longer than the goal time, it is aborted with the hold's reason."""
        if self._held_since_s is None:
            self._held_since_s = now_s
        held_s = now_s - self._held_since_s
        if held_s > self.tolerances.goal_time_s:
            self._stop_motion()
            self._set(ExecutorState.ABORTED, f"held for {held_s:.2f} s (more than the goal time "
                      f"{self.tolerances.goal_time_s:g} s): {verdict.message}", self.status.keyframe_stamp_ns)

    def _joint_error(self, error: np.ndarray, what: str, tolerance: float, when: str) -> str:
        i = int(np.argmax(error))
        return f"{self.safety.limits.names[i]} is {error[i]:.4f} rad {what} (tolerance {tolerance:g} rad){when}"

    def _end_motion(self, state: ExecutorState, reason: str) -> None:
        self._setpoint = self._motion.goal.copy()
        self._motion, self._next = None, None
        self._set(state, reason, self.status.keyframe_stamp_ns)

    def _stop_motion(self) -> None:
        """No motion and no setpoint: nothing is commanded. The stream that broke off resumes only
        after the gap G, from rest, as both safety layers then expect."""
        self._motion, self._next, self._setpoint = None, None, None
        self._held_since_s = None
        self._generation += 1
        if self._last_command is not None:
            self._quiet_until_s = self._last_command.stamp_s + self.gap_s

    def _rest_position(self) -> np.ndarray | None:
        """Where a motion from rest starts: the setpoint held, or the last accepted command, or
        (first start, e-stop, fault) the measured joints."""
        if self._setpoint is not None:
            return self._setpoint
        if self._last_command is not None and not self._from_measured:
            return np.asarray(self._last_command.positions, dtype=np.float64)
        return self._measured

    def _first_unsafe_sample(self, trajectory: CellTrajectory) -> str | None:
        samples = trajectory.sample(self.safety.parameters.control_period_s)
        found = self.safety.check_configurations(samples.positions)
        if found is None:
            return None
        index, refusal = found
        return f"{refusal.reason.value} at t = {samples.times[index]:.2f} s of the planned motion: {refusal.message}"

    def _refuse(self, reason: str, stamp_ns: int) -> ExecutorStatus:
        self._stop_motion()
        return self._set(ExecutorState.REFUSED, reason, stamp_ns)

    def _set(self, state: ExecutorState, reason: str, stamp_ns: int) -> ExecutorStatus:
        self.status = ExecutorStatus(state, reason, stamp_ns)
        return self.status
