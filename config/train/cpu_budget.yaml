# A quick budget: the deployable `cpu` model on a 2-core CPU in about 15 minutes. Far short of the
# paper's 100k iterations at batch 64: a first policy for a quick look, not a result to cite. The
# shipped checkpoint was trained with config/train/suite.yaml (models/pa_bicoop_cpu.md); longer:
# config/train/cpu.yaml.
model: cpu
batch_size: 8
iterations: 1200
seed: 0
num_workers: 0
log_interval: 25
checkpoint_interval: 200
optimizer:
  lr: 5.0e-4                 # the paper's lr
  weight_decay: 1.0e-6
  betas: [0.9, 0.999]
  eps: 1.0e-6
  max_trust_norm: 10.0
schedule:
  warmup_iterations: 100
  final_lr_fraction: 0.0
augmentation:
  enabled: true
  translation_m: [0.03, 0.03, 0.03]
  yaw_deg: 15.0
  tries: 10
  mirror_probability: 0.0     # > 0: that share of samples seen in the mirror y -> -y, arms swapped (training/mirroring.py)
validation:
  fraction: 0.1
  interval: 200
  batch_size: 8
