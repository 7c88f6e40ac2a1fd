"""Conversions between ROS 2 messages and numpy, with no cv_bridge and no rclpy.

``image``: sensor_msgs/Image <-> arrays (colour, mono and depth encodings).
``camera_info``: sensor_msgs/CameraInfo <-> pinhole intrinsics.
``joint_state``: one sensor_msgs/JointState <-> the two arms' joint vectors.
"""
