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
