"""A folder of recorded episodes as a user curates it: list them, delete some, mark failures, merge another.

Episodes are named by their number (episode_0003 is 3). Every edit is validated whole before
anything changes: an index that is not there, one asked to be deleted and marked at once, a merge
from a folder recorded differently (data/session_profile.py) or holding unfinished bags refuses
the edit with nothing changed. Deleting leaves the other numbers as they are (a dataset built
before names its episodes by them); merged episodes are numbered after the highest one present.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from pa_bicoop_ros.data.bag_recovery import unfinished_bags
from pa_bicoop_ros.data.episodes import EpisodeMetadata, episode_number, list_episodes, metadata_path, next_episode_path
from pa_bicoop_ros.data.roles import roles_override_path
from pa_bicoop_ros.data.session_profile import PROFILE_FILE, SessionProfile
from pa_bicoop_ros.errors import InputError

BAG_METADATA = "metadata.yaml"


class EpisodeEditError(InputError):
    """An edit that cannot be carried out as asked; nothing was changed."""


@dataclass
class EpisodeSummary:
    number: int
    bag: Path
    metadata: EpisodeMetadata
    duration_s: float
    message_counts: dict[str, int]
    keyframes: int | None = None  # None: not discovered (see keyframe_error)
    keyframe_error: str = ""


def episode_summary(bag: Path) -> EpisodeSummary:
    """What the sidecar and the bag's own metadata say (no message is read)."""
    sidecar = metadata_path(bag)
    metadata = EpisodeMetadata.read(sidecar) if sidecar.exists() else EpisodeMetadata()
    info = _bag_information(bag)
    counts = {entry["topic_metadata"]["name"]: int(entry["message_count"])
              for entry in info.get("topics_with_message_count", [])}
    duration_s = int(info.get("duration", {}).get("nanoseconds", 0)) / 1e9
    return EpisodeSummary(episode_number(bag.name), bag, metadata, duration_s, counts)


def _bag_information(bag: Path) -> dict:
    path = bag / BAG_METADATA
    if not path.exists():
        return {}  # unfinished: `pa-bicoop bag recover` writes it
    return yaml.safe_load(path.read_text()).get("rosbag2_bagfile_information", {})


@dataclass
class EpisodeEdit:
    delete: list[int] = field(default_factory=list)
    mark_failure: list[int] = field(default_factory=list)
    merge: Path | None = None


def parse_indices(text: str) -> list[int]:
    """"3,7" -> [3, 7]; anything else than comma-separated whole numbers is an EpisodeEditError."""
    try:
        indices = [int(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise EpisodeEditError(f"episode indices must be comma-separated numbers such as 3,7, got {text!r}") from None
    if not indices or any(index < 0 for index in indices):
        raise EpisodeEditError(f"episode indices must be comma-separated numbers such as 3,7, got {text!r}")
    return indices


def edit_episodes(directory: Path, edit: EpisodeEdit) -> list[str]:
    """Carry out `edit` on `directory`; one line per change. Validated first, whole."""
    directory = Path(directory)
    if not directory.is_dir():
        raise EpisodeEditError(f"{directory} is not a folder of episodes")
    bags = {episode_number(bag.name): bag for bag in list_episodes(directory)}
    missing = sorted({index for index in edit.delete + edit.mark_failure if index not in bags})
    if missing:
        raise EpisodeEditError(f"{directory} has no episode {', '.join(map(str, missing))} "
                               f"(it has {', '.join(map(str, bags)) or 'none'}); nothing changed")
    both = sorted(set(edit.delete) & set(edit.mark_failure))
    if both:
        raise EpisodeEditError(f"episode {', '.join(map(str, both))} both deleted and marked as a failure; "
                               "nothing changed")
    incoming = _episodes_to_merge(directory, edit.merge) if edit.merge is not None else []

    done = []
    for index in sorted(set(edit.mark_failure)):
        _mark_failure(bags[index])
        done.append(f"{bags[index].name}: marked as a failure")
    for index in sorted(set(edit.delete)):
        for path in _episode_files(bags[index]):
            shutil.rmtree(path) if path.is_dir() else path.unlink()
        done.append(f"{bags[index].name}: deleted")
    for bag in incoming:
        target = next_episode_path(directory)
        _copy_episode(bag, target)
        done.append(f"{target.name}: merged from {bag}")
    return done


def _episodes_to_merge(directory: Path, other: Path) -> list[Path]:
    other = Path(other)
    if not other.is_dir() or not list_episodes(other):
        raise EpisodeEditError(f"--merge {other}: not a folder of episodes; nothing changed")
    if other.resolve() == directory.resolve():
        raise EpisodeEditError(f"--merge {other}: that is the folder being edited; nothing changed")
    unfinished = unfinished_bags(other)
    if unfinished:
        raise EpisodeEditError(f"--merge {other}: unfinished episode(s) {', '.join(b.name for b in unfinished)}: "
                               f"`pa-bicoop bag recover {other}` first; nothing changed")
    ours, theirs = directory / PROFILE_FILE, other / PROFILE_FILE
    if ours.exists() and theirs.exists():
        differences = SessionProfile.read(other).differences(SessionProfile.read(directory))
        if differences:
            raise EpisodeEditError(f"--merge {other}: recorded differently ({'; '.join(differences)}); nothing changed")
    elif ours.exists() != theirs.exists():
        recorded = directory if ours.exists() else other
        raise EpisodeEditError(f"--merge {other}: only {recorded} says what it was recorded with ({PROFILE_FILE}), "
                               "so the two cannot be checked to match; nothing changed")
    return list_episodes(other)


def _episode_files(bag: Path) -> list[Path]:
    """The bag folder and what lies beside it: its metadata sidecar and roles override."""
    return [path for path in (bag, metadata_path(bag), roles_override_path(bag)) if path.exists()]


def _mark_failure(bag: Path) -> None:
    sidecar = metadata_path(bag)
    metadata = EpisodeMetadata.read(sidecar) if sidecar.exists() else EpisodeMetadata()
    metadata.success = False
    metadata.write(sidecar)
    # The bag's own copy (custom_data in metadata.yaml) says the same, for a bag copied alone.
    path = bag / BAG_METADATA
    if path.exists():
        content = yaml.safe_load(path.read_text())
        content["rosbag2_bagfile_information"].setdefault("custom_data", {})["success"] = "false"
        _replace_text(path, yaml.safe_dump(content, sort_keys=False))


def _copy_episode(bag: Path, target: Path) -> None:
    """Copy an episode under a new number: its folder, storage files renamed after it, and its sidecars."""
    shutil.copytree(bag, target)
    renames = {}
    for path in target.iterdir():
        if path.name.startswith(bag.name) and path.name != BAG_METADATA:
            new_name = target.name + path.name[len(bag.name):]
            path.rename(target / new_name)
            renames[path.name] = new_name
    metadata_file = target / BAG_METADATA
    if metadata_file.exists():
        content = yaml.safe_load(metadata_file.read_text())
        info = content["rosbag2_bagfile_information"]
        info["relative_file_paths"] = [renames.get(name, name) for name in info.get("relative_file_paths", [])]
        for entry in info.get("files", []):
            entry["path"] = renames.get(entry["path"], entry["path"])
        _replace_text(metadata_file, yaml.safe_dump(content, sort_keys=False))
    for source, destination in ((metadata_path(bag), metadata_path(target)),
                                (roles_override_path(bag), roles_override_path(target))):
        if source.exists():
            shutil.copy2(source, destination)


def _replace_text(path: Path, text: str) -> None:
    temporary = path.with_name(path.name + ".tmp")
    temporary.write_text(text)
    temporary.replace(path)
