"""The PA-BiCoop network: shared RVT-style encoder, primary and auxiliary decoders, role module.

`config` reads a model YAML; `network.PABiCoopNetwork` maps virtual views, proprioception and an
instruction to raw predictions (`outputs`); `decoding` turns those into per-arm keyframes;
`targets` and `losses` train it.
"""
