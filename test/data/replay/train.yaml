# The bag-replay tests' checkpoint (tools/make_replay_fixtures.sh): model.yaml trained to fit
# the two shipped episodes, so that its keyframes on their replay can be held against the
# demonstration's. Fitting, not generalising: no augmentation, no held-out episodes.
model: model.yaml
batch_size: 4
iterations: 1500
seed: 0
num_workers: 0
log_interval: 50
checkpoint_interval: 500
optimizer:
  lr: 1.0e-3
  weight_decay: 0.0
  betas: [0.9, 0.999]
  eps: 1.0e-6
  max_trust_norm: 10.0
schedule:
  warmup_iterations: 50
  final_lr_fraction: 0.0
augmentation:
  enabled: false
  translation_m: [0.0, 0.0, 0.0]
  yaw_deg: 0.0
  tries: 1
  mirror_probability: 0.0
validation:
  fraction: 0.0
  interval: 500
  batch_size: 4
