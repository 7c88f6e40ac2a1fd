# The deployable `cpu` model, trained on one machine (a GPU when there is one: --device cuda).
model: cpu
batch_size: 16
iterations: 20000
seed: 0
num_workers: 2
log_interval: 50
checkpoint_interval: 1000
optimizer:
  lr: 5.0e-4                 # the paper's lr
  weight_decay: 1.0e-6
  betas: [0.9, 0.999]
  eps: 1.0e-6
  max_trust_norm: 10.0
schedule:
  warmup_iterations: 1000
  final_lr_fraction: 0.0
augmentation:
  enabled: true
  translation_m: [0.03, 0.03, 0.03]
  yaw_deg: 15.0
  tries: 10
  mirror_probability: 0.5     # half the samples seen in the mirror y -> -y, arms swapped (training/mirroring.py, #15)
first_keyframe_repeats: 6     # the step read from the scene alone, about a quarter of the batches (#15)
validation:
  fraction: 0.1
  interval: 500
  batch_size: 16
