# Deployment on a small CPU (2 cores): the paper's decoder depths, RVT-2's three views, small
# images and width so that render + forward + decode fit a 20 fps camera. Measured on the 2-core
# dev machine, batch 1: 64 px -> ~23 ms, 96 px -> ~28 ms for render (20k points then; 16384 now) + forward +
# decode; 96 px keeps the same 8 x 8 patch grid and gives sub-centimetre voxels (0.6-0.75 cm) in
# the shipped cell's 0.60 x 0.72 x 0.60 m workspace.
name: cpu
views: [top, front, side]
image_size: 96
image_channels: 9
patch_size: 12
width: 96
heads: 4
mlp_ratio: 2
within_view_layers: 2
joint_layers: 2
text_encoder:
  name: hashing
  vocabulary_size: 4096
  max_tokens: 16
  layers: 1
primary_layers: 8
heatmap_channels: 16
auxiliary_cross_layers: 1
auxiliary_self_layers: 6
role_context_layers: 1
role_action_layers: 6
rotation_resolution_deg: 5
loss:
  heatmap_sigma_px: 1.5
  lambda_auxiliary: 1.0
  lambda_role: 1.0
  kappa: 0.002777777777777778  # 1 / 360
  auxiliary_point_unit_px: 4.0  # the 2D-point MSE in 4 px units: at the start it weighs about what L_P does (#15)
ablation:
  decoders: primary_auxiliary
  auxiliary_frame: primary
  role: learned
  primary_token: argmax        # the paper; soft: differentiable expectations (before #15)
  auxiliary_translation: points  # the paper; heatmap: in C_bc from the primary's pixel features (#15)
