"""Orthographic virtual views: hand-checked pixels, z-buffer, cropping, exact 3D <-> 2D maps."""

import numpy as np
import pytest
import torch
from torch.testing import assert_close

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.perception import (
    CHANNELS,
    EMPTY_DEPTH,
    RVT1_VIEWS,
    VIEW_AXES,
    VirtualViews,
    batch_point_clouds,
)

# The default cell's workspace: min (-0.12, -0.36, -0.02), max (0.48, 0.36, 0.58), i.e. 0.6 x 0.72 x 0.6 m.
# At 60 px a voxel is 10 mm x 12 mm x 10 mm, so voxel centres have round coordinates.
SIZE = 60
WORKSPACE = load_cell().workspace
# Voxel (15, 40, 10): x = -0.12 + 15.5 * 0.01, y = -0.36 + 40.5 * 0.012, z = -0.02 + 10.5 * 0.01.
POINT = torch.tensor([0.035, 0.126, 0.085])
# (u, v) by hand, u = column, v = row, pixel centres at integers: '+' axes give the voxel index i,
# '-' axes S - 1 - i. Depth: top looks along -z (1 - 10.5/60), front along -x (1 - 15.5/60),
# back along +x (15.5/60), left along -y (1 - 40.5/60), right and side along +y (40.5/60).
EXPECTED = {
    "top": ((40, 15), 1 - 10.5 / 60),
    "front": ((40, 49), 1 - 15.5 / 60),
    "back": ((19, 49), 15.5 / 60),
    "left": ((44, 49), 1 - 40.5 / 60),
    "right": ((15, 49), 40.5 / 60),
    "side": ((15, 49), 40.5 / 60),
}
ALL_VIEWS = RVT1_VIEWS + ("side",)


def views(names=("top", "front", "side"), size=SIZE):
    return VirtualViews.from_workspace(WORKSPACE, names, size)


def render_one(renderer, points, colors):
    """Render one cloud given as lists (N, 3)."""
    points, colors, valid = batch_point_clouds([(np.asarray(points), np.asarray(colors))])
    return renderer.render(points, colors, valid)[0]


def random_points_in_box(count, seed=0):
    generator = torch.Generator().manual_seed(seed)
    low = torch.as_tensor(WORKSPACE.minimum, dtype=torch.float32)
    high = torch.as_tensor(WORKSPACE.maximum, dtype=torch.float32)
    return low + torch.rand(count, 3, generator=generator) * (high - low)


def test_known_point_lands_on_hand_computed_pixel_in_every_view():
    renderer = views(ALL_VIEWS)
    expected_uv = torch.tensor([EXPECTED[name][0] for name in ALL_VIEWS], dtype=torch.float32)
    assert_close(renderer.points_to_pixels(POINT), expected_uv)

    images = render_one(renderer, [POINT.tolist()], [[1.0, 0.5, 0.0]])
    assert images.shape == (len(ALL_VIEWS), 9, SIZE, SIZE)
    for view, name in enumerate(ALL_VIEWS):
        (column, row), depth = EXPECTED[name]
        filled = (images[view, 3] != EMPTY_DEPTH).nonzero().tolist()
        assert filled == [[row, column]], name
        pixel = images[view, :, row, column]
        assert_close(pixel[:3], torch.tensor([1.0, 0.0, -1.0]))  # rgb in [-1, 1]
        assert_close(pixel[3], torch.tensor(depth))
        # xyz normalised over the box: 2 * (15.5, 40.5, 10.5) / 60 - 1.
        assert_close(pixel[4:7], torch.tensor([-29 / 60, 21 / 60, -39 / 60]))
        assert_close(pixel[7:9], torch.tensor([2 * (column + 0.5) / SIZE - 1, 2 * (row + 0.5) / SIZE - 1]))


def test_views_are_proper_cameras():
    # u x v must be the viewing direction, as for an optical frame: no view is a mirror image.
    def vector(direction):
        out = np.zeros(3)
        out["xyz".index(direction[1])] = 1.0 if direction[0] == "+" else -1.0
        return out

    for name, (u, v, looking) in VIEW_AXES.items():
        assert np.array_equal(np.cross(vector(u), vector(v)), vector(looking)), name


