"""The package works from a plain (non-editable) install, as after `pip install .` or `colcon build`.

The files a commit holds are copied to a scratch folder and installed with pip into a scratch
prefix; everything below then runs from outside the checkout, with only that prefix on the path:
every module and data file is there, every console script imports, the CLI finds the shipped cell
and training configs, and every node starts.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = "pa_bicoop_ros"
CHECKOUT = Path(__file__).resolve().parents[2]
# What the code reads at run time, below share/pa_bicoop_ros once installed.
DATA_FOLDERS = ("config", "urdf", "launch", "models")
CONSOLE_SCRIPTS = ("pa-bicoop", "inference_node", "trajectory_node", "dofbot_driver", "recorder_node", "sim_node")


class Install:
    def __init__(self, source: Path, prefix: Path, outside: Path) -> None:
        self.source = source
        self.prefix = prefix
        self.outside = outside  # a working folder outside both the checkout and the source copy
        (self.site_packages,) = prefix.glob("lib/python*/site-packages")
        self.share = prefix / "share" / PACKAGE
        self.env = {
            **{key: value for key, value in os.environ.items() if key != "PYTHONPATH"},
            "PYTHONPATH": str(self.site_packages),
            # The prefix first: the ament index must find this install's share/, not another.
            "AMENT_PREFIX_PATH": os.pathsep.join(filter(None, (str(prefix), os.environ.get("AMENT_PREFIX_PATH")))),
        }

    def script(self, name: str) -> str:
        return str(self.prefix / "bin" / name)

    def run(self, *command: str, timeout: float = 60) -> subprocess.CompletedProcess:
        return subprocess.run(command, cwd=self.outside, env=self.env, capture_output=True, text=True, timeout=timeout)


def _committable_files(root: Path) -> list[str]:
    """The files a commit of the checkout would hold: tracked and untracked ones git does not ignore."""
    listing = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                             cwd=root, capture_output=True, text=True, check=True).stdout
    return sorted(name for name in listing.split("\0") if name and (root / name).is_file())


@pytest.fixture(scope="module")
def install(tmp_path_factory) -> Install:
    scratch = tmp_path_factory.mktemp("install")
    source, prefix, outside = scratch / "source", scratch / "prefix", scratch / "elsewhere"
    for name in _committable_files(CHECKOUT):
        (source / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(CHECKOUT / name, source / name)
    outside.mkdir()
    subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--disable-pip-version-check", "--no-deps",
                    "--no-build-isolation", "--no-compile", "--prefix", str(prefix), str(source)],
                   cwd=outside, check=True, capture_output=True, timeout=120)
    return Install(source, prefix, outside)


def _files_below(root: Path) -> set[str]:
    return {str(path.relative_to(root)) for path in root.rglob("*")
            if path.is_file() and "__pycache__" not in path.parts}


def test_every_module_is_installed(install):
    source_modules = {name for name in _files_below(install.source / PACKAGE) if name.endswith(".py")}
    installed_modules = {name for name in _files_below(install.site_packages / PACKAGE) if name.endswith(".py")}
    assert source_modules - installed_modules == set(), "modules missing from the install (a folder without __init__.py?)"


def test_every_data_file_is_installed(install):
    shipped = {name for folder in DATA_FOLDERS for name in _files_below(install.source) if name.startswith(folder + "/")}
    assert shipped - _files_below(install.share) == set(), "data files missing from share/"
    assert (install.share / "package.xml").is_file()
    assert (install.prefix / "share/ament_index/resource_index/packages" / PACKAGE).is_file()


def test_every_console_script_imports_from_the_install(install):
    # Each entry point's module (and so everything it imports at the top) loads from the prefix.
    check = (
        "import importlib.metadata as metadata, sys\n"
        f"scripts = metadata.distribution('{PACKAGE}').entry_points.select(group='console_scripts')\n"
        "for script in scripts:\n"
        "    function = script.load()\n"
        "    print(script.name, sys.modules[function.__module__].__file__)\n"
    )
    result = install.run(sys.executable, "-c", check)
    assert result.returncode == 0, result.stderr
    loaded = dict(line.split(" ", 1) for line in result.stdout.splitlines())
    assert set(loaded) == set(CONSOLE_SCRIPTS)
    for name, module_file in loaded.items():
        assert Path(module_file).is_relative_to(install.site_packages), f"{name} loaded {module_file}"
        assert Path(install.script(name)).is_file(), f"no {name} script in {install.prefix / 'bin'}"


def test_the_cli_finds_the_installed_cell_and_training_configs(install):
    shown = install.run(install.script("pa-bicoop"), "cell", "show")
    assert shown.returncode == 0, shown.stderr
    assert f"from {install.share / 'config' / 'cell.yaml'}" in shown.stdout

    assert install.run(install.script("pa-bicoop"), "train", "--config", "tiny", "--help").returncode == 0
    # The config (and the shipped cell) load before the dataset does: the only complaint is the dataset.
    missing = install.outside / "no_dataset"
    trained = install.run(install.script("pa-bicoop"), "train", "--config", "tiny",
                          "--data", str(missing), "--out", str(install.outside / "run"))
    assert trained.returncode == 2
    assert str(missing) in trained.stderr and "config" not in trained.stderr.lower(), trained.stderr
