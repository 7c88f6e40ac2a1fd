"""Running the simulated cell as ROS node processes from Python, for the demo and for recording.

Above the nodes: this package starts them as processes (node_processes), talks to them through an
orchestrator node of its own (sim_session) and uses their QoS profiles (nodes/ros_io). The MuJoCo
twin itself, which the nodes wrap, is pa_bicoop_ros.sim.
"""
