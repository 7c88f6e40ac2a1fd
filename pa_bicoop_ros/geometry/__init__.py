"""Geometry core: rotations, rigid transforms, pinhole cameras and the paper's frame conventions.

Every function accepts numpy arrays or torch tensors (batched over leading dimensions) and
returns the same kind it was given; torch is never imported unless a tensor is passed in.
"""
