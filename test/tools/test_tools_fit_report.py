"""tools/fit_report.py on the replay fixtures: the checkpoint fitted to them reproduces the
role-switching handover open loop (the chain replay in test/nodes plays the lift_tray bag), and the
role is probed against the instruction's arm word only where an instruction names an arm."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from pa_bicoop_ros.data.dataset import build_dataset, load_dataset
from pa_bicoop_ros.model.checkpoint import load_checkpoint

ROOT = Path(__file__).resolve().parents[2]
REPLAY = ROOT / "test" / "data" / "replay"
_spec = importlib.util.spec_from_file_location("fit_report", ROOT / "tools" / "fit_report.py")
fit_report = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(fit_report)


@pytest.fixture(scope="module")
def fixtures(cell, tmp_path_factory):
    """(the fixtures' samples, fit_report's errors of the fitted checkpoint on them)."""
    out = tmp_path_factory.mktemp("fit") / "dataset"
    build_dataset([REPLAY / "handover_item" / "episode_0000", REPLAY / "lift_tray" / "episode_0000"], out, cell,
                  progress=lambda line: None)
    samples = load_dataset(out)
    return samples, fit_report.fit_errors(load_checkpoint(REPLAY / "fitted.pt", expected_cell=cell), samples)


def test_the_arm_words_swap_and_nothing_else_changes():
    swap = fit_report.swap_arm_words
    assert swap("hand the bar from the left arm to the right arm") == "hand the bar from the right arm to the left arm"
    assert swap("right arm holds, left arm picks") == "left arm holds, right arm picks"
    assert swap("lift the bin and drop the cube into it") == "lift the bin and drop the cube into it"
    assert swap("the leftmost cube, then rightwards") == "the leftmost cube, then rightwards"


def test_the_fitted_checkpoint_reproduces_the_role_switching_handover(fixtures):
    samples, errors = fixtures
    handover = [sample for sample in samples if sample.task == "handover_item"]
    assert {sample.primary for sample in handover} == {0, 1}  # the demonstration switches roles
    rows = {(row["task"], row["role"]): row for row in fit_report.summarise(errors)}
    assert set(rows) == {(task, role) for task in ("handover_item", "lift_tray") for role in ("primary", "auxiliary")}
    assert sum(row["samples"] for row in rows.values()) == 2 * len(samples)  # each arm of each sample once
    for role in ("primary", "auxiliary"):
        row = rows[("handover_item", role)]
        # As the chain replay holds it: 64 px views of the workspace, about 1 cm a pixel.
        assert row["translation_cm_median"] < 2.0, row
        assert row["gripper_accuracy"] >= 0.8 and row["xi_accuracy"] >= 0.8, row


def test_the_role_is_probed_against_the_arm_word_only_where_one_is_named(fixtures):
    samples, errors = fixtures
    assert "left arm" in samples[0].instruction or "right arm" in samples[0].instruction  # the handover names both
    named = [sample for sample in samples if fit_report.swap_arm_words(sample.instruction) != sample.instruction]
    probes = {(row["task"], row["keyframes"]): row for row in fit_report.summarise_arm_words(errors)}
    assert set(probes) == {("handover_item", "all"), ("handover_item", "first")}  # lift_tray's names no arm
    assert probes[("handover_item", "all")]["samples"] == len(named)
    assert probes[("handover_item", "first")]["samples"] == 1
    # Unswapped, the probe scores the very roles the fit rows score: the fitted handover's.
    assert probes[("handover_item", "all")]["xi_accuracy"] >= 0.8
    assert "arm word swapped" in fit_report.arm_word_markdown(list(probes.values()))
