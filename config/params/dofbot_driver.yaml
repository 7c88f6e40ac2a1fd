# dofbot_driver: `ros2 run pa_bicoop_ros dofbot_driver --ros-args --params-file THIS_FILE`
# (dofbot_pair.launch.py loads it). `ros2 param describe /dofbot_driver NAME` gives each one's
# description and range; all are read once at start (read-only).
dofbot_driver:
  ros__parameters:
    cell: ""                          # empty: the shipped config/cell.yaml
    backend: simulated                # simulated, i2c or serial
    left_bus: "1"                     # I2C bus number or serial device, e.g. /dev/ttyUSB0
    right_bus: "2"
    control_rate_hz: 50.0
    gripper_open_rad: 0.0             # the toggle services' two gripper angles
    gripper_closed_rad: 1.35
    simulated_time_constant_s: 0.05   # simulated backend only
    simulated_read_noise_counts: 0.0
    simulated_bus_timing: none        # simulated backend: none, or a bus whose time each transaction takes (e.g. i2c@100000)
    joint_command_topic: /pa_bicoop/joint_commands
    left_controller_topic: /left_arm_controller/joint_trajectory
    right_controller_topic: /right_arm_controller/joint_trajectory
    estop_topic: /pa_bicoop/estop
    joint_states_topic: /joint_states
    diagnostics_topic: /pa_bicoop/driver_status
