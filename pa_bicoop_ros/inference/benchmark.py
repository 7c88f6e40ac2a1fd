"""`pa-bicoop bench node`: message in -> keyframe out, through real DDS, for inference_node.

inference_node runs as its own process (a freshly initialised network of the chosen config saved
as a checkpoint: latency does not depend on the weights; the first seed whose prediction for the
benchmark's frame the node may publish, since one with a target outside the workspace is held
back) with trigger "rate" at 50 Hz, the way a
deployment without closed-loop stepping runs it. This process publishes one 1280x720 RGB-D frame
of the default camera at a time (colour, 32FC1 depth, camera info) with the joint states and the
instruction, and waits for the keyframe stamped with that frame. Latency = keyframe received -
frame published, so it includes DDS both ways, image decoding, the polling period and the policy.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from pa_bicoop_ros.resources import fastdds_profile_file

_FRAMES = 30
_WARM_UP_FRAMES = 3
_WARM_UP_TIMEOUT_S = 1.0
_FRAME_TIMEOUT_S = 10.0  # a timed frame not answered by then counts as lost (keyframes < frames)
_RATE_HZ = 50.0
_INSTRUCTION = "lift the tray with both arms"
# Its own name: another node's /joint_states on the domain would pair with the frames, change the
# prediction and could take it out of the workspace (then held back, not published).
_JOINT_STATES_TOPIC = "/bench_node/joint_states"


def _publishable_network(config, cell, observation):
    """The network of the first seed whose keyframe for `observation` passes the node's target check."""
    from pa_bicoop_ros.inference.engine import target_problem
    from pa_bicoop_ros.policy import Policy, prediction_to_keyframe

    for seed in range(20):
        policy = Policy.untrained(config, cell, seed=seed)
        if target_problem(prediction_to_keyframe(policy.predict(observation), 0, "cell"), cell.safety) is None:
            return policy.network
    raise RuntimeError(f"no seed of 20 gives the {config.name} network a keyframe inside the workspace")


def node_benchmark(args: argparse.Namespace, frames: int = _FRAMES) -> dict:
    """frames: how many are timed (after three answered ones that warm the path up)."""
    import rclpy
    from builtin_interfaces.msg import Time
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import CameraInfo, Image, JointState
    from std_msgs.msg import String
    from trajectory_msgs.msg import JointTrajectory

    from pa_bicoop_ros.cell import ARM_SIDES, load_cell
    from pa_bicoop_ros.messages.camera_info import camera_info_from_intrinsics
    from pa_bicoop_ros.messages.image import numpy_to_image
    from pa_bicoop_ros.messages.joint_state import arms_to_joint_state, cell_joint_names
    from pa_bicoop_ros.model.checkpoint import SceneSpec, save_checkpoint
    from pa_bicoop_ros.model.config import load_model_config
    from pa_bicoop_ros.policy import synthetic_observation

    cell = load_cell()
    config = load_model_config(args.config or "cpu")
    camera = cell.cameras["front"]
    frame = synthetic_observation(cell).frames[0]
    environment = {**os.environ, "FASTRTPS_DEFAULT_PROFILES_FILE": str(fastdds_profile_file())}
    environment.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ["FASTRTPS_DEFAULT_PROFILES_FILE"] = environment["FASTRTPS_DEFAULT_PROFILES_FILE"]
    with tempfile.TemporaryDirectory(prefix="pa_bicoop_bench_node_") as folder:
        checkpoint = Path(folder) / f"{config.name}.pt"
        observation = dataclasses.replace(synthetic_observation(cell), instruction=_INSTRUCTION)
        save_checkpoint(checkpoint, _publishable_network(config, cell, observation), SceneSpec.from_cell(cell))
        node_process = subprocess.Popen(
            [sys.executable, "-m", "pa_bicoop_ros.nodes.inference_node", "--ros-args", "-p",
             f"checkpoint:={checkpoint}",
             "-p", "trigger:=rate", "-p", f"rate_hz:={_RATE_HZ}", "-p", f"device:={args.device or 'cpu'}",
             "-p", f"joint_states_topic:={_JOINT_STATES_TOPIC}"],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=environment)
        rclpy.init()
        node = rclpy.create_node("node_benchmark")
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        publishers = {
            "color": node.create_publisher(Image, camera.topics.color, qos_profile_sensor_data),
            "depth": node.create_publisher(Image, camera.topics.depth, qos_profile_sensor_data),
            "info": node.create_publisher(CameraInfo, camera.topics.camera_info, qos_profile_sensor_data),
            "joints": node.create_publisher(JointState, _JOINT_STATES_TOPIC, qos_profile_sensor_data),
        }
        node.create_publisher(String, "/instruction", latched).publish(String(data=_INSTRUCTION))
        received: dict[int, float] = {}
        condition = threading.Condition()

        def on_keyframe(msg: JointTrajectory) -> None:
            with condition:
                received[msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec] = time.perf_counter()
                condition.notify_all()

        node.create_subscription(JointTrajectory, "/pa_bicoop/keyframe", on_keyframe, 10)
        spinner = threading.Thread(target=rclpy.spin, args=(node,), daemon=True)
        spinner.start()
        names = tuple(cell_joint_names(cell)[side] for side in ARM_SIDES)
        latencies = []
        try:
            deadline = time.monotonic() + 120.0
            while any(p.get_subscription_count() == 0 for p in publishers.values()):
                if time.monotonic() > deadline or node_process.poll() is not None:
                    raise RuntimeError(
                        "inference_node did not come up (see `pa-bicoop bench node` with the node's log)")
                time.sleep(0.1)

            def round_trip(timeout_s: float) -> float | None:
                """Publish one frame; the latency (ms) of its keyframe, or None if none came in time."""
                stamp_ns = time.time_ns()
                stamp = Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000)
                publishers["joints"].publish(arms_to_joint_state(cell.home, cell.home, *names, stamp=stamp))
                publishers["info"].publish(camera_info_from_intrinsics(frame.intrinsics, stamp=stamp))
                publishers["depth"].publish(numpy_to_image(frame.depth_m.astype(np.float32), "32FC1", stamp=stamp))
                sent = time.perf_counter()
                publishers["color"].publish(numpy_to_image(frame.rgb, "rgb8", stamp=stamp))
                with condition:
                    if not condition.wait_for(lambda: stamp_ns in received, timeout=timeout_s):
                        return None
                return (received[stamp_ns] - sent) * 1e3

            # Warm-up, not timed, until three frames have been answered. The first frames after
            # discovery are often lost (best-effort topics whose readers are not matched yet), so a
            # frame not answered within a second is followed by the next instead of waited on.
            while len(received) < _WARM_UP_FRAMES:
                if time.monotonic() > deadline or node_process.poll() is not None:
                    raise RuntimeError("inference_node answered no warm-up frames (see `pa-bicoop bench node`)")
                round_trip(_WARM_UP_TIMEOUT_S)
            for _ in range(frames):
                latency = round_trip(_FRAME_TIMEOUT_S)
                if latency is not None:
                    latencies.append(latency)
        finally:
            node.destroy_node()
            rclpy.shutdown()
            node_process.terminate()
            node_process.wait(timeout=20)
    return {
        "config": config.name,
        "frames": frames,
        "keyframes": len(latencies),
        "latency_ms_median": float(np.median(latencies)) if latencies else float("nan"),
        "latency_ms_p90": float(np.percentile(latencies, 90)) if latencies else float("nan"),
        "trigger_period_ms": 1000.0 / _RATE_HZ,
        "image": f"{camera.intrinsics.width}x{camera.intrinsics.height}",
    }
