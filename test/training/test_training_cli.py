"""`pa-bicoop train` end to end on a dataset built from two synthetic bags, and its config errors."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from pa_bicoop_ros.cell import load_cell
from pa_bicoop_ros.cli.main import main
from pa_bicoop_ros.data.dataset import DatasetSettings, build_dataset, load_dataset
from pa_bicoop_ros.data.episodes import EpisodeMetadata
from pa_bicoop_ros.data.synthetic_episode import segment_trajectory, write_synthetic_episode
from pa_bicoop_ros.errors import InputError
from pa_bicoop_ros.model.checkpoint import load_checkpoint
from pa_bicoop_ros.training.config import load_training_config
from pa_bicoop_ros.training.trainer import provenance_with, train

SHIPPED = load_training_config("tiny")


def reach_and_grasp(first: int) -> np.ndarray:
    """One arm (joint columns from `first`) reaches, stops and closes its gripper."""
    home = np.zeros(12)
    reach = home.copy()
    reach[[first, first + 1]] = 0.5, 0.4
    grasp = reach.copy()
    grasp[first + 5] = 1.2
    return segment_trajectory(home, [(reach, 8), (reach, 6), (grasp, 6), (grasp, 6)])


@pytest.fixture(scope="module")
def dataset(tmp_path_factory, cell):
    bags = tmp_path_factory.mktemp("bags")
    for first, instruction in ((0, "lift it"), (6, "pass it")):
        write_synthetic_episode(bags, cell, reach_and_grasp(first), EpisodeMetadata(task="t", instruction=instruction))
    out = tmp_path_factory.mktemp("data") / "dataset"
    build_dataset([bags], out, cell, DatasetSettings(max_points=512), progress=lambda line: None)
    return out


def write_config(folder, **changes) -> str:
    data = yaml.safe_load(open(SHIPPED.source))
    data.update(batch_size=2, iterations=4, log_interval=1, checkpoint_interval=2, validation={
        "fraction": 0.5, "interval": 2, "batch_size": 4})
    data["schedule"]["warmup_iterations"] = 1
    data.update(changes)
    path = folder / "train.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


def test_train_then_resume_from_the_command_line(dataset, tmp_path, capsys):
    config = write_config(tmp_path)
    run = tmp_path / "run"
    common = ["train", "--config", config, "--data", str(dataset), "--out", str(run)]
    assert main(common + ["--stop-after", "2"]) == 0
    assert "iteration  2/4" in capsys.readouterr().out
    assert main(common + ["--resume", "--no-progress"]) == 0
    out = capsys.readouterr()
    assert "iteration  4/4" in out.out and "validation loss" in out.out
    log = [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]
    assert [e["iteration"] for e in log if e["kind"] == "train"] == [1, 2, 3, 4]
    assert {"checkpoints", "curves.png", "log.jsonl", "run.json"} <= {p.name for p in run.iterdir()}
    assert json.loads((run / "run.json").read_text())["samples"]["validation"] > 0


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"batch_size": 0}, "batch_size: must be >= 1"),
        ({"model": "huge"}, "model: expected one of tiny, cpu, paper"),
        ({"learning_rate": 1.0}, "unknown key.*learning_rate"),
        ({"augmentation": {"enabled": True, "translation_m": [0.1, 0.1], "yaw_deg": 5, "tries": 3}}, "translation_m"),
        ({"loss": {"lambda_role": -1}}, "loss.lambda_role"),
    ],
)
def test_a_bad_training_config_names_file_and_key(dataset, tmp_path, capsys, changes, message):
    config = write_config(tmp_path, **changes)
    assert main(["train", "--config", config, "--data", str(dataset), "--out", str(tmp_path / "run")]) == 2
    error = capsys.readouterr().err
    assert "train.yaml" in error
    assert re.search(message, error), error


def test_loss_weight_overrides_reach_the_model_config(tmp_path):
    config = load_training_config(write_config(tmp_path, loss={"lambda_role": 0.25}))
    assert config.model.loss.lambda_role == 0.25
    assert config.model.loss.lambda_auxiliary == SHIPPED.model.loss.lambda_auxiliary
    assert config.recipe()["model"]["loss"]["lambda_role"] == 0.25


def test_an_ablation_run_changes_the_switch_and_nothing_else(dataset, tmp_path, capsys):
    config = write_config(tmp_path)
    run = tmp_path / "run"
    arguments = ["train", "--config", config, "--data", str(dataset), "--out", str(run), "--no-progress"]
    assert main(arguments + ["--ablation", "decoders=primary_primary", "--ablation", "auxiliary_frame=base",
                             "--iterations", "1"]) == 0
    recipe = json.loads((run / "run.json").read_text())["recipe"]
    assert recipe["model"]["ablation"] == {"decoders": "primary_primary", "auxiliary_frame": "base",
                                                  "role": "learned", "primary_token": "argmax",
                                                  "auxiliary_translation": "points"}
    full = load_training_config(config).recipe()
    full["model"].pop("ablation")
    recipe["model"].pop("ablation")
    assert (recipe.pop("iterations"), full.pop("iterations")) == (1, 4)
    assert recipe == full
    assert load_checkpoint(run / "checkpoints" / "last.pt", load_cell()).config.ablation.decoders == "primary_primary"
    capsys.readouterr()
    # A switch the model would misread is refused like a bad YAML value, naming it.
    assert main(arguments[:-3] + ["--out", str(tmp_path / "bad"), "--ablation", "decoders=primary_primary"]) == 2
    assert "primary_primary decoders predict in C_bc" in capsys.readouterr().err
    assert main(arguments[:-3] + ["--out", str(tmp_path / "bad"), "--ablation", "role"]) == 2
    assert "--ablation expects KEY=VALUE" in capsys.readouterr().err
    # So is an iteration count the config refuses, naming the key.
    assert main(arguments[:-3] + ["--out", str(tmp_path / "bad"), "--iterations", "0"]) == 2
    assert "train.yaml for --iterations 0: iterations: must be >= 1, got 0" in capsys.readouterr().err


def test_init_fine_tunes_from_a_checkpoints_weights_and_refuses_another_model(dataset, tmp_path, capsys):
    arguments = ["train", "--data", str(dataset), "--no-progress"]
    first = tmp_path / "first"
    assert main(arguments + ["--config", write_config(tmp_path, iterations=1), "--out", str(first)]) == 0
    start = first / "checkpoints" / "last.pt"
    # An lr so small that one step leaves the weights where --init put them (LAMB moves each tensor
    # by at most lr x max_trust_norm). A fresh start has the same seed, so it lies `first`'s one step
    # away from them: up to 1.2e-3.
    tiny_steps = tmp_path / "tiny_steps"
    tiny_steps.mkdir()
    config = write_config(tiny_steps, iterations=1, optimizer={**SHIPPED.optimizer.model_dump(), "lr": 1e-12})
    tuned = tmp_path / "tuned"
    assert main(arguments + ["--config", config, "--out", str(tuned), "--init", str(start)]) == 0
    started, finished = (load_checkpoint(run / "checkpoints" / "last.pt").network.state_dict()
                         for run in (first, tuned))
    assert all(torch.allclose(started[name], finished[name], atol=1e-9) for name in started)
    fresh = tmp_path / "fresh"
    assert main(arguments + ["--config", config, "--out", str(fresh)]) == 0
    untuned = load_checkpoint(fresh / "checkpoints" / "last.pt").network.state_dict()
    assert not all(torch.allclose(started[name], untuned[name], atol=1e-6) for name in started)
    assert json.loads((tuned / "run.json").read_text())["init"] == str(start)
    assert load_checkpoint(tuned / "checkpoints" / "last.pt").provenance["initialised_from"]["file"] == str(start)
    capsys.readouterr()
    # Another model (an ablation switch changed) is refused, naming what differs; so is --resume with it.
    assert main(arguments + ["--config", config, "--out", str(tmp_path / "other"), "--init", str(start),
                             "--ablation", "role=fixed_left"]) == 2
    assert "model config differs from the run's in ablation" in capsys.readouterr().err
    assert main(arguments + ["--config", config, "--out", str(tuned), "--init", str(start), "--resume"]) == 2
    assert "--resume continues RUN from its own" in capsys.readouterr().err


def test_a_fine_tuned_runs_provenance_holds_every_seed_its_network_has_seen():
    run = {"data": "mine", "episode_seeds": {"lift_tray": [5, 7]}, "instructions": ["lift it"]}
    start = {"data": "shipped", "episode_seeds": {"lift_tray": [1, 5], "push_box": [2]}, "instructions": ["push"]}
    merged = provenance_with(run, start, Path("start.pt"))
    assert merged["episode_seeds"] == {"lift_tray": [1, 5, 7], "push_box": [2]}
    assert merged["instructions"] == ["lift it", "push"]
    assert merged["data"] == "mine"
    assert merged["initialised_from"] == {"file": "start.pt", "data": "shipped"}


def test_torchrun_runs_two_gloo_processes_as_one_ddp_run(dataset, tmp_path):
    config = write_config(tmp_path, iterations=2)
    run = tmp_path / "run"
    command = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2", "-m", "pa_bicoop_ros.cli.main",
               "train", "--config", config, "--data", str(dataset), "--out", str(run), "--no-progress"]
    # The environment is passed on unchanged (the ROS wheels' LD_LIBRARY_PATH, see docs/stack.md).
    finished = subprocess.run(command, capture_output=True, text=True, timeout=240)
    assert finished.returncode == 0, finished.stderr[-2000:]
    assert finished.stdout.count("iteration  2/2") == 1  # rank 0 alone reports
    assert json.loads((run / "run.json").read_text())["world_size"] == 2
    assert load_checkpoint(run / "checkpoints" / "last.pt").training["world_size"] == 2
    with pytest.raises(InputError, match="2 process"):
        train(load_training_config(config), load_dataset(dataset), load_cell(), run, resume=True, show_progress=False)
