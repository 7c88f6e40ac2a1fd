"""What the model needs from the virtual-view renderer (perception.virtual_views.VirtualViews).

The network, the targets and the decoding only map between 3D cell-frame points and 2D view
pixels, always in the renderer's own pixel convention; typing against this protocol keeps the
model free of the renderer's rasterising code.
"""

from __future__ import annotations

from typing import Protocol, Sequence

import torch


class ViewProjection(Protocol):
    view_names: Sequence[str]
    image_size: int

    def points_to_pixels(self, points: torch.Tensor) -> torch.Tensor:
        """(..., 3) cell-frame points -> (..., V, 2) continuous (u, v) pixels in every view."""

    def pixels_to_points(self, pixels: torch.Tensor) -> torch.Tensor:
        """(..., V, 2) pixels -> (..., 3) cell-frame points."""

    def heatmaps_to_points(self, heatmaps: torch.Tensor, neighbours: int = 0) -> torch.Tensor:
        """(B, V, S, S) heatmap logits -> (B, 3) the cell-frame point the views agree on (the best
        voxel centre; neighbours > 0: refined within the voxel by the pixels around it)."""

    def soft_pixels(self, heatmaps: torch.Tensor) -> torch.Tensor:
        """(B, V, S, S) logits -> (B, V, 2) expected pixels under each view's softmax."""

    def mirrored_offset_signs(self) -> torch.Tensor:
        """(V, 2) per view and image axis: -1 where a 2D offset changes sign in the mirror y -> -y, else 1."""

    def gaussian_heatmaps(self, pixels: torch.Tensor, sigma_px: float) -> torch.Tensor:
        """(..., V, 2) pixels -> (..., V, S, S) Gaussians around them, each view summing to 1."""
