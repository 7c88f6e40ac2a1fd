"""The demo's view of a running simulated cell: inference status, latency and the camera at each keyframe."""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from sensor_msgs.msg import Image
from trajectory_msgs.msg import JointTrajectory

from pa_bicoop_ros.messages.image import image_to_rgb
from pa_bicoop_ros.nodes.ros_io import COMMAND_QOS, LATCHED_QOS, SENSOR_QOS
from pa_bicoop_ros.orchestration.node_processes import NodeProcesses
from pa_bicoop_ros.orchestration.sim_session import SimSession


class DemoSession(SimSession):
    def __init__(self, processes: NodeProcesses, color_topic: str) -> None:
        self.color_topic = color_topic
        self.inference_ready: bool | None = None  # None until inference_node has said
        self.inference_message = ""
        self.latencies_ms: list[float] = []
        self.keyframe_images: list[np.ndarray] = []
        self._latest_image: Image | None = None
        super().__init__(processes, "demo")

    def _connect(self) -> None:
        self.node.create_subscription(DiagnosticStatus, "/pa_bicoop/inference_status", self._on_inference, LATCHED_QOS)
        self.node.create_subscription(Image, self.color_topic, self._on_image, SENSOR_QOS)
        self.node.create_subscription(JointTrajectory, "/pa_bicoop/keyframe", self._on_keyframe, COMMAND_QOS)

    def _on_inference(self, msg: DiagnosticStatus) -> None:
        values = {value.key: value.value for value in msg.values}
        with self.lock:
            # Every status but a refused checkpoint comes from a node that has loaded its policy.
            self.inference_ready = not msg.message.startswith("checkpoint refused")
            self.inference_message = msg.message
            if "total_ms" in values:
                self.latencies_ms.append(float(values["total_ms"]))

    def _on_image(self, msg: Image) -> None:
        self._latest_image = msg

    def _on_keyframe(self, _msg: JointTrajectory) -> None:
        """The camera as the policy saw it when it chose this keyframe."""
        if self._latest_image is not None:
            image = np.array(image_to_rgb(self._latest_image))
            with self.lock:
                self.keyframe_images.append(image)
