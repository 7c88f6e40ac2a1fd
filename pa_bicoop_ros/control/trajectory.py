"""Jerk-limited trajectories of both arms as one Ruckig problem over the cell's twelve joints.

Both arms (left 6 then right 6, `CellConfig.joint_names` order) are one 12-DoF problem with
Ruckig's time synchronisation: every joint that moves starts and arrives at the same instant, so
the arms finish a keyframe together. Limits come from the cell file. A keyframe that changes a
gripper becomes chained state-to-state segments (`control.gripper`: open before leaving, close
after arriving), since the community Ruckig has no intermediate waypoints.

Re-planning: when a new keyframe arrives mid-motion, plan again from `trajectory.state_at(now)`
(position, velocity and acceleration), so the new motion continues the old one without a jump
in position or velocity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ruckig import ControlInterface, InputParameter, Result, Ruckig, RuckigError, Synchronization, Trajectory

from pa_bicoop_ros.cell.config import CellConfig
from pa_bicoop_ros.control.gripper import CELL_DOFS, PhaseGoal, sequence_keyframe

# How far (radians) a trajectory may seem to pass a position limit through Ruckig's rounding.
_POSITION_TOLERANCE = 1e-9


class TrajectoryError(ValueError):
    """A trajectory that cannot be planned within the cell's limits; the message says why."""


@dataclass(frozen=True, eq=False)
class CellJointLimits:
    """Position, velocity, acceleration and jerk limits of the cell's twelve joints."""

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    @classmethod
    def from_cell(cls, cell: CellConfig) -> CellJointLimits:
        per_arm = cell.joint_limits  # both arms share one set of limits

        def both_arms(field: str) -> np.ndarray:
            values = np.array([getattr(limit, field) for limit in per_arm])
            return np.concatenate([values, values])

        return cls(
            names=cell.joint_names,
            lower=both_arms("lower"),
            upper=both_arms("upper"),
            velocity=both_arms("velocity"),
            acceleration=both_arms("acceleration"),
            jerk=both_arms("jerk"),
        )


