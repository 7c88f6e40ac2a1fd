"""RVT-style orthographic virtual views of the workspace box, and exact maps between 3D and 2D.

A view looks at the axis-aligned workspace box along one cell axis, from outside one of its faces.
Cell frame (config/cell.yaml): x from the arms towards the real camera, y towards the left arm, z up.
Each view is written as (image column direction, image row direction, viewing direction):

    view    u (columns grow)   v (rows grow)   looks along   camera stands
    top     +y                 +x              -z            above the table
    front   +y                 -z              -x            at the real camera's side
    back    -y                 -z              +x            behind the arms
    left    -x                 -z              -y            beside the left arm
    right   +x                 -z              +y            beside the right arm
    side    the same as right (the third view of the default RVT-2-like set top, front, side)

Every view is a proper camera (u x v = viewing direction, like an optical frame), none is mirrored.
So in the top view the real camera's side is at the bottom and the left arm on the right, as a
person at the real camera sees the table from above; the front view is what that camera sees.

Pixel convention (the same as geometry.camera): pixel centres sit at integer coordinates, so
pixel (row i, column j) covers u in [j - 0.5, j + 0.5) and v in [i - 0.5, i + 0.5), and the box
spans [-0.5, S - 0.5] in both. Each box axis is scaled to the full image on its own: a box that is
not a cube gives pixels (and voxels, size / S per axis) that are not square in metres; the maps
below are exact either way.

Everything is pure torch, batched, and runs on the device of its inputs.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from pa_bicoop_ros.cell import WorkspaceBounds

# Rendered channels, in order. rgb in [-1, 1]; depth along the viewing direction in [0, 1] from the
# box face nearest the virtual camera to the farthest; x, y, z the cell-frame point normalised to
# [-1, 1] over the box; u, v the pixel centre's position normalised to [-1, 1] across the image.
CHANNELS = ("r", "g", "b", "depth", "x", "y", "z", "u", "v")
# Empty pixels: rgb and xyz are 0; depth is EMPTY_DEPTH, outside [0, 1] so that "no point" never
# reads as "a point on the near face"; u, v are filled everywhere.
EMPTY_DEPTH = -1.0

# name -> (image u direction, image v direction, viewing direction); see the module docstring.
VIEW_AXES: dict[str, tuple[str, str, str]] = {
    "top": ("+y", "+x", "-z"),
    "front": ("+y", "-z", "-x"),
    "back": ("-y", "-z", "+x"),
    "left": ("-x", "-z", "-y"),
    "right": ("+x", "-z", "+y"),
    "side": ("+x", "-z", "+y"),
}
RVT2_VIEWS = ("top", "front", "side")
RVT1_VIEWS = ("top", "front", "back", "left", "right")

_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}
# Depth is quantised to this many levels in the z-buffer key: float32's own resolution just below 1.
_DEPTH_LEVELS = 1 << 24
_INDEX_BITS = 32
_INDEX_MASK = (1 << _INDEX_BITS) - 1
# heatmaps_to_points: (x, y) columns scored exactly before the bound is checked, and the most voxels
# a full-grid fallback scores at once (bounds its memory at 220 px).
_CANDIDATE_COLUMNS = 1024
_MAX_GRID_VOXELS = 1 << 24


def _parse_direction(direction: str) -> tuple[int, int]:
    """'+y' -> (axis 1, sign +1)."""
    return _AXIS_INDEX[direction[1]], 1 if direction[0] == "+" else -1


class VirtualViews:
    """Orthographic renderer of point clouds into V square views of S x S pixels, with its maps.

    ``bounds_min`` / ``bounds_max`` (3,) are the workspace box in the cell frame, in metres.
    """

    channels: tuple[str, ...] = CHANNELS

    def __init__(
        self,
        bounds_min: Sequence[float] | np.ndarray,
        bounds_max: Sequence[float] | np.ndarray,
        view_names: Sequence[str] = RVT2_VIEWS,
        image_size: int = 128,
    ) -> None:
        bounds_min = np.asarray(bounds_min, dtype=np.float64)
        bounds_max = np.asarray(bounds_max, dtype=np.float64)
        if bounds_min.shape != (3,) or bounds_max.shape != (3,):
            raise ValueError(
                f"bounds must have shape (3,), got {bounds_min.shape} and {bounds_max.shape}"
            )
        if not (np.all(np.isfinite(bounds_min)) and np.all(np.isfinite(bounds_max))):
            raise ValueError(f"bounds must be finite, got {bounds_min} and {bounds_max}")
        if np.any(bounds_max <= bounds_min):
            raise ValueError(f"bounds_max {bounds_max} must exceed bounds_min {bounds_min} on every axis")
        if isinstance(image_size, bool) or not isinstance(image_size, int) or image_size < 2:
            raise ValueError(f"image_size must be an integer >= 2, got {image_size!r}")
        view_names = tuple(view_names)
        if not view_names:
            raise ValueError("view_names must name at least one view")
        unknown = [name for name in view_names if name not in VIEW_AXES]
        if unknown:
            raise ValueError(f"unknown view(s) {unknown}; known views: {sorted(VIEW_AXES)}")
        if len(set(view_names)) != len(view_names):
            raise ValueError(f"view_names has duplicates: {view_names}")

        self.bounds_min = bounds_min
        self.bounds_max = bounds_max
        self.view_names = view_names
        self.image_size = image_size

        # Per view and image axis (u, v, depth): which cell axis, and whether it runs backwards.
        # Depth grows along the viewing direction, so depth 0 is the box face nearest the camera.
        parsed = [[_parse_direction(d) for d in VIEW_AXES[name]] for name in view_names]
        self._axes = np.array([[axis for axis, _ in view] for view in parsed])  # (V, 3)
        self._signs = np.array([[sign for _, sign in view] for view in parsed])  # (V, 3)
        image_axes = self._axes[:, :2].reshape(-1)
        seen = set(image_axes.tolist())
        if seen != {0, 1, 2}:
            missing = [name for name, axis in _AXIS_INDEX.items() if axis not in seen]
            raise ValueError(
                f"views {view_names} never show the {'/'.join(missing)} axis in an image, so 2D "
                "points cannot be lifted back to 3D; add a view that does"
            )
        # pixels_to_points: each image axis votes for its cell axis; equal weights = least squares.
        votes = np.zeros((len(image_axes), 3))
        votes[np.arange(len(image_axes)), image_axes] = 1.0
        self._vote_weights = votes / votes.sum(0)  # (2V, 3)
        self._mirrored_offset_signs = torch.as_tensor(np.where(self._axes[:, :2] == _AXIS_INDEX["y"], -1.0, 1.0),
                                                      dtype=torch.float32)
        self._constants: dict[tuple[torch.device, torch.dtype], dict[str, torch.Tensor]] = {}

    @classmethod
    def from_workspace(
        cls,
        workspace: WorkspaceBounds,
        view_names: Sequence[str] = RVT2_VIEWS,
        image_size: int = 128,
    ) -> VirtualViews:
        """Views of a cell's workspace bounds (``load_cell().workspace``)."""
        return cls(workspace.minimum, workspace.maximum, view_names, image_size)

    @property
    def channel_count(self) -> int:
        return len(self.channels)

    @property
    def view_count(self) -> int:
        return len(self.view_names)

    @property
    def voxel_size(self) -> np.ndarray:
        """(3,) metres per pixel along the cell's x, y, z axes."""
        return (self.bounds_max - self.bounds_min) / self.image_size

    def __repr__(self) -> str:
        return (
            f"VirtualViews(bounds_min={self.bounds_min.tolist()}, bounds_max={self.bounds_max.tolist()}, "
            f"view_names={self.view_names}, image_size={self.image_size})"
        )

    # ---------------------------------------------------------------- 3D -> 2D
    def mirrored_offset_signs(self) -> torch.Tensor:
        """(V, 2): the factors a 2D offset between two points takes, per view and image axis, when
        the scene is seen in the mirror y -> -y: -1 where the image axis runs along y, else 1."""
        return self._mirrored_offset_signs

    def points_to_pixels(self, points: torch.Tensor) -> torch.Tensor:
        """Continuous pixel coordinates (..., V, 2) as (u, v) = (column, row) of points (..., 3).

        Points outside the box map by the same affine map, to coordinates outside the image.
        """
        return self._view_coordinates(self._normalise(points))[..., :2] * self.image_size - 0.5

    def render(self, points: torch.Tensor, colors: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
        """Render point clouds into images (B, V, C, S, S), channels as :data:`CHANNELS`.

        ``points`` (B, N, 3) in the cell frame, ``colors`` (B, N, 3) floating in [0, 1], ``valid``
        (B, N) bool (False for padding). Points outside the box (boundary included) or not valid are
        ignored. Z-buffered: in every pixel the point nearest to the virtual camera wins; of points at
        the same depth (to 2^-24 of the box, the resolution of the depth channel), the one with the
        lowest index. Images come in the points' dtype, at least float32 (half precision cannot
        hold the z-buffer's depth levels).
        """
        self._check_cloud(points, colors, valid)
        points = points.to(torch.promote_types(points.dtype, torch.float32))
        batch, count = points.shape[:2]
        views, size = self.view_count, self.image_size
        constants = self._constants_for(points)
        normalised = self._normalise(points)  # (B, N, 3), [0, 1] inside the box
        inside = valid & ((normalised >= 0) & (normalised <= 1)).all(-1)
        coordinates = self._view_coordinates(normalised)  # (B, N, V, 3): u, v, depth in [0, 1]

        # Pixel index in the flattened (B, V, S, S) image; all ignored points share one spare slot.
        column_row = (coordinates[..., :2] * size).floor().clamp_(0, size - 1).long()
        batch_view = (
            torch.arange(batch, device=points.device)[:, None] * views
            + torch.arange(views, device=points.device)
        )[:, None, :]  # (B, 1, V)
        pixel = (batch_view * size + column_row[..., 1]) * size + column_row[..., 0]
        spare_slot = batch * views * size * size
        pixel = torch.where(inside[..., None], pixel, spare_slot)

        # z-buffer: one int64 key per (point, view) = quantised depth above the point's index, so a
        # single scatter-amin finds the nearest point of each pixel, which point it is, and its depth.
        point_index = torch.arange(batch * count, device=points.device).view(batch, count, 1)
        depth_level = (coordinates[..., 2] * _DEPTH_LEVELS).long().clamp_(0, _DEPTH_LEVELS)
        key = (depth_level << _INDEX_BITS) | point_index
        # The empty key sorts after every real one and decodes to the spare row past the last point.
        empty_point = batch * count
        empty_key = ((_DEPTH_LEVELS + 1) << _INDEX_BITS) | empty_point
        nearest = torch.full((spare_slot + 1,), empty_key, dtype=torch.long, device=points.device)
        nearest.scatter_reduce_(0, pixel.reshape(-1), key.reshape(-1), "amin")
        nearest = nearest[:spare_slot]
        winner = nearest & _INDEX_MASK  # (B*V*S*S,) point index, or empty_point

        # Channel-first table of per-point values plus one column of empty values, gathered by winners.
        point_values = torch.cat([colors.to(points.dtype) * 2 - 1, normalised * 2 - 1], -1).reshape(-1, 6)
        table = torch.cat([point_values, points.new_zeros(1, 6)]).T.contiguous()  # (6, B*N + 1)
        gathered = table.index_select(1, winner).view(6, batch, views, size, size)
        depth = (nearest >> _INDEX_BITS).to(points.dtype) / _DEPTH_LEVELS
        depth = torch.where(winner == empty_point, EMPTY_DEPTH, depth).view(batch, views, size, size)

        images = points.new_empty(batch, views, self.channel_count, size, size)
        by_channel = images.permute(2, 0, 1, 3, 4)  # a (C, B, V, S, S) view to fill plane by plane
        by_channel[0:3] = gathered[0:3]
        by_channel[3] = depth
        by_channel[4:7] = gathered[3:6]
        by_channel[7:9] = constants["pixel_channels"][:, None, None]
        return images

    # ---------------------------------------------------------------- 2D -> 3D
    def pixels_to_points(self, pixels: torch.Tensor) -> torch.Tensor:
        """Points (..., 3) in the cell frame from their pixel coordinates (..., V, 2) in all views.

        Each view fixes two cell coordinates; a coordinate seen by several views is their mean
        (the least-squares point, as all views share one pixel scale). Exact for consistent input.
        """
        views = self.view_count
        if pixels.ndim < 2 or tuple(pixels.shape[-2:]) != (views, 2):
            raise ValueError(f"pixels must have shape (..., {views}, 2), got {tuple(pixels.shape)}")
        if not pixels.is_floating_point():
            raise ValueError(f"pixels must be floating, got {pixels.dtype}")
        constants = self._constants_for(pixels)
        along_image = (pixels.flatten(-2) + 0.5) / self.image_size  # (..., 2V) in [0, 1] on the box
        # Undo each image axis's direction, then average the votes for each cell axis.
        normalised = (along_image * constants["image_signs"] + constants["image_offsets"]) @ constants[
            "vote_weights"
        ]
        return constants["bounds_min"] + normalised * constants["size"]

    def soft_pixels(self, heatmaps: torch.Tensor) -> torch.Tensor:
        """Expected pixel (..., V, 2) as (u, v) under the softmax of each view's logits (..., V, S, S).

        Differentiable: the network's continuous 2D points.
        """
        self._check_heatmaps(heatmaps)
        size = self.image_size
        probabilities = heatmaps.flatten(-2).softmax(-1).unflatten(-1, (size, size))
        centres = torch.arange(size, device=heatmaps.device, dtype=heatmaps.dtype)
        u = probabilities.sum(-2) @ centres  # marginal over rows -> columns
        v = probabilities.sum(-1) @ centres
        return torch.stack([u, v], -1)

    def heatmaps_to_points(self, heatmaps: torch.Tensor, neighbours: int = 0) -> torch.Tensor:
        """The translation (B, 3) that the views' heatmap logits (B, V, S, S) agree on best.

        RVT's rule: every voxel centre of an S^3 grid over the box scores the sum over views of the
        softmax probability at its pixel, and the best-scoring voxel centre wins. Voxel centres
        project exactly onto pixel centres, so consistent peaks give their voxel exactly, and a
        continuous point whose views all peak around it comes back within half a voxel. A view that
        disagrees is outvoted instead of dragging the point off as an average of peaks would.

        Exact search without scoring all S^3 voxels: views sharing an axis pair add up to three
        maps, score(x, y, z) = XY[x, y] + XZ[x, z] + YZ[y, z]. Over z this is at most
        XY[x, y] + max XZ[x, :] + max YZ[y, :]; the (x, y) columns with the highest such bounds are
        scored exactly, and if the best of them beats every other column's bound it is the
        maximum. Otherwise (flat heatmaps, e.g. an untrained network) that sample scores the grid.

        neighbours > 0 refines the best voxel centre within the voxel grid (`_within_the_voxel`); 0
        is RVT's rule alone.
        """
        self._check_heatmaps(heatmaps)
        if heatmaps.ndim != 4:
            raise ValueError(f"heatmaps must have shape (B, V, S, S), got {tuple(heatmaps.shape)}")
        batch, size = heatmaps.shape[0], self.image_size
        probabilities = heatmaps.flatten(-2).softmax(-1).unflatten(-1, (size, size))
        # pair_maps[a]: the summed views that do not show cell axis a, indexed [smaller, larger axis].
        pair_maps = heatmaps.new_zeros(3, batch, size, size)
        for view in range(self.view_count):
            pair_maps[self._axes[view, 2]] += self._on_axis_pair(probabilities[:, view], view)
        yz, xz, xy = pair_maps

        bound = xy + xz.amax(2)[:, :, None] + yz.amax(2)[:, None, :]  # (B, S, S) over (x, y)
        candidate_count = min(size * size, _CANDIDATE_COLUMNS)
        bounds, columns = bound.flatten(1).topk(min(size * size, candidate_count + 1), dim=1)
        columns = columns[:, :candidate_count]
        x, y = columns // size, columns % size  # (B, K)
        rows = torch.arange(batch, device=heatmaps.device)[:, None]
        along_z = xz[rows, x] + yz[rows, y]  # (B, K, S)
        best_along_z, z = along_z.max(2)
        best_score, best = (xy[rows, x, y] + best_along_z).max(1)
        voxel = torch.stack([x, y, z], -1)[torch.arange(batch, device=heatmaps.device), best]  # (B, 3)
        if candidate_count < size * size:
            uncertain = (best_score < bounds[:, candidate_count]).nonzero().squeeze(1)
            if len(uncertain):
                voxel[uncertain] = self._best_voxel_on_grid(xy[uncertain], xz[uncertain], yz[uncertain])

        refined = voxel.to(heatmaps.dtype)
        if neighbours > 0:
            refined = refined + self._within_the_voxel(voxel, (xy, xz, yz), neighbours)
        constants = self._constants_for(heatmaps)
        return constants["bounds_min"] + (refined + 0.5) / size * constants["size"]

    def _within_the_voxel(self, voxel: torch.Tensor, maps: tuple[torch.Tensor, ...], neighbours: int) -> torch.Tensor:
        """Voxel-unit offsets (B, 3) of the point from the best voxel's centre: in each axis-pair map
        (XY, XZ, YZ), the probability-weighted mean offset of the pixels within `neighbours` of the
        voxel's pixel; each axis averages its two maps, weighted by their mass there.

        The voxel centre alone is up to half a voxel off a point the views all peak around (0.3-0.4
        cm at the cpu config's 96 px); its neighbours say which way. Near the image's edge the
        window shrinks to what fits on both sides (a peak cut off by the edge would pull the point
        inwards), and a map without mass there (a view the model lacks) drops out.
        """
        size = self.image_size
        offsets = torch.arange(-neighbours, neighbours + 1, device=voxel.device)
        reach = torch.minimum(voxel, size - 1 - voxel).clamp(max=neighbours)  # (B, 3) symmetric window
        used = offsets.abs() <= reach[..., None]  # (B, 3, 2n + 1)
        rows = torch.arange(len(voxel), device=voxel.device)[:, None, None]
        shifts = maps[0].new_zeros(len(voxel), 3)
        masses = maps[0].new_zeros(len(voxel), 3)
        for pair_map, (first, second) in zip(maps, ((0, 1), (0, 2), (1, 2))):
            a, b = voxel[:, first, None] + offsets, voxel[:, second, None] + offsets  # (B, 2n + 1)
            inside = used[:, first, :, None] & used[:, second, None, :]
            patch = pair_map[rows, a.clamp(0, size - 1)[:, :, None], b.clamp(0, size - 1)[:, None, :]] * inside
            weights = offsets.to(patch.dtype)
            shifts[:, first] += patch.sum(2) @ weights
            shifts[:, second] += patch.sum(1) @ weights
            mass = patch.sum((1, 2))
            masses[:, first] += mass
            masses[:, second] += mass
        return shifts / masses.clamp_min(torch.finfo(masses.dtype).tiny)

    def gaussian_heatmaps(self, pixels: torch.Tensor, sigma_px: float) -> torch.Tensor:
        """Per-view Gaussian distributions (..., V, S, S) centred on pixels (..., V, 2) as (u, v).

        Each view's map sums to 1 (a cross-entropy target); the pixel convention is the renderer's.
        A centre far outside the image still gives a distribution, peaked on the nearest pixels.
        """
        views, size = self.view_count, self.image_size
        if pixels.ndim < 2 or tuple(pixels.shape[-2:]) != (views, 2):
            raise ValueError(f"pixels must have shape (..., {views}, 2), got {tuple(pixels.shape)}")
        if not sigma_px > 0:
            raise ValueError(f"sigma_px must be positive, got {sigma_px}")
        centres = torch.arange(size, device=pixels.device, dtype=pixels.dtype)
        # exp(-(du^2 + dv^2) / 2 sigma^2) normalised over the image is the outer product of the
        # normalised column and row profiles; softmax of the log-density cannot underflow to 0 / 0.
        column_profile = (-((centres - pixels[..., 0:1]) ** 2) / (2 * sigma_px**2)).softmax(-1)
        row_profile = (-((centres - pixels[..., 1:2]) ** 2) / (2 * sigma_px**2)).softmax(-1)
        return row_profile[..., :, None] * column_profile[..., None, :]

    # ---------------------------------------------------------------- helpers
    def _normalise(self, points: torch.Tensor) -> torch.Tensor:
        """Cell-frame points (..., 3) -> [0, 1]^3 over the box."""
        if points.ndim < 1 or points.shape[-1] != 3:
            raise ValueError(f"points must have shape (..., 3), got {tuple(points.shape)}")
        if not points.is_floating_point():
            raise ValueError(f"points must be floating, got {points.dtype}")
        constants = self._constants_for(points)
        return (points - constants["bounds_min"]) / constants["size"]

    def _view_coordinates(self, normalised: torch.Tensor) -> torch.Tensor:
        """[0, 1]^3 box coordinates (..., 3) -> each view's (u, v, depth) in [0, 1], (..., V, 3)."""
        # Coordinate c of a '+' image axis is c, of a '-' one 1 - c: exact as c @ (+-1, 0) + (0 or 1).
        constants = self._constants_for(normalised)
        return (normalised @ constants["view_matrix"] + constants["view_offsets"]).unflatten(-1, (-1, 3))

    def _on_axis_pair(self, view_map: torch.Tensor, view: int) -> torch.Tensor:
        """A view's (B, S, S) map [row, column] re-indexed by voxel [smaller, larger cell axis]."""
        (u_axis, v_axis, _), (u_sign, v_sign, _) = self._axes[view], self._signs[view]
        # Voxel i along an axis projects to pixel i on a '+' image axis and S - 1 - i on a '-' one.
        flipped_dims = [dim for dim, sign in ((1, v_sign), (2, u_sign)) if sign < 0]
        pair_map = view_map.flip(flipped_dims) if flipped_dims else view_map
        return pair_map.transpose(1, 2) if v_axis > u_axis else pair_map

    def _best_voxel_on_grid(self, xy: torch.Tensor, xz: torch.Tensor, yz: torch.Tensor) -> torch.Tensor:
        """(B, 3) voxel indices maximising XY[x, y] + XZ[x, z] + YZ[y, z] over the whole grid."""
        size = self.image_size
        chunk = max(1, _MAX_GRID_VOXELS // size**3)  # bounds memory: 64 MB of scores at most
        best = torch.cat(
            [
                (xy[start : start + chunk, :, :, None] + xz[start : start + chunk, :, None, :]
                 + yz[start : start + chunk, None, :, :]).flatten(1).argmax(1)
                for start in range(0, len(xy), chunk)
            ]
        )
        return torch.stack([best // (size * size), best // size % size, best % size], -1)

    def _constants_for(self, like: torch.Tensor) -> dict[str, torch.Tensor]:
        """The box and view tables as tensors on ``like``'s device and dtype, built once per pair."""
        dtype = like.dtype if like.is_floating_point() else torch.get_default_dtype()
        cache_key = (like.device, dtype)
        if cache_key not in self._constants:
            size = self.image_size

            def tensor(values: np.ndarray, kind: torch.dtype = dtype) -> torch.Tensor:
                return torch.as_tensor(values, dtype=kind, device=like.device)

            signs = self._signs[:, :2].reshape(-1)
            view_matrix = np.zeros((3, self._axes.size))  # (3, 3V): box coordinates -> (u, v, depth)s
            view_matrix[self._axes.reshape(-1), np.arange(self._axes.size)] = self._signs.reshape(-1)
            centres = (np.arange(size) + 0.5) / size * 2 - 1
            pixel_channels = np.stack(
                [np.broadcast_to(centres, (size, size)), np.broadcast_to(centres[:, None], (size, size))]
            )
            self._constants[cache_key] = {
                "bounds_min": tensor(self.bounds_min),
                "size": tensor(self.bounds_max - self.bounds_min),
                "view_matrix": tensor(view_matrix),
                "view_offsets": tensor((self._signs < 0).reshape(-1).astype(np.float64)),
                "image_signs": tensor(signs.astype(np.float64)),
                "image_offsets": tensor((signs < 0).astype(np.float64)),
                "vote_weights": tensor(self._vote_weights),
                "pixel_channels": tensor(pixel_channels),
            }
        return self._constants[cache_key]

    def _check_cloud(self, points: torch.Tensor, colors: torch.Tensor, valid: torch.Tensor) -> None:
        if points.ndim != 3 or points.shape[-1] != 3:
            raise ValueError(f"points must have shape (B, N, 3), got {tuple(points.shape)}")
        if not points.is_floating_point():
            raise ValueError(f"points must be floating, got {points.dtype}")
        if tuple(colors.shape) != tuple(points.shape):
            raise ValueError(f"colors must have shape {tuple(points.shape)}, got {tuple(colors.shape)}")
        if not colors.is_floating_point():
            raise ValueError(f"colors must be floating in [0, 1], got {colors.dtype}")
        if tuple(valid.shape) != tuple(points.shape[:2]) or valid.dtype != torch.bool:
            raise ValueError(
                f"valid must be a bool tensor of shape {tuple(points.shape[:2])}, "
                f"got {valid.dtype} {tuple(valid.shape)}"
            )
        if not (points.device == colors.device == valid.device):
            raise ValueError(
                f"points, colors and valid must be on one device, got {points.device}, "
                f"{colors.device}, {valid.device}"
            )
        if points.shape[0] * points.shape[1] * self.view_count >= 1 << _INDEX_BITS:
            raise ValueError(f"too many points for one render call: {tuple(points.shape[:2])}")

    def _check_heatmaps(self, heatmaps: torch.Tensor) -> None:
        views, size = self.view_count, self.image_size
        if heatmaps.ndim < 3 or tuple(heatmaps.shape[-3:]) != (views, size, size):
            raise ValueError(
                f"heatmaps must have shape (..., {views}, {size}, {size}), got {tuple(heatmaps.shape)}"
            )
        if not heatmaps.is_floating_point():
            raise ValueError(f"heatmaps must be floating logits, got {heatmaps.dtype}")
