# recorder_node (node name: recorder): `ros2 run pa_bicoop_ros recorder_node --ros-args --params-file THIS_FILE`.
recorder:
  ros__parameters:
    output_dir: recordings
    topics:                           # name, or name:pkg/msg/Type (a bare name takes the publishers' type)
      - /camera/color/image_raw
      - /camera/depth/image_raw
      - /camera/color/camera_info
      - /joint_states
      - /instruction
    storage: mcap                     # mcap or sqlite3
    compression: ""                   # MCAP chunk compression: "" (none), lz4 or zstd
    max_rates: [""]                   # "TOPIC:HZ" entries, e.g. "/camera/color/image_raw:10"; [""]: none
    depth_millimetres: false          # store 32FC1 depth (metres) as 16UC1 millimetres, invalid -> 0
    task: ""                          # the episode metadata
    instruction: ""
    seed: -1                          # -1: none
    autostart: false
    status_period_s: 2.0
