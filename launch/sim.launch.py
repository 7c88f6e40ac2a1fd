"""The simulated cell instead of the hardware: sim_node, the trajectory node and the policy, on sim time.

    ros2 launch pa_bicoop_ros sim.launch.py task:=handover_item seed:=100000
    ros2 service call /sim_node/reset std_srvs/srv/Trigger     # starts the episode

Each node reads its parameter file, config/params/NODE.yaml, then the arguments below.
The same as `pa-bicoop demo` does with processes. Not runnable from the PyPI wheels the project
tests with (there is no launch_ros wheel).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

ARGUMENTS = {
    "task": ("handover_item", "task name (pa-bicoop sim tasks)"),
    "seed": ("100000", "episode seed"),
    "checkpoint": ("", "policy checkpoint; empty: the shipped models/pa_bicoop_cpu.pt"),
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
        node("sim_node", task=value["task"], seed=value["seed"]),
        node("trajectory_node", use_sim_time=True),
        node("inference_node", use_sim_time=True, checkpoint=value["checkpoint"]),
    ])
