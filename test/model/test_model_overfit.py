"""The tiny model can fit a small synthetic batch: translation through heatmaps_to_points, bins, xi."""

import pytest
import torch
from model_support import make_views, synthetic_images

from pa_bicoop_ros.geometry.rotations import euler_to_bins, euler_to_quaternion
from pa_bicoop_ros.model.decoding import decode_keyframes
from pa_bicoop_ros.model.losses import pabicoop_loss
from pa_bicoop_ros.model.network import PABiCoopNetwork
from pa_bicoop_ros.model.targets import KeyframeLabels, build_targets

BATCH = 4
STEPS = 160  # it first fits all four at 120 (one thread, seeded: the same run every time)


@pytest.fixture
def one_thread():
    """One intra-op thread: on a shared 2-core machine, two spinning threads run many times slower."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_tiny_model_overfits_four_keyframes(tiny_config, one_thread):
    torch.manual_seed(0)
    generator = torch.Generator().manual_seed(1)
    views = make_views(tiny_config)
    network = PABiCoopNetwork(tiny_config, views)
    images = synthetic_images(tiny_config, BATCH, generator)
    proprioception = torch.rand(BATCH, 12, generator=generator) * 2 - 1
    ids, padding = network.tokenize(["lift the ball", "push the box", "put it in the drawer", "hand over"])
    # Near voxel centres (within 0.2 of a 1 cm voxel), so that the voxel to find is well defined:
    # finding it gives errors under 0.35 cm.
    voxels = torch.randint(2, 30, (BATCH, 2, 3), generator=generator)
    jitter = (torch.rand(BATCH, 2, 3, generator=generator) - 0.5) * 0.004
    positions = torch.tensor([-0.155, -0.155, 0.005]) + 0.01 * voxels + jitter
    bins = torch.randint(0, 72, (BATCH, 2, 3), generator=generator)
    bins[..., 1] = torch.randint(0, 12, (BATCH, 2), generator=generator)  # pitch well away from gimbal lock
    labels = KeyframeLabels(
        positions=positions,
        quaternions=euler_to_quaternion(bins.float() * 5.0),
        gripper_closed=torch.randint(0, 2, (BATCH, 2), generator=generator),
        ignore_collisions=torch.randint(0, 2, (BATCH, 2), generator=generator),
        primary_arm=torch.tensor([0, 1, 1, 0]),
    )
    targets = build_targets(labels, views, tiny_config)
    optimizer = torch.optim.Adam(network.parameters(), lr=4e-3)
    for _ in range(STEPS):
        loss = pabicoop_loss(network(images, proprioception, ids, padding), targets, tiny_config)
        optimizer.zero_grad()
        loss.total.backward()
        optimizer.step()

    network.eval()
    with torch.no_grad():
        keyframes = decode_keyframes(network(images, proprioception, ids, padding), views, tiny_config)
    for row, keyframe in enumerate(keyframes):
        assert keyframe.primary_arm == ("left", "right")[int(labels.primary_arm[row])]
        for index, side in enumerate(("left", "right")):
            arm = keyframe.arm(side)
            error = float((torch.as_tensor(arm.position, dtype=torch.float32) - positions[row, index]).norm())
            assert error < 0.01, f"sample {row} {side}: translation error {error * 100:.2f} cm"
            predicted_bins = euler_to_bins(torch.as_tensor(arm.euler_deg)).tolist()
            assert predicted_bins == bins[row, index].tolist(), f"sample {row} {side}"
            assert arm.gripper_closed == bool(labels.gripper_closed[row, index])
            assert arm.ignore_collisions == bool(labels.ignore_collisions[row, index])
