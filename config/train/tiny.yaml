# Smoke tests and CI: the tiny model, a few hundred iterations on a laptop CPU. Never for a robot.
model: tiny
batch_size: 4
iterations: 200
seed: 0
num_workers: 0
log_interval: 10
checkpoint_interval: 100
optimizer:
  lr: 1.0e-3
  weight_decay: 1.0e-6
  betas: [0.9, 0.999]
  eps: 1.0e-6
  max_trust_norm: 10.0       # LAMB's clamp of ||w|| in the trust ratio
schedule:
  warmup_iterations: 20
  final_lr_fraction: 0.0
augmentation:
  enabled: true
  translation_m: [0.03, 0.03, 0.03]   # scaled to the DoFbot cell (PerAct2: 0.125 m on RLBench)
  yaw_deg: 15.0                       # (PerAct2: 45 deg); see training/augmentation.py
  tries: 10
  mirror_probability: 0.0     # > 0: that share of samples seen in the mirror y -> -y, arms swapped (training/mirroring.py)
validation:
  fraction: 0.2              # of the episodes, held out whole
  interval: 50
  batch_size: 8
