"""Control of the two arms below the policy: timing of keyframe motions.

``trajectory``: one synchronised, jerk-limited Ruckig trajectory over both arms' twelve joints.
``gripper``: the rule that splits a keyframe into release / move / grasp phases.
``safety``: the last check every joint command passes before it reaches a servo.
``benchmark``: `pa-bicoop bench control`.
IK lives with the robot model in ``pa_bicoop_ros.kinematics.ik``.
"""
