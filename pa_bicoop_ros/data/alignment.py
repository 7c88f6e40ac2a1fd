"""Which messages make one observation: the pairing rule of the dataset builder and of inference.

An observation is one colour image of the reference camera (the cell's first camera) together with

* for every other camera, its colour image nearest in header stamp to the reference image;
* for every camera, the depth image and camera info nearest in stamp to that camera's colour image
  (depth registered to its colour image, as an RGB-D driver's aligned-depth stream);
* the joint state nearest in stamp to the reference image.

Cameras pair within ``camera_tolerance_s``, joints within ``joint_tolerance_s``; nearest, never
interpolated, so an observation's joints are exactly a recorded message. Equal distances go to
the earlier message, so the choice never depends on the order the messages arrived in. The
dataset builder (data.bag_observations) applies the rule to a whole bag at once; inference
(inference.engine, inference.frame_sync) to the messages queued so far, with the same settings:
a policy sees observations paired as its training samples were.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

NS_PER_S = 1_000_000_000


@dataclass(frozen=True)
class AlignmentSettings:
    """camera_tolerance_s: the most a camera's colour, depth and info stamps (and other cameras'
    colour stamps) may differ from the reference; under half a 30 Hz frame period, so a neighbouring
    frame never matches. joint_tolerance_s: the most the nearest joint state may be away (a 20 Hz
    joint state stream is always within it)."""

    camera_tolerance_s: float = 0.015
    joint_tolerance_s: float = 0.05

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not value >= 0:
                raise ValueError(f"{name} must be >= 0, got {value}")

    @property
    def camera_tolerance_ns(self) -> int:
        return round(self.camera_tolerance_s * NS_PER_S)

    @property
    def joint_tolerance_ns(self) -> int:
        return round(self.joint_tolerance_s * NS_PER_S)

    def as_dict(self) -> dict:
        return asdict(self)


def nearest_indices(stamps: Sequence[int] | np.ndarray, queries: Sequence[int] | np.ndarray,
                    tolerance_ns: int) -> np.ndarray:
    """For each query stamp, the index of the nearest of `stamps` (unsorted, in their own order),
    -1 where the nearest is more than `tolerance_ns` away. Ties go to the earlier stamp."""
    stamps = np.asarray(stamps, dtype=np.int64)
    queries = np.asarray(queries, dtype=np.int64)
    if len(stamps) == 0:
        return np.full(len(queries), -1)
    order = np.argsort(stamps, kind="stable")
    ordered = stamps[order]
    after = np.clip(np.searchsorted(ordered, queries), 0, len(ordered) - 1)
    before = np.clip(after - 1, 0, len(ordered) - 1)
    pick = np.where(np.abs(ordered[before] - queries) <= np.abs(ordered[after] - queries), before, after)
    found = np.abs(ordered[pick] - queries) <= tolerance_ns
    return np.where(found, order[pick], -1)


def nearest_index(stamps: Sequence[int] | np.ndarray, query: int, tolerance_ns: int) -> int:
    """nearest_indices for one query: an index into `stamps`, or -1."""
    return int(nearest_indices(stamps, [query], tolerance_ns)[0])
