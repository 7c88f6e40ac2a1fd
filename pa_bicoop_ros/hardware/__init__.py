"""The DoFbot servo bus: the vendor protocol, its I2C / serial / simulated backends, and one arm on a bus."""

from pa_bicoop_ros.hardware.dofbot_arm import DofbotArm
from pa_bicoop_ros.hardware.dofbot_protocol import SERVO_IDS, ServoCommandError
from pa_bicoop_ros.hardware.i2c_bus import I2CBus
from pa_bicoop_ros.hardware.joint_servo_map import JointServoMap
from pa_bicoop_ros.hardware.serial_bus import SerialBus
from pa_bicoop_ros.hardware.servo_bus import BackendPackageMissing, BusWrite, ServoBus, ServoBusError
from pa_bicoop_ros.hardware.simulated_bus import SimulatedServoBus

__all__ = [
    "BackendPackageMissing",
    "BusWrite",
    "DofbotArm",
    "I2CBus",
    "JointServoMap",
    "SERVO_IDS",
    "SerialBus",
    "ServoBus",
    "ServoBusError",
    "ServoCommandError",
    "SimulatedServoBus",
]
