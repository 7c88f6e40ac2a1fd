"""Where the package's data (config/, urdf/, models/) lives: the source tree or the install's share/."""

from __future__ import annotations

import sys
from functools import lru_cache
from pathlib import Path

PACKAGE_NAME = "pa_bicoop_ros"


@lru_cache(maxsize=1)
def share_directory() -> Path:
    """The root that holds config/, urdf/ and models/.

    Run from a source checkout (or a `pip install -e .`), that is the checkout itself; after
    `colcon build` it is the ament share directory; after a plain `pip install` it is
    `<prefix>/share/pa_bicoop_ros`, where setup.py's data_files put them.
    """
    source_root = Path(__file__).resolve().parent.parent
    if (source_root / "package.xml").is_file():
        return source_root
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE_NAME))
    except (ImportError, LookupError, ValueError):
        pass
    installed = Path(sys.prefix) / "share" / PACKAGE_NAME
    if installed.is_dir():
        return installed
    raise FileNotFoundError(
        f"cannot find the {PACKAGE_NAME} share directory (config/, urdf/): looked in {source_root}, "
        f"the ament index and {installed}"
    )


def default_cell_file() -> Path:
    return share_directory() / "config" / "cell.yaml"


def fastdds_profile_file() -> Path:
    """The FastDDS profile (shared memory + loopback UDP) for image-heavy processes on one host."""
    return share_directory() / "config" / "fastdds.xml"


def default_checkpoint_file() -> Path:
    """The shipped PA-BiCoop checkpoint for the default cell (see its model card beside it)."""
    return share_directory() / "models" / "pa_bicoop_cpu.pt"


def shipped_config_path(kind: str, name_or_file: str | Path) -> Path:
    """`config/<kind>/<name>.yaml` for a shipped config's name (e.g. model "cpu"), or the YAML file given."""
    path = Path(name_or_file)
    if path.suffix in (".yaml", ".yml"):
        return path
    return share_directory() / "config" / kind / f"{name_or_file}.yaml"
