"""Shared fixture of the training tests: small synthetic keyframe samples (the cell comes from test/conftest.py)."""

from __future__ import annotations

import pytest

from pa_bicoop_ros.training.synthetic_samples import synthetic_samples


@pytest.fixture(scope="session")
def samples(cell):
    """4 episodes of 2 keyframes, 512 points each."""
    return synthetic_samples(cell, episodes=4, keyframes=2, points=512, seed=1)
