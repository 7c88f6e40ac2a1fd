# inference_node: `ros2 run pa_bicoop_ros inference_node --ros-args --params-file THIS_FILE`
# (both launch files load it).
inference_node:
  ros__parameters:
    cell: ""                          # empty: the shipped config/cell.yaml
    checkpoint: ""                    # empty: the shipped models/pa_bicoop_cpu.pt
    device: cpu                       # cpu or cuda
    threads: 1                        # torch intra-op threads; 0: torch's default (one per core, slow on a shared CPU)
    trigger: arrived                  # arrived: a keyframe after each arrival; rate: at rate_hz
    rate_hz: 2.0
    joint_state_timeout_s: 0.5
    camera_timeout_s: 1.0             # a camera silent for longer is reported stale
    unknown_instruction: warn         # an instruction the checkpoint was not trained on: warn, or refuse
    keyframe_topic: /pa_bicoop/keyframe
    overlay_topic: /pa_bicoop/heatmaps
    diagnostics_topic: /pa_bicoop/inference_status
    instruction_topic: /instruction
    joint_states_topic: /joint_states
    trajectory_status_topic: /pa_bicoop/trajectory_status
