"""sim_node under real rclpy: cameras at the configured size, /joint_states, /clock, and the arms move
when commanded exactly as dofbot_driver is commanded (a streamed JointState and a JointTrajectory)."""

import threading
import time

import numpy as np
import pytest
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import CameraInfo, Image, JointState
from trajectory_msgs.msg import JointTrajectory

from pa_bicoop_ros.messages.camera_info import intrinsics_from_camera_info
from pa_bicoop_ros.messages.image import image_to_depth_m, image_to_rgb
from pa_bicoop_ros.messages.joint_state import ArmJointNames, arms_to_joint_state, joint_state_to_arms
from pa_bicoop_ros.messages.trajectory import arm_joint_trajectories
from pa_bicoop_ros.nodes.ros_io import COMMAND_QOS, COMMAND_STREAM_QOS
from pa_bicoop_ros.sim.rendering import resized_camera

NAMES = (ArmJointNames.with_prefix("left_"), ArmJointNames.with_prefix("right_"))
WIDTH, HEIGHT = 48, 32


def smooth_step(t, duration, amplitude):
    """0 -> amplitude with zero velocity and acceleration at both ends (minimum jerk): a half cosine
    starts with a jump in acceleration, which the driver's safety layer refuses as a jerk."""
    s = np.clip(t / duration, 0.0, 1.0)
    return amplitude * (10 * s**3 - 15 * s**4 + 6 * s**5)


class Latest:
    def __init__(self, node, camera):
        self.lock = threading.Lock()
        self.values = {}
        subscribe = lambda kind, topic, key: node.create_subscription(  # noqa: E731
            kind, topic, lambda msg: self._set(key, msg), qos_profile_sensor_data)
        subscribe(Image, camera.topics.color, "color")
        subscribe(Image, camera.topics.depth, "depth")
        subscribe(CameraInfo, camera.topics.camera_info, "info")
        subscribe(JointState, "/joint_states", "joints")
        subscribe(Clock, "/clock", "clock")

    def _set(self, key, msg):
        with self.lock:
            self.values[key] = msg

    def get(self, key):
        with self.lock:
            return self.values.get(key)

    def joints(self):
        state = joint_state_to_arms(self.get("joints"), *NAMES)
        return np.concatenate([state.left.position, state.right.position])

    def clock_ns(self):
        clock = self.get("clock").clock
        return clock.sec * 1_000_000_000 + clock.nanosec

    def wait(self, keys, timeout_s):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if all(self.get(key) is not None for key in keys):
                return
            time.sleep(0.05)
        raise AssertionError(f"timed out waiting for {keys}; have {sorted(self.values)}")

    def sleep_simulated(self, seconds, timeout_s=60):
        """Until the simulated clock has advanced by `seconds`: on a loaded machine the simulator runs
        slower than the wall clock, and a wall-clock wait ended motions before they had."""
        end_ns = self.clock_ns() + int(seconds * 1e9)
        deadline = time.monotonic() + timeout_s
        while self.clock_ns() < end_ns:
            assert time.monotonic() < deadline, f"the simulated clock did not advance {seconds} s in {timeout_s} s"
            time.sleep(0.01)


