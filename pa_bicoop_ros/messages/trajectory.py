"""trajectory_msgs/JointTrajectory <-> sampled joint arrays of one arm.

A cell trajectory covers both arms' twelve joints (left 6, right 6); each arm's controller takes
its own JointTrajectory (JointTrajectoryController style), so the conversion splits the samples
per arm with that arm's joint names. time_from_start is relative to header.stamp.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Duration, Time
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from pa_bicoop_ros.messages.joint_state import JOINTS_PER_ARM, ArmJointNames

_NANOSECONDS_PER_SECOND = 1_000_000_000


def arm_joint_trajectories(
    times: np.ndarray,
    positions: np.ndarray,
    velocities: np.ndarray,
    accelerations: np.ndarray,
    arm_names: Sequence[ArmJointNames],
    stamp: Time | None = None,
) -> list[JointTrajectory]:
    """One JointTrajectory per arm from samples of all arms: times (n,), joint arrays (n, 6 * arms).

    Arm k owns columns 6k .. 6k+5 and is named by ``arm_names[k]``. Times must be finite, start at
    or after 0 and strictly increase (a controller rejects anything else).
    """
    times = np.asarray(times, dtype=np.float64)
    columns = JOINTS_PER_ARM * len(arm_names)
    arrays = {"positions": positions, "velocities": velocities, "accelerations": accelerations}
    arrays = {field: np.asarray(values, dtype=np.float64) for field, values in arrays.items()}
    for field, values in arrays.items():
        if values.shape != (times.size, columns):
            raise ValueError(f"{field} must have shape ({times.size}, {columns}), got {values.shape}")
        if not np.all(np.isfinite(values)):
            raise ValueError(f"{field} must be finite")
    if times.size == 0 or not np.all(np.isfinite(times)) or times[0] < 0 or np.any(np.diff(times) <= 0):
        raise ValueError("times must be non-empty, finite, from 0 on and strictly increasing")
    header = Header(stamp=Time() if stamp is None else stamp)
    durations = [_duration(time) for time in times.tolist()]
    trajectories = []
    for arm, names in enumerate(arm_names):
        arm_columns = slice(arm * JOINTS_PER_ARM, (arm + 1) * JOINTS_PER_ARM)
        per_arm = {field: values[:, arm_columns] for field, values in arrays.items()}
        points = [
            JointTrajectoryPoint(
                positions=per_arm["positions"][index].tolist(),
                velocities=per_arm["velocities"][index].tolist(),
                accelerations=per_arm["accelerations"][index].tolist(),
                time_from_start=durations[index],
            )
            for index in range(times.size)
        ]
        trajectories.append(JointTrajectory(header=header, joint_names=list(names), points=points))
    return trajectories


def joint_trajectory_to_arrays(
    msg: JointTrajectory, names: ArmJointNames
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times (n,), positions and velocities (n, 6) in ``names`` order, whatever the message order.

    Velocities are NaN where the message carries none (they are optional in JointTrajectory).
    """
    index_of = {name: index for index, name in enumerate(msg.joint_names)}
    missing = [name for name in names if name not in index_of]
    if missing or len(index_of) != len(msg.joint_names):
        raise ValueError(
            f"JointTrajectory must name each joint once; missing {missing}, got {list(msg.joint_names)}"
        )
    order = [index_of[name] for name in names]
    times = np.array(
        [p.time_from_start.sec + p.time_from_start.nanosec / _NANOSECONDS_PER_SECOND for p in msg.points]
    )
    positions = np.full((len(msg.points), len(names)), np.nan)
    velocities = np.full((len(msg.points), len(names)), np.nan)
    for row, point in enumerate(msg.points):
        if len(point.positions) != len(index_of):
            raise ValueError(f"point {row} has {len(point.positions)} positions for {len(index_of)} joints")
        positions[row] = np.asarray(point.positions)[order]
        if len(point.velocities) == len(index_of):
            velocities[row] = np.asarray(point.velocities)[order]
    return times, positions, velocities


def _duration(seconds: float) -> Duration:
    nanoseconds = round(seconds * _NANOSECONDS_PER_SECOND)
    return Duration(sec=nanoseconds // _NANOSECONDS_PER_SECOND, nanosec=nanoseconds % _NANOSECONDS_PER_SECOND)
