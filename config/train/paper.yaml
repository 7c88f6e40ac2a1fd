# The paper's recipe: LAMB at 5e-4, cosine decay with 3k warm-up iterations, 100k iterations,
# global batch 64 (here 8 per GPU: torchrun --nproc_per_node 8; adjust batch_size to the GPUs).
model: paper
batch_size: 8
iterations: 100000
seed: 0
num_workers: 4
log_interval: 100
checkpoint_interval: 5000
optimizer:
  lr: 5.0e-4
  weight_decay: 1.0e-6
  betas: [0.9, 0.999]
  eps: 1.0e-6
  max_trust_norm: 10.0
schedule:
  warmup_iterations: 3000
  final_lr_fraction: 0.0
augmentation:
  enabled: true
  translation_m: [0.03, 0.03, 0.03]
  yaw_deg: 15.0
  tries: 10
  mirror_probability: 0.0     # > 0: that share of samples seen in the mirror y -> -y, arms swapped (training/mirroring.py)
validation:
  fraction: 0.1
  interval: 2000
  batch_size: 16
