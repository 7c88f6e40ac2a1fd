"""`pa-bicoop demo`: the main job on the embedded default cell.

At this stage of the project the demo loads the cell, builds its two-arm Pinocchio model, solves
forward kinematics of both arms for a few joint configurations and checks each tool point against
the workspace and every camera's image. Later stages grow it into the closed-loop simulated episode.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from pa_bicoop_ros.cell import ARM_SIDES, CellConfig, load_cell
from pa_bicoop_ros.cli.cell import add_cell_argument, format_pose, summarise_cell
from pa_bicoop_ros.geometry.camera import project
from pa_bicoop_ros.geometry.se3 import apply, invert
from pa_bicoop_ros.kinematics.cell_model import CellKinematics

_FK_TIMING_CALLS = 2000


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser("demo", help="run the main job on the default cell")
    add_cell_argument(parser)
    parser.set_defaults(handler=run_demo)


def demo_configurations(cell: CellConfig) -> dict[str, np.ndarray]:
    """Named one-arm joint configurations (arm_joint1..5, grip_joint), all inside the cell's limits."""
    reach_forward = np.radians([0.0, 50.0, 40.0, 60.0, 0.0, 0.0])  # tool down, in front of the arm
    reach_inward = np.radians([-35.0, 45.0, 45.0, 50.0, 90.0, 60.0])  # left arm towards the middle
    return {
        "home": cell.home,
        "reach forward": np.clip(reach_forward, cell.lower_limits, cell.upper_limits),
        "reach inward": np.clip(reach_inward, cell.lower_limits, cell.upper_limits),
    }


def run_demo(args: argparse.Namespace) -> int:
    cell = load_cell(args.cell)
    kinematics = CellKinematics(cell)
    print("\n".join(summarise_cell(cell, kinematics)))
    print("\nforward kinematics of both arms (Pinocchio), tool frames in the cell frame:")
    for name, q in demo_configurations(cell).items():
        # Mirror the configuration for the right arm so both reach towards the middle.
        q_right = q * np.array([-1, 1, 1, 1, -1, 1])
        poses = kinematics.tool_poses(q, q_right)
        separation = np.linalg.norm(poses["left"][:3, 3] - poses["right"][:3, 3])
        print(f"  {name}: tool separation {separation * 100:.1f} cm")
        for side in ARM_SIDES:
            print(f"    {side:<5} {format_pose(poses[side])}  [{_visibility(cell, poses[side][:3, 3])}]")
    print(f"\nforward kinematics of both tools: {_median_fk_us(kinematics, cell):.1f} us median "
          f"over {_FK_TIMING_CALLS} calls")
    return 0


def _visibility(cell: CellConfig, point: np.ndarray) -> str:
    notes = ["in workspace" if cell.workspace.contains(point) else "OUTSIDE workspace"]
    for camera in cell.cameras.values():
        in_camera = apply(invert(camera.pose_in_cell), point[None])[0]
        projection = project(camera.intrinsics, in_camera)
        u, v = projection.uv
        k = camera.intrinsics
        seen = projection.depth > 0 and 0 <= u < k.width and 0 <= v < k.height
        notes.append(f"{camera.name} pixel ({u:.0f}, {v:.0f})" if seen else f"not seen by {camera.name}")
    return ", ".join(notes)


def _median_fk_us(kinematics: CellKinematics, cell: CellConfig) -> float:
    rng = np.random.default_rng(0)
    samples = rng.uniform(cell.lower_limits, cell.upper_limits, size=(_FK_TIMING_CALLS, 2, len(cell.home)))
    durations = np.empty(_FK_TIMING_CALLS)
    for i, (q_left, q_right) in enumerate(samples):
        start = time.perf_counter()
        kinematics.tool_poses(q_left, q_right)
        durations[i] = time.perf_counter() - start
    return float(np.median(durations) * 1e6)
