task: lift_tray
instruction: raise the tray off the table, keeping it level
seed: 3
success: true
notes: ''
start_time_ns: 1797138157898087927
end_time_ns: 1797138166274617656
message_counts:
  /camera/color/image_raw: 84
  /camera/depth/image_raw: 84
  /camera/color/camera_info: 84
  /joint_states: 416
  /instruction: 1
  /pa_bicoop/keyframe: 5
  /pa_bicoop/trajectory_status: 10
