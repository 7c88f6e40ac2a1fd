"""`pa-bicoop calibrate arm` (registered by cli/calibrate.py): measure one arm's tool offset and base
pose by touching known points.

    pa-bicoop calibrate arm --side left --points board.yaml --backend serial --bus /dev/ttyUSB0 \
        --cell my_cell.yaml [--out fitted_cell.yaml]

The arm goes into teach mode (torque off). For each point of the points file (`points: {name:
[x, y, z], ...}`, metres in the cell frame: marks on the calibration board or the table) put the
gripping point, between the fingertips, on it and press Enter; the joints are read then. After
the last point the arm holds where it is, the fit (kinematics/touch_calibration) prints each
touch's remaining distance, and the fitted base pose and tool offset are written into the cell
file (in place, or to --out). Talks to the arm's bus directly: stop dofbot_driver first.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from pa_bicoop_ros.cell import ARM_SIDES, load_cell
from pa_bicoop_ros.cell.arm_geometry_update import update_arm_geometry
from pa_bicoop_ros.cli.cell import add_cell_argument, format_pose
from pa_bicoop_ros.configuration import ConfigSchema, load_config, vector
from pa_bicoop_ros.errors import InputError

if TYPE_CHECKING:  # imported where used: the CLI starts without Pinocchio
    from pa_bicoop_ros.hardware import DofbotArm
    from pa_bicoop_ros.kinematics.touch_calibration import ArmFit, Touch

# Joint reads averaged per touch (the read-back noise is about a count).
READS_PER_TOUCH = 5


def add_arm_action(actions: argparse._SubParsersAction) -> None:
    """`calibrate arm`, beside the camera's actions."""
    arm = actions.add_parser("arm", help="fit an arm's tool offset and base pose to touched points (teach mode)")
    arm.add_argument("--side", choices=ARM_SIDES, required=True)
    arm.add_argument("--points", required=True, metavar="FILE",
                     help="YAML: points: {name: [x, y, z]} in the cell frame, m")
    arm.add_argument("--backend", choices=("i2c", "serial"), required=True)
    arm.add_argument("--bus", required=True,
                     help="the arm's I2C bus number (Raspberry Pi 1, Jetson Orin 7) or serial device")
    add_cell_argument(arm)
    arm.add_argument("--out", metavar="FILE", help="write the fitted cell file here (default: --cell, in place)")
    arm.set_defaults(handler=run_calibrate_arm)


class TouchPoints(ConfigSchema):
    """The --points file: named points in the cell frame, metres."""

    points: dict[str, vector(3)]


def read_points(file: str | Path) -> dict[str, np.ndarray]:
    return {name: np.array(point) for name, point in load_config(TouchPoints, file).points.items()}


def touch_points(arm: DofbotArm, points: dict[str, np.ndarray], wait: Callable[[str], None]) -> list[Touch]:
    """Teach mode; for each point, `wait(prompt)` returns once the gripping point is on it, then
    the joints are read. The arm holds where it is when this returns (or fails)."""
    from pa_bicoop_ros.kinematics.touch_calibration import Touch

    arm.set_teach_mode(True)
    touches = []
    try:
        for name, point in points.items():
            wait(f"put the {arm.name} gripping point on {name} {np.round(point, 4).tolist()} and press Enter")
            q = np.mean([arm.read_positions() for _ in range(READS_PER_TOUCH)], axis=0)
            touches.append(Touch(point, q))
    finally:
        arm.set_teach_mode(False)
    return touches


def write_fit(cell_file: Path, out: Path, side: str, fit: ArmFit) -> None:
    """The fit written into the cell file's text; `out` is replaced only once the result loads
    back as a cell with the fitted values."""
    trial = out.with_name(out.name + ".fitting")
    trial.write_text(update_arm_geometry(cell_file.read_text(), side, fit.base_pose, fit.tool_offset_m))
    try:
        written = load_cell(trial).arms[side]
        if written.tool_offset_m is None or not np.allclose(written.base_pose, fit.base_pose, atol=1e-5):
            raise ValueError(f"{trial}: the fit did not read back as written")
    except Exception:
        trial.unlink()
        raise
    trial.replace(out)


def run_calibrate_arm(args: argparse.Namespace) -> int:
    from pa_bicoop_ros.hardware import BackendPackageMissing, DofbotArm, I2CBus, SerialBus, ServoBusError
    from pa_bicoop_ros.kinematics.cell_model import CellKinematics
    from pa_bicoop_ros.kinematics.touch_calibration import fit_arm

    if args.cell is None and args.out is None:
        raise InputError("calibrate arm: name the cell file to update (--cell) or a new one (--out)")
    cell = load_cell(args.cell)
    points = read_points(args.points)
    try:
        bus = I2CBus.open(int(args.bus)) if args.backend == "i2c" else SerialBus.open(args.bus)
        try:
            touches = touch_points(DofbotArm.from_arm_config(bus, cell.arms[args.side]), points, input)
        finally:
            bus.close()
        fit = fit_arm(CellKinematics(cell), args.side, touches)
    except (BackendPackageMissing, ServoBusError, ValueError) as error:
        raise InputError(f"calibrate arm: {error}") from error
    for name, residual in zip(points, fit.residuals_m):
        print(f"{name:<12} {residual * 1000:6.2f} mm")
    print(f"tool offset  {fit.tool_offset_m:.4f} m past the wrist pitch")
    print(f"base pose    {format_pose(fit.base_pose)}")
    out = Path(args.out or cell.source)
    write_fit(cell.source, out, args.side, fit)
    print(f"written to {out}")
    return 0
