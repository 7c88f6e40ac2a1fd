task: handover_item
instruction: right arm picks up the bar, left arm takes it and puts it down on the
  target
seed: 2
success: true
notes: ''
start_time_ns: 1797138133602151836
end_time_ns: 1797138151453292628
message_counts:
  /camera/color/image_raw: 178
  /camera/depth/image_raw: 178
  /camera/color/camera_info: 178
  /joint_states: 889
  /instruction: 1
  /pa_bicoop/keyframe: 12
  /pa_bicoop/trajectory_status: 21
