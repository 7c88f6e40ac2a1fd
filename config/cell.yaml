# The default two-DoFbot cell: what calibration of a real rig produces, and what the simulator is
# built from. Frames: the cell frame C_bc is the table top, x pointing from the arms towards the
# camera, y to the left arm, z up; metres, radians, quaternions x y z w.
# `pa-bicoop cell show --cell FILE` validates a file and prints its summary.

name: dofbot_pair
urdf: urdf/dofbot.urdf            # one arm; relative paths are relative to the package share root

arms:
  left:
    prefix: left_                 # joint names: left_arm_joint1..5, left_grip_joint
    base_pose:
      xyz: [0.0, 0.16, 0.0]
      quat_xyzw: [0.0, 0.0, 0.0, 1.0]
    # Servo angle (degrees) = zero_deg + sign * gain * joint angle (degrees). Defaults: the signs and
    # zero offsets a public ROS 2 port measured on one unit; check them on yours (docs/dofbot-arm.md).
    servo_calibration:
      arm_joint1: {sign: 1, zero_deg: 90.0}
      arm_joint2: {sign: -1, zero_deg: 92.0}
      arm_joint3: {sign: -1, zero_deg: 92.0}
      arm_joint4: {sign: -1, zero_deg: 92.0}
      arm_joint5: {sign: 1, zero_deg: 88.0}
      grip_joint: {sign: 1, zero_deg: 0.0, gain: 1.8889}   # 0..90 deg joint -> 0..170 servo deg
  right:
    prefix: right_
    base_pose:
      xyz: [0.0, -0.16, 0.0]
      quat_xyzw: [0.0, 0.0, 0.0, 1.0]
    servo_calibration:
      arm_joint1: {sign: 1, zero_deg: 90.0}
      arm_joint2: {sign: -1, zero_deg: 92.0}
      arm_joint3: {sign: -1, zero_deg: 92.0}
      arm_joint4: {sign: -1, zero_deg: 92.0}
      arm_joint5: {sign: 1, zero_deg: 88.0}
      grip_joint: {sign: 1, zero_deg: 0.0, gain: 1.8889}

# Per joint of one arm (both arms share them). Position limits may narrow the URDF's, never widen
# them, and must map into each servo's range through the calibration above (2-degree zero offsets
# cost joints 2-5 two degrees at one end). Velocity follows the vendor's 1 rad/s; acceleration
# and jerk keep a plastic arm smooth.
joint_limits:
  arm_joint1: {lower: -1.5707, upper: 1.5707, velocity: 1.0, acceleration: 2.0, jerk: 10.0}
  arm_joint2: {lower: -1.5358, upper: 1.5707, velocity: 1.0, acceleration: 2.0, jerk: 10.0}
  arm_joint3: {lower: -1.5358, upper: 1.5707, velocity: 1.0, acceleration: 2.0, jerk: 10.0}
  arm_joint4: {lower: -1.5358, upper: 1.5707, velocity: 1.0, acceleration: 2.0, jerk: 10.0}
  arm_joint5: {lower: -1.5358, upper: 3.1415, velocity: 1.0, acceleration: 2.0, jerk: 10.0}
  grip_joint: {lower: 0.0, upper: 1.5707, velocity: 2.0, acceleration: 8.0, jerk: 40.0}

# Joint configuration the arms start from and return to: all servos at 90 degrees (straight up),
# gripper open. Order: arm_joint1..5, grip_joint.
home: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]

# RGB-D cameras. Default: one front camera as in the paper's rig (1280x720), looking back at the arms.
# pose_in_cell is the optical frame (z forward, x right, y down) expressed in the cell frame.
cameras:
  front:
    topics:
      color: /camera/color/image_raw
      depth: /camera/depth/image_raw
      camera_info: /camera/color/camera_info
    width: 1280
    height: 720
    intrinsics: {fx: 910.0, fy: 910.0, cx: 640.0, cy: 360.0}
    depth_range: [0.1, 2.0]       # metres; depth outside this is dropped
    pose_in_cell:
      xyz: [0.72, 0.0, 0.46]
      quat_xyzw: [-0.631512, -0.631512, 0.318109, 0.318109]

# The cube of the cell that the point cloud is cropped to and the virtual views render
# (RVT-style scene bounds), in the cell frame.
workspace:
  min: [-0.12, -0.36, -0.02]
  max: [0.48, 0.36, 0.58]

# The safety layer's limits (control/safety.py): trajectory_node checks every sample of a planned
# motion against them before it starts, the driver every command before a servo sees it.
safety:
  # The tools stay inside this box. It must lie inside the scene box above, which is the policy's
  # (a checkpoint is trained for it): narrow this one to keep the arms in, never that one.
  workspace:
    min: [-0.12, -0.36, 0.0]
    max: [0.48, 0.36, 0.58]
  max_step_rad: [0.05, 0.05, 0.05, 0.05, 0.05, 0.1]   # per control period; arm_joint1..5, grip_joint
  limit_tolerance_rad: 0.02       # beyond a joint limit by less: clamped into it; by more: refused
  dynamics_margin: 0.1            # velocity, acceleration, jerk may exceed joint_limits by this fraction
  min_arm_distance_m: 0.02        # between any link capsule of one arm and any of the other's
  tool_floor_margin_m: 0.005      # the tools (gripping points) stay this high above the table
  gripper_radius_m: 0.025         # the capsule around the fingers (no collision geometry in the URDF)
  joint_state_timeout_s: 0.25     # joint states older than this: both arms hold
  command_timeout_s: 0.2          # no command newer than this: both arms hold; after a gap this long
                                  # a command is judged as a motion from rest (the gap G of both layers)