def test_sim_node_publishes_cameras_and_follows_commands(cell, ros_node, start_node, tmp_path):
    camera = next(iter(cell.cameras.values()))
    node = start_node("sim_node", camera_width=WIDTH, camera_height=HEIGHT, camera_rate_hz=10.0)
    log = lambda: (tmp_path / "sim_node.log").read_text()[-3000:]  # noqa: E731  the node's refusals, if any
    latest = Latest(ros_node, camera)
    latest.wait(("color", "depth", "info", "joints", "clock"), 40)

    color, depth, info = latest.get("color"), latest.get("depth"), latest.get("info")
    assert (color.width, color.height, color.encoding) == (WIDTH, HEIGHT, "rgb8")
    assert (depth.width, depth.height, depth.encoding) == (WIDTH, HEIGHT, "32FC1")
    rgb, depth_m = image_to_rgb(color), image_to_depth_m(depth)
    assert rgb.std() > 5.0  # a scene, not a blank frame
    near, far = camera.depth_range
    seen = depth_m[depth_m > 0]
    assert seen.size > 0.5 * depth_m.size and seen.min() >= near and seen.max() <= far
    expected = resized_camera(camera, WIDTH, HEIGHT).intrinsics
    got = intrinsics_from_camera_info(info)
    np.testing.assert_allclose([got.fx, got.fy, got.cx, got.cy], [expected.fx, expected.fy, expected.cx, expected.cy])
    assert (got.width, got.height) == (WIDTH, HEIGHT)
    home = latest.joints()
    np.testing.assert_allclose(home, np.tile(cell.home, 2), atol=0.02)

    # Streamed: left shoulder (arm_joint1) 0 -> 0.25 rad, stamped on the simulated clock like
    # trajectory_node, which starts a motion from rest where the arms are (a stream that starts
    # mid-motion would be refused as a jump from rest).
    commands = ros_node.create_publisher(JointState, "/pa_bicoop/joint_commands", COMMAND_STREAM_QOS)
    amplitude, duration, at_rest = 0.25, 1.5, 0.3
    start_ns = latest.clock_ns()
    last_ns = start_ns
    while (last_ns - start_ns) * 1e-9 < at_rest + duration + 0.5:
        now_ns = latest.clock_ns()
        if now_ns > last_ns:
            target = home.copy()
            target[0] += smooth_step(max((now_ns - start_ns) * 1e-9 - at_rest, 0.0), duration, amplitude)
            stamp = type(color.header.stamp)(sec=now_ns // 1_000_000_000, nanosec=now_ns % 1_000_000_000)
            commands.publish(arms_to_joint_state(target[:6], target[6:], *NAMES, stamp=stamp))
            last_ns = now_ns
        time.sleep(0.005)
    latest.sleep_simulated(0.5)
    moved = latest.joints()
    assert abs(moved[0] - (home[0] + amplitude)) < 0.02, (moved, node.poll(), log())
    np.testing.assert_allclose(moved[6:], home[6:], atol=0.02)  # the other arm held still

    # A JointTrajectory per arm (as a JointTrajectoryController gets it): right shoulder 0 -> -0.3 rad.
    times = np.arange(1, 76) * 0.02
    positions = np.tile(moved, (times.size, 1))
    positions[:, 0] = home[0] + amplitude
    positions[:, 6] = home[6] - smooth_step(times, times[-1], 0.3)
    zeros = np.zeros_like(positions)
    publishers = {
        side: ros_node.create_publisher(JointTrajectory, f"/{side}_arm_controller/joint_trajectory", COMMAND_QOS)
        for side in ("left", "right")}
    for side, trajectory in zip(("left", "right"), arm_joint_trajectories(times, positions, zeros, zeros, NAMES)):
        publishers[side].publish(trajectory)
    latest.sleep_simulated(times[-1] + 1.5)
    final = latest.joints()
    assert abs(final[6] - (home[6] - 0.3)) < 0.02, (final, node.poll(), log())
    assert abs(final[0] - (home[0] + amplitude)) < 0.02
    assert "refused" not in log()  # both streams were smooth enough for the driver's safety layer
    assert node.poll() is None


def test_sim_arm_commands_reads_and_teach_mode(cell):
    from pa_bicoop_ros.sim.sim_arm import SimServos
    from pa_bicoop_ros.sim.simulation import CellSimulation, compile_cell_model

    sim = CellSimulation(cell, compile_cell_model(cell))
    servos = SimServos(sim)
    left, right = servos.arms["left"], servos.arms["right"]
    target = cell.home + np.array([0.3, 0.2, 0.0, 0.0, 0.0, 0.5])
    left.command(target, 0.02)
    right.command_joint("arm_joint1", cell.home[0] - 0.2, 0.02)
    for _ in range(100):  # 2 s
        sim.step()
    np.testing.assert_allclose(left.read_positions()[:5], target[:5], atol=0.01)
    assert abs(right.read_positions()[0] - (cell.home[0] - 0.2)) < 0.01
    np.testing.assert_allclose(right.read_positions()[1:5], cell.home[1:5], atol=0.01)

    # Teach mode: the arm stays where it is (nobody pushes it), the gripper still obeys.
    left.set_teach_mode(True)
    held = left.read_positions()
    left.command_joint("grip_joint", 0.0, 0.5)
    for _ in range(50):
        left.read_positions()
        sim.step()
    now = left.read_positions()
    np.testing.assert_allclose(now[:5], held[:5], atol=0.02)
    assert abs(now[5]) < 0.05

    with pytest.raises(ValueError, match="6 finite joint positions"):
        left.command(np.zeros(5), 0.02)
    with pytest.raises(ValueError, match="unknown joint 'wrist'"):
        left.command_joint("wrist", 0.0, 0.02)
