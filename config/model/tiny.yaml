# The smallest complete PA-BiCoop: every block of the paper, shallow and narrow, for tests (a training
# step in tens of milliseconds on a CPU), never for a robot. The paper's depths are in cpu.yaml / paper.yaml.
name: tiny
views: [top, front, side]
image_size: 32
image_channels: 9            # the renderer's channels: rgb 3, depth 1, xyz 3, pixel coordinates 2
patch_size: 8
width: 32
heads: 2
mlp_ratio: 2
within_view_layers: 1
joint_layers: 1
text_encoder:
  name: hashing
  vocabulary_size: 512
  max_tokens: 8
  layers: 1
primary_layers: 2            # paper: 8 self-attention layers
heatmap_channels: 16
auxiliary_cross_layers: 1    # paper: 1 cross-attention layer
auxiliary_self_layers: 2     # paper: 6 self-attention layers
role_context_layers: 1       # paper: 1 cross-attention to image/language tokens
role_action_layers: 2        # paper: 6 cross-attention blocks to the action tokens
rotation_resolution_deg: 5   # 72 bins per Euler angle
loss:
  heatmap_sigma_px: 1.5
  lambda_auxiliary: 1.0
  lambda_role: 1.0
  kappa: 0.002777777777777778  # 1 / 360
  auxiliary_point_unit_px: 4.0  # the 2D-point MSE in 4 px units: at the start it weighs about what L_P does (#15)
ablation:
  decoders: primary_auxiliary  # or primary_primary (then auxiliary_frame must be base)
  auxiliary_frame: primary     # C_pc (the paper), base (C_bc) or primary_mirrored (C_pc, mirrored for a left primary)
  role: learned                # or fixed_left / fixed_right
  primary_token: argmax        # the paper; soft: differentiable expectations (before #15)
  auxiliary_translation: points  # the paper; heatmap: in C_bc from the primary's pixel features (#15)