def test_channels_and_empty_pixels():
    renderer = views()
    assert renderer.channels == CHANNELS == ("r", "g", "b", "depth", "x", "y", "z", "u", "v")
    assert renderer.channel_count == 9
    images = render_one(renderer, [POINT.tolist()], [[0.2, 0.4, 0.6]])
    empty = images[:, 3] == EMPTY_DEPTH
    assert empty.sum() == 3 * (SIZE * SIZE - 1)
    assert torch.all(images[:, :3][empty[:, None].expand(-1, 3, -1, -1)] == 0)
    assert torch.all(images[:, 4:7][empty[:, None].expand(-1, 3, -1, -1)] == 0)
    # Pixel channels everywhere: u along columns, v along rows, at pixel centres.
    centres = (torch.arange(SIZE) + 0.5) / SIZE * 2 - 1
    assert_close(images[1, 7], centres.expand(SIZE, SIZE))
    assert_close(images[1, 8], centres[:, None].expand(SIZE, SIZE))


@pytest.mark.parametrize("nearer_first", [True, False])
def test_z_buffer_nearest_point_wins_in_every_view(nearer_first):
    renderer = views(ALL_VIEWS)
    red, blue = [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]
    for view, name in enumerate(ALL_VIEWS):
        axis = "xyz".index(VIEW_AXES[name][2][1])
        towards_camera = -1.0 if VIEW_AXES[name][2][0] == "+" else 1.0
        nearer = POINT.clone()
        nearer[axis] += towards_camera * 0.1  # on POINT's ray, 0.1 m closer to this view's camera
        points, colors = [nearer.tolist(), POINT.tolist()], [red, blue]
        if not nearer_first:
            points, colors = points[::-1], colors[::-1]
        image = render_one(renderer, points, colors)[view]
        (column, row), depth = EXPECTED[name]
        assert_close(image[:3, row, column], torch.tensor([1.0, -1.0, -1.0]), msg=name)
        assert image[3, row, column] < depth, name
        assert (image[3] != EMPTY_DEPTH).sum() == 1, name


def test_points_outside_the_box_or_invalid_are_ignored():
    renderer = views()
    low, high = WORKSPACE.minimum, WORKSPACE.maximum
    outside = [
        [low[0] - 1e-3, 0.0, 0.1],
        [0.1, high[1] + 1e-3, 0.1],
        [0.1, 0.0, low[2] - 1e-3],
        [np.nan, 0.0, 0.1],
        [np.inf, 0.0, 0.1],
    ]
    images = render_one(renderer, outside, [[1.0, 1.0, 1.0]] * len(outside))
    assert torch.all(images[:, 3] == EMPTY_DEPTH)
    assert torch.all(images[:, :3] == 0)
    # The box boundary is inside: both corners render, into the image's corner pixels.
    images = render_one(renderer, [low.tolist(), high.tolist()], [[1.0, 1.0, 1.0]] * 2)
    assert torch.all((images[:, 3] != EMPTY_DEPTH).sum((-2, -1)) == 2)
    # An in-box point flagged not valid is ignored too.
    points = POINT.expand(1, 2, 3).contiguous()
    images = renderer.render(points, torch.ones(1, 2, 3), torch.tensor([[False, False]]))
    assert torch.all(images[:, :, 3] == EMPTY_DEPTH)


def test_padding_never_renders_and_batches_are_independent():
    renderer = views()
    short = random_points_in_box(3, seed=1), torch.rand(3, 3)
    long = random_points_in_box(50, seed=2), torch.rand(50, 3)
    points, colors, valid = batch_point_clouds([short, long])
    batched = renderer.render(points, colors, valid)
    # Padding is (0, 0, 0), which lies inside this box: only the mask keeps it out.
    assert WORKSPACE.contains(np.zeros(3))
    for index, cloud in enumerate([short, long]):
        alone = renderer.render(*batch_point_clouds([cloud]))
        assert torch.equal(batched[index], alone[0])


