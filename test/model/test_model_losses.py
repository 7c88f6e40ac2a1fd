"""Loss values and targets: circular MSE, Gaussian heatmap targets, role mapping, loss parts."""

import math

import pytest
import torch
from model_support import make_views, perfect_output

from pa_bicoop_ros.geometry.frames import auxiliary_euler_to_primary
from pa_bicoop_ros.geometry.rotations import euler_to_quaternion
from pa_bicoop_ros.model.losses import auxiliary_loss, auxiliary_terms, circular_squared_error, pabicoop_loss
from pa_bicoop_ros.model.outputs import AuxiliaryPrediction
from pa_bicoop_ros.model.targets import KeyframeLabels, build_targets


def test_circular_squared_error_takes_the_short_way_round():
    predicted = torch.tensor([45.0, 270.0, 10.0, 350.0, -30.0])
    target = torch.tensor([270.0, 45.0, 10.0, 10.0, 330.0])
    expected = torch.tensor([135.0**2, 135.0**2, 0.0, 20.0**2, 0.0])
    assert torch.allclose(circular_squared_error(predicted, target), expected, atol=1e-3)


def _labels(batch=2, primary=(0, 1)):
    generator = torch.Generator().manual_seed(3)
    euler = torch.tensor([[[10.0, 20.0, 30.0], [40.0, 5.0, 300.0]], [[0.0, 0.0, 90.0], [180.0, 15.0, 45.0]]])
    return KeyframeLabels(
        positions=torch.rand(batch, 2, 3, generator=generator) * 0.2 + torch.tensor([-0.1, -0.1, 0.05]),
        quaternions=euler_to_quaternion(euler[:batch]),
        gripper_closed=torch.tensor([[1, 0], [0, 1]])[:batch],
        ignore_collisions=torch.tensor([[0, 0], [1, 0]])[:batch],
        primary_arm=torch.tensor(primary[:batch]),
    )


def test_auxiliary_rotation_term_is_kappa_times_the_mean_circular_error(tiny_config):
    targets = build_targets(_labels(), make_views(tiny_config), tiny_config)
    # Predict everything exactly except one angle, 45 degrees where the target is 270.
    euler = targets.auxiliary_euler_deg.clone()
    targets.auxiliary_euler_deg[0, 0] = 270.0
    euler[0, 0] = 45.0
    confident = torch.nn.functional.one_hot(targets.auxiliary.gripper, 2).float() * 50
    collision = torch.nn.functional.one_hot(targets.auxiliary.collision, 2).float() * 50
    prediction = AuxiliaryPrediction(targets.auxiliary_points.clone(), euler, confident, collision)
    loss = auxiliary_loss(prediction, targets, kappa=1 / 360, image_size=tiny_config.image_size)
    # Mean over 2 samples x 3 angles of one 135^2 error.
    assert float(loss) == pytest.approx(135.0**2 / 360 / 6, rel=1e-4)


def test_auxiliary_points_term_is_the_mse_in_units_of_the_configured_pixels(tiny_config):
    targets = build_targets(_labels(), make_views(tiny_config), tiny_config)
    confident = torch.nn.functional.one_hot(targets.auxiliary.gripper, 2).float() * 50
    collision = torch.nn.functional.one_hot(targets.auxiliary.collision, 2).float() * 50
    points = targets.auxiliary_points.clone()
    points[0, 0, 0] += 3.0 / tiny_config.image_size  # one coordinate of one view 3 px off
    prediction = AuxiliaryPrediction(points, targets.auxiliary_euler_deg.clone(), confident, collision)
    loss = auxiliary_loss(prediction, targets, kappa=1 / 360, image_size=tiny_config.image_size)
    assert float(loss) == pytest.approx(3.0**2 / points.numel(), rel=1e-4)
    in_fours = auxiliary_loss(prediction, targets, kappa=1 / 360, image_size=tiny_config.image_size, point_unit_px=4.0)
    assert float(in_fours) == pytest.approx((3.0 / 4) ** 2 / points.numel(), rel=1e-4)


