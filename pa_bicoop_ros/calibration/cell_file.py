"""Writing a calibrated camera pose back into a cell file, comments and layout kept.

The cell file is edited as text: only the numbers inside the `[...]` of the camera's
`pose_in_cell: xyz` and `quat_xyzw` lines change, so every comment and every other line stays as
the person wrote it. The edit is checked by parsing the result: the camera's pose must read back
as the new one and the rest of the file unchanged. Where the file's layout defeats the edit (a
pose in block style, an anchor), a new file is written beside it instead (PyYAML keeps no
comments), named <stem>.calibrated.yaml.
"""

from __future__ import annotations

import copy
import re
from pathlib import Path

import numpy as np
import yaml

from pa_bicoop_ros.geometry.rotations import matrix_to_quaternion

_FLOW_LIST = re.compile(r"^(?P<head>\s*(?P<key>xyz|quat_xyzw)\s*:\s*)\[[^\]]*\](?P<tail>.*)$")
_KEY = re.compile(r"^(?P<indent>\s*)(?P<key>[^\s#:][^:#]*?)\s*:(\s|$)")


def camera_pose_values(T_cell_camera: np.ndarray) -> dict[str, list[float]]:
    """The pose as the cell file spells it: xyz to 0.01 mm, quaternion x y z w to 1e-6."""
    return {
        "xyz": [round(float(v), 5) for v in T_cell_camera[:3, 3]],
        "quat_xyzw": [round(float(v), 6) for v in matrix_to_quaternion(T_cell_camera[:3, :3])],
    }


def write_camera_pose(cell_file: Path, camera_name: str, T_cell_camera: np.ndarray) -> tuple[Path, bool]:
    """Put the camera's new pose into the cell file; (the file written, whether comments were kept)."""
    text = Path(cell_file).read_text()
    original = yaml.safe_load(text)
    pose = camera_pose_values(T_cell_camera)
    expected = copy.deepcopy(original)
    expected["cameras"][camera_name]["pose_in_cell"] = pose
    edited = _edit_pose_lines(text, camera_name, pose)
    if edited is not None and yaml.safe_load(edited) == expected:
        Path(cell_file).write_text(edited)
        return Path(cell_file), True
    beside = Path(cell_file).with_name(Path(cell_file).stem + ".calibrated.yaml")
    beside.write_text(yaml.safe_dump(expected, sort_keys=False))
    return beside, False


def _edit_pose_lines(text: str, camera_name: str, pose: dict[str, list[float]]) -> str | None:
    """The text with the camera's pose lines rewritten, or None when they are not found as expected."""
    lines = text.splitlines(keepends=True)
    path = ["cameras", camera_name, "pose_in_cell"]
    stack: list[tuple[int, str]] = []  # (indent, key) of the mappings the current line is inside
    replaced = set()
    for number, line in enumerate(lines):
        match = _KEY.match(line)
        if not match:
            continue
        indent, key = len(match["indent"]), match["key"].strip().strip("'\"")
        while stack and stack[-1][0] >= indent:
            stack.pop()
        if [k for _, k in stack] == path:
            flow = _FLOW_LIST.match(line.rstrip("\n"))
            if flow and flow["key"] in pose:
                values = ", ".join(f"{v:.6f}" if flow["key"] == "quat_xyzw" else f"{v:.5f}" for v in pose[flow["key"]])
                newline = "\n" if line.endswith("\n") else ""
                lines[number] = f"{flow['head']}[{values}]{flow['tail']}{newline}"
                replaced.add(flow["key"])
        stack.append((indent, key))
    return "".join(lines) if replaced == set(pose) else None
