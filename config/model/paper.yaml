# RVT size, as the paper trains it: 5 views at 220 px, 11 px patches (20 x 20 per view), 512 wide,
# 8 encoder layers (4 within views, 4 joint), 8 primary decoder layers. A GPU model.
name: paper
views: [top, front, back, left, right]
image_size: 220
image_channels: 9
patch_size: 11
width: 512
heads: 8
mlp_ratio: 4
within_view_layers: 4
joint_layers: 4
text_encoder:
  name: hashing
  vocabulary_size: 8192
  max_tokens: 77
  layers: 2
primary_layers: 8
heatmap_channels: 64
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
