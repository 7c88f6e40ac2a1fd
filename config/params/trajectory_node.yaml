# trajectory_node: `ros2 run pa_bicoop_ros trajectory_node --ros-args --params-file THIS_FILE`
# (both launch files load it). The safety limits (joint_state_timeout_s too) are the cell file's
# `safety:` section, which the driver reads as well.
trajectory_node:
  ros__parameters:
    cell: ""                          # empty: the shipped config/cell.yaml
    control_rate_hz: 50.0
    gripper_open_rad: 0.0             # the gripper angles of an open and a closed keyframe
    gripper_closed_rad: 1.35
    max_pitch_change_deg: 30.0        # an unreachable approach is tilted in the arm's plane by at most this
    project_near_misses: true         # near-miss targets (under the table margin, just out of reach) projected, reported
    publish_controller_trajectories: false
    keyframe_topic: /pa_bicoop/keyframe
    joint_states_topic: /joint_states
    estop_topic: /pa_bicoop/estop
    joint_command_topic: /pa_bicoop/joint_commands
    left_controller_topic: /left_arm_controller/joint_trajectory
    right_controller_topic: /right_arm_controller/joint_trajectory
    status_topic: /pa_bicoop/trajectory_status
    driver_status_topic: /pa_bicoop/driver_status  # a "refused" there ends the motion
