"""What a folder of session episodes was recorded with, so a resumed session never mixes recordings.

    DIR/session.yaml   topics (name:type), each camera's size and frame rate, the recorder's
                       maximum rates and depth storage, the cell file (its path and SHA-256)

Written by the first session in a folder; a later session measures its own profile before its
first episode and refuses to record when anything differs, naming what (a dataset built from the
folder assumes one camera geometry and one set of topics). Camera rates are the cameras' own, from
the camera_info stamps, and match within `RATE_TOLERANCE`: a loaded machine receives late, a
camera does not run slower.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass, field
from pathlib import Path

import yaml
from pydantic import ConfigDict

from pa_bicoop_ros.configuration import load_config
from pa_bicoop_ros.errors import InputError

PROFILE_FILE = "session.yaml"
RATE_TOLERANCE = 0.2  # relative


@dataclass(frozen=True)
class CameraProfile:
    __pydantic_config__ = ConfigDict(extra="forbid")

    width: int
    height: int
    rate_hz: float

    def size(self) -> str:
        return f"{self.width}x{self.height}"


@dataclass
class SessionProfile:
    __pydantic_config__ = ConfigDict(extra="forbid")

    topics: list[str]  # name:pkg/msg/Type, sorted
    cameras: dict[str, CameraProfile]
    cell_file: str
    cell_sha256: str
    max_rates: list[str] = field(default_factory=list)  # the recorder's TOPIC:HZ entries, sorted
    depth_millimetres: bool = False

    def differences(self, before: "SessionProfile") -> list[str]:
        """What differs from `before` (the folder's), one phrase each; empty when the two match."""
        found = []
        if self.topics != before.topics:
            added = sorted(set(self.topics) - set(before.topics))
            removed = sorted(set(before.topics) - set(self.topics))
            found.append(f"topics: {', '.join(added) or 'none'} added, {', '.join(removed) or 'none'} missing")
        for name in sorted(set(self.cameras) | set(before.cameras)):
            now, then = self.cameras.get(name), before.cameras.get(name)
            if now is None or then is None:
                found.append(f"camera {name}: {'missing now' if now is None else 'not in the folder'}")
                continue
            if now.size() != then.size():
                found.append(f"camera {name} size: {then.size()} before, {now.size()} now")
            if abs(now.rate_hz - then.rate_hz) > RATE_TOLERANCE * then.rate_hz:
                found.append(f"camera {name} rate: {then.rate_hz:.1f} Hz before, {now.rate_hz:.1f} Hz now")
        if self.max_rates != before.max_rates:
            found.append(f"maximum rates: {before.max_rates or 'none'} before, {self.max_rates or 'none'} now")
        if self.depth_millimetres != before.depth_millimetres:
            found.append(
                f"depth stored as millimetres: {before.depth_millimetres} before, {self.depth_millimetres} now")
        if self.cell_sha256 != before.cell_sha256:
            found.append(f"cell file: {before.cell_file} before, {self.cell_file} now (contents differ)")
        return found

    def write(self, directory: Path) -> None:
        data = asdict(self)
        (directory / PROFILE_FILE).write_text(yaml.safe_dump(data, sort_keys=False))

    @classmethod
    def read(cls, directory: Path) -> "SessionProfile":
        return load_config(cls, directory / PROFILE_FILE)


def file_sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def check_folder(directory: Path, profile: SessionProfile, has_episodes: bool) -> None:
    """Accept `profile` for `directory`: a folder without episodes gets it (a session that ended
    before its first episode binds nothing), one with episodes and a profile must match it;
    episodes without a profile (recorded outside a session) cannot be checked and are refused."""
    if has_episodes and (directory / PROFILE_FILE).exists():
        differences = profile.differences(SessionProfile.read(directory))
        if differences:
            raise InputError(f"{directory} holds episodes recorded differently; not resuming there: "
                             + "; ".join(differences) + ". Record into another folder.")
        return
    if has_episodes:
        raise InputError(f"{directory} holds episodes but no {PROFILE_FILE} (recorded outside a session): "
                         "what they were recorded with is unknown; record the session into another folder")
    directory.mkdir(parents=True, exist_ok=True)
    profile.write(directory)