def test_empty_cloud_renders_empty_images():
    renderer = views()
    images = renderer.render(*batch_point_clouds([(np.zeros((0, 3)), np.zeros((0, 3)))]))
    assert images.shape == (1, 3, 9, SIZE, SIZE)
    assert torch.all(images[:, :, 3] == EMPTY_DEPTH)


@pytest.mark.parametrize("names", [("top", "front", "side"), RVT1_VIEWS])
def test_round_trip_3d_2d_3d(names):
    renderer = views(names, size=64)
    points = random_points_in_box(500).double()
    recovered = renderer.pixels_to_points(renderer.points_to_pixels(points))
    # Exact up to rounding, far inside the required half voxel.
    assert_close(recovered, points, atol=1e-12, rtol=0)
    # And the continuous pixel lies inside the rendered pixel: round() picks the rendered one.
    pixels = renderer.points_to_pixels(points.float())
    all_valid = torch.ones(1, 500, dtype=torch.bool)
    images = renderer.render(points.float()[None], torch.ones(1, 500, 3), all_valid)
    rows, columns = pixels[..., 1].round().long(), pixels[..., 0].round().long()
    for view in range(len(names)):
        assert torch.all(images[0, view, 3, rows[:, view], columns[:, view]] != EMPTY_DEPTH)


def test_pixels_to_points_is_least_squares_over_redundant_views():
    renderer = views()  # top (u = +y, v = +x), front (u = +y, v = -z), side (u = +x, v = -z)
    pixels = renderer.points_to_pixels(POINT.double()).clone()
    pixels[1, 0] += 1.0  # front says y is one pixel larger than top does: the mean moves by half
    pixels[2, 1] -= 2.0  # side says z is two pixels higher than front does: again half
    expected = POINT.double() + torch.tensor([0.0, 0.5 * 0.012, 1.0 * 0.01], dtype=torch.float64)
    assert_close(renderer.pixels_to_points(pixels), expected, atol=1e-12, rtol=0)


def test_heatmap_peaks_give_the_translation_within_half_a_voxel():
    renderer = views(size=64)
    points = random_points_in_box(16, seed=3)
    logits = renderer.gaussian_heatmaps(renderer.points_to_pixels(points), sigma_px=1.5).log()
    recovered = renderer.heatmaps_to_points(logits)
    error = (recovered - points).abs()
    assert torch.all(error <= torch.as_tensor(renderer.voxel_size / 2, dtype=torch.float32) + 1e-6)


def test_refined_heatmap_peaks_give_the_translation_within_a_tenth_of_a_voxel():
    # Away from the box's edge, where a window of three pixels a side fits around every peak.
    renderer = views(size=64)
    low, high = (torch.as_tensor(bound, dtype=torch.float32) for bound in (renderer.bounds_min, renderer.bounds_max))
    generator = torch.Generator().manual_seed(3)
    points = low + (0.1 + 0.8 * torch.rand(32, 3, generator=generator)) * (high - low)
    logits = renderer.gaussian_heatmaps(renderer.points_to_pixels(points), sigma_px=1.5).log()
    voxel = torch.as_tensor(renderer.voxel_size, dtype=torch.float32)
    centre_error = ((renderer.heatmaps_to_points(logits) - points).abs() / voxel).max()
    refined_error = ((renderer.heatmaps_to_points(logits, neighbours=3) - points).abs() / voxel).max()
    assert refined_error < 0.1 < 0.4 < centre_error


def test_refining_leaves_a_peak_on_a_voxel_centre_and_a_peak_cut_off_by_the_edge_where_they_are():
    renderer = views(size=64)
    centre = renderer.heatmaps_to_points(renderer.gaussian_heatmaps(renderer.points_to_pixels(POINT[None]), 1.5).log())
    on_centre = renderer.gaussian_heatmaps(renderer.points_to_pixels(centre), sigma_px=1.5).log()
    assert_close(renderer.heatmaps_to_points(on_centre, neighbours=3), centre)
    # A point just inside the box's lowest corner: its peaks are cut off by the images' edges, and
    # the window shrinks to nothing there instead of pulling the point inwards.
    corner = torch.as_tensor(renderer.bounds_min, dtype=torch.float32)[None] + 1e-4
    cut_off = renderer.gaussian_heatmaps(renderer.points_to_pixels(corner), sigma_px=1.5).log()
    assert_close(renderer.heatmaps_to_points(cut_off, neighbours=3), renderer.heatmaps_to_points(cut_off))


