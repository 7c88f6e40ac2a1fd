"""The real rig: two DoFbots on their servo buses, the trajectory node and the PA-BiCoop policy.

    ros2 launch pa_bicoop_ros dofbot_pair.launch.py cell:=/path/my_cell.yaml backend:=serial \
        left_bus:=/dev/ttyUSB0 right_bus:=/dev/ttyUSB1 checkpoint:=/path/policy.pt

Each node reads its parameter file, config/params/NODE.yaml, then the arguments below.
The camera driver is started separately (e.g. realsense2_camera with aligned depth) and must
publish the topics named in the cell file. The instruction goes to /instruction (latched String).
Not runnable from the PyPI wheels the project tests with (there is no launch_ros wheel).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

ARGUMENTS = {
    "cell": ("", "cell file; empty: the shipped config/cell.yaml"),
    "backend": ("serial", "servo bus backend: serial, i2c or simulated"),
    "left_bus": ("/dev/ttyUSB0", "left arm's serial device or I2C bus number"),
    "right_bus": ("/dev/ttyUSB1", "right arm's serial device or I2C bus number"),
    "checkpoint": ("", "policy checkpoint; empty: the shipped models/pa_bicoop_cpu.pt"),
    "device": ("cpu", "cpu or cuda"),
}


def node(executable: str, **overrides) -> Node:
    """One of the package's nodes: its parameter file, then the launch arguments given."""
    parameter_file = PathJoinSubstitution([FindPackageShare("pa_bicoop_ros"), "config", "params", f"{executable}.yaml"])
    return Node(package="pa_bicoop_ros", executable=executable, output="screen",
                parameters=[parameter_file, overrides])


def generate_launch_description() -> LaunchDescription:
    value = {name: LaunchConfiguration(name) for name in ARGUMENTS}
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, (default, text) in ARGUMENTS.items()),
        node("dofbot_driver", cell=value["cell"], backend=value["backend"],
             left_bus=value["left_bus"], right_bus=value["right_bus"]),
        node("trajectory_node", cell=value["cell"]),
        node("inference_node", cell=value["cell"], checkpoint=value["checkpoint"], device=value["device"]),
    ])
