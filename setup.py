"""ament_python package setup: `colcon build` on a Jazzy install, `pip install .` (or `-e .`) in a venv.

Everything the code reads at run time is installed under share/pa_bicoop_ros (resources.py finds it
there): every file below the data folders, subfolders included, so a new config is never left out.
test/install/test_install.py installs the package into a scratch prefix and checks it is all there.
"""

import os

from setuptools import find_packages, setup

PACKAGE = "pa_bicoop_ros"
SHARE = f"share/{PACKAGE}"
# The folders of run-time data, installed whole under share/pa_bicoop_ros.
DATA_FOLDERS = ("config", "urdf", "launch", "models")


def data_files(folders):
    """(install folder, files) for every folder below `folders` that holds files (bytecode left out)."""
    entries = []
    for top in folders:
        for folder, subfolders, files in sorted(os.walk(top)):
            subfolders[:] = sorted(name for name in subfolders if name != "__pycache__")
            paths = sorted(os.path.join(folder, name) for name in files if not name.endswith(".pyc"))
            if paths:
                entries.append((f"{SHARE}/{folder}", paths))
    return entries


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (SHARE, ["package.xml"]),
        *data_files(DATA_FOLDERS),
    ],
    install_requires=["setuptools"],
    # `pa-bicoop dataset export-lerobot` (data/lerobot_export.py); both are in requirements.lock too.
    extras_require={"lerobot": ["pyarrow", "av"]},
    zip_safe=True,
    maintainer="pa_bicoop_ros maintainers",
    description="PA-BiCoop bimanual policy on two DoFbot arms under ROS 2 Jazzy",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "pa-bicoop = pa_bicoop_ros.cli.main:main",
            "inference_node = pa_bicoop_ros.nodes.inference_node:main",
            "trajectory_node = pa_bicoop_ros.nodes.trajectory_node:main",
            "dofbot_driver = pa_bicoop_ros.nodes.dofbot_driver:main",
            "recorder_node = pa_bicoop_ros.nodes.recorder_node:main",
            "sim_node = pa_bicoop_ros.nodes.sim_node:main",
        ],
    },
)