def test_a_heatmap_translation_is_scored_against_the_auxiliarys_gaussians_and_keeps_the_points(tiny_config):
    config = tiny_config.changed(ablation=dict(auxiliary_translation="heatmap"))
    targets = build_targets(_labels(), make_views(config), config)
    confident = torch.nn.functional.one_hot(targets.auxiliary.gripper, 2).float() * 50
    collision = torch.nn.functional.one_hot(targets.auxiliary.collision, 2).float() * 50
    gaussians = targets.auxiliary.heatmaps
    exact = torch.log(gaussians.clamp_min(1e-30))

    def terms(logits, points=targets.auxiliary_points):
        prediction = AuxiliaryPrediction(points, targets.auxiliary_euler_deg.clone(), confident, collision, logits)
        return auxiliary_terms(prediction, targets, kappa=1 / 360, image_size=config.image_size)

    found = terms(exact)
    # The paper's points MSE stays beside the heatmap (C_pc offsets, the primary frame): 3 px off is 9.
    assert float(found["points"]) == pytest.approx(0.0, abs=1e-9)
    assert float(terms(exact, targets.auxiliary_points + 3.0 / config.image_size)["points"]) == pytest.approx(9.0)
    # At the target the cross-entropy is the Gaussians' own entropy; the primary's Gaussians score worse.
    entropy = -(gaussians.flatten(2) * exact.flatten(2)).sum(-1).mean()
    assert float(found["heatmap"]) == pytest.approx(float(entropy), rel=1e-5)
    assert float(terms(torch.log(targets.primary.heatmaps.clamp_min(1e-30)))["heatmap"]) > float(entropy) + 1.0


def test_heatmap_targets_are_gaussians_peaked_at_the_projected_ground_truth(tiny_config):
    views = make_views(tiny_config)
    labels = _labels()
    # Voxel centres of the 1 cm grid project onto pixel centres (integers in the renderer).
    labels.positions[0, 0] = torch.tensor([-0.155 + 0.12, -0.155 + 0.03, 0.005 + 0.21])
    targets = build_targets(labels, views, tiny_config)
    heatmaps = targets.primary.heatmaps[0]  # sample 0: the left arm is primary
    assert torch.allclose(heatmaps.flatten(1).sum(-1), torch.ones(3))
    pixels = views.points_to_pixels(labels.positions[0, 0])
    assert torch.allclose(pixels, pixels.round(), atol=1e-4)
    for view in range(3):
        u, v = (int(c) for c in pixels[view].round())
        assert int(heatmaps[view].flatten().argmax()) == v * 32 + u
        # One pixel to the side of the peak: exp(-1 / (2 sigma^2)) of the peak.
        ratio = float(heatmaps[view, v, u + 1] / heatmaps[view, v, u])
        assert ratio == pytest.approx(math.exp(-1 / (2 * 1.5**2)), rel=1e-4)


def test_targets_map_physical_arms_to_roles_and_to_the_primary_frame(tiny_config):
    labels = _labels()
    views = make_views(tiny_config)
    targets = build_targets(labels, views, tiny_config)
    # Sample 0: left primary; sample 1: right primary.
    assert targets.primary.gripper.tolist() == [1, 1] and targets.auxiliary.gripper.tolist() == [0, 0]
    assert targets.primary.collision.tolist() == [0, 0] and targets.auxiliary.collision.tolist() == [0, 1]
    assert targets.primary.rotation_bins.tolist() == [[2, 4, 6], [36, 3, 9]]
    primary_pixels = views.points_to_pixels(labels.positions[[0, 1], [0, 1]])
    auxiliary_pixels = views.points_to_pixels(labels.positions[[0, 1], [1, 0]])
    assert torch.allclose(targets.auxiliary_points, (auxiliary_pixels - primary_pixels) / 32, atol=1e-6)
    expected_relative = auxiliary_euler_to_primary(targets.primary.euler_deg, targets.auxiliary.euler_deg)
    assert torch.allclose(targets.auxiliary_euler_deg, expected_relative)