def test_one_hot_heatmaps_at_a_voxel_centre_give_it_exactly():
    renderer = views(ALL_VIEWS)
    one_hot = torch.zeros(1, len(ALL_VIEWS), SIZE, SIZE)
    for view, name in enumerate(ALL_VIEWS):
        (column, row), _ = EXPECTED[name]
        one_hot[0, view, row, column] = 10.0
    assert_close(renderer.heatmaps_to_points(one_hot)[0], POINT)


def test_heatmaps_to_points_outvotes_a_disagreeing_view():
    renderer = views()
    logits = renderer.gaussian_heatmaps(renderer.points_to_pixels(POINT[None]), sigma_px=1.0).log()
    # The side view (x, z) peaks somewhere else, as sharply: top and front still agree on POINT.
    logits[0, 2] = renderer.gaussian_heatmaps(torch.tensor([[[5.0, 5.0]] * 3]), sigma_px=1.0)[0, 2].log()
    assert_close(renderer.heatmaps_to_points(logits)[0], POINT)
    # Averaging the three peaks instead would have been far off.
    peaks = renderer.soft_pixels(logits)
    assert (renderer.pixels_to_points(peaks)[0] - POINT).abs().max() > 0.1


def test_soft_pixels_expectation_and_gradient():
    renderer = views()
    target = renderer.points_to_pixels(POINT[None])  # interior, so the Gaussian is not cut off
    logits = renderer.gaussian_heatmaps(target, sigma_px=2.0).log().requires_grad_(True)
    pixels = renderer.soft_pixels(logits)
    assert pixels.shape == (1, 3, 2)
    assert_close(pixels.detach(), target, atol=1e-4, rtol=0)
    pixels[0, 0, 0].backward()  # top view's u
    gradient = logits.grad[0, 0]
    assert torch.isfinite(logits.grad).all() and torch.all(logits.grad[0, 1:] == 0)
    # Raising a logit right of the expected column pulls u right, left of it pulls u left.
    (column, row), _ = EXPECTED["top"]
    assert gradient[row, column + 2] > 0 > gradient[row, column - 2]


def test_bad_input_gives_clear_errors():
    with pytest.raises(ValueError, match="unknown view"):
        views(("top", "bottom"))
    with pytest.raises(ValueError, match="never show the x axis"):
        views(("front", "back"))
    with pytest.raises(ValueError, match="must exceed bounds_min"):
        VirtualViews([0, 0, 0], [1, 0, 1])
    with pytest.raises(ValueError, match="image_size"):
        VirtualViews([0, 0, 0], [1, 1, 1], image_size=1)
    renderer = views()
    with pytest.raises(ValueError, match=r"valid must be a bool tensor of shape \(1, 2\)"):
        renderer.render(torch.zeros(1, 2, 3), torch.zeros(1, 2, 3), torch.ones(1, 2))
    with pytest.raises(ValueError, match="colors must be floating"):
        uint8_colors = torch.zeros(1, 2, 3, dtype=torch.uint8)
        renderer.render(torch.zeros(1, 2, 3), uint8_colors, torch.ones(1, 2, dtype=torch.bool))
    with pytest.raises(ValueError, match=r"pixels must have shape \(\.\.\., 3, 2\)"):
        renderer.pixels_to_points(torch.zeros(5, 2))
    with pytest.raises(ValueError, match=r"heatmaps must have shape \(\.\.\., 3, 60, 60\)"):
        renderer.heatmaps_to_points(torch.zeros(1, 3, 64, 64))


@pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device")
def test_cuda_matches_cpu():
    renderer = views(size=64)
    points, colors = random_points_in_box(2000), torch.rand(2000, 3)
    cpu = renderer.render(*batch_point_clouds([(points, colors)]))
    cuda = renderer.render(*batch_point_clouds([(points, colors)], device="cuda"))
    assert torch.equal(cuda.cpu(), cpu)
    logits = torch.randn(2, 3, 64, 64)
    assert_close(renderer.heatmaps_to_points(logits.cuda()).cpu(), renderer.heatmaps_to_points(logits))


def brute_force_heatmap_points(renderer, logits):
    """The definition, voxel by voxel: project every voxel centre and sum its views' probabilities."""
    size = renderer.image_size
    index = torch.arange(size, dtype=torch.float64)
    voxels = torch.stack(torch.meshgrid(index, index, index, indexing="ij"), -1).reshape(-1, 3)
    low = torch.as_tensor(renderer.bounds_min)
    centres = low + (voxels + 0.5) / size * torch.as_tensor(renderer.bounds_max - renderer.bounds_min)
    pixels = renderer.points_to_pixels(centres).round().long()  # voxel centres hit pixel centres
    probabilities = logits.double().flatten(-2).softmax(-1)  # (B, V, S*S)
    flat = pixels[..., 1] * size + pixels[..., 0]  # (S^3, V)
    scores = sum(probabilities[:, view, flat[:, view]] for view in range(renderer.view_count))
    return centres[scores.argmax(1)]


@pytest.mark.parametrize("names", [("top", "front", "side"), RVT1_VIEWS, ("top", "front")])
def test_pruned_heatmap_search_equals_scoring_every_voxel(names):
    renderer = views(names, size=40)  # 1600 (x, y) columns: more than the pruned search scores
    generator = torch.Generator().manual_seed(4)
    for scale in (0.05, 8.0):  # nearly flat, and sharply peaked
        logits = scale * torch.randn(3, len(names), 40, 40, generator=generator, dtype=torch.float64)
        assert_close(renderer.heatmaps_to_points(logits), brute_force_heatmap_points(renderer, logits))


def test_heatmap_search_falls_back_to_the_full_grid_when_the_bound_is_loose(monkeypatch):
    renderer = views(size=40)  # top (x, y), front (y, z), side (x, z)
    index = torch.arange(40)
    logits = torch.zeros(1, 3, 40, 40, dtype=torch.float64)
    # Side peaks at z = x % 10 for every x, front at z = 20 + y % 10 for every y: no voxel gets both,
    # yet every (x, y) column's bound counts both, so the pruned search cannot certify its best.
    logits[0, 2, 39 - index % 10, index] = 6.0
    logits[0, 1, 39 - (20 + index % 10), index] = 5.0
    logits[0, 0, 3, 7] = 1.0  # top: a weak preference for x = 3, y = 7
    grid_calls = []
    full_grid = renderer._best_voxel_on_grid
    def counted_full_grid(*maps):
        grid_calls.append(1)
        return full_grid(*maps)

    monkeypatch.setattr(renderer, "_best_voxel_on_grid", counted_full_grid)
    assert_close(renderer.heatmaps_to_points(logits), brute_force_heatmap_points(renderer, logits))
    assert grid_calls == [1]


def test_gaussian_heatmaps_are_distributions_on_the_renderers_pixels():
    renderer = views()
    pixels = renderer.points_to_pixels(POINT[None].double())
    maps = renderer.gaussian_heatmaps(pixels, sigma_px=1.5)
    assert_close(maps.sum((-2, -1)), torch.ones(1, 3, dtype=torch.float64))
    for view, name in enumerate(("top", "front", "side")):
        (column, row), _ = EXPECTED[name]
        assert maps[0, view].argmax() == row * SIZE + column
        # exp(-1 / (2 * 1.5^2)) between the centre and its neighbour one pixel right.
        ratio = maps[0, view, row, column + 1] / maps[0, view, row, column]
        assert_close(ratio, torch.tensor(np.exp(-1 / 4.5), dtype=torch.float64))
    far = renderer.gaussian_heatmaps(torch.tensor([[[1e4, -1e4]] * 3]), sigma_px=1.0)
    assert torch.isfinite(far).all() and far[0, 0, 0, SIZE - 1] == far.max()  # top-right corner
