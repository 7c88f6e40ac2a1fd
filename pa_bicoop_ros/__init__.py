"""PA-BiCoop on two Yahboom DoFbot arms: policy, control, data and simulation for ROS 2 Jazzy."""

__version__ = "0.1.0"