def test_fixed_role_maps_by_the_configured_arm_and_base_frame_keeps_absolute_targets(tiny_config):
    labels = _labels()
    views = make_views(tiny_config)
    config = tiny_config.changed(ablation=dict(role="fixed_right", auxiliary_frame="base"))
    targets = build_targets(labels, views, config)
    assert targets.primary_arm.tolist() == [1, 1]
    assert targets.primary.gripper.tolist() == [0, 1]  # the right arm's labels
    assert torch.allclose(targets.auxiliary_points, views.points_to_pixels(labels.positions[:, 0]) / 32)
    assert torch.allclose(targets.auxiliary_euler_deg, targets.auxiliary.euler_deg)


def test_malformed_labels_are_named():
    labels = _labels()
    labels.quaternions = labels.quaternions[:, :, :3]
    with pytest.raises(ValueError, match="labels.quaternions must have shape"):
        labels.validate()
    labels = _labels()
    labels.primary_arm = torch.tensor([0, 2])
    with pytest.raises(ValueError, match="primary_arm must be 0"):
        labels.validate()


def _entropy(heatmaps):
    """Mean per-view entropy: the heatmap CE of logits equal to the targets' log."""
    return float(-(heatmaps * heatmaps.clamp_min(1e-30).log()).flatten(2).sum(-1).mean())


def test_total_is_primary_plus_weighted_auxiliary_and_role_with_both_primary_losses_in_pp(tiny_config):
    views = make_views(tiny_config)
    labels = _labels()
    for config in (
        tiny_config.changed(loss=dict(lambda_auxiliary=0.5, lambda_role=2.0)),
        tiny_config.changed(ablation=dict(decoders="primary_primary", auxiliary_frame="base"),
                            loss=dict(lambda_auxiliary=0.5)),
        tiny_config.changed(ablation=dict(role="fixed_left")),
    ):
        targets = build_targets(labels, views, config)
        output = perfect_output(targets, config)
        output.primary.rotation_logits = torch.zeros_like(output.primary.rotation_logits)  # 3 ln 72
        if config.ablation.decoders == "primary_primary":
            output.auxiliary.gripper_logits = torch.zeros(2, 2)  # ln 2
        else:
            output.auxiliary.euler_deg = output.auxiliary.euler_deg + 36.0  # 36^2 / 360 = 3.6
        if output.role_logits is not None:
            output.role_logits = torch.zeros(2, 2)  # ln 2
        parts = pabicoop_loss(output, targets, config)
        # The perfect heatmap logits still pay the target's entropy: compare against it.
        assert float(parts.primary) == pytest.approx(_entropy(targets.primary.heatmaps) + 3 * math.log(72), abs=1e-3)
        if config.ablation.decoders == "primary_primary":
            expected_auxiliary = _entropy(targets.auxiliary.heatmaps) + math.log(2)
        else:
            expected_auxiliary = config.loss.kappa * 36.0**2
        assert float(parts.auxiliary) == pytest.approx(expected_auxiliary, abs=1e-3)
        expected_role = math.log(2) if config.ablation.role == "learned" else 0.0
        assert float(parts.role) == pytest.approx(expected_role, abs=1e-5)
        expected_total = float(parts.primary) + config.loss.lambda_auxiliary * expected_auxiliary
        assert float(parts.total) == pytest.approx(expected_total + config.loss.lambda_role * expected_role, abs=1e-3)
        # The logged terms are the parts the two losses sum, kappa applied.
        terms = {name: float(value) for name, value in parts.terms.items()}
        assert sum(v for k, v in terms.items() if k.startswith("primary_")) == pytest.approx(float(parts.primary),
                                                                                             abs=1e-4)
        assert sum(v for k, v in terms.items() if k.startswith("auxiliary_")) == pytest.approx(float(parts.auxiliary),
                                                                                               abs=1e-4)
        assert terms["primary_rotation"] == pytest.approx(3 * math.log(72), abs=1e-4)
        if config.ablation.decoders == "primary_auxiliary":
            assert terms["auxiliary_rotation"] == pytest.approx(config.loss.kappa * 36.0**2, abs=1e-4)
        assert parts.as_floats()["term_primary_rotation"] == pytest.approx(terms["primary_rotation"])
