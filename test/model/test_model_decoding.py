"""Decoding: outputs that equal the targets decode back to the ground-truth keyframe of each arm."""

import numpy as np
import pytest
import torch
from model_support import make_views, perfect_output

from pa_bicoop_ros.geometry.rotations import euler_to_matrix, euler_to_quaternion, quaternion_to_matrix
from pa_bicoop_ros.model.decoding import decode_keyframes, refined_bin_angles
from pa_bicoop_ros.model.targets import KeyframeLabels, build_targets

# Positions on voxel centres (1 cm voxels, centres at 0.5 cm), which the renderer's heatmap
# decoding reproduces exactly; rotations on bin centres for the primary.
POSITIONS = torch.tensor(
    [[[-0.055, 0.025, 0.105], [0.035, -0.085, 0.155]], [[0.005, 0.005, 0.205], [-0.105, 0.065, 0.045]]]
)
EULER = torch.tensor(
    [[[10.0, 20.0, 30.0], [33.0, 12.0, 301.0]], [[72.0, 8.0, 181.0], [180.0, 15.0, 45.0]]]
)


def _labels():
    return KeyframeLabels(
        positions=POSITIONS,
        quaternions=euler_to_quaternion(EULER),
        gripper_closed=torch.tensor([[1, 0], [0, 1]]),
        ignore_collisions=torch.tensor([[0, 1], [1, 0]]),
        primary_arm=torch.tensor([0, 1]),  # sample 0: left primary; sample 1: right primary
    )


def _rotation_error_deg(quaternion: np.ndarray, euler: torch.Tensor) -> float:
    a = quaternion_to_matrix(np.asarray(quaternion))
    b = quaternion_to_matrix(euler_to_quaternion(euler.double().numpy()))
    return float(np.degrees(np.arccos(np.clip((np.trace(a.T @ b) - 1) / 2, -1, 1))))


@pytest.mark.parametrize(
    "decoders, frame, translation",
    [("primary_auxiliary", "primary", "points"), ("primary_auxiliary", "primary_mirrored", "points"),
     ("primary_auxiliary", "base", "points"), ("primary_auxiliary", "primary", "heatmap"),
     ("primary_auxiliary", "base", "heatmap"), ("primary_primary", "base", "points")],
)
def test_perfect_outputs_decode_to_the_ground_truth_of_each_physical_arm(tiny_config, decoders, frame, translation):
    config = tiny_config.changed(ablation=dict(decoders=decoders, auxiliary_frame=frame,
                                               auxiliary_translation=translation))
    views = make_views(config)
    labels = _labels()
    output = perfect_output(build_targets(labels, views, config), config)
    keyframes = decode_keyframes(output, views, config)
    assert [k.primary_arm for k in keyframes] == ["left", "right"]
    assert all(k.primary_probability > 0.99 for k in keyframes)
    for row, keyframe in enumerate(keyframes):
        for index, side in enumerate(("left", "right")):
            arm = keyframe.arm(side)
            np.testing.assert_allclose(arm.position, POSITIONS[row, index].numpy(), atol=1e-5)
            assert arm.gripper_closed == bool(labels.gripper_closed[row, index])
            assert arm.ignore_collisions == bool(labels.ignore_collisions[row, index])
            is_primary = index == int(labels.primary_arm[row])
            # The primary's rotation is its 5-degree bin; the auxiliary's is continuous in C_bc,
            # and binned too when a primary decoder predicts it (primary_primary).
            exact = not is_primary and decoders == "primary_auxiliary"
            tolerance = 1e-3 if exact else 2.5 * np.sqrt(3) + 1e-3
            assert _rotation_error_deg(arm.quaternion_xyzw, EULER[row, index]) < tolerance


def test_auxiliary_in_the_primary_frame_follows_the_decoded_primary(tiny_config):
    """R_A = Gamma(R_P) Gamma(R_hat_A) and V_A = V_P + V_hat_A with the decoded primary."""
    views = make_views(tiny_config)
    targets = build_targets(_labels(), views, tiny_config)
    output = perfect_output(targets, tiny_config)
    output.auxiliary.euler_deg = torch.zeros(2, 3)  # the same rotation as the primary
    output.auxiliary.points = torch.zeros(2, 3, 2)  # at the primary's point in every view
    keyframe = decode_keyframes(output, views, tiny_config)[0]
    np.testing.assert_allclose(keyframe.right.position, keyframe.left.position, atol=1e-6)
    np.testing.assert_allclose(keyframe.right.quaternion_xyzw, keyframe.left.quaternion_xyzw, atol=1e-6)
    # One pixel (1 cm) along u of the side view (+x) and along v of the top view (+x) moves x by
    # 1 cm (the renderer's view axes).
    output.auxiliary.points[0, 2, 0] = output.auxiliary.points[0, 0, 1] = 1 / 32
    keyframe = decode_keyframes(output, views, tiny_config)[0]
    np.testing.assert_allclose(keyframe.right.position - keyframe.left.position, [0.01, 0.0, 0.0], atol=1e-6)


def test_arm_lookup_refuses_an_unknown_side(tiny_config):
    views = make_views(tiny_config)
    output = perfect_output(build_targets(_labels(), views, tiny_config), tiny_config)
    keyframe = decode_keyframes(output, views, tiny_config)[0]
    with pytest.raises(ValueError, match="arm side must be one of"):
        keyframe.arm("middle")


