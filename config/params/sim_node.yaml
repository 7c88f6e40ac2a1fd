# sim_node: `ros2 run pa_bicoop_ros sim_node --ros-args --params-file THIS_FILE` (sim.launch.py
# loads it). It takes dofbot_driver's parameters too (backend and buses aside): it is the driver
# over simulated arms.
sim_node:
  ros__parameters:
    cell: ""                          # empty: the shipped config/cell.yaml
    task: lift_tray                   # pa-bicoop sim tasks
    seed: 0                           # the next ~/reset's seed; each reset increments it
    expert: false
    expert_start_delay_s: 0.5
    expert_detour_share: 0.0          # expert: recovery detours' probability (sim/recovery_detours.py)
    expert_detour_cm: 2.0
    expert_detour_deg: 5.0
    rate_factor: 1.0                  # simulated seconds per wall-clock second
    camera_width: 640
    camera_height: 360
    camera_rate_hz: 10.0
    status_rate_hz: 4.0
    control_rate_hz: 50.0             # the simulator's step: 50 Hz only
    gripper_open_rad: 0.0
    gripper_closed_rad: 1.35
    joint_command_topic: /pa_bicoop/joint_commands
    left_controller_topic: /left_arm_controller/joint_trajectory
    right_controller_topic: /right_arm_controller/joint_trajectory
    estop_topic: /pa_bicoop/estop
    joint_states_topic: /joint_states
    diagnostics_topic: /pa_bicoop/driver_status
    instruction_topic: /instruction
    task_status_topic: /pa_bicoop/sim/task_status
    keyframe_topic: /pa_bicoop/keyframe
    trajectory_status_topic: /pa_bicoop/trajectory_status
