"""Pick numpy or torch for an argument, so each geometry function is written once for both.

torch is imported lazily, only when a tensor is actually passed in: the ROS nodes that do
pure-numpy geometry must not pay torch's import time or need it installed.
"""

from __future__ import annotations

import functools
from types import ModuleType
from typing import Any

import numpy

# numpy.ndarray or torch.Tensor; typed loosely because torch is an optional import.
Array = Any


def _is_tensor(value: object) -> bool:
    return type(value).__module__.startswith("torch")


def namespace(*arrays: object) -> ModuleType:
    """Return ``torch`` if any argument is a torch tensor, else ``numpy``."""
    if any(_is_tensor(array) for array in arrays):
        import torch

        return torch
    return numpy


def as_floats(*arrays: object) -> tuple[Array, ...]:
    """Convert the arguments to floating arrays of one kind, ready to be combined.

    If any argument is a torch tensor, all become tensors on the first tensor's device, in the
    promoted floating dtype of the floating tensors given (torch's default dtype if none is):
    torch does not promote inside matmul, and a numpy constant should not upcast a float32
    batch. Otherwise all become numpy arrays, floating dtypes kept and anything else (lists,
    ints) turned into float64.
    """
    xp = namespace(*arrays)
    if xp is numpy:
        converted = [numpy.asarray(array) for array in arrays]
        return tuple(
            array if numpy.issubdtype(array.dtype, numpy.floating) else array.astype(numpy.float64)
            for array in converted
        )
    tensors = [array for array in arrays if _is_tensor(array)]
    floating_dtypes = [tensor.dtype for tensor in tensors if tensor.is_floating_point()]
    dtype = (
        functools.reduce(xp.promote_types, floating_dtypes)
        if floating_dtypes
        else xp.get_default_dtype()
    )
    return tuple(xp.as_tensor(array, dtype=dtype, device=tensors[0].device) for array in arrays)


def as_float(array: object) -> Array:
    """Single-argument :func:`as_floats`."""
    return as_floats(array)[0]


def astype(array: Array, dtype: Any) -> Array:
    """Cast to ``dtype`` (a numpy or torch dtype matching the array's kind)."""
    return array.to(dtype) if _is_tensor(array) else array.astype(dtype)


def require_trailing_shape(array: Array, trailing: tuple[int, ...], name: str) -> None:
    """Raise ValueError unless the last dimensions of ``array`` are ``trailing``."""
    shape = tuple(array.shape)
    if shape[-len(trailing) :] != trailing:
        expected = ", ".join(["..."] + [str(size) for size in trailing])
        raise ValueError(f"{name} must have shape ({expected}), got {shape}")
