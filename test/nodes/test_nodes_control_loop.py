"""trajectory_node + dofbot_driver (simulated servos) as real processes on real DDS.

A keyframe goes in; the driver's /joint_states must arrive at the IK solution of that keyframe,
both arms together, the status must report moving then arrived, and the e-stop must stop the arms.
"""

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from trajectory_msgs.msg import JointTrajectory

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.geometry.se3 import pose_from_transform
from pa_bicoop_ros.keyframe import ArmTarget, BimanualKeyframe
from pa_bicoop_ros.kinematics.cell_model import CellKinematics
from pa_bicoop_ros.messages.joint_state import ArmJointNames, joint_state_to_arms
from pa_bicoop_ros.messages.keyframe import keyframe_to_message
from node_support import Observed

RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Observer(Observed):
    def __init__(self, node):
        super().__init__()
        self.joints = None
        self.statuses = []
        self.reasons = []
        names = (ArmJointNames.with_prefix("left_"), ArmJointNames.with_prefix("right_"))
        node.create_subscription(JointState, "/joint_states", lambda m: self._joints(m, names), qos_profile_sensor_data)
        node.create_subscription(DiagnosticStatus, "/pa_bicoop/trajectory_status", self._status, LATCHED)

    def _joints(self, msg, names):
        state = joint_state_to_arms(msg, *names)
        with self.lock:
            self.joints = np.concatenate([state.left.position, state.right.position])

    def _status(self, msg):
        with self.lock:
            self.statuses.append(msg.message)
            self.reasons.append({value.key: value.value for value in msg.values}["reason"])

    def describe(self) -> str:
        return f"statuses {list(zip(self.statuses, self.reasons))}, joints {self.joints}"



def make_keyframe(kinematics, q_left, q_right, stamp):
    targets = {}
    for side, pose in kinematics.tool_poses(q_left, q_right).items():
        position, quaternion = pose_from_transform(pose)
        targets[side] = ArmTarget(position, quaternion, False, False)
    return BimanualKeyframe(targets["left"], targets["right"], "left", 1.0, stamp, "cell")


def test_keyframe_to_servo_motion_and_estop(ros_node, start_node):
    cell = load_cell()
    kinematics = CellKinematics(cell)
    start_node("dofbot_driver", backend="simulated")
    start_node("trajectory_node")
    observer = Observer(ros_node)
    keyframes = ros_node.create_publisher(JointTrajectory, "/pa_bicoop/keyframe", RELIABLE)
    estop = ros_node.create_publisher(Bool, "/pa_bicoop/estop", RELIABLE)
    observer.wait(lambda o: o.joints is not None and "idle" in o.statuses, 30,
                  "the driver's joint states and the idle status")
    deadline = time.monotonic() + 20
    while keyframes.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)

    q_left = np.radians([-20.0, 35.0, 40.0, 55.0, 10.0, 0.0])
    q_right = np.radians([20.0, 40.0, 35.0, 60.0, -10.0, 0.0])
    keyframes.publish(keyframe_to_message(make_keyframe(kinematics, q_left, q_right, 1)))
    observer.wait(lambda o: "moving" in o.statuses, 10, "moving")
    observer.wait(lambda o: o.statuses[-1] == "arrived", 30, "arrived")
    time.sleep(0.3)  # the servos settle over their move time
    with observer.lock:
        joints = observer.joints.copy()
    np.testing.assert_allclose(joints[:5], q_left[:5], atol=np.radians(1.0))
    np.testing.assert_allclose(joints[6:11], q_right[:5], atol=np.radians(1.0))

    # Back towards home, then the e-stop mid-motion: the arms stop and stay stopped.
    keyframes.publish(keyframe_to_message(make_keyframe(kinematics, cell.home, cell.home, 2)))
    observer.wait(lambda o: o.statuses[-1] == "moving", 10, "moving again")
    # Mid-motion: once the arm has left the first keyframe (on a loaded machine that takes longer).
    observer.wait(lambda o: np.max(np.abs(o.joints[:5] - q_left[:5])) > np.radians(3.0), 20, "the arm on its way home")
    estop.publish(Bool(data=True))
    observer.wait(lambda o: o.statuses[-1] == "stopped", 5, "stopped")
    time.sleep(0.3)
    with observer.lock:
        stopped_at = observer.joints.copy()
    time.sleep(1.0)
    with observer.lock:
        assert np.max(np.abs(observer.joints - stopped_at)) < np.radians(1.0)
    assert np.max(np.abs(stopped_at[:5] - cell.home[:5])) > np.radians(3.0)  # stopped before home


def test_driver_follows_a_joint_trajectory(ros_node, start_node):
    from trajectory_msgs.msg import JointTrajectoryPoint
    from builtin_interfaces.msg import Duration

    start_node("dofbot_driver", backend="simulated")
    observer = Observer(ros_node)
    observer.wait(lambda o: o.joints is not None, 30, "the driver's joint states")
    with observer.lock:
        start = observer.joints.copy()
    publishers = {side: ros_node.create_publisher(JointTrajectory, f"/{side}_arm_controller/joint_trajectory", RELIABLE)
                  for side in ("left", "right")}
    deadline = time.monotonic() + 20
    while any(p.get_subscription_count() == 0 for p in publishers.values()) and time.monotonic() < deadline:
        time.sleep(0.05)
    goal = start[:6] + np.radians([15.0, 20.0, -10.0, 10.0, 25.0, 0.0])
    times = np.arange(1, 126) * 0.02  # dense minimum-jerk samples over 2.5 s
    phase = times / times[-1]
    blend = 10 * phase**3 - 15 * phase**4 + 6 * phase**5
    points = [JointTrajectoryPoint(positions=(start[:6] + b * (goal - start[:6])).tolist(),
                                   time_from_start=Duration(sec=int(t), nanosec=int(round((t % 1) * 1e9))))
              for t, b in zip(times, blend)]
    names = ArmJointNames.with_prefix("left_")
    publishers["left"].publish(JointTrajectory(joint_names=list(names), points=points))
    time.sleep(1.25)
    with observer.lock:
        midway = observer.joints.copy()
    assert np.all(np.abs(midway[:5] - start[:5]) > np.radians(2.0))  # on its way
    time.sleep(2.0)
    with observer.lock:
        final = observer.joints.copy()
    np.testing.assert_allclose(final[:6], goal, atol=np.radians(1.0))
    np.testing.assert_allclose(final[6:], start[6:], atol=np.radians(0.5))  # the other arm held still
