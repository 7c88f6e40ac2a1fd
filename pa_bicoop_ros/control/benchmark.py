"""`pa-bicoop bench control`: IK success, precision and speed; 12-DoF trajectory planning speed.

IK: 1000 targets, each the FK pose of a random in-limit configuration of a random arm, solved
from another random configuration (seeded, so every run measures the same targets). Trajectories:
`CellTrajectoryPlanner.plan` from rest at a random configuration to another, grippers unchanged,
so each plan is exactly one 12-DoF Ruckig problem (the time includes input checks and the
position-limit check of the result). Plan + check: what a keyframe costs trajectory_node after IK,
the plan and the check of every 50 Hz sample of it at once (`check_configurations`), for motions
between mirrored configurations. Safety: `SafetyLayer.check` on every 50 Hz sample of planned
trajectories, fed as a driver would (joint state, then the command of that cycle).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from pa_bicoop_ros.cell.config import ARM_SIDES, load_cell
from pa_bicoop_ros.control.gripper import GRIPPER_DOFS
from pa_bicoop_ros.control.safety import JointCommand, SafetyLayer
from pa_bicoop_ros.control.trajectory import CellTrajectoryPlanner, MotionState
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.kinematics.ik import ArmIK

IK_TARGETS = 1000
TRAJECTORIES = 300
SEED = 4


def run(args: argparse.Namespace) -> dict[str, float]:
    cell = load_cell()
    rng = np.random.default_rng(SEED)
    kinematics = CellKinematics(cell)
    solvers = {side: ArmIK(kinematics, side) for side in ARM_SIDES}

    successes, ik_seconds, position_errors, orientation_errors = 0, [], [], []
    for _ in range(IK_TARGETS):
        side = ARM_SIDES[int(rng.integers(len(ARM_SIDES)))]
        target = kinematics.tool_pose(side, rng.uniform(cell.lower_limits, cell.upper_limits))
        q_current = rng.uniform(cell.lower_limits, cell.upper_limits)
        started = time.perf_counter()
        result = solvers[side].solve(target, q_current)
        ik_seconds.append(time.perf_counter() - started)
        if result.success:
            successes += 1
            position_errors.append(result.position_error_m)
            orientation_errors.append(result.orientation_error_deg)

    planner = CellTrajectoryPlanner(cell)
    lower, upper = planner.limits.lower, planner.limits.upper
    plan_seconds, durations = [], []
    for _ in range(TRAJECTORIES):
        start = rng.uniform(lower, upper)
        target = rng.uniform(lower, upper)
        target[GRIPPER_DOFS] = start[GRIPPER_DOFS]  # no gripper phase: one Ruckig problem
        started = time.perf_counter()
        trajectory = planner.plan(MotionState.at_rest(start), target)
        plan_seconds.append(time.perf_counter() - started)
        durations.append(trajectory.duration)

    plan_check_seconds, samples = _plan_and_check_seconds(cell, kinematics, planner, rng)
    safety_seconds = _safety_check_seconds(cell, kinematics, planner, rng)
    return {
        "ik_targets": IK_TARGETS,
        "ik_success_rate": successes / IK_TARGETS,
        "ik_ms_median": float(np.median(ik_seconds) * 1e3),
        "ik_ms_p99": float(np.percentile(ik_seconds, 99) * 1e3),
        "ik_position_error_mm_p99": _p99(position_errors) * 1e3,
        "ik_orientation_error_deg_p99": _p99(orientation_errors),
        "trajectories": TRAJECTORIES,
        "ruckig_us_median": float(np.median(plan_seconds) * 1e6),
        "trajectory_duration_s_median": float(np.median(durations)),
        "plan_and_check_ms_median": float(np.median(plan_check_seconds) * 1e3),
        "plan_and_check_ms_p99": float(np.percentile(plan_check_seconds, 99) * 1e3),
        "plan_samples_median": float(np.median(samples)),
        "safety_checks": len(safety_seconds),
        "safety_check_us_median": float(np.median(safety_seconds) * 1e6),
        "safety_check_us_p99": float(np.percentile(safety_seconds, 99) * 1e6),
    }


def _mirrored_motion(cell, rng) -> tuple[np.ndarray, np.ndarray]:
    """From home to a random configuration of the left arm and its mirror image on the right (the
    right arm turns opposite to the left, so they stay apart)."""
    left = rng.uniform(cell.lower_limits, cell.upper_limits) * [0.5, 0.6, 0.6, 0.6, 1, 1]
    mirror = np.array([-1, 1, 1, 1, 1, 1])
    return np.concatenate([cell.home, cell.home]), np.concatenate([left, left * mirror])


def _plan_and_check_seconds(cell, kinematics, planner, rng, motions: int = 50) -> tuple[list[float], list[int]]:
    safety = SafetyLayer(cell, kinematics)
    period = safety.parameters.control_period_s
    seconds, sample_counts = [], []
    for _ in range(motions):
        start, target = _mirrored_motion(cell, rng)
        started = time.perf_counter()
        samples = planner.plan(MotionState.at_rest(start), target).sample(period)
        safety.check_configurations(samples.positions)
        seconds.append(time.perf_counter() - started)
        sample_counts.append(len(samples.times))
    return seconds, sample_counts


def _safety_check_seconds(cell, kinematics, planner, rng, trajectories: int = 5) -> list[float]:
    """Time every check of a few planned motions between mirrored, collision-free configurations."""
    safety = SafetyLayer(cell, kinematics)
    period = safety.parameters.control_period_s
    seconds = []
    for _ in range(trajectories):
        start, target = _mirrored_motion(cell, rng)
        samples = planner.plan(MotionState.at_rest(start), target).sample(period)
        for time_s, positions in zip(samples.times, samples.positions):
            safety.observe_joint_state(positions, time_s)
            started = time.perf_counter()
            safety.check(JointCommand(positions, time_s), time_s)
            seconds.append(time.perf_counter() - started)
        safety = SafetyLayer(cell, kinematics)  # a fresh history for the next motion
    return seconds


def _p99(values: list[float]) -> float:
    """The 99th percentile, NaN when nothing succeeded (so a broken solver cannot look precise)."""
    return float(np.percentile(values, 99)) if values else float("nan")
