"""Model configs: the shipped ones load with the paper's structure; bad keys name themselves."""


import pytest

from pa_bicoop_ros.configuration import ConfigError
from pa_bicoop_ros.model.config import ModelConfig, load_model_config, model_config_file


@pytest.mark.parametrize("name", ["tiny", "cpu", "paper"])
def test_shipped_configs_load_and_round_trip_through_their_dump(name):
    config = load_model_config(name)
    assert config.rotation_bins == 72
    assert config.loss.kappa == pytest.approx(1 / 360)
    ablation = config.ablation
    assert (ablation.decoders, ablation.auxiliary_frame, ablation.role) == ("primary_auxiliary", "primary", "learned")
    assert config.ablation.primary_token == "argmax"  # the paper
    assert config.ablation.auxiliary_translation == "points"  # the paper
    assert ModelConfig.from_checkpoint(config.model_dump(mode="json")) == config


def test_a_config_saved_before_the_token_switch_and_point_unit_keeps_what_it_was_trained_with(yaml_variant):
    data = load_model_config("cpu").model_dump(mode="json")
    del data["ablation"]["primary_token"], data["ablation"]["auxiliary_translation"]
    del data["loss"]["auxiliary_point_unit_px"]
    old = ModelConfig.from_checkpoint(data)  # a checkpoint of before #15
    assert (old.ablation.primary_token, old.loss.auxiliary_point_unit_px) == ("soft", 1.0)
    assert old.ablation.auxiliary_translation == "points"
    # A model YAML must say so: a missing switch is an error, never a silent choice.
    path = yaml_variant(model_config_file("tiny"), lambda d: d["ablation"].pop("primary_token"))
    with pytest.raises(ConfigError, match="primary_token"):
        load_model_config(path)


def test_paper_config_is_rvt_sized_with_the_paper_decoder_depths():
    config = load_model_config("paper")
    assert config.view_count == 5 and config.image_size == 220 and config.width == 512
    assert config.within_view_layers + config.joint_layers == 8
    assert config.primary_layers == 8
    assert (config.auxiliary_cross_layers, config.auxiliary_self_layers) == (1, 6)
    assert (config.role_context_layers, config.role_action_layers) == (1, 6)


@pytest.mark.parametrize(
    "change, key, message",
    [
        (lambda d: d["ablation"].update(decoders="two_heads"), "ablation.decoders", "expected one of"),
        (lambda d: d["ablation"].update(role="random"), "ablation.role", "expected one of"),
        (lambda d: d["ablation"].update(decoders="primary_primary"), "ablation.auxiliary_frame", "set it to base"),
        (lambda d: d["ablation"].update(decoders="primary_primary", auxiliary_frame="base",
                                        auxiliary_translation="heatmap"),
         "ablation.auxiliary_translation", "decoders must be primary_auxiliary"),
        (lambda d: d["ablation"].update(auxiliary_frame="primary_mirrored", auxiliary_translation="heatmap"),
         "ablation.auxiliary_translation", "auxiliary_frame primary or base"),
        (lambda d: d.update(patch_size=5), "patch_size", "does not divide"),
        (lambda d: d.update(rotation_resolution_deg=7), "rotation_resolution_deg", "does not divide 360"),
        (lambda d: d.update(views=["top", "below"]), "views", "expected distinct names"),
        (lambda d: d["loss"].update(lamda_role=1.0), "loss", "unknown key(s): lamda_role"),
        (lambda d: d["text_encoder"].update(name="clip"), "text_encoder.name", "unknown text encoder"),
        (lambda d: d.pop("width"), "width", "required key is missing"),
        (lambda d: d.update(layers=3), "", "unknown key(s): layers"),
        (lambda d: d.update(image_size=2), "image_size", "must be >= 4, got 2"),
        (lambda d: d.update(width="wide"), "width", "expected an integer, got str 'wide'"),
        (lambda d: d["text_encoder"].update(layers=True), "text_encoder.layers", "expected an integer"),
        (lambda d: d["loss"].update(kappa="0.1"), "loss.kappa", "expected a finite number, got str '0.1'"),
        (lambda d: d["loss"].update(lambda_role=-0.5), "loss.lambda_role", "must be >= 0, got -0.5"),
        (lambda d: d["ablation"].update(role=1), "ablation.role", "expected one of"),
    ],
)
def test_a_bad_key_is_refused_by_name(yaml_variant, change, key, message):
    path = yaml_variant(model_config_file("tiny"), change)
    with pytest.raises(ConfigError) as error:
        load_model_config(path)
    assert error.value.key == key
    assert message in str(error.value) and str(path) in str(error.value)
