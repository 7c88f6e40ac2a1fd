"""tools/fit_report.py: the open-loop fit of a checkpoint on its samples, and its probe of the role
against the instruction's arm word."""

from __future__ import annotations

import dataclasses
import importlib.util
from pathlib import Path

from pa_bicoop_ros.model.checkpoint import load_checkpoint
from pa_bicoop_ros.training.config import load_training_config
from pa_bicoop_ros.training.synthetic_samples import synthetic_samples
from pa_bicoop_ros.training.trainer import train

_TOOL = Path(__file__).resolve().parents[2] / "tools" / "fit_report.py"
_spec = importlib.util.spec_from_file_location("fit_report", _TOOL)
fit_report = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fit_report)


def test_the_arm_words_swap_and_nothing_else_changes():
    swap = fit_report.swap_arm_words
    assert swap("hand the bar from the left arm to the right arm") == "hand the bar from the right arm to the left arm"
    assert swap("Right arm holds, left arm picks") == "Right arm holds, right arm picks"  # the tokeniser lowercases
    assert swap("lift the bin and drop the cube into it") == "lift the bin and drop the cube into it"
    assert swap("the leftmost cube, then rightwards") == "the leftmost cube, then rightwards"


def test_the_report_probes_the_role_only_where_an_instruction_names_an_arm(cell, tmp_path):
    samples = synthetic_samples(cell, episodes=3, keyframes=2, points=512, seed=1)
    named = [dataclasses.replace(sample, task="named", instruction=sample.instruction + " with the left arm")
             for sample in samples[:4]]
    samples = named + samples[4:]
    config = load_training_config("tiny").changed(batch_size=2, iterations=1, checkpoint_interval=1,
                                                  schedule=dict(warmup_iterations=0), validation=dict(fraction=0.0))
    train(config, samples, cell, tmp_path / "run", show_progress=False)
    errors = fit_report.fit_errors(load_checkpoint(tmp_path / "run" / "checkpoints" / "last.pt"), samples)

    rows = fit_report.summarise(errors)
    assert {(row["task"], row["role"]) for row in rows} == {
        (task, role) for task in ("named", "synthetic") for role in ("primary", "auxiliary")}
    assert sum(row["samples"] for row in rows) == 2 * len(samples)  # each arm of each sample once
    arm_words = {row["keyframes"]: row for row in fit_report.summarise_arm_words(errors)}
    assert {row["task"] for row in arm_words.values()} == {"named"}
    assert arm_words["all"]["samples"] == 4 and arm_words["first"]["samples"] == 2  # two episodes named
    for row in arm_words.values():
        assert 0.0 <= row["xi_accuracy"] <= 1.0 and 0.0 <= row["xi_accuracy_word_swapped"] <= 1.0
    assert "arm word swapped" in fit_report.arm_word_markdown(list(arm_words.values()))