def test_the_mirrored_frame_gives_a_scene_and_its_mirror_one_auxiliary_target(tiny_config):
    """The mirror y -> -y swaps the arms (so the roles): in C_pc the auxiliary's offset then points
    the other way along y, in the mirrored C_pc it is the same target, rotation included."""
    labels = _labels()
    mirror = torch.tensor([1.0, -1.0, 1.0])
    quaternion_mirror = torch.tensor([-1.0, 1.0, -1.0, 1.0])  # M R M for M = diag(1, -1, 1)
    seen_in_the_mirror = KeyframeLabels(
        positions=labels.positions.flip(1) * mirror,
        quaternions=labels.quaternions.flip(1) * quaternion_mirror,
        gripper_closed=labels.gripper_closed.flip(1),
        ignore_collisions=labels.ignore_collisions.flip(1),
        primary_arm=1 - labels.primary_arm,
    )
    views = make_views(tiny_config)
    paper = [build_targets(each, views, tiny_config) for each in (labels, seen_in_the_mirror)]
    y_axis = views.mirrored_offset_signs() < 0
    torch.testing.assert_close(paper[1].auxiliary_points[:, y_axis], -paper[0].auxiliary_points[:, y_axis])
    assert not torch.allclose(paper[1].auxiliary_points, paper[0].auxiliary_points)
    config = tiny_config.changed(ablation=dict(auxiliary_frame="primary_mirrored"))
    mirrored = [build_targets(each, views, config) for each in (labels, seen_in_the_mirror)]
    torch.testing.assert_close(mirrored[1].auxiliary_points, mirrored[0].auxiliary_points, atol=1e-6, rtol=0)
    rotations = [euler_to_matrix(targets.auxiliary_euler_deg.double()) for targets in mirrored]
    torch.testing.assert_close(rotations[1], rotations[0], atol=1e-5, rtol=0)
    # The right primary's targets are the paper's C_pc unchanged.
    right = labels.primary_arm == 1
    torch.testing.assert_close(mirrored[0].auxiliary_points[right], paper[0].auxiliary_points[right])


def _bin_logits(probabilities: dict[int, float], bins: int = 72) -> torch.Tensor:
    """Logits (1, 3, bins) whose softmax puts these probabilities on these bins (the rest ~0), on each axis."""
    distribution = torch.full((bins,), 1e-12, dtype=torch.float64)
    for index, probability in probabilities.items():
        distribution[index] = probability
    return distribution.log().expand(1, 3, bins)


def test_a_bin_alone_decodes_to_its_centre():
    np.testing.assert_allclose(refined_bin_angles(_bin_logits({10: 1.0}), 5.0).numpy(), 50.0, atol=1e-6)


def test_two_neighbouring_bins_decode_between_them_and_far_bins_count_for_nothing():
    # 0.6 on bin 10, 0.4 on bin 11: 50 + 0.4 * 5 deg. A third of the mass far away changes nothing.
    np.testing.assert_allclose(refined_bin_angles(_bin_logits({10: 0.6, 11: 0.4}), 5.0).numpy(), 52.0, atol=1e-6)
    np.testing.assert_allclose(refined_bin_angles(_bin_logits({10: 0.4, 11: 0.27, 40: 0.33}), 5.0).numpy(),
                               50.0 + 5.0 * 0.27 / 0.67, atol=1e-6)


def test_the_neighbourhood_wraps_around_the_circle():
    # The best bin 0 with mass on bin 71 (-5 deg): the angle goes below 0, not towards 355 / 2.
    np.testing.assert_allclose(refined_bin_angles(_bin_logits({0: 0.75, 71: 0.25}), 5.0).numpy(), -1.25, atol=1e-6)
    np.testing.assert_allclose(refined_bin_angles(_bin_logits({71: 0.75, 0: 0.25}), 5.0).numpy(), 356.25, atol=1e-6)


def test_the_primary_rotation_is_decoded_between_its_bins(tiny_config):
    # Sample 0's left arm is primary at Euler (10, 20, 30): its best z bin (6, 30 deg) given 0.4 of
    # its mass on bin 7 decodes to z = 32 deg, through the whole decoding.
    views = make_views(tiny_config)
    output = perfect_output(build_targets(_labels(), views, tiny_config), tiny_config)
    z_logits = torch.full_like(output.primary.rotation_logits[0, 2], -30.0)
    z_logits[6], z_logits[7] = np.log(0.6), np.log(0.4)
    output.primary.rotation_logits[0, 2] = z_logits
    left = decode_keyframes(output, views, tiny_config)[0].left
    np.testing.assert_allclose(left.euler_deg, [10.0, 20.0, 32.0], atol=1e-3)


def test_translations_between_voxel_centres_are_decoded_between_them(tiny_config):
    # Both arms 0.3 voxel (3 mm) off their voxel centres along every axis: the voxel centre alone
    # would be 5 mm off, the decoding is within 1 mm.
    config = tiny_config.changed(ablation=dict(auxiliary_translation="heatmap"))
    views = make_views(config)
    labels = _labels()
    labels = KeyframeLabels(**{**vars(labels), "positions": labels.positions + 0.003})
    keyframes = decode_keyframes(perfect_output(build_targets(labels, views, config), config), views, config)
    for row, keyframe in enumerate(keyframes):
        for index, side in enumerate(("left", "right")):
            error = np.linalg.norm(keyframe.arm(side).position - labels.positions[row, index].numpy())
            assert error < 0.001, f"sample {row} {side}: {error * 1000:.2f} mm"
