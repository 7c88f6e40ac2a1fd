"""The simulated cell instead of the hardware: sim_node, the trajectory node and the policy, on sim time.

    ros2 launch pa_bicoop_ros sim.launch.py task:=handover_item seed:=100000
    ros2 service call /sim_node/reset std_srvs/srv/Trigger     # starts the episode

The same as `pa-bicoop demo` does with processes. Not runnable from the PyPI wheels the project
tests with (there is no launch_ros wheel).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

ARGUMENTS = {
    "task": ("handover_item", "task name (pa-bicoop sim tasks)"),
    "seed": ("100000", "episode seed"),
    "checkpoint": ("", "policy checkpoint; empty: the shipped models/pa_bicoop_cpu.pt"),
}


def generate_launch_description() -> LaunchDescription:
    value = {name: LaunchConfiguration(name) for name in ARGUMENTS}
    sim_time = {"use_sim_time": True}
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, (default, text) in ARGUMENTS.items()),
        Node(package="pa_bicoop_ros", executable="sim_node", output="screen",
             parameters=[{"task": value["task"], "seed": value["seed"]}]),
        Node(package="pa_bicoop_ros", executable="trajectory_node", output="screen", parameters=[sim_time]),
        Node(package="pa_bicoop_ros", executable="inference_node", output="screen",
             parameters=[{**sim_time, "checkpoint": value["checkpoint"]}]),
    ])