@dataclass(frozen=True, eq=False)
class MotionState:
    """The kinematic state of the twelve cell joints."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    @classmethod
    def at_rest(cls, position: np.ndarray) -> MotionState:
        position = np.asarray(position, dtype=np.float64)
        return cls(position, np.zeros_like(position), np.zeros_like(position))


@dataclass(frozen=True, eq=False)
class TrajectorySegment:
    """One Ruckig trajectory of the chain, starting `start_time` seconds into the whole motion."""

    phase: str
    start_time: float
    trajectory: Trajectory

    @property
    def end_time(self) -> float:
        return self.start_time + self.trajectory.duration


@dataclass(frozen=True, eq=False)
class SampledTrajectory:
    """A trajectory at a fixed control period: times (n,), and (n, 12) joint arrays."""

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray


class CellTrajectory:
    """Chained segments from one start state to one keyframe; time 0 is the start."""

    def __init__(self, segments: list[TrajectorySegment]) -> None:
        if not segments:
            raise ValueError("a trajectory needs at least one segment")
        self.segments = tuple(segments)

    @property
    def duration(self) -> float:
        return self.segments[-1].end_time

    @property
    def phases(self) -> tuple[str, ...]:
        return tuple(segment.phase for segment in self.segments)

    def state_at(self, time: float) -> MotionState:
        """The state at `time` seconds; before 0 the start, after the end the (resting) target."""
        time = min(max(float(time), 0.0), self.duration)
        segment = next(s for s in self.segments if time <= s.end_time)
        position, velocity, acceleration = segment.trajectory.at_time(time - segment.start_time)
        return MotionState(np.array(position), np.array(velocity), np.array(acceleration))

    def sample(self, period: float) -> SampledTrajectory:
        """States every `period` seconds from 0, plus the end time itself (the target, exactly)."""
        if not period > 0:
            raise ValueError(f"the sampling period must be positive, got {period}")
        times = np.arange(0.0, self.duration, period)
        if times.size == 0 or self.duration - times[-1] > 1e-12:
            times = np.append(times, self.duration)
        states = [self.state_at(time) for time in times]
        return SampledTrajectory(
            times=times,
            positions=np.array([state.position for state in states]),
            velocities=np.array([state.velocity for state in states]),
            accelerations=np.array([state.acceleration for state in states]),
        )


class CellTrajectoryPlanner:
    """Plans `CellTrajectory`s within the cell's limits; one instance is reused for every plan.

    Thread-safe: the executor plans keyframes on a planning thread while its control cycle may
    re-plan a motion after a gap, so each solve has its own Ruckig input (a shared one, filled by
    both threads at once, gave plans that started from the other thread's state)."""

    def __init__(self, cell: CellConfig) -> None:
        self.limits = CellJointLimits.from_cell(cell)

    def plan(self, start: MotionState, target: np.ndarray) -> CellTrajectory:
        """From `start` to rest at `target` (12,), through the gripper phases the keyframe needs.

        Raises TrajectoryError for a target outside the position limits, a non-finite state, or a
        motion that would pass a position limit (possible when starting fast towards one).
        """
        start = self._checked_start(start)
        target = self._checked_target(target)
        segments = []
        state, time = start, 0.0
        # A start already past a limit (servo noise, calibration drift) may be planned back
        # inside, never further out.
        lower = np.minimum(self.limits.lower, start.position)
        upper = np.maximum(self.limits.upper, start.position)
        for goal in sequence_keyframe(start.position, target):
            trajectory = self._solve(state, goal)
            self._check_position_extrema(trajectory, goal.name, lower, upper)
            segments.append(TrajectorySegment(goal.name, time, trajectory))
            time += trajectory.duration
            # Every phase ends at rest; its sampled end carries ~1e-16 velocities that Ruckig can
            # refuse as the next phase's start, so the next phase starts exactly at rest.
            state = MotionState.at_rest(np.array(trajectory.at_time(trajectory.duration)[0]))
        return CellTrajectory(segments)

    def _solve(self, state: MotionState, goal: PhaseGoal) -> Trajectory:
        inp = InputParameter(CELL_DOFS)
        inp.max_velocity = self.limits.velocity.tolist()
        inp.max_acceleration = self.limits.acceleration.tolist()
        inp.max_jerk = self.limits.jerk.tolist()
        inp.target_velocity = [0.0] * CELL_DOFS
        inp.target_acceleration = [0.0] * CELL_DOFS
        inp.current_position = state.position.tolist()
        inp.current_velocity = state.velocity.tolist()
        inp.current_acceleration = state.acceleration.tolist()
        inp.target_position = goal.target.tolist()
        # Holding joints are velocity-controlled to rest, each as fast as it can (no
        # synchronisation): a joint at rest stays put, a moving one brakes the shortest way.
        inp.per_dof_control_interface = [
            ControlInterface.Velocity if hold else ControlInterface.Position for hold in goal.hold
        ]
        inp.per_dof_synchronization = [
            Synchronization.No if hold else Synchronization.Time for hold in goal.hold
        ]
        trajectory = Trajectory(CELL_DOFS)
        try:
            result = Ruckig(CELL_DOFS).calculate(inp, trajectory)
        except RuckigError as error:
            raise TrajectoryError(f"{goal.name} phase: Ruckig refused the input: {error}") from None
        if result != Result.Working:
            raise TrajectoryError(f"{goal.name} phase: Ruckig could not plan it ({result.name})")
        return trajectory

    def _check_position_extrema(
        self, trajectory: Trajectory, phase: str, lower: np.ndarray, upper: np.ndarray
    ) -> None:
        for index, extrema in enumerate(trajectory.position_extrema):
            below = extrema.min < lower[index] - _POSITION_TOLERANCE
            if below or extrema.max > upper[index] + _POSITION_TOLERANCE:
                raise TrajectoryError(
                    f"{phase} phase: {self.limits.names[index]} would reach "
                    f"[{extrema.min:.4f}, {extrema.max:.4f}] rad, outside its limits "
                    f"[{self.limits.lower[index]:g}, {self.limits.upper[index]:g}]"
                )

    def _checked_start(self, start: MotionState) -> MotionState:
        fields = {"position": start.position, "velocity": start.velocity, "acceleration": start.acceleration}
        checked = {}
        for field, values in fields.items():
            values = np.asarray(values, dtype=np.float64)
            if values.shape != (CELL_DOFS,):
                raise TrajectoryError(f"start {field} must have shape ({CELL_DOFS},), got {values.shape}")
            bad = [self.limits.names[i] for i in np.flatnonzero(~np.isfinite(values))]
            if bad:
                raise TrajectoryError(f"start {field} is not finite for {', '.join(bad)}")
            checked[field] = values
        return MotionState(**checked)

    def _checked_target(self, target: np.ndarray) -> np.ndarray:
        target = np.asarray(target, dtype=np.float64)
        if target.shape != (CELL_DOFS,):
            raise TrajectoryError(f"target must have shape ({CELL_DOFS},), got {target.shape}")
        outside = ~np.isfinite(target) | (target < self.limits.lower) | (target > self.limits.upper)
        if outside.any():
            limits = self.limits
            problems = [
                f"{limits.names[i]} = {target[i]:.4f} (limits [{limits.lower[i]:g}, {limits.upper[i]:g}])"
                for i in np.flatnonzero(outside)
            ]
            raise TrajectoryError("target outside the joint limits: " + "; ".join(problems))
        return target
