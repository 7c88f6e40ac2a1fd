"""Training PA-BiCoop: LAMB, the warm-up + cosine schedule, SE(3) augmentation, batching, the trainer.

`trainer.train` is what `pa-bicoop train` runs; `config` reads the training YAML (config/train/);
`distributed` sets up torchrun / DDP. Checkpoints live in model.checkpoint.
"""
