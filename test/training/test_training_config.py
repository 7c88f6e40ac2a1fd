"""The training config's schema: an unknown key, a value out of range or of the wrong type is refused
naming the file and the key; a loaded config's dump (its recipe) validates back to the same recipe."""

import pytest
import yaml

from pa_bicoop_ros.configuration import ConfigError, validated
from pa_bicoop_ros.model.config import model_config_file
from pa_bicoop_ros.training.config import TrainingConfig, load_training_config

SHIPPED = load_training_config("tiny")


@pytest.mark.parametrize(
    "change, key, message",
    [
        (lambda d: d["optimizer"].update(momentum=0.9), "optimizer", "unknown key(s): momentum"),
        (lambda d: d.update(epochs=3, lr=1.0), "", "unknown key(s): epochs, lr"),
        (lambda d: d["validation"].update(fraction=0.95), "validation.fraction", "must be <= 0.9, got 0.95"),
        (lambda d: d["optimizer"].update(betas=[0.9, 1.0]), "optimizer.betas.1", "must be < 1, got 1"),
        (lambda d: d["schedule"].update(warmup_iterations=500), "schedule.warmup_iterations", "exceeds iterations"),
        (lambda d: d["augmentation"].update(translation_m=[0.1, -0.1, 0.0]), "augmentation.translation_m.1",
         "must be >= 0"),
        (lambda d: d["augmentation"].update(enabled="yes"), "augmentation.enabled",
         "expected true or false, got 'yes'"),
        (lambda d: d.update(iterations="10"), "iterations", "expected an integer, got str '10'"),
        (lambda d: d["optimizer"].update(lr=None), "optimizer.lr", "expected a finite number, got nothing"),
        (lambda d: d.update(model="huge"), "model", "expected one of tiny, cpu, paper or a .yaml path"),
    ],
)
def test_a_bad_training_config_is_refused_naming_file_and_key(yaml_variant, change, key, message):
    path = yaml_variant(SHIPPED.source, change, "train.yaml")
    with pytest.raises(ConfigError) as caught:
        load_training_config(path)
    assert (caught.value.source, caught.value.key) == (str(path), key)
    assert message in str(caught.value)


def test_a_bad_model_file_is_named_through_the_training_config(tmp_path, yaml_variant):
    model = yaml.safe_load(model_config_file("tiny").read_text())
    model["width"] = 0
    (tmp_path / "small.yaml").write_text(yaml.safe_dump(model))
    # The model file is named relative to the training file's folder.
    path = yaml_variant(SHIPPED.source, lambda d: d.update(model="small.yaml"), "train.yaml")
    with pytest.raises(ConfigError) as caught:
        load_training_config(path)
    assert caught.value.key == "model"
    assert f"{tmp_path / 'small.yaml'}: width: must be >= 4, got 0" in str(caught.value)


def test_the_dump_validates_back_to_the_same_config(yaml_variant):
    path = yaml_variant(SHIPPED.source, lambda d: d.update(loss={"lambda_role": 0.5}), "train.yaml")
    config = load_training_config(path)
    assert config.model.loss.lambda_role == 0.5
    again = validated(TrainingConfig, config.recipe(), "recipe")
    assert again.recipe() == config.recipe() and again.model == config.model
