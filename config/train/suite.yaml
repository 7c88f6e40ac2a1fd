# The evaluation suite's budget (models/README: the table): the deployable `cpu` model, one budget
# for PA-BiCoop and each ablation (`pa-bicoop train --ablation ...`), on a 2-core CPU. Every
# demonstration trains (no held-out episodes: closed-loop success on disjoint seeds is the measure).
# Augmentation matches the tasks' spread of object placements (+-1 cm, +-5 deg yaw, sim/tasks).
model: cpu
batch_size: 8
iterations: 3000
seed: 0
num_workers: 0
log_interval: 25
checkpoint_interval: 250
optimizer:
  lr: 2.0e-3                 # not the paper's 5e-4: at batch 8 x 3000 iterations it barely moves the primary decoder (models/pa_bicoop_cpu.md, #15)
  weight_decay: 1.0e-6
  betas: [0.9, 0.999]
  eps: 1.0e-6
  max_trust_norm: 10.0
schedule:
  warmup_iterations: 150
  final_lr_fraction: 0.0
augmentation:
  enabled: true
  translation_m: [0.01, 0.01, 0.01]
  yaw_deg: 5.0
  tries: 10
  mirror_probability: 0.5     # half the samples seen in the mirror y -> -y, arms swapped (training/mirroring.py, #15)
first_keyframe_repeats: 6     # the step read from the scene alone, about a quarter of the batches (#15)
validation:
  fraction: 0.0
  interval: 500
  batch_size: 8
