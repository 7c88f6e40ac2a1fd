"""Fixtures of the model tests; the helper functions are in model_support.py."""

import pytest

from pa_bicoop_ros.model.config import ModelConfig, load_model_config


@pytest.fixture(scope="session")
def tiny_config() -> ModelConfig:
    return load_model_config("tiny")
