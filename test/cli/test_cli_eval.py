"""`pa-bicoop eval` end to end on a tiny untrained checkpoint: the JSON line, and seed overlap refused."""

import json

import cv2

from pa_bicoop_ros.cli.main import main
from pa_bicoop_ros.model.checkpoint import SceneSpec, save_checkpoint
from pa_bicoop_ros.model.config import load_model_config
from pa_bicoop_ros.policy import Policy


def make_checkpoint(cell, path, trained_seeds):
    policy = Policy.untrained(load_model_config("tiny"), cell)
    save_checkpoint(path, policy.network, SceneSpec.from_cell(cell), provenance={"episode_seeds": trained_seeds})


def test_eval_prints_one_json_object_last(cell, tmp_path, capsys):
    checkpoint = tmp_path / "tiny.pt"
    make_checkpoint(cell, checkpoint, {"push_box": [0, 1]})
    strips = tmp_path / "failures"
    code = main(["eval", "--checkpoint", str(checkpoint), "--tasks", "push_box", "--episodes", "1",
                 "--seed-base", "500", "--camera-width", "160", "--camera-height", "90", "--json",
                 "--failure-strips", str(strips)])
    assert code == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    task = summary["tasks"]["push_box"]
    assert task["episodes"] == 1 and task["seeds"] == [500]
    assert 0.0 <= task["success_rate"] <= 1.0 and summary["average_success"] == task["success_rate"]
    assert task["ci95"][0] <= task["success_rate"] <= task["ci95"][1]
    # An untrained policy fails: its strip shows the camera at each keyframe and at the end.
    assert task["success_rate"] == 0.0
    strip = cv2.imread(str(strips / "push_box_500.png"))
    assert strip.shape[0] == 90 and strip.shape[1] % 160 == 0 and strip.shape[1] >= 160


def test_eval_refuses_training_seeds(cell, tmp_path, capsys):
    checkpoint = tmp_path / "tiny.pt"
    make_checkpoint(cell, checkpoint, {"push_box": [3, 4, 5]})
    code = main(["eval", "--checkpoint", str(checkpoint), "--tasks", "push_box", "--episodes", "2", "--seed-base", "4"])
    assert code == 2
    assert "were training seeds" in capsys.readouterr().err


def test_eval_runs_the_expert_and_names_it_in_the_json(capsys):
    code = main(["eval", "--policy", "expert", "--noise-cm", "0.5", "--noise-deg", "2", "--tasks", "lift_tray",
                 "--episodes", "1", "--seed-base", "500", "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["policy"] == {"kind": "expert", "noise_cm": 0.5, "noise_deg": 2.0}
    assert summary["projection"] is True
    assert summary["tasks"]["lift_tray"]["success_rate"] == 1.0


def test_eval_replays_the_mean_keyframes_of_the_training_seeds_blind(capsys):
    code = main(["eval", "--policy", "mean-keyframes", "--train-seeds", "0-1", "--tasks", "push_box", "--episodes", "1",
                 "--seed-base", "500", "--no-projection", "--json"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert summary["policy"] == {"kind": "mean-keyframes", "train_seeds": [0, 1]} and summary["projection"] is False
    assert summary["tasks"]["push_box"]["episodes"] == 1


def test_eval_needs_what_each_policy_runs_on(capsys):
    assert main(["eval", "--tasks", "push_box"]) == 2
    assert "needs --checkpoint" in capsys.readouterr().err
    assert main(["eval", "--policy", "mean-keyframes", "--tasks", "push_box"]) == 2
    assert "needs --train-seeds" in capsys.readouterr().err
    # The mean of the evaluation seeds themselves would not be blind.
    code = main(["eval", "--policy", "mean-keyframes", "--train-seeds", "3-5", "--tasks", "push_box", "--episodes", "2",
                 "--seed-base", "4"])
    assert code == 2 and "were training seeds" in capsys.readouterr().err


def open_loop_summary(capsys, *policy_arguments: str) -> dict:
    code = main(["eval", "--open-loop", *policy_arguments, "--tasks", "push_box", "--episodes", "1",
                 "--seed-base", "500", "--json"])
    assert code == 0
    return json.loads(capsys.readouterr().out.strip().splitlines()[-1])


def test_open_loop_scores_the_expert_against_itself_as_exact(capsys):
    summary = open_loop_summary(capsys, "--policy", "expert")
    assert summary["open_loop"] is True
    groups = summary["tasks"]["push_box"]["open_loop"]
    assert set(groups) == {"all", "first_keyframe", "later_keyframes"}
    assert groups["first_keyframe"]["samples"] == 1
    assert groups["all"]["samples"] == groups["first_keyframe"]["samples"] + groups["later_keyframes"]["samples"]
    for role in ("primary", "auxiliary"):
        assert groups["all"][f"{role}_translation_cm"] < 1e-6
        assert groups["all"][f"{role}_rotation_deg"] < 1e-3
        assert groups["all"][f"{role}_gripper_accuracy"] == 1.0
    # The role scored is the dataset's label of the expert's motion, not the one its plan names: the
    # plan names the left arm, but both arms push alike, a tie a demonstration labels right (data/roles.py).
    assert summary["tasks"]["push_box"]["roles"] == ["LLL"]
    assert groups["all"]["xi_accuracy"] == 0.0


def test_open_loop_measures_the_noise_and_the_blind_replay(capsys):
    noisy = open_loop_summary(capsys, "--policy", "expert", "--noise-cm", "2", "--noise-deg", "5")
    figures = noisy["tasks"]["push_box"]["open_loop"]["all"]
    # The noise is scaled to a 2 cm / 5 deg median per arm; a few keyframes give a rough median.
    assert 0.5 < figures["primary_translation_cm"] < 5.0 and 1.0 < figures["primary_rotation_deg"] < 12.0
    blind = open_loop_summary(capsys, "--policy", "mean-keyframes", "--train-seeds", "0-1")
    assert blind["tasks"]["push_box"]["open_loop"]["all"]["primary_translation_cm"] > 0.5
