"""Write a fitted base pose and tool offset into a cell file's text, keeping everything else as it was.

The cell file is edited line by line (its comments are its documentation): within `arms:` ->
`<side>:`, the `base_pose` block's `xyz` and `quat_xyzw` lines get the new values and the
`geometry` block's `tool_offset_m` is set (the block is added after `base_pose` when missing).
A file whose arm entry is not written in block style is refused with the reason; the result is
loaded back by the caller before it is kept.
"""

from __future__ import annotations

import re

import numpy as np

from pa_bicoop_ros.errors import InputError
from pa_bicoop_ros.geometry.se3 import pose_from_transform

_DIGITS = 6  # micrometres and micro-units of a quaternion


class CellFileEditError(InputError):
    """The cell file's text is not laid out so that the fit can be written into it."""


def update_arm_geometry(text: str, side: str, base_pose: np.ndarray, tool_offset_m: float) -> str:
    lines = text.splitlines(keepends=True)
    arms = _find(lines, 0, len(lines), "arms", 0)
    arm = _find(lines, arms + 1, _block_end(lines, arms), side, None)
    arm_end = _block_end(lines, arm)
    base = _find(lines, arm + 1, arm_end, "base_pose", None)
    base_end = _block_end(lines, base)
    xyz, quat = pose_from_transform(base_pose)
    for key, values in (("xyz", xyz), ("quat_xyzw", quat)):
        index = _find(lines, base + 1, base_end, key, None, value=True)
        lines[index] = f"{_indent(lines[index]) * ' '}{key}: [{', '.join(_number(v) for v in values)}]\n"
    offset_line = f"tool_offset_m: {_number(tool_offset_m)}   # fitted by pa-bicoop calibrate arm\n"
    geometry = _find(lines, arm + 1, arm_end, "geometry", None, required=False)
    if geometry is None:
        indent = _indent(lines[base]) * " "
        lines[base_end:base_end] = [f"{indent}geometry:\n", f"{indent}  {offset_line}"]
    else:
        geometry_end = _block_end(lines, geometry)
        existing = _find(lines, geometry + 1, geometry_end, "tool_offset_m", None, value=True, required=False)
        if existing is None:
            lines.insert(geometry + 1, f"{(_indent(lines[geometry]) + 2) * ' '}{offset_line}")
        else:
            lines[existing] = f"{_indent(lines[existing]) * ' '}{offset_line}"
    return "".join(lines)


def _number(value: float) -> str:
    return repr(round(float(value), _DIGITS) + 0.0)  # + 0.0: no "-0.0"


def _indent(line: str) -> int:
    return len(line) - len(line.lstrip(" "))


def _content(line: str) -> bool:
    stripped = line.strip()
    return bool(stripped) and not stripped.startswith("#")


def _block_end(lines: list[str], start: int) -> int:
    """The index after the last line indented deeper than line `start` (blank lines and comments
    within belong to the block, trailing ones not)."""
    end = start + 1
    for index in range(start + 1, len(lines)):
        if _content(lines[index]):
            if _indent(lines[index]) <= _indent(lines[start]):
                break
            end = index + 1
    return end


def _find(lines: list[str], start: int, end: int, key: str, indent: int | None,
          value: bool = False, required: bool = True) -> int | None:
    """The line in [start, end) with `key:` at the block's own depth (the first content line's
    indentation, or `indent`); with value=False it must open a block (nothing after the colon)."""
    depth = indent
    pattern = re.compile(rf"^( *){re.escape(key)}:(.*)$")
    for index in range(start, end):
        line = lines[index]
        if not _content(line):
            continue
        if depth is None:
            depth = _indent(line)
        if _indent(line) != depth:
            continue
        match = pattern.match(line.rstrip("\n"))
        if match:
            rest = match.group(2).split("#")[0].strip()
            if not value and rest:
                raise CellFileEditError(f"'{key}:' is written inline ({rest}); write it as a block to let "
                                        "the fit edit it")
            return index
    if required:
        raise CellFileEditError(f"no '{key}:' entry where the fit must write")
    return None
