"""The training loop: it learns, it resumes exactly, it splits by episode, and it writes its run folder."""

from __future__ import annotations

import json
import shutil

import cv2
import numpy as np
import pytest

from pa_bicoop_ros.errors import InputError
from pa_bicoop_ros.model.checkpoint import load_checkpoint
from pa_bicoop_ros.training.config import load_training_config
from pa_bicoop_ros.training.data_order import BatchOrder, split_by_episode, training_pool
from pa_bicoop_ros.training.synthetic_samples import synthetic_samples
from pa_bicoop_ros.training.trainer import train

TIMING = ("samples_per_s",)  # differs from run to run


@pytest.fixture(scope="module")
def quick():
    """tiny, batch 2, 6 iterations, augmentation on, validation of 1 of 4 episodes every 3 iterations."""
    config = load_training_config("tiny")
    return config.changed(
        batch_size=2, iterations=6, log_interval=1, checkpoint_interval=3, schedule=dict(warmup_iterations=2),
        validation=dict(fraction=0.25, interval=3, batch_size=4),
    )


def read_log(run):
    return [json.loads(line) for line in (run / "log.jsonl").read_text().splitlines()]


def read_events(run) -> dict[str, list[tuple[int, float]]]:
    """The scalars TensorBoard shows for the run, read by TensorBoard's own reader: {tag: [(step, value)]}."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(str(run / "tensorboard"))
    events.Reload()
    return {tag: [(event.step, event.value) for event in events.Scalars(tag)] for tag in events.Tags()["scalars"]}


def log_as_scalars(log) -> dict[str, list[tuple[int, float]]]:
    """What read_events should give for `log`: every number of every entry, as float32."""
    scalars = {}
    for entry in log:
        for key, value in entry.items():
            if key not in ("kind", "iteration"):
                scalars.setdefault(f"{entry['kind']}/{key}", []).append((entry["iteration"], float(np.float32(value))))
    return scalars


def test_a_short_run_on_a_tiny_dataset_lowers_the_loss(cell, tmp_path):
    samples = synthetic_samples(cell, episodes=1, keyframes=2, points=512, seed=1)
    config = load_training_config("tiny")
    config = config.changed(
        batch_size=2, iterations=20, schedule=dict(warmup_iterations=3), validation=dict(fraction=0.0),
        augmentation=dict(enabled=False), optimizer=dict(lr=3e-3), checkpoint_interval=100,
    )
    result = train(config, samples, cell, tmp_path / "run", show_progress=False)
    assert len(result.losses) == 20
    assert sum(result.losses[-3:]) / 3 < 0.6 * sum(result.losses[:3]) / 3
    # No validation episodes: the log still says how well it fits its own samples, at the end.
    fits = [entry for entry in read_log(tmp_path / "run") if entry["kind"] == "fit"]
    assert fits and fits[-1]["iteration"] == 20 and fits[-1]["fit_samples"] >= 1
    assert fits[-1]["fit_primary_translation_cm"] > 0 and result.validation is None


def test_a_resumed_run_continues_exactly_where_it_stopped(cell, samples, quick, tmp_path):
    whole = train(quick, samples, cell, tmp_path / "whole", show_progress=False)
    first = train(quick, samples, cell, tmp_path / "split", stop_after=3, show_progress=False)
    last = tmp_path / "split" / "checkpoints" / "last.pt"
    assert load_checkpoint(last).training["iteration"] == 3
    shutil.copy(last, tmp_path / "at_3.pt")
    rest = train(quick, samples, cell, tmp_path / "split", resume=True, show_progress=False)
    assert len(first.losses) == 3 and len(rest.losses) == 3
    assert first.losses + rest.losses == whole.losses  # bit for bit
    assert rest.validation == whole.validation
    strip = lambda log: [{k: v for k, v in e.items() if k not in TIMING} for e in log]  # noqa: E731
    assert strip(read_log(tmp_path / "split")) == strip(read_log(tmp_path / "whole"))
    assert rest.iteration == 6 and rest.best_validation_loss == whole.best_validation_loss
    # As after a crash: the run went on past its last checkpoint (iterations 4-6 logged), and resumes
    # from it. The log and TensorBoard both drop what came after it; the run ends as the whole one.
    shutil.copy(tmp_path / "at_3.pt", last)
    again = train(quick, samples, cell, tmp_path / "split", resume=True, show_progress=False)
    assert again.losses == rest.losses
    assert strip(read_log(tmp_path / "split")) == strip(read_log(tmp_path / "whole"))
    events = {tag: values for tag, values in read_events(tmp_path / "split").items() if not tag.endswith(TIMING)}
    assert events == {tag: values for tag,
                      values in read_events(tmp_path / "whole").items() if not tag.endswith(TIMING)}


def test_the_run_folder_holds_the_log_curves_and_checkpoints(cell, samples, quick, tmp_path):
    run = tmp_path / "run"
    result = train(quick, samples, cell, run, show_progress=False)
    log = read_log(run)
    assert [e["iteration"] for e in log if e["kind"] == "train"] == [1, 2, 3, 4, 5, 6]
    validations = [e for e in log if e["kind"] == "validation"]
    assert [e["iteration"] for e in validations] == [3, 6]
    for entry in validations:
        assert entry["samples"] == 2  # the held-out episode's keyframes
        assert 0 <= entry["xi_accuracy"] <= 1 and 0 <= entry["gripper_accuracy"] <= 1
        assert 0 <= entry["rotation_error_deg"] <= 180 and entry["translation_error_cm"] > 0
        for prefix in ("", "fit_"):  # the held-out episode, and as many training samples
            for role in ("primary", "auxiliary"):
                assert entry[f"{prefix}{role}_translation_cm"] > 0
                assert 0 <= entry[f"{prefix}{role}_rotation_deg"] <= 180
                assert 0 <= entry[f"{prefix}{role}_gripper_accuracy"] <= 1
        assert entry["fit_samples"] == 2
    assert result.best_validation_loss == min(e["loss"] for e in validations)
    image = cv2.imread(str(run / "curves.png"))
    # Two panels: the losses, and the errors per role; each has drawn lines in its role's colour.
    assert image.shape == (840, 960, 3) and (image[:420] != 255).any()
    assert (np.abs(image[420:].astype(int) - (40, 150, 40)).sum(-1) < 30).any()
    # TensorBoard reads the same numbers from RUN/tensorboard.
    assert read_events(run) == log_as_scalars(log)
    last = load_checkpoint(run / "checkpoints" / "last.pt", expected_cell=cell)
    assert last.training["iteration"] == 6
    # inference_node checks instructions against these
    assert last.trained_instructions == tuple(sorted({sample.instruction for sample in samples}))
    assert load_checkpoint(run / "checkpoints" / "best.pt").training is None
    run_file = json.loads((run / "run.json").read_text())
    assert run_file["samples"] == {"train": 6, "validation": 2, "epoch": 6}
    with pytest.raises(InputError, match="new or empty"):
        train(quick, samples, cell, run, show_progress=False)


def test_a_resume_with_another_recipe_is_refused(cell, samples, quick, tmp_path):
    train(quick, samples, cell, tmp_path / "run", stop_after=1, show_progress=False)
    changed = quick.changed(batch_size=3)
    with pytest.raises(InputError, match="batch_size"):
        train(changed, samples, cell, tmp_path / "run", resume=True, show_progress=False)
    with pytest.raises(InputError, match="nothing to resume"):
        train(quick, samples, cell, tmp_path / "empty", resume=True, show_progress=False)


def test_the_split_keeps_each_episode_on_one_side_and_is_seeded():
    episodes = [f"e{i // 3}" for i in range(30)]  # 10 episodes of 3 keyframes
    split = split_by_episode(episodes, 0.2, seed=4)
    assert len(split.validation_episodes) == 2
    held = {episodes[i] for i in split.validation}
    assert held == set(split.validation_episodes)
    assert not held & {episodes[i] for i in split.train}
    assert sorted(split.train + split.validation) == list(range(30))
    assert split_by_episode(episodes, 0.2, seed=4) == split
    assert split_by_episode(episodes, 0.2, seed=5).validation_episodes != split.validation_episodes
    with pytest.raises(InputError, match="at least 2 episodes"):
        split_by_episode(["only"] * 4, 0.2, seed=0)


def test_with_tasks_every_task_holds_out_episodes_of_its_own():
    # 8 episodes of lift, 3 of push, 1 of hand: 10 % of each, at least one where a task has two.
    counts = {"lift": 8, "push": 3, "hand": 1}
    episodes = [f"{task}/{number}" for task, count in counts.items() for number in range(count) for _ in range(2)]
    tasks = [episode.split("/")[0] for episode in episodes]
    split = split_by_episode(episodes, 0.1, seed=0, tasks=tasks)
    held = [episode.split("/")[0] for episode in split.validation_episodes]
    assert sorted(held) == ["lift", "push"]  # hand's only episode trains
    assert split_by_episode(episodes, 0.1, seed=0, tasks=tasks) == split


def test_the_pool_repeats_only_the_first_keyframes_of_the_training_episodes():
    keyframe_index = [0, 1, 2, 0, 1, 0, 1]  # three episodes; sample 5 (an episode start) is held out
    train = (0, 1, 2, 3, 4, 6)
    assert training_pool(train, keyframe_index, 1) == train
    assert training_pool(train, keyframe_index, 3) == (0, 0, 0, 1, 2, 3, 3, 3, 4, 6)


def test_a_run_draws_its_batches_from_the_pool_with_first_keyframes_repeated(cell, samples, quick, tmp_path):
    repeated = quick.changed(first_keyframe_repeats=3, iterations=3, checkpoint_interval=3)
    train(repeated, samples, cell, tmp_path / "run", show_progress=False)
    run_file = json.loads((tmp_path / "run" / "run.json").read_text())
    assert run_file["samples"] == {"train": 6, "validation": 2, "epoch": 12}  # 3 training episodes, 2 more copies each
    assert run_file["recipe"]["first_keyframe_repeats"] == 3


def test_ranks_read_disjoint_shards_of_every_epoch():
    orders = [BatchOrder(count=10, batch_size=5, seed=2, rank=rank, world_size=2) for rank in range(2)]
    epoch = [orders[rank].batch(0) for rank in range(2)]
    assert sorted(epoch[0] + epoch[1]) == list(range(10))
    single = BatchOrder(count=10, batch_size=4, seed=2)
    stream = single.batch(0) + single.batch(1) + single.batch(2)  # crosses into the second epoch
    assert sorted(stream[:10]) == list(range(10)) and stream[10:] == single.batch(2)[2:]


def test_dataloader_workers_build_the_same_batches(cell, samples, quick, tmp_path):
    short = quick.changed(iterations=3, validation=dict(fraction=0.0))
    in_process = train(short, samples, cell, tmp_path / "zero", show_progress=False)
    with_workers = train(short.changed(num_workers=2), samples, cell, tmp_path / "two", show_progress=False)
    assert with_workers.losses == in_process.losses
