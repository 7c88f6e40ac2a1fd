"""Checkpoints: a round trip gives identical predictions; every kind of bad file is a clear error."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from pa_bicoop_ros.model.checkpoint import (
    CheckpointError,
    SceneSpec,
    load_checkpoint,
    save_checkpoint,
    save_deployable_copy,
)
from pa_bicoop_ros.model.config import load_model_config
from pa_bicoop_ros.model.decoding import decode_keyframes
from pa_bicoop_ros.model.network import PABiCoopNetwork
from pa_bicoop_ros.training.batching import collate_samples, network_inputs


@pytest.fixture(scope="module")
def saved(tmp_path_factory, cell):
    torch.manual_seed(3)
    config = load_model_config("tiny")
    scene = SceneSpec.from_cell(cell)
    limits = [torch.as_tensor(np.tile(values, 2)) for values in (cell.lower_limits, cell.upper_limits)]
    network = PABiCoopNetwork(config, scene.renderer(config), *limits).eval()
    path = tmp_path_factory.mktemp("checkpoint") / "model.pt"
    save_checkpoint(path, network, scene, training={"iteration": 7, "rng": torch.get_rng_state()})
    return path, network, scene


def predictions(network, renderer, samples):
    batch = collate_samples(samples[:2])
    with torch.no_grad():
        output = network(*network_inputs(batch, renderer, network.tokenize))
    return output, decode_keyframes(output, renderer, network.config)


def test_a_round_trip_gives_identical_predictions(saved, samples, cell):
    path, network, scene = saved
    loaded = load_checkpoint(path, expected_cell=cell)
    assert loaded.config == network.config
    assert loaded.scene == scene
    assert loaded.training["iteration"] == 7
    before, keyframes_before = predictions(network, scene.renderer(network.config), samples)
    after, keyframes_after = predictions(loaded.network, loaded.renderer, samples)
    torch.testing.assert_close(after.primary.heatmap_logits, before.primary.heatmap_logits, rtol=0, atol=0)
    torch.testing.assert_close(after.role_logits, before.role_logits, rtol=0, atol=0)
    for a, b in zip(keyframes_before, keyframes_after):
        np.testing.assert_array_equal(a.left.position, b.left.position)
        np.testing.assert_array_equal(a.right.quaternion_xyzw, b.right.quaternion_xyzw)
        assert a.primary_arm == b.primary_arm
    # The proprioception normalisation from the cell's joint limits travels in the weights.
    torch.testing.assert_close(
        loaded.network.encoder.proprioception_centre, network.encoder.proprioception_centre, rtol=0, atol=0
    )


def rewrite(path, target, change):
    content = torch.load(path, weights_only=True)
    change(content)
    torch.save(content, target)
    return target


def test_damaged_or_foreign_files_are_refused(saved, tmp_path):
    path = saved[0]
    data = path.read_bytes()
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="corrupt or truncated"):
        load_checkpoint(truncated)
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint at all")
    with pytest.raises(CheckpointError, match="corrupt or truncated"):
        load_checkpoint(garbage)
    foreign = tmp_path / "foreign.pt"
    torch.save({"state_dict": {}}, foreign)
    with pytest.raises(CheckpointError, match="not a PA-BiCoop checkpoint"):
        load_checkpoint(foreign)
    with pytest.raises(CheckpointError, match="no such file"):
        load_checkpoint(tmp_path / "missing.pt")
    random_bytes = tmp_path / "random.pt"
    random_bytes.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(CheckpointError, match="corrupt or truncated") as refused:
        load_checkpoint(random_bytes)
    assert "weights_only" not in str(refused.value)  # torch's advice would run the file's code


def test_the_instructions_trained_on_travel_and_old_checkpoints_still_load(saved, tmp_path, cell):
    from pa_bicoop_ros.resources import default_checkpoint_file

    path, network, scene = saved
    listed = tmp_path / "listed.pt"
    save_checkpoint(listed, network, scene, provenance={"instructions": ["lift the tray", "push the box"]})
    assert load_checkpoint(listed).trained_instructions == ("lift the tray", "push the box")
    assert load_checkpoint(path).trained_instructions is None
    # A checkpoint written before provenance listed its instructions.
    legacy = rewrite(listed, tmp_path / "legacy.pt", lambda content: content["provenance"].pop("instructions"))
    assert load_checkpoint(legacy).trained_instructions is None
    shipped = load_checkpoint(default_checkpoint_file(), expected_cell=cell)
    assert "lift the tray with both arms" in shipped.trained_instructions
    assert shipped.training is None  # the shipped file carries no optimizer state
    bad = rewrite(listed, tmp_path / "bad.pt", lambda content: content["provenance"].update(instructions="lift"))
    with pytest.raises(CheckpointError, match="provenance.instructions must be a list of strings"):
        load_checkpoint(bad)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda c: c.update(format_version=99), "format version 99"),
        (lambda c: c["model_config"].update(width=33), "model config does not validate.*heads"),
        (lambda c: c["model_config"]["ablation"].update(role="sometimes"), "ablation.role"),
        (lambda c: c["weights"].pop("encoder.language_type"), "missing encoder.language_type"),
        (lambda c: c["weights"].update(extra=torch.zeros(1)), "unexpected extra"),
        (lambda c: c["weights"].update({"encoder.language_type": torch.zeros(5)}), "wrong shape"),
        (lambda c: c["text_encoder"].update(tokenizer="wordpiece"), "text encoder mismatch"),
        (lambda c: c["conventions"].update(euler="intrinsic_zyx"), "label convention euler"),
        (lambda c: c["conventions"].update(xi="1=left primary"), "label convention xi"),
        (lambda c: c.pop("scene"), r"missing field\(s\) \['scene'\]"),
    ],
)
def test_every_mismatch_names_what_is_wrong(saved, tmp_path, change, message):
    with pytest.raises(CheckpointError, match=message):
        load_checkpoint(rewrite(saved[0], tmp_path / "changed.pt", change))


def test_a_cell_with_other_bounds_or_joints_is_refused(saved, cell):
    path = saved[0]
    moved = dataclasses.replace(cell,
                                workspace=dataclasses.replace(cell.workspace, maximum=cell.workspace.maximum + 0.1))
    with pytest.raises(CheckpointError, match="workspace bounds"):
        load_checkpoint(path, expected_cell=moved)
    left = cell.arms["left"]
    renamed_arms = {**cell.arms, "left": dataclasses.replace(left, prefix="l_")}
    with pytest.raises(CheckpointError, match="joint order"):
        load_checkpoint(path, expected_cell=dataclasses.replace(cell, arms=renamed_arms))


def test_saving_is_atomic_and_leaves_no_temporary_files(saved, tmp_path):
    _, network, scene = saved
    target = tmp_path / "again.pt"
    target.write_bytes(b"old")
    save_checkpoint(target, network, scene)
    assert [p.name for p in tmp_path.iterdir()] == ["again.pt"]
    assert load_checkpoint(target).training is None


def test_a_deployable_copy_keeps_everything_but_the_training_state(saved, tmp_path, samples):
    path, network, scene = saved
    listed = tmp_path / "listed.pt"
    save_checkpoint(listed, network, scene, training={"iteration": 7, "moments": torch.ones(20000)},
                    provenance={"instructions": ["lift the tray"], "episode_seeds": {"lift_tray": [0, 1]}})
    copy = save_deployable_copy(listed, tmp_path / "shipped.pt")
    assert copy.training is None
    assert copy.provenance == load_checkpoint(listed).provenance
    assert copy.config == network.config and copy.scene == scene
    assert (tmp_path / "shipped.pt").stat().st_size < listed.stat().st_size - 60_000
    before, _ = predictions(network, scene.renderer(network.config), samples)
    after, _ = predictions(copy.network, copy.renderer, samples)
    torch.testing.assert_close(after.primary.heatmap_logits, before.primary.heatmap_logits, rtol=0, atol=0)
    with pytest.raises(CheckpointError, match="no such file"):
        save_deployable_copy(tmp_path / "missing.pt", tmp_path / "never.pt")
    assert not (tmp_path / "never.pt").exists()
