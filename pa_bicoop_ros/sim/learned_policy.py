"""A trained Policy as a keyframe policy of the simulated episode loop (sim/episode.py).

At each keyframe the cell's cameras are rendered (at the configured size, with intrinsics to
match), and the policy sees exactly what it would see on the robot: RGB-D frames, the episode's
instruction and the joint positions.
"""

from __future__ import annotations

import numpy as np

from pa_bicoop_ros.keyframe import BimanualKeyframe
from pa_bicoop_ros.perception.point_cloud import CameraFrame
from pa_bicoop_ros.policy import Observation, Policy, prediction_to_keyframe
from pa_bicoop_ros.sim.rendering import CameraRenderer
from pa_bicoop_ros.sim.simulation import CellSimulation

_NS = 1_000_000_000


class LearnedPolicy:
    def __init__(self, policy: Policy, renderers: list[CameraRenderer], instruction: str) -> None:
        self.policy = policy
        self.renderers = renderers
        self.instruction = instruction
        self.images: list[np.ndarray] = []  # the first camera's RGB at each keyframe (failure strips)

    def next_keyframe(self, sim: CellSimulation) -> BimanualKeyframe | None:
        frames = []
        for renderer in self.renderers:
            rendered = renderer.render(sim.data)
            camera = renderer.camera
            frames.append(CameraFrame(rendered.rgb, rendered.depth_m, camera.intrinsics, camera.pose_in_cell,
                                      camera.depth_range))
        stamp = int(sim.time * _NS)
        prediction = self.policy.predict(Observation(frames, self.instruction, sim.joint_positions(), stamp))
        self.images.append(frames[0].rgb)
        return prediction_to_keyframe(prediction, stamp, "cell")
