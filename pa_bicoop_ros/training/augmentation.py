"""PerAct2-style SE(3) augmentation: one random rigid motion of the whole scene per sample, after
the left-right mirror (training/mirroring.py) with probability `mirror_probability`.

The motion is a yaw about the cell's z axis through the workspace centre followed by a translation,
T = Trans(centre + t) Rz(yaw) Trans(-centre), yaw ~ U(-yaw_deg, yaw_deg) and t_k ~ U(-r_k, r_k).
It moves the point cloud and BOTH arms' target tool poses (positions and orientations: T @ pose).
The auxiliary labels in the primary's frame (C_pc) are unchanged by a common rigid motion, since
(T P)^-1 (T A) = P^-1 A, so they are carried over as they are (a test checks the identity).
If a moved target would leave the workspace, another motion is drawn, `tries` times in all, and
the sample stays as it is when none fits: a target outside the box has no pixel to be trained on.

Ranges. PerAct2 uses 0.125 m and 45 deg on RLBench, whose workspace is about 1 m across. The
DoFbot cell's workspace is 0.6 m x 0.72 m and the arms reach about 0.3 m, so the defaults scale
down to 0.03 m and 15 deg: larger motions carry targets out of reach (and out of the box) so often
that most draws would be refused, and they move the scene relative to the fixed arm bases, which
the network never sees moved at test time.

Proprioception is NOT changed: joint angles of the moved scene would need IK for arm bases that
stay put, and no joint vector reaches a target moved off the arm's reach. So after augmentation
the joint angles no longer match the end-effector poses in the images; the network learns to read
the scene from the images and uses proprioception only as a weak cue (as PerAct2 does with its
low-dimensional state). Keep the ranges small for that reason too.
"""

from __future__ import annotations

import dataclasses
from typing import Annotated

import numpy as np
from pydantic import Field, StrictBool

from pa_bicoop_ros.cell.config import WorkspaceBounds
from pa_bicoop_ros.configuration import ConfigSchema, Integer, NonNegative, vector
from pa_bicoop_ros.data.dataset import KeyframeSample
from pa_bicoop_ros.geometry.rotations import euler_to_matrix
from pa_bicoop_ros.geometry.se3 import apply, compose, make_transform
from pa_bicoop_ros.training.mirroring import CellMirror


class AugmentationSettings(ConfigSchema):
    """The training config's `augmentation:` section."""

    enabled: StrictBool
    translation_m: vector(3, NonNegative)  # the range r_k of each axis, metres
    yaw_deg: Annotated[NonNegative, Field(le=180)]
    tries: Annotated[Integer, Field(ge=1)]
    mirror_probability: Annotated[NonNegative, Field(le=1)] = 0.0  # optional: of seeing a sample in the cell's mirror


def workspace_motion(yaw_deg: float, translation: np.ndarray, workspace: WorkspaceBounds) -> np.ndarray:
    """(4, 4) the rigid motion: yaw about the vertical through the workspace centre, then translation."""
    centre = (workspace.minimum + workspace.maximum) / 2
    rotation = euler_to_matrix(np.array([0.0, 0.0, yaw_deg]))
    return compose(
        make_transform(np.eye(3), centre + np.asarray(translation, dtype=np.float64)),
        make_transform(rotation, np.zeros(3)),
        make_transform(np.eye(3), -centre),
    )


def sample_motion(
    settings: AugmentationSettings,
    workspace: WorkspaceBounds,
    target_positions: np.ndarray,
    generator: np.random.Generator,
) -> np.ndarray:
    """A random motion that keeps every target position (K, 3) inside the workspace; identity if
    `settings.tries` draws all fail (or augmentation is off)."""
    if settings.enabled:
        ranges = np.asarray(settings.translation_m, dtype=np.float64)
        for _ in range(settings.tries):
            yaw = generator.uniform(-settings.yaw_deg, settings.yaw_deg)
            translation = generator.uniform(-ranges, ranges)
            motion = workspace_motion(yaw, translation, workspace)
            if workspace.contains(apply(motion, target_positions)).all():
                return motion
    return np.eye(4)


def augment_sample(
    sample: KeyframeSample,
    settings: AugmentationSettings,
    workspace: WorkspaceBounds,
    generator: np.random.Generator,
    mirror: CellMirror | None = None,
) -> KeyframeSample:
    """The sample, mirrored with the settings' probability (needs `mirror`, the cell's), with one
    random scene motion applied to its cloud and both target poses."""
    if settings.enabled and settings.mirror_probability > 0:
        if mirror is None:
            raise ValueError("mirror_probability > 0 needs the cell's CellMirror")
        if generator.uniform() < settings.mirror_probability:
            sample = mirror.mirror(sample)
    motion = sample_motion(settings, workspace, sample.tool_poses[:, :3, 3], generator)
    return dataclasses.replace(
        sample,
        points=apply(motion, sample.points.astype(np.float64)).astype(np.float32),
        tool_poses=motion @ sample.tool_poses,
    )
