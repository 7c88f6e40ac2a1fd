"""The assembled network: shapes, the ablation switches, gradient paths, input checks."""

import pytest
import torch
from model_support import make_views, synthetic_images

from pa_bicoop_ros.model.action_token import PrimaryActionToken
from pa_bicoop_ros.model.decoding import TRANSLATION_NEIGHBOURS, decode_keyframes
from pa_bicoop_ros.model.losses import auxiliary_loss
from pa_bicoop_ros.model.network import PABiCoopNetwork
from pa_bicoop_ros.model.outputs import PrimaryPrediction
from pa_bicoop_ros.model.targets import KeyframeLabels, build_targets


def _inputs(network, batch=2, seed=0):
    generator = torch.Generator().manual_seed(seed)
    images = synthetic_images(network.config, batch, generator)
    proprioception = torch.rand(batch, 12, generator=generator) - 0.5
    ids, padding = network.tokenize(["lift the tray", "hand over the ball"][:batch] * (batch // 2 or 1))
    return images, proprioception, ids[:batch], padding[:batch]


def _network(config, seed=0):
    torch.manual_seed(seed)
    return PABiCoopNetwork(config, make_views(config))


def _tensor(array):
    return torch.as_tensor(array, dtype=torch.float32)


def _module_names(network):
    return {name.split(".")[0] for name, _ in network.named_parameters()}


@pytest.mark.parametrize("views", [("top", "front", "side"), ("top", "front", "back", "left", "right")])
def test_output_shapes_for_three_and_five_views(tiny_config, views):
    config = tiny_config.changed(views=views)
    network = _network(config)
    output = network(*_inputs(network, batch=2))
    count = len(views)
    assert output.primary.heatmap_logits.shape == (2, count, 32, 32)
    assert output.primary.rotation_logits.shape == (2, 3, 72)
    assert output.primary.gripper_logits.shape == output.primary.collision_logits.shape == (2, 2)
    assert output.auxiliary.points.shape == (2, count, 2) and output.auxiliary.euler_deg.shape == (2, 3)
    assert output.role_logits.shape == (2, 2)
    keyframes = decode_keyframes(output, network.projection, config)
    assert len(keyframes) == 2 and keyframes[0].heatmaps.shape == (count, 32, 32)
    for keyframe in keyframes:
        for arm in (keyframe.left, keyframe.right):
            assert arm.position.shape == (3,) and abs(float((arm.quaternion_xyzw**2).sum()) - 1) < 1e-6


def test_primary_primary_has_two_primary_decoders_and_no_auxiliary_decoder(tiny_config):
    paper = _network(tiny_config)
    ablated = _network(tiny_config.changed(ablation=dict(decoders="primary_primary", auxiliary_frame="base")))
    assert "auxiliary_decoder" in _module_names(paper)
    assert "second_primary_decoder" not in _module_names(paper)
    assert "auxiliary_decoder" not in _module_names(ablated)
    assert {"primary_decoder", "second_primary_decoder", "role_module"} <= _module_names(ablated)
    output = ablated(*_inputs(ablated))
    assert isinstance(output.auxiliary, PrimaryPrediction)
    assert output.auxiliary.heatmap_logits.shape == (2, 3, 32, 32)
    # The second decoder is independent of the first: different weights, different heatmaps.
    assert not torch.allclose(output.primary.heatmap_logits, output.auxiliary.heatmap_logits)


@pytest.mark.parametrize("role, side", [("fixed_left", "left"), ("fixed_right", "right")])
def test_fixed_roles_have_no_role_module_and_always_the_configured_primary(tiny_config, role, side):
    config = tiny_config.changed(ablation=dict(role=role))
    network = _network(config)
    assert "role_module" not in _module_names(network)
    output = network(*_inputs(network))
    assert output.role_logits is None
    keyframes = decode_keyframes(output, network.projection, config)
    assert [k.primary_arm for k in keyframes] == [side, side]
    assert all(k.primary_probability == 1.0 for k in keyframes)
    # The configured arm carries the primary decoder's heatmap translation.
    expected = network.projection.heatmaps_to_points(output.primary.heatmap_logits, TRANSLATION_NEIGHBOURS)
    assert torch.allclose(_tensor(keyframes[0].arm(side).position), expected[0])


def test_auxiliary_frame_base_skips_the_transform_on_identical_weights(tiny_config):
    network = _network(tiny_config)
    base_config = tiny_config.changed(ablation=dict(auxiliary_frame="base"))
    base = PABiCoopNetwork(base_config, network.projection)
    base.load_state_dict(network.state_dict())  # same parameter set, different computation
    inputs = _inputs(network)
    with torch.no_grad():
        output = network(*inputs)
        base_output = base(*inputs)
    assert torch.allclose(output.auxiliary.points, base_output.auxiliary.points)
    in_primary = decode_keyframes(output, network.projection, tiny_config)[0]
    in_base = decode_keyframes(base_output, base.projection, base_config)[0]
    auxiliary_side = "right" if in_primary.primary_arm == "left" else "left"
    raw = output.auxiliary
    # Base mode: the raw prediction is the pose (points -> 3D, angles wrapped), no transform.
    expected_position = base.projection.pixels_to_points(raw.points[:1] * 32)[0]
    base_arm, primary_frame_arm = in_base.arm(auxiliary_side), in_primary.arm(auxiliary_side)
    assert torch.allclose(_tensor(base_arm.position), expected_position, atol=1e-6)
    assert torch.allclose(_tensor(base_arm.euler_deg), torch.remainder(raw.euler_deg[0], 360), atol=1e-4)
    assert not torch.allclose(_tensor(primary_frame_arm.position), _tensor(base_arm.position))


def _auxiliary_loss_gradients(config):
    """Back-propagate the auxiliary loss alone: (the primary heatmap's gradient, its projection's,
    the encoder's and the primary decoder's pixel conv's absolute sums)."""
    network = _network(config)
    output = network(*_inputs(network))
    output.primary.heatmap_logits.retain_grad()
    labels = KeyframeLabels(
        positions=torch.tensor([[[0.0, 0.0, 0.1], [0.05, 0.02, 0.1]]] * 2),
        quaternions=torch.tensor([[[0.0, 0.0, 0.0, 1.0]] * 2] * 2),
        gripper_closed=torch.zeros(2, 2, dtype=torch.long),
        ignore_collisions=torch.zeros(2, 2, dtype=torch.long),
        primary_arm=torch.tensor([0, 1]),
    )
    targets = build_targets(labels, network.projection, config)
    auxiliary_loss(output.auxiliary, targets, config.loss.kappa, config.image_size).backward()
    encoder = sum(float(p.grad.abs().sum()) for p in network.encoder.parameters() if p.grad is not None)
    decoder = network.primary_decoder
    gradient = decoder.pixel_conv.weight.grad
    pixel_conv = 0.0 if gradient is None else float(gradient.abs().sum())
    return output.primary.heatmap_logits.grad, decoder.heatmap_projection.weight.grad, encoder, pixel_conv


def test_the_auxiliary_loss_trains_the_encoder_but_not_the_primary_heads(tiny_config):
    # The paper's argmax token: the auxiliary decoder reads the primary prediction, detached.
    assert tiny_config.ablation.primary_token == "argmax"
    heatmap, projection, encoder, pixel_conv = _auxiliary_loss_gradients(tiny_config)
    assert heatmap is None and projection is None and pixel_conv == 0.0
    assert encoder > 0


def test_a_heatmap_translation_shares_the_primary_decoders_pixel_features_not_its_heads(tiny_config):
    config = tiny_config.changed(ablation=dict(auxiliary_translation="heatmap"))
    network = _network(config)
    output = network(*_inputs(network))
    assert output.auxiliary.points.shape == (2, config.view_count, 2)  # still trained, not decoded
    assert output.auxiliary.heatmap_logits.shape == (2, config.view_count, 32, 32)
    keyframes = decode_keyframes(output, network.projection, config)
    positions = [keyframe.arm(side).position for keyframe in keyframes for side in ("left", "right")]
    assert all(torch.isfinite(_tensor(position)).all() for position in positions)
    # The auxiliary loss trains the pixel features both heatmaps are drawn from; the primary's own
    # heatmap projection and its argmax token stay the primary loss's alone.
    heatmap, projection, encoder, pixel_conv = _auxiliary_loss_gradients(config)
    assert heatmap is None and projection is None and encoder > 0 and pixel_conv > 0


def test_the_soft_token_ablation_lets_the_auxiliary_loss_reach_the_primary_heatmaps(tiny_config):
    heatmap, projection, _, _ = _auxiliary_loss_gradients(tiny_config.changed(ablation=dict(primary_token="soft")))
    assert heatmap is not None and float(heatmap.abs().sum()) > 0
    assert projection.abs().sum() > 0


def test_the_argmax_token_reads_the_heatmap_peaks_and_the_best_bins(tiny_config):
    token = PrimaryActionToken(tiny_config)
    size, views = tiny_config.image_size, tiny_config.view_count
    heatmaps = torch.zeros(1, views, size, size)
    peaks = [(3, 7), (20, 1), (31, 30)][:views]  # (u, v)
    for view, (u, v) in enumerate(peaks):
        heatmaps[0, view, v, u] = 5.0
    rotation = torch.zeros(1, 3, tiny_config.rotation_bins)
    rotation[0, torch.arange(3), torch.tensor([0, 18, 36])] = 4.0  # 0, 90, 180 degrees
    primary = PrimaryPrediction(heatmaps, rotation, torch.tensor([[0.0, 2.0]]), torch.tensor([[2.0, 0.0]]))
    features = token._argmax(primary)[0]
    pixels = features[: 2 * views].reshape(views, 2) * size
    assert torch.equal(pixels, torch.tensor(peaks, dtype=torch.float32))
    angles = features[2 * views : 2 * views + 6].reshape(3, 2)
    assert torch.allclose(angles, torch.tensor([[0.0, 1.0], [1.0, 0.0], [0.0, -1.0]]), atol=1e-6)
    assert features[-2:].tolist() == [1.0, 0.0]  # gripper closed, collisions not ignored


def test_role_module_reads_the_auxiliary_action_tokens(tiny_config):
    network = _network(tiny_config)
    output = network(*_inputs(network))
    output.role_logits.sum().backward()
    assert network.auxiliary_decoder.query.grad.abs().sum() > 0  # xi depends on the action tokens


def test_proprioception_is_normalised_by_the_joint_limits_when_given(tiny_config):
    lower = torch.full((12,), -1.5)
    upper = torch.full((12,), 0.5)
    network = PABiCoopNetwork(tiny_config, make_views(tiny_config), lower, upper)
    assert torch.allclose(network.encoder.proprioception_centre, torch.full((12,), -0.5))
    assert torch.allclose(network.encoder.proprioception_half_range, torch.ones(12))
    with pytest.raises(ValueError, match="upper joint limit"):
        PABiCoopNetwork(tiny_config, make_views(tiny_config), upper, lower)


def test_mismatched_renderer_and_inputs_are_refused(tiny_config):
    with pytest.raises(ValueError, match="expects"):
        PABiCoopNetwork(tiny_config, make_views(tiny_config.changed(image_size=64)))
    network = _network(tiny_config)
    images, proprioception, ids, padding = _inputs(network)
    with pytest.raises(ValueError, match="images must have shape"):
        network(images[:, :2], proprioception, ids, padding)
    with pytest.raises(ValueError, match="proprioception must have shape"):
        network(images, proprioception[:, :6], ids, padding)
